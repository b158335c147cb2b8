"""USD scene reader (rendering model §9): the only package of vrwarp that imports ``pxr``.

``UsdScene(path)`` opens a stage once and turns any integer frame into the plain
dataclasses of :mod:`vrwarp.scene` (``frame(f) -> (Scene, RenderSettings)``);
``load_usd(path, frame)`` is the one-shot form. Every value is read at the
frame's time code, so anything time-sampled in the file animates.

Rules the reader follows (documented for users in ``scenes/README.md``):

- Only *authored* values are read; anything unauthored takes the fallbacks in
  :data:`.attrs.ATTRIBUTES`, which equal the codeless schema's (a test checks it).
  So a scene reads the same with and without the schema plugin registered.
- Everything the file says that vrwarp does not render (light filters, IES
  profiles, textured domes, unsupported light types, ...) is reported once per
  stage as a :class:`UsdSceneWarning`; nothing is dropped silently. So is every authored
  ``vrwarp:`` attribute the table does not define for its prim's kind (with the nearest valid
  name, or the prim it belongs on), an unauthored DistantLight intensity (UsdLux's 50000), and
  a light whose E is more than 100x off the median of the scene's other lights.
- Bad scenes raise :class:`vrwarp.errors.SceneFileError` naming the file, the
  prim, the attribute and what was expected.
- Data files are cached across frames: an animation of a static volume reads
  its file once and reuses the same :class:`vrwarp.Volume` object (the renderer
  caches device copies and gradients per object).

Modules: :mod:`.stage` (opening, discovery, static checks, frames), :mod:`.attrs` (the
attribute table and typed getters), :mod:`.convert` (camera, settings, lights, transfer
function, material), :mod:`.volume` (field asset -> Volume through :mod:`vrwarp.readers`),
``schema/`` (the codeless schema plugin). Importing this package registers the plugin;
``import vrwarp`` does not import it.
"""

from pathlib import Path

from pxr import Plug

SCHEMA_DIR = Path(__file__).resolve().parent / "schema"


def register_schema() -> None:
    """Register vrwarp's codeless USD schema plugin (idempotent: USD registers a path once).

    It must happen before the first stage or schema-registry use in the process
    to take effect (later, USD ignores it silently and scenes still load with
    vrwarp's own defaults). Importing :mod:`vrwarp.usd` calls it.
    """
    Plug.Registry().RegisterPlugins(str(SCHEMA_DIR))


register_schema()

# after the plugin: these import the rest of pxr
from .attrs import ATTRIBUTES, FIELD_DEFAULTS, SETTINGS_DEFAULTS, VOLUME_DEFAULTS, UsdSceneWarning  # noqa: E402
from .stage import LightInfo, UsdScene, load_usd  # noqa: E402

__all__ = ["ATTRIBUTES", "FIELD_DEFAULTS", "SCHEMA_DIR", "SETTINGS_DEFAULTS", "VOLUME_DEFAULTS", "LightInfo",
           "UsdScene", "UsdSceneWarning", "load_usd", "register_schema"]
