"""A wp.Volume (NanoVDB float grid) on the render device, read in place (docs/formats.md, "NanoVDB").

Nothing dense: the kernels look the values up (value kind "nanovdb", kernels/interp.py value_funcs), the
empty-space test is per tile of the domain's tile grid (one byte per 8^3 voxels), the paper's node
gradients are found from lookups at each sample, and the per-tile value ranges are per allocated tile.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import warp as wp

from ..errors import InputError
from ..kernels.interp import TILE_SHIFT, NanoVDBRef
from ..kernels import sparse as K
from ..scene import Volume
from .precision import Precision


@dataclass
class SparseTiles:
    """The allocated tiles of a wp.Volume and what the frames need of them."""

    volume: object  # the wp.Volume (kept alive with the device volume)
    tiles: wp.array  # vec3i per allocated tile: its index origin
    ranges: wp.array  # vec2f per allocated tile: (min, max) of its voxels in the domain
    counts: wp.array  # int32 per allocated tile: its voxels in the domain (0: outside)
    tile_lo: tuple  # the domain's first tile (index >> 3) per axis
    tile_shape: tuple  # tiles of the domain's tile grid per axis
    tile_base: tuple  # node (i, j, k) lies in tile ((i, j, k) + tile_base) >> 3 of that grid
    background: float
    count: int  # allocated tiles (entries of tiles, ranges, counts that are real)
    active_tiles: int  # allocated tiles in the domain
    nbytes: int  # device bytes vrwarp holds for it (besides the NanoVDB grid itself)


def background_of(volume) -> float:
    """A wp.Volume's background value (the lookup of an index no tile holds)."""
    out = wp.zeros(1, dtype=wp.float32, device=volume.device)
    wp.launch(K.background_kernel, dim=1, inputs=[volume.id], outputs=[out], device=volume.device)
    return float(out.numpy()[0])


def _tiles(volume) -> tuple[wp.array, int]:
    """(vec3i per allocated tile: its index origin (at least one entry), how many there are)."""
    n = int(volume.get_tile_count())
    out = wp.zeros(max(n, 1), dtype=wp.vec3i, device=volume.device)
    if n:
        volume.get_tiles(out=out)
    return out, n


def check_device(volume: Volume, device) -> None:
    here = str(volume.values.device)
    if here != str(device):
        raise InputError(f"Volume.values: the wp.Volume is on {here}, the render on {device}; render with "
                         f"RenderSettings(device={here!r}) (a NanoVDB volume is read in place, never copied)",
                         field="Volume.values")


def sparse_tiles(volume: Volume, device) -> SparseTiles:
    """The tiles of ``volume`` (a wp.Volume Volume) and their value ranges in its domain."""
    check_device(volume, device)
    vol = volume.values
    lo, hi = volume.index_bbox
    tiles, n = _tiles(vol)
    ranges = wp.empty(max(n, 1), dtype=wp.vec2f, device=device)
    counts = wp.zeros(max(n, 1), dtype=wp.int32, device=device)
    if n:
        wp.launch(K.tile_range_kernel, dim=n, inputs=[vol.id, tiles, wp.vec3i(*lo), wp.vec3i(*hi), K.TILE ** 3],
                  outputs=[ranges, counts], device=device)
    tile_lo = tuple(a >> TILE_SHIFT for a in lo)
    tile_shape = tuple((b >> TILE_SHIFT) - a + 1 for a, b in zip(tile_lo, hi))
    tile_base = tuple(a - (t << TILE_SHIFT) for a, t in zip(lo, tile_lo))
    active = int(np.count_nonzero(counts.numpy()[:n])) if n else 0
    nbytes = max(n, 1) * (12 + 8 + 4) + int(np.prod(tile_shape))
    return SparseTiles(volume=vol, tiles=tiles, ranges=ranges, counts=counts, tile_lo=tile_lo, tile_shape=tile_shape,
                       tile_base=tile_base, background=background_of(vol), count=n, active_tiles=active, nbytes=nbytes)


def reference(volume: Volume, device) -> wp.array:
    """The 1x1x1 NanoVDBRef the kernels get in the values' place."""
    r = NanoVDBRef()
    r.id = volume.values.id
    r.offset = wp.vec3i(*volume.index_bbox[0])
    return wp.array([r], dtype=NanoVDBRef, device=device).reshape((1, 1, 1))


def sparse_g_eps(values: wp.array, tiles: SparseTiles, volume: Volume, p: Precision, device) -> float:
    """g_eps (rendering model §3) of a wp.Volume: 1e-6 times its largest node-gradient norm."""
    max_sq = wp.zeros(1, dtype=wp.float64, device=device)
    n = tiles.count if tiles.active_tiles else 0
    if n:
        wp.launch(K.max_gradient_kernel(p.dtype), dim=(n, (K.TILE + 2) ** 3),
                  inputs=[values, tiles.tiles, wp.vec3i(*volume.index_bbox[0]), wp.vec3i(*volume.shape)],
                  outputs=[max_sq], device=device)
    return 1e-6 * math.sqrt(float(max_sq.numpy()[0]))


def build_tile_visibility(tiles: SparseTiles, tf_arg, p: Precision, device) -> wp.array:
    """uint8 per tile of the domain's tile grid: 1 where the TF's opacity is above 0 on the tile's value range
    (an unallocated tile: at the background). A new array each time: renders in flight keep theirs."""
    background_visible, scatter_visible = K.tile_visibility_kernels(p.dtype)
    flag = wp.zeros(1, dtype=wp.int32, device=device)
    wp.launch(background_visible, dim=1, inputs=[tf_arg, p.dtype(tiles.background)], outputs=[flag], device=device)
    visible = wp.full(tiles.tile_shape, int(flag.numpy()[0]), dtype=wp.uint8, device=device)
    n = tiles.count if tiles.active_tiles else 0
    if n:
        wp.launch(scatter_visible, dim=n, inputs=[tf_arg, tiles.tiles, tiles.ranges, tiles.counts,
                                                  wp.vec3i(*tiles.tile_lo)], outputs=[visible], device=device)
    return visible


def build_sparse_device_volume(volume: Volume, p: Precision, device):
    """The DeviceVolume of a wp.Volume Volume: its reference in the values' place, the axes and bucket tables
    (per axis), 1-cell placeholders for the dense per-cell ranges, and its tiles (``dv.sparse``)."""
    from .volume import DeviceVolume, lookup_arrays

    tiles = sparse_tiles(volume, device)
    axes, _tables, buckets, cells = lookup_arrays(volume, p, device)
    placeholder = wp.zeros((1, 1, 1), dtype=p.dtype, device=device)
    return DeviceVolume(values=reference(volume, device), axes=axes, buckets=buckets, cells=cells,
                        cell_min=placeholder, cell_max=placeholder, version=volume.version, value_type="nanovdb",
                        sparse=tiles)


def build_sparse_bricks(tile_visible: wp.array, tiles: SparseTiles, cell_shape: tuple, device) -> wp.array:
    """Brick leaping's brick visibility (device/bricks.py) from a wp.Volume's tile visibility."""
    from .bricks import brick_counts

    bricks = wp.empty(brick_counts(cell_shape), dtype=wp.uint8, device=device)
    wp.launch(K.brick_visibility_kernel, dim=bricks.shape, inputs=[tile_visible, wp.vec3i(*tiles.tile_base),
                                                                   wp.vec3i(*cell_shape)],
              outputs=[bricks], device=device)
    return bricks
