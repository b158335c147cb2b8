"""How to render: :class:`RenderSettings` (image size, sampling, compositing, precision, device,
tiling), the byte sizes it accepts, and the limits the renderer modules share.

Imports only :mod:`vrwarp.errors` and the argument checks in :mod:`vrwarp._validate`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._validate import choice, positive_int, scalar, vec
from .errors import InputError

MAX_PLANES = 10_000_000  # slab planes per ray: a sampling this fine is a mistake, not a render
MAX_PIXELS = 2**31 - 1  # kernels index pixels with int32

COMPOSITING_MODES = ("physical", "paper", "preintegrated")
# pre-integrated segments (rendering model §12): the value linear between the segment's ends (SPEC 11.2), or
# piecewise linear through the cell faces the segment crosses (the trilinear field's value at each face)
PREINTEGRATIONS = ("ends", "faces")
BLEND_MODES = ("composite", "mip", "minip", "average")  # SPEC 11.3; all but composite are unshaded
SHADOW_METHODS = ("march", "sweep")  # how a directional light's shadow volume is filled (rendering model §13)
PRECISIONS = ("float32", "float64")
INTERPOLATIONS = ("trilinear", "nearest")
CELL_LOOKUPS = ("table", "search")
GRADIENTS = ("paper", "analytic", "central")
# opt-in approximations (docs/accuracy.md gives what each costs in PSNR): float32 only
SHADING_MODES = ("exact", "table")  # table: directional lights shaded from a per-frame table of normal directions
GRADIENT_STORAGES = ("exact", "float16")  # float16: node gradients kept as float16 triples (8 bytes a node)
TRANSFER_TABLE_MAX = 1 << 20  # entries of a baked transfer-function table


@dataclass(frozen=True)
class RenderSettings:
    """How to render: image size, sampling, termination, compositing, precision, device.

    ``sampling_distance`` is in the volume's local units (None: L_ref);
    ``samples_per_ray`` (exactly that many planes over the volume's depth) wins over it.
    ``cell_lookup`` picks how rectilinear grids find a sample's cell: "table" (O(1)
    bucket table + short walk) or "search" (the paper's per-axis search); both are exact.
    ``gradient`` is how a sample's gradient is estimated (rendering model §3): "paper" (interpolated
    node gradients), "analytic" (of the trilinear interpolant) or "central" (central
    differences of the reconstructed field at the sample).
    The screen is split into tiles (the paper's screen split): ``tile_size`` (w, h) pixels,
    or interleaved row groups sized so each tile's per-pixel state fits ``max_memory``
    (bytes, or a string such as "256MB"); ``threads`` workers (None: all cores) render
    tiles concurrently. The image is bit-identical for every split and thread count.
    ``compositing``: "physical" (point samples, rendering model §6), "paper" (the seed's formulas) or
    "preintegrated" (each segment between two planes integrated exactly for a linear value, §12).
    ``preintegration`` (with ``compositing="preintegrated"``): "ends" (the value linear between a segment's
    two samples, SPEC 11.2) or "faces" (also split at every cell face the segment crosses, where the
    trilinear field's value and gradient are taken, each piece lit at its middle: far more accurate at few
    samples, a piece's cost per face; §12).
    ``jitter``: each pixel's planes shifted by a fixed offset in [-dt/2, dt/2) from a hash of the pixel
    (rings become fine noise; still the same image for every split and thread count).
    ``blend``: "composite" (front-to-back compositing), or one value per ray: "mip" (the largest
    reconstructed value of its in-domain samples), "minip" (the smallest), "average" (their mean), shown
    with the raw TF opacity, unshaded; blend modes ignore ``compositing`` and ``early_termination``
    (rendering model §13).
    ``shadow_method``: how a shadowed directional light's transmittance volume is filled (rendering model
    §13): "march" (from every node toward the light) or "sweep" (rays parallel to the light, swept layer
    by layer: about 6x cheaper a first frame, a little less accurate; docs/accuracy.md). Point and spot
    lights always march.

    Opt-in approximations (float32 only; each one's PSNR cost is in docs/accuracy.md, and a frame's metadata
    and ``vrwarp info`` list those in use, :attr:`approximations`):
    ``shading``: "exact" (default) or "table": directional lights are shaded from a table over
    quantized normal directions, rebuilt every frame (VTK's trade; the ambient term, point and spot lights
    and shadowed lights stay exact; a perspective view shades the table for the camera's axis). ``transfer_table``: None (default: the knots are searched per sample) or N: colour and
    opacity (its unit-distance correction included) are looked up in a table of N entries over the
    knots' value range, linearly interpolated. ``gradient_storage``: "exact" (default: node gradients in the
    precision's own floats) or "float16" (half the bytes a node; rendering model §3's node gradients rounded).
    """

    width: int = 250
    height: int = 250
    samples_per_ray: int | None = None
    sampling_distance: float | None = None
    early_termination: float = 1e-4
    compositing: str = "physical"
    precision: str = "float32"
    interpolation: str = "trilinear"
    background: tuple[float, float, float] = (0.0, 0.0, 0.0)
    device: str = "cpu"
    cell_lookup: str = "table"
    gradient: str = "paper"
    jitter: bool = False
    shadow_step: float = 0.5
    shadow_resolution: int = 1
    threads: int | None = None
    tile_size: tuple[int, int] | None = None
    max_memory: int | str | None = None
    blend: str = "composite"
    shadow_method: str = "march"
    shading: str = "exact"
    transfer_table: int | None = None
    gradient_storage: str = "exact"
    preintegration: str = "ends"

    def __post_init__(self):
        for name in ("width", "height"):
            object.__setattr__(self, name, positive_int(getattr(self, name), f"RenderSettings.{name}"))
        if self.width * self.height > MAX_PIXELS:
            raise InputError(f"RenderSettings.width x height: {self.width} x {self.height} pixels exceeds the "
                             f"limit of {MAX_PIXELS} (pixel indices are 32-bit)", field="RenderSettings.width")
        spr = positive_int(self.samples_per_ray, "RenderSettings.samples_per_ray", optional=True)
        if spr is not None and spr > MAX_PLANES:
            raise InputError(f"RenderSettings.samples_per_ray: {spr} planes per ray exceeds the limit of "
                             f"{MAX_PLANES}", field="RenderSettings.samples_per_ray")
        object.__setattr__(self, "samples_per_ray", spr)
        if self.sampling_distance is not None:
            object.__setattr__(self, "sampling_distance",
                               scalar(self.sampling_distance, "RenderSettings.sampling_distance", positive=True))
        object.__setattr__(self, "early_termination",
                           scalar(self.early_termination, "RenderSettings.early_termination", minimum=0.0, maximum=1.0))
        choice(self.compositing, "RenderSettings.compositing", COMPOSITING_MODES)
        choice(self.precision, "RenderSettings.precision", PRECISIONS)
        choice(self.interpolation, "RenderSettings.interpolation", INTERPOLATIONS)
        choice(self.cell_lookup, "RenderSettings.cell_lookup", CELL_LOOKUPS)
        choice(self.gradient, "RenderSettings.gradient", GRADIENTS)
        choice(self.blend, "RenderSettings.blend", BLEND_MODES)
        choice(self.shadow_method, "RenderSettings.shadow_method", SHADOW_METHODS)
        choice(self.shading, "RenderSettings.shading", SHADING_MODES)
        choice(self.preintegration, "RenderSettings.preintegration", PREINTEGRATIONS)
        choice(self.gradient_storage, "RenderSettings.gradient_storage", GRADIENT_STORAGES)
        if self.transfer_table is not None:
            n = positive_int(self.transfer_table, "RenderSettings.transfer_table")
            if not 2 <= n <= TRANSFER_TABLE_MAX:
                raise InputError(f"RenderSettings.transfer_table: expected 2 to {TRANSFER_TABLE_MAX} entries (or None), "
                                 f"got {n}", field="RenderSettings.transfer_table")
            object.__setattr__(self, "transfer_table", n)
        if self.approximations and self.precision == "float64":
            name = "RenderSettings." + self.approximations[0].split("=")[0]
            raise InputError(f"{name}: {', '.join(self.approximations)} is a float32 approximation; float64 "
                             f"renders stay exact (use precision='float32', or drop it)", field=name)
        if not isinstance(self.jitter, (bool, np.bool_)):
            raise InputError(f"RenderSettings.jitter: expected True or False, got {self.jitter!r}",
                             field="RenderSettings.jitter")
        object.__setattr__(self, "jitter", bool(self.jitter))
        object.__setattr__(self, "shadow_step", scalar(self.shadow_step, "RenderSettings.shadow_step", positive=True))
        object.__setattr__(self, "shadow_resolution", positive_int(self.shadow_resolution,
                                                                   "RenderSettings.shadow_resolution"))
        if self.shadow_resolution > 16:
            raise InputError(f"RenderSettings.shadow_resolution: at most 16 shadow nodes a cell per axis, got "
                             f"{self.shadow_resolution}", field="RenderSettings.shadow_resolution")
        object.__setattr__(self, "background", vec(self.background, 3, "RenderSettings.background", nonnegative=True))
        object.__setattr__(self, "threads", positive_int(self.threads, "RenderSettings.threads", optional=True))
        if self.tile_size is not None:
            object.__setattr__(self, "tile_size", _tile_size(self.tile_size))
        if self.max_memory is not None:
            object.__setattr__(self, "max_memory", parse_bytes(self.max_memory, "RenderSettings.max_memory"))
        if not isinstance(self.device, str) or not (self.device == "cpu" or self.device.startswith("cuda")):
            raise InputError(f"RenderSettings.device: expected 'cpu' or 'cuda[:N]', got {self.device!r}",
                             field="RenderSettings.device")

    @property
    def approximations(self) -> tuple[str, ...]:
        """The opt-in approximations in use, as ``name=value`` texts (empty: an exact render)."""
        out = []
        if self.shading != "exact":
            out.append(f"shading={self.shading}")
        if self.transfer_table is not None:
            out.append(f"transfer_table={self.transfer_table}")
        if self.gradient_storage != "exact":
            out.append(f"gradient_storage={self.gradient_storage}")
        return tuple(out)


def _tile_size(value) -> tuple[int, int]:
    name = "RenderSettings.tile_size"
    ts = (value, value) if isinstance(value, (int, np.integer)) else value
    try:
        tw, th = ts
        if any(isinstance(v, (bool, np.bool_)) or int(v) != v for v in (tw, th)):
            raise ValueError("not whole numbers")
        tw, th = int(tw), int(th)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InputError(f"{name}: expected (width, height) in whole pixels, got {value!r}", field=name) from exc
    if tw < 1 or th < 1:
        raise InputError(f"{name}: must be >= 1 pixel, got {value!r}", field=name)
    return tw, th


_UNITS = {"": 1, "B": 1, "KB": 10**3, "MB": 10**6, "GB": 10**9, "TB": 10**12,
          "KIB": 2**10, "MIB": 2**20, "GIB": 2**30, "TIB": 2**40}


def parse_bytes(value, name: str) -> int:
    """Bytes from an int or a string such as "256MB", "1.5 GiB"; errors name ``name`` (their ``field``)."""
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        n = int(value)
    elif isinstance(value, str):
        text = value.strip().upper().replace(" ", "")
        num = text.rstrip("KMGTIB")
        unit = text[len(num):]
        try:
            n = int(float(num) * _UNITS[unit])
        except (ValueError, KeyError, OverflowError) as exc:
            raise InputError(f"{name}: expected bytes such as 268435456 or '256MB', got {value!r}",
                             field=name) from exc
    else:
        raise InputError(f"{name}: expected bytes such as 268435456 or '256MB', got {value!r}", field=name)
    if n < 1:
        raise InputError(f"{name}: must be positive, got {value!r}", field=name)
    return n


__all__ = ["BLEND_MODES", "CELL_LOOKUPS", "COMPOSITING_MODES", "GRADIENTS", "GRADIENT_STORAGES", "INTERPOLATIONS",
           "MAX_PIXELS", "MAX_PLANES", "PRECISIONS", "PREINTEGRATIONS", "RenderSettings", "SHADING_MODES", "TRANSFER_TABLE_MAX",
           "parse_bytes"]
