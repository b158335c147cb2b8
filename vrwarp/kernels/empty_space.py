"""Empty-space preprocessing: which cells (and rectilinear bucket boxes) the transfer function leaves empty.

Once per volume, the min and max of each cell's 8 node values; per transfer function,
1 for each cell on whose value range the opacity is anywhere > 0, and on rectilinear
grids the OR of those over boxes of buckets (the plane sweep's cheap pre-test). A
sample in an empty cell changes neither colour nor transmittance, so it is never listed.
"""


import functools

import warp as wp

from .interp import value_dtype
from .transfer import transfer_funcs
from .types import types_for


@functools.cache
def cell_range_kernel(dtype, value_type: str = ""):
    """Min and max of each cell's 8 node values (once per volume, for empty-space skipping), in the precision."""
    value_t = value_dtype(dtype, value_type)

    @wp.kernel(enable_backward=False, module="unique")
    def cell_value_range(
        values: wp.array3d(dtype=value_t),
        # outputs
        min_out: wp.array3d(dtype=dtype),
        max_out: wp.array3d(dtype=dtype),
    ):
        i, j, k = wp.tid()
        lo = dtype(values[i, j, k])
        hi = lo
        for di in range(2):
            for dj in range(2):
                for dk in range(2):
                    v = dtype(values[i + di, j + dj, k + dk])
                    lo = wp.min(lo, v)
                    hi = wp.max(hi, v)
        min_out[i, j, k] = lo
        max_out[i, j, k] = hi

    return cell_value_range


@functools.cache
def cell_visibility_kernel(dtype):
    """Per cell: 1 if the transfer function gives any opacity > 0 on its node value range."""
    T = types_for(dtype)
    TF = transfer_funcs(dtype)

    @wp.kernel(enable_backward=False, module="unique")
    def cell_visibility(
        tf: T.TransferArg,
        min_in: wp.array3d(dtype=dtype),
        max_in: wp.array3d(dtype=dtype),
        # outputs
        visible_out: wp.array3d(dtype=wp.uint8),
    ):
        i, j, k = wp.tid()
        lo = min_in[i, j, k]
        hi = max_in[i, j, k]
        # widen by a few ulps: a trilinear value may round just outside its nodes' range
        pad = (wp.abs(lo) + wp.abs(hi)) * dtype(1e-5)
        visible = wp.uint8(0)
        if TF.max_opacity(tf, lo - pad, hi + pad) > dtype(0.0):
            visible = wp.uint8(1)
        visible_out[i, j, k] = visible

    return cell_visibility


@functools.cache
def bucket_visibility_kernel():
    """Per bucket box: 1 if any cell it touches is visible (OR over the box's cell range)."""

    @wp.kernel(enable_backward=False, module="unique")
    def bucket_visibility(
        cell_visible: wp.array3d(dtype=wp.uint8),
        x_lo: wp.array(dtype=wp.int32),
        y_lo: wp.array(dtype=wp.int32),
        z_lo: wp.array(dtype=wp.int32),
        x_hi: wp.array(dtype=wp.int32),
        y_hi: wp.array(dtype=wp.int32),
        z_hi: wp.array(dtype=wp.int32),
        # outputs
        visible_out: wp.array3d(dtype=wp.uint8),
    ):
        i, j, k = wp.tid()
        visible = wp.uint8(0)
        for a in range(x_lo[i], x_hi[i] + 1):
            for b in range(y_lo[j], y_hi[j] + 1):
                for c in range(z_lo[k], z_hi[k] + 1):
                    if cell_visible[a, b, c] != wp.uint8(0):
                        visible = wp.uint8(1)
        visible_out[i, j, k] = visible

    return bucket_visibility


BRICK_CELLS = 8  # cells per brick edge: the coarse visibility process 1 leaps over (sweep.ray_setup_func)


@functools.cache
def brick_visibility_kernel():
    """Per brick of BRICK_CELLS^3 cells: 1 if any cell of it, or of the one-cell apron around it, is visible.

    The apron keeps process 1's walk through the bricks conservative: a sample whose rounded position
    lies in a visible cell has its exact ray point within half a cell of it, so in a brick whose
    apron holds that cell."""

    @wp.kernel(enable_backward=False, module="unique")
    def brick_visibility(
        cell_visible: wp.array3d(dtype=wp.uint8),
        # outputs
        visible_out: wp.array3d(dtype=wp.uint8),
    ):
        i, j, k = wp.tid()
        visible = wp.uint8(0)
        for a in range(wp.max(i * BRICK_CELLS - 1, 0), wp.min(i * BRICK_CELLS + BRICK_CELLS + 1,
                                                              cell_visible.shape[0])):
            for b in range(wp.max(j * BRICK_CELLS - 1, 0), wp.min(j * BRICK_CELLS + BRICK_CELLS + 1,
                                                                  cell_visible.shape[1])):
                for c in range(wp.max(k * BRICK_CELLS - 1, 0), wp.min(k * BRICK_CELLS + BRICK_CELLS + 1,
                                                                      cell_visible.shape[2])):
                    if cell_visible[a, b, c] != wp.uint8(0):
                        visible = wp.uint8(1)
                        break
                if visible != wp.uint8(0):
                    break
            if visible != wp.uint8(0):
                break
        visible_out[i, j, k] = visible

    return brick_visibility
