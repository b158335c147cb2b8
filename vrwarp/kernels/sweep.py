"""A whole tile in one CPU launch: processes 1-4 for every plane, and the tile's final pixels.

The work is the same as with one launch per process and plane (the GPU path): ray setup
and the entrant sort, then per plane, front to back, process 2 compacts the live samples
into the list and processes 2-4 run over that list, then the pixels are resolved. On the
CPU a launch is a serial loop anyway, so one launch only removes the launch costs and the
Python between launches (which also holds the GIL that the other tile threads want).
"""

import functools

import warp as wp

from ..effects import EffectSet
from .p1_ray_setup import ray_setup_func
from .p2_samples import advance_func, sort_entrants
from .p4_shade_composite import resolve_func, shade_func
from .types import DTYPES, types_for


@functools.cache
def tile_kernel(effects: EffectSet, skip_empty: bool):
    dtype = DTYPES[effects.precision]
    T = types_for(dtype)
    setup_pixels = ray_setup_func(dtype)
    advance_plane = advance_func(dtype, effects.grid, skip_empty, effects.projection == "orthographic", serial=True)
    shade_plane = shade_func(effects)
    resolve_pixels = resolve_func(dtype, reset=True)  # and C = 0, T = 1 for the next frame that keeps the rays

    @wp.kernel(enable_backward=False, module="unique")
    def render_tile(
        view: T.ViewArg,
        tile: wp.vec4i,
        pixel_count: wp.int32,
        plane_count: wp.int32,
        grid: T.GridArg,
        cell_visible: wp.array3d(dtype=wp.uint8),
        values: wp.array3d(dtype=dtype),
        nodes: wp.array3d(dtype=T.vec4),
        tf: T.TransferArg,
        lights: T.LightsArg,
        shade: T.ShadeArg,
        exposure: dtype,
        background: T.vec3,
        cursor: wp.array(dtype=wp.int32),  # per plane: scratch of the entrant sort
        rays_ready: wp.int32,  # 1: rays, plane ranges and entrants are this tile's already (same view)
        # outputs
        lists: T.ListArg,
        rays: T.RayArg,
        rgba_out: wp.array2d(dtype=wp.vec4f),
    ):
        if rays_ready == 0:
            # process 1, and the pixels listed by first plane (kept rays: C = 0 and T = 1 since the last
            # frame's resolve)
            setup_pixels(view, grid, tile, pixel_count, 0, 1, lists.plane_depth, rays.origin_world,
                         rays.step_world, rays.origin_grid, rays.step_grid, rays.view_dir, rays.segment_ratio,
                         rays.plane_range, rays.color, rays.transmittance)
            sort_entrants(rays.plane_range, pixel_count, plane_count, cursor, lists.entrants_start, lists.entrants)
        lists.clamp_flag[0] = 0
        # processes 2-4, plane by plane (process 2 stores each plane's counts, so none are zeroed here)
        for plane in range(plane_count):
            advance_plane(plane, 0, 1, grid, rays, cell_visible, lists)
            shade_plane(plane, 0, 1, grid, values, nodes, tf, lights, shade, rays, lists)
        # the tile's final pixels
        resolve_pixels(tile, exposure, background, rays.color, rays.transmittance, pixel_count, 0, 1, rgba_out)

    return render_tile
