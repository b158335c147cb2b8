"""Brick visibility: the coarse empty-space grid process 1 leaps over (rendering model §6, "Live samples").

The cells are grouped in bricks of ``BRICK_CELLS``^3 (the last brick of an axis may be shorter); a
brick is visible where any of its cells, or of the one-cell apron around it, is visible under the
transfer function. Built from the per-cell visibility a frame already has, on its device; the
DeviceCache keeps one per cell-visibility array, so it is rebuilt exactly when that is (new opacity
knots, new data).
"""

from __future__ import annotations

import warp as wp

from ..kernels.empty_space import BRICK_CELLS, brick_visibility_kernel

__all__ = ["BRICK_CELLS", "brick_counts", "build_bricks"]


def brick_counts(cell_shape: tuple) -> tuple:
    """Bricks per axis for a cell grid of ``cell_shape``."""
    return tuple(-(-int(n) // BRICK_CELLS) for n in cell_shape)


def build_bricks(cell_visible: wp.array, device) -> wp.array:
    """uint8 per brick: 1 where a cell of the brick or its apron is visible (a new array each time)."""
    bricks = wp.empty(brick_counts(cell_visible.shape), dtype=wp.uint8, device=device)
    wp.launch(brick_visibility_kernel(), dim=bricks.shape, inputs=[cell_visible], outputs=[bricks], device=device)
    return bricks
