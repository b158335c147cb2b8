"""Device side: Warp start-up, the volume and argument structs on the render device, and the
cache of them that a :class:`vrwarp.renderer.Renderer` owns.

Layering: ``device`` imports ``scene``, ``settings``, ``kernels`` and Warp; nothing below it imports it.
"""

from .cache import DeviceCache
from .precision import Precision, precision_of
from .warp_init import ensure_warp

__all__ = ["DeviceCache", "Precision", "precision_of", "ensure_warp"]
