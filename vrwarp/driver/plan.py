"""The frame's plan: its planes (rendering model, section 6) and the screen split into tiles."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

from ..errors import InputError
from ..scene import Scene
from ..settings import MAX_PLANES, RenderSettings

__all__ = ["SlabPlan", "plan_slabs", "Tile", "split_tiles", "bytes_per_pixel", "bytes_per_node", "resolve_threads",
           "sparse_bytes"]


@dataclass(frozen=True)
class SlabPlan:
    """The planes of a frame (rendering model §6), world units along the camera's forward axis."""

    t_near: float
    t_far: float
    dt: float
    plane_count: int
    world_scale: float  # s = |det|^(1/3)
    ref_length_world: float  # s * L_ref

    def plane_depth(self, k: int) -> float:
        return self.t_near + (k + 0.5) * self.dt


def plan_slabs(scene: Scene, settings: RenderSettings) -> SlabPlan | None:
    """Depth range of the volume's box in view, clipped; None when nothing of it is in view."""
    eye, _, _, forward = scene.camera.basis()
    depths = (scene.volume.corners_world() - eye) @ forward
    near, far = scene.camera.clipping_range
    t_near = max(float(depths.min()), near)
    t_far = min(float(depths.max()), far)
    if not t_far > t_near:
        return None
    s = scene.volume.world_scale()
    l_ref = scene.unit_distance()
    if settings.samples_per_ray is not None:
        plane_count = settings.samples_per_ray
        dt = (t_far - t_near) / plane_count
    else:
        local = settings.sampling_distance if settings.sampling_distance is not None else l_ref
        dt = local * s
        n = (t_far - t_near) / dt
        if not n <= MAX_PLANES:
            raise InputError(f"RenderSettings.sampling_distance: {local:g} (local units) gives {n:.3g} planes "
                             f"over the volume's depth; the limit is {MAX_PLANES}",
                             field="RenderSettings.sampling_distance")
        plane_count = max(1, math.ceil(n))
    return SlabPlan(t_near=t_near, t_far=t_far, dt=dt, plane_count=plane_count, world_scale=s,
                    ref_length_world=s * l_ref)


@dataclass(frozen=True)
class Tile:
    """Pixels (row_start + row_step * i, col_start + c) for i < row_count, c < col_count."""

    row_start: int
    row_step: int
    row_count: int
    col_start: int
    col_count: int

    @property
    def pixel_count(self) -> int:
        return self.row_count * self.col_count


def bytes_per_pixel(precision: str) -> int:
    """Per-pixel state of a tile: 5 vec3 and a scalar of ray data in ``precision``, the colour and
    transmittance accumulators in float64, a plane range and last plane, an entrant slot, three
    list slots and the live list's cell (3 int32) and fractions (a vec3), and the pre-integrated
    segments' front end (4 float64) and gradient, its plane and the last empty cell (3 int32)."""
    s = 4 if precision == "float32" else 8
    return 16 * s + 24 + 8 + 8 + 4 + 4 + 3 * 4 + 12 + 3 * s + 32 + 3 * s + 4 + 12


def bytes_per_node(precision: str, node_gradients: bool, color_field: bool = False,
                   shadow_layers: int = 0, shadow_resolution: int = 1, gradient_storage: str = "exact",
                   value_type: str = "") -> int:
    """Device bytes a volume node holds while frames render (rendering model §1): its value in the
    render precision, the (gradient, value) vec4 when the variant reads node gradients, the colour
    field's value, a transmittance per shadowed light; and per cell (one per node, near enough) the
    value range of empty-space skipping and its visibility byte. Shadow volumes finer than the grid
    (``shadow_resolution`` > 1) add theirs on top. ``gradient_storage="float16"``: the node gradients take
    a vec4h (8 bytes) instead. ``value_type``: an integer type the values keep (Volume.stored_type), its size."""
    s = 4 if precision == "float32" else 8
    value = {"uint8": 1, "int8": 1, "uint16": 2, "int16": 2}.get(value_type, s)
    shadows = s * shadow_layers if shadow_resolution == 1 else 0
    gradients = (8 if gradient_storage == "float16" else 4 * s) if node_gradients else 0
    return value + gradients + (s if color_field else 0) + shadows + 2 * s + 1


def sparse_bytes(volume) -> tuple[int, int, int]:
    """A wp.Volume Volume's device footprint: (its NanoVDB grid's bytes, vrwarp's per-tile arrays' bytes (24 per
    allocated tile, 1 per tile of the domain's tile grid), its stored voxels)."""
    vol = volume.values
    tiles = int(vol.get_tile_count())
    lo, hi = volume.index_bbox
    domain_tiles = 1
    for a, b in zip(lo, hi):
        domain_tiles *= (b >> 3) - (a >> 3) + 1
    return int(vol.get_grid_info().size_in_bytes), 24 * max(tiles, 1) + domain_tiles, int(vol.get_voxel_count())


def resolve_threads(settings: RenderSettings, pixel_bytes: int | None = None) -> int:
    """Worker threads: as asked (None: all cores), no more than the memory budget can feed one pixel each."""
    threads = getattr(settings, "threads", None)
    threads = max(1, os.cpu_count() or 1) if threads is None else threads
    budget = getattr(settings, "max_memory", None)
    if budget is not None and pixel_bytes:
        threads = max(1, min(threads, budget // pixel_bytes))
    return threads


_BANDS_FROM_BYTES = 16 * 2**20  # a thread's row group above this: bands instead
_BAND_BYTES = 9 * 2**19  # 4.5 MB of per-pixel state a band


SAMPLES_PER_TILE_MAX = 2**26  # ~0.3 s of work: the render can be interrupted between tiles


def split_tiles(width: int, height: int, settings: RenderSettings, pixel_bytes: int, planes: int = 1
                ) -> list[Tile]:
    """The screen split of the paper: by explicit tile size, else interleaved row groups.

    Interleaved rows (group g takes rows g, g + G, ...) balance work between threads
    without extra tiles; G grows until the tiles the threads hold at once fit ``max_memory``.
    Without a budget, a frame whose row groups would hold over 16 MB of state each is cut into
    bands of adjacent rows (about 4.5 MB each) instead, and one whose row groups would take over
    SAMPLES_PER_TILE_MAX samples into bands of at most that many (so Ctrl-C is seen between them) and
    at most 4.5 MB.
    """
    tile_size = getattr(settings, "tile_size", None)
    if tile_size is not None:
        tw, th = tile_size
        return [Tile(y, 1, min(th, height - y), x, min(tw, width - x))
                for y in range(0, height, th) for x in range(0, width, tw)]
    threads = resolve_threads(settings, pixel_bytes)
    # one row group a thread: per-tile work (setup, entrant sort, launches) is paid once per thread;
    # interleaved rows already give the threads the same work (two a thread measured 0.9 ms slower)
    groups = min(height, threads)
    budget = getattr(settings, "max_memory", None)
    if budget is None and width * -(-height // groups) * planes > SAMPLES_PER_TILE_MAX:
        # very many samples a ray: tiles of a bounded sample count (Ctrl-C acts between them)
        if width * planes > SAMPLES_PER_TILE_MAX:
            cols = max(1, SAMPLES_PER_TILE_MAX // planes)
            return [Tile(y, 1, 1, x, min(cols, width - x)) for y in range(height) for x in range(0, width, cols)]
        # and of at most _BAND_BYTES of state, as the bands below: the queue then evens out the threads
        # (1024^2 at 256 samples a ray: 0.67x of 256-row tiles; 4096^2 at 72: 0.62x of 227-row tiles)
        rows = max(1, min(SAMPLES_PER_TILE_MAX // (width * planes), _BAND_BYTES // (width * pixel_bytes)))
        return [Tile(y, 1, min(rows, height - y), 0, width) for y in range(0, height, rows)]
    if budget is None and width * -(-height // groups) * pixel_bytes > _BANDS_FROM_BYTES:
        # a big frame: bands of adjacent rows whose state stays in cache, taken from a queue
        # (1024x1024 at 256 samples a ray: 12 % faster than two row groups)
        rows = max(1, _BAND_BYTES // (width * pixel_bytes))
        return [Tile(y, 1, min(rows, height - y), 0, width) for y in range(0, height, rows)]
    if budget is not None:
        # the budget is the total: every worker thread holds one tile's state at a time
        max_pixels = budget // (pixel_bytes * threads)
        if max_pixels < 1:
            raise InputError(f"RenderSettings.max_memory: {budget} bytes cannot hold one pixel's state "
                             f"({pixel_bytes} bytes)")
        while groups < height and width * -(-height // groups) > max_pixels:
            groups = min(height, max(groups + 1, groups * 2))
        if width * -(-height // groups) > max_pixels:  # one row is too much: split the columns too
            cols = max_pixels
            return [Tile(y, 1, 1, x, min(cols, width - x)) for y in range(height) for x in range(0, width, cols)]
    return [Tile(g, groups, len(range(g, height, groups)), 0, width) for g in range(groups)]
