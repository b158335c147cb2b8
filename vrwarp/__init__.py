"""vrwarp: Takei's vectorized slab-sweep volume renderer on NVIDIA Warp.

The public API. Importing vrwarp is cheap and changes nothing in the host program (no warning
filter, no Warp, pxr or OpenImageIO import): Warp loads on the first render, pxr on the first
``load_usd`` and OpenImageIO on the first frame written. What an image means:
``docs/rendering-model.md``.
"""

from . import readers  # noqa: F401 (vrwarp.readers.read_volume, ...)
from ._version import __version__
from .defaults import EmptyTransferWarning, default_scene
from .effects import EffectSet, effect_set
from .errors import (BlendLightsWarning, EmptyFrameWarning, InputError, PaperClampWarning, RenderError,
                     SaturatedFrameWarning, SceneFileError, VrwarpError)
from .io.names import expand_pattern
from .jobs import parse_frames
from .picture import Picture, show
from .renderer import Levers, Renderer, estimate_error, render
from .scene import (
    AmbientLight,
    Camera,
    DirectionalLight,
    GridKind,
    Material,
    PointLight,
    RectilinearGrid,
    Scene,
    SpotLight,
    TransferFunction,
    UniformGrid,
    Volume,
)
from .settings import RenderSettings


def write_image(path, image, metadata=None, *, premultiplied: bool = True, opaque: bool | None = None,
                **options):
    """Write a linear RGBA frame ``(H, W, 4)`` to ``path`` (EXR, PNG, JPEG or TIFF by extension),
    verified and atomically; returns the final path. ``premultiplied``: RGB is premultiplied by
    alpha (a render over a black background); False: RGB is already over a background, and 8-bit
    files are then opaque unless ``opaque=False``. Options: see :func:`vrwarp.io.frames.write_frame`."""
    from .io.frames import write_frame

    return write_frame(path, image, metadata, premultiplied=premultiplied, opaque=opaque, **options)


def load_usd(path, frame=None):
    """Read a USD scene at an integer frame (default: the stage's start) -> (Scene, RenderSettings)."""
    from .usd import load_usd as _load_usd

    return _load_usd(path, frame)


__all__ = [
    "AmbientLight", "BlendLightsWarning", "Camera", "DirectionalLight", "EffectSet", "EmptyFrameWarning", "EmptyTransferWarning", "GridKind", "InputError", "Levers", "Material",
    "PaperClampWarning", "Picture", "PointLight", "RectilinearGrid", "RenderError", "RenderSettings", "Renderer", "SaturatedFrameWarning", "Scene",
    "SceneFileError", "SpotLight", "TransferFunction", "UniformGrid", "Volume", "VrwarpError", "__version__",
    "default_scene", "effect_set", "estimate_error", "expand_pattern", "load_usd", "parse_frames", "render", "show", "write_image",
]
