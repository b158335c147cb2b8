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


def render(scene: Scene, settings: RenderSettings | None = None):
    """Render ``scene`` to a float32 ``(H, W, 4)`` array: linear RGB + alpha, row 0 at the top."""
    from .render import render as _render

    return _render(scene, settings if settings is not None else RenderSettings())


def load_usd(path, frame=None):
    """Read a USD scene at an integer frame (default: the stage's start) -> (Scene, RenderSettings)."""
    from .usd_scene import load_usd as _load_usd

    return _load_usd(path, frame)


__all__ = [
    "AmbientLight", "Camera", "DirectionalLight", "GridKind", "InputError", "Material", "PointLight",
    "RectilinearGrid", "RenderError", "RenderSettings", "Scene", "SceneFileError", "SpotLight",
    "TransferFunction", "UniformGrid", "Volume", "VrwarpError", "load_usd", "render", "__version__",
]
