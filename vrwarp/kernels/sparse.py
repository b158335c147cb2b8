"""A wp.Volume (NanoVDB) read in place: its per-tile value ranges and visibility, g_eps, its stored values.

Everything here is per allocated tile (a NanoVDB leaf of 8^3 voxels), or per tile of the domain's tile
grid (one byte each), never per node: memory follows the active voxels. A node of the domain is
``(i, j, k)``, index ``(i, j, k) + offset``; an unallocated tile is all background.
"""


import functools

import warp as wp

from .empty_space import BRICK_CELLS
from .interp import NANOVDB, TILE_SHIFT, value_dtype, value_funcs
from .transfer import transfer_funcs
from .types import types_for

TILE = 1 << TILE_SHIFT
FAR_INDEX = 1 << 30  # an index no tile holds: its lookup is the background


@wp.kernel(enable_backward=False, module="unique")
def background_kernel(volume: wp.uint64, out: wp.array(dtype=wp.float32)):
    out[0] = wp.volume_lookup_f(volume, FAR_INDEX, FAR_INDEX, FAR_INDEX)


@wp.kernel(enable_backward=False, module="unique")
def tile_range_kernel(volume: wp.uint64, tiles: wp.array(dtype=wp.vec3i), lo: wp.vec3i, hi: wp.vec3i,
                      voxels: int, range_out: wp.array(dtype=wp.vec2f), count_out: wp.array(dtype=wp.int32)):
    """Per allocated tile: (min, max) of its ``voxels`` (8^3, a run-time count: the loop is not unrolled) in the
    domain's index box [lo, hi] (an inactive voxel gives the background), and how many of them lie there (0: the
    tile is outside the domain)."""
    t = wp.tid()
    origin = tiles[t]
    v_min = float(3.0e38)
    v_max = float(-3.0e38)
    n = int(0)
    for m in range(voxels):
        i = origin[0] + m / (TILE * TILE)
        j = origin[1] + (m / TILE) % TILE
        k = origin[2] + m % TILE
        if i >= lo[0] and i <= hi[0] and j >= lo[1] and j <= hi[1] and k >= lo[2] and k <= hi[2]:
            v = wp.volume_lookup_f(volume, i, j, k)
            v_min = wp.min(v_min, v)
            v_max = wp.max(v_max, v)
            n = n + 1
    range_out[t] = wp.vec2f(v_min, v_max)
    count_out[t] = n


@wp.kernel(enable_backward=False, module="unique")
def stored_values_kernel(volume: wp.uint64, tiles: wp.array(dtype=wp.vec3i), lo: wp.vec3i, hi: wp.vec3i,
                         values_out: wp.array2d(dtype=wp.float32), inside_out: wp.array2d(dtype=wp.uint8)):
    """Every voxel of the allocated tiles (its value, and 1 where it lies in the domain's index box)."""
    t, v = wp.tid()
    origin = tiles[t]
    i = origin[0] + v / (TILE * TILE)
    j = origin[1] + (v / TILE) % TILE
    k = origin[2] + v % TILE
    values_out[t, v] = wp.volume_lookup_f(volume, i, j, k)
    inside = wp.uint8(0)
    if i >= lo[0] and i <= hi[0] and j >= lo[1] and j <= hi[1] and k >= lo[2] and k <= hi[2]:
        inside = wp.uint8(1)
    inside_out[t, v] = inside


@functools.cache
def tile_visibility_kernels(dtype):
    """(background's visibility, scatter of the allocated tiles' visibility) under a transfer function."""
    T = types_for(dtype)
    TF = transfer_funcs(dtype)

    @wp.func
    def shows(tf: T.TransferArg, lo: dtype, hi: dtype):
        # widened as kernels/empty_space.py's cell test (a trilinear value may round just outside its nodes)
        pad = (wp.abs(lo) + wp.abs(hi)) * dtype(2e-5)
        return TF.max_opacity(tf, lo - pad, hi + pad) > dtype(0.0)

    @wp.kernel(enable_backward=False, module="unique")
    def background_visible(tf: T.TransferArg, background: dtype, out: wp.array(dtype=wp.int32)):
        out[0] = wp.where(shows(tf, background, background), 1, 0)

    @wp.kernel(enable_backward=False, module="unique")
    def scatter_visible(tf: T.TransferArg, tiles: wp.array(dtype=wp.vec3i), ranges: wp.array(dtype=wp.vec2f),
                        counts: wp.array(dtype=wp.int32), tile_lo: wp.vec3i, visible_out: wp.array3d(dtype=wp.uint8)):
        """An allocated tile in the domain: visible where the TF shows its value range (the background holds
        for every other tile, filled before)."""
        t = wp.tid()
        if counts[t] > 0:
            r = ranges[t]
            p = tiles[t]
            on = wp.uint8(0)
            if shows(tf, dtype(r[0]), dtype(r[1])):
                on = wp.uint8(1)
            visible_out[(p[0] >> TILE_SHIFT) - tile_lo[0], (p[1] >> TILE_SHIFT) - tile_lo[1],
                        (p[2] >> TILE_SHIFT) - tile_lo[2]] = on

    return background_visible, scatter_visible


@functools.cache
def max_gradient_kernel(dtype):
    """The largest squared norm of the paper's node gradients (for g_eps): only nodes of an allocated tile or
    next to one can have a non-zero gradient, so each tile with a one-node apron (10^3 nodes) is visited."""
    V = value_funcs(dtype, NANOVDB)
    value_t = value_dtype(dtype, NANOVDB)
    apron = TILE + 2

    @wp.kernel(enable_backward=False, module="unique")
    def max_gradient(values: wp.array3d(dtype=value_t), tiles: wp.array(dtype=wp.vec3i), offset: wp.vec3i,
                     n: wp.vec3i, max_sq_out: wp.array(dtype=wp.float64)):
        t, v = wp.tid()
        p = tiles[t]
        i = p[0] - 1 + v / (apron * apron) - offset[0]
        j = p[1] - 1 + (v / apron) % apron - offset[1]
        k = p[2] - 1 + v % apron - offset[2]
        if i >= 0 and i < n[0] and j >= 0 and j < n[1] and k >= 0 and k < n[2]:
            q = V.node_q(values, n, i, j, k)
            sq = wp.float64(q[0]) * wp.float64(q[0]) + wp.float64(q[1]) * wp.float64(q[1]) \
                + wp.float64(q[2]) * wp.float64(q[2])
            wp.atomic_max(max_sq_out, 0, sq)

    return max_gradient


@wp.kernel(enable_backward=False, module="unique")
def brick_visibility_kernel(tile_visible: wp.array3d(dtype=wp.uint8), tile_base: wp.vec3i, cells: wp.vec3i,
                            visible_out: wp.array3d(dtype=wp.uint8)):
    """Brick leaping's bricks (BRICK_CELLS^3 cells, kernels/empty_space.py) of a wp.Volume: 1 where a tile holding
    a node of a cell of the brick or of its one-cell apron is visible (so wherever value_funcs.cell_shows is)."""
    bi, bj, bk = wp.tid()
    b = wp.vec3i(bi, bj, bk)
    t0 = wp.vec3i(0, 0, 0)
    t1 = wp.vec3i(0, 0, 0)
    for a in range(3):
        first = wp.max(b[a] * BRICK_CELLS - 1, 0)  # the apron's first cell, and its last cell's upper node
        last = wp.min(b[a] * BRICK_CELLS + BRICK_CELLS, cells[a] - 1) + 1
        t0[a] = (first + tile_base[a]) >> TILE_SHIFT
        t1[a] = (last + tile_base[a]) >> TILE_SHIFT
    on = wp.uint8(0)
    for i in range(t0[0], t1[0] + 1):
        for j in range(t0[1], t1[1] + 1):
            for k in range(t0[2], t1[2] + 1):
                if tile_visible[i, j, k] != wp.uint8(0):
                    on = wp.uint8(1)
    visible_out[bi, bj, bk] = on
