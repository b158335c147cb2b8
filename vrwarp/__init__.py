"""vrwarp: Takei's vectorized slab-sweep volume renderer on NVIDIA Warp.

Importing vrwarp is cheap: Warp is loaded on the first render, pxr on the
first ``load_usd`` and OpenImageIO on the first frame written.
"""

from .errors import InputError, RenderError, SceneFileError, VrwarpError
from .scene import (
    AmbientLight,
    Camera,
    DirectionalLight,
    GridKind,
    Material,
    PointLight,
    RectilinearGrid,
    RenderSettings,
    Scene,
    SpotLight,
    TransferFunction,
    UniformGrid,
    Volume,
)

__version__ = "0.1.0"

# The driver module imports Warp only when a frame is rendered. Binding the function
# after the submodule import keeps ``vrwarp.render`` the function.
from .render import EffectSet, effect_set, render  # noqa: E402


def load_usd(path, frame=None):
    """Read a USD scene at an integer frame (default: the stage's start) -> (Scene, RenderSettings)."""
    from .usd_scene import load_usd as _load_usd

    return _load_usd(path, frame)


__all__ = [
    "AmbientLight", "Camera", "EffectSet", "effect_set", "DirectionalLight", "GridKind", "InputError", "Material", "PointLight",
    "RectilinearGrid", "RenderError", "RenderSettings", "Scene", "SceneFileError", "SpotLight",
    "TransferFunction", "UniformGrid", "Volume", "VrwarpError", "load_usd", "render", "__version__",
]
