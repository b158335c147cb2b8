"""Processes 2-4 for every plane of a tile in one CPU launch.

The slab sweep is the same as with one launch per plane and kernel (the GPU path):
per plane, front to back, process 2 compacts the live samples into the list and then
processes 2-4 run over that list. On the CPU a launch is a serial loop anyway, so
looping over the planes inside one launch only removes the per-plane launch cost and
the Python between launches (which also holds the GIL that the other tile threads want).
"""

import functools

import warp as wp

from ..effects import EffectSet
from .p2_samples import advance_func
from .p4_shade_composite import shade_func
from .types import DTYPES, types_for


@functools.cache
def sweep_kernel(effects: EffectSet, skip_empty: bool):
    dtype = DTYPES[effects.precision]
    T = types_for(dtype)
    advance_plane = advance_func(dtype, effects.grid, skip_empty, effects.projection == "orthographic")
    shade_plane = shade_func(effects)

    @wp.kernel(enable_backward=False, module="unique")
    def sweep_planes(
        plane_count: wp.int32,
        eps_t: dtype,
        grid: T.GridArg,
        cell_visible: wp.array3d(dtype=wp.uint8),
        values: wp.array3d(dtype=dtype),
        nodes: wp.array3d(dtype=T.vec4),
        tf: T.TransferArg,
        lights: T.LightsArg,
        shade: T.ShadeArg,
        # outputs
        lists: T.ListArg,
        rays: T.RayArg,
    ):
        for plane in range(plane_count):
            advance_plane(plane, 0, 1, eps_t, grid, rays, cell_visible, lists)
            shade_plane(plane, 0, 1, grid, values, nodes, tf, lights, shade, rays, lists)

    return sweep_planes
