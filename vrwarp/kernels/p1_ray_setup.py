"""Process 1: per-pixel ray setup, vectorized over all pixels.

For every pixel, in pixel order: the ray (SPEC 6), its sample position per unit
depth in world and grid-local space (so the sample on plane k is
``origin + t_k * step``), the view vector, the opacity-correction exponent
``LEN / (s * L_ref)``, the range of planes whose samples lie in the closed domain
(exactly: the sample points are formed as process 2 forms them and tested at the
range's ends), colour 0 and transmittance 1. The driver then lists the pixels by first plane
(the entrants of each plane).
"""


import functools

import warp as wp

from .p2_samples import sample_funcs
from .types import types_for


@functools.cache
def ray_setup_func(dtype):
    """Process 1 for a range of tile pixels, as a @wp.func (the GPU kernel and the CPU tile launch call it)."""
    T = types_for(dtype)
    S = sample_funcs(dtype)
    vec3 = T.vec3
    zero = dtype(0.0)
    one = dtype(1.0)
    half = dtype(0.5)

    @wp.func
    def plane_range(origin_grid: vec3, step_grid: vec3, grid: T.GridArg, view: T.ViewArg):
        """Planes [k_first, k_last] whose sample may lie in the domain; one plane of margin for rounding."""
        t_lo = view.t_near - view.dt * dtype(2.0)
        t_hi = view.t_near + view.dt * dtype(view.plane_count + 2)
        t_in = t_lo
        t_out = t_hi
        for a in range(3):
            if step_grid[a] != zero:
                inv_step = one / step_grid[a]
                t1 = (grid.lo[a] - origin_grid[a]) * inv_step
                t2 = (grid.hi[a] - origin_grid[a]) * inv_step
                t_in = wp.max(t_in, wp.min(t1, t2))
                t_out = wp.min(t_out, wp.max(t1, t2))
            elif origin_grid[a] < grid.lo[a] or origin_grid[a] > grid.hi[a]:
                t_out = t_lo - view.dt  # never inside: empty range
        # plane k sits at depth t_near + (k + 0.5) dt
        inv_dt = one / view.dt
        f_in = wp.clamp((t_in - view.t_near) * inv_dt - half, dtype(-4.0), dtype(view.plane_count + 4))
        f_out = wp.clamp((t_out - view.t_near) * inv_dt - half, dtype(-4.0), dtype(view.plane_count + 4))
        k_first = wp.max(int(wp.ceil(f_in)) - 1, 0)
        k_last = wp.min(int(wp.floor(f_out)) + 1, view.plane_count - 1)
        return wp.vec2i(k_first, k_last)

    @wp.func
    def exact_plane_range(origin_grid: vec3, step_grid: vec3, grid: T.GridArg, view: T.ViewArg,
                          plane_depth: wp.array(dtype=dtype)):
        """plane_range narrowed to the planes whose sample (as process 2 forms it) is in the closed domain.

        Each coordinate of origin + t * step is monotonic in t even after rounding (a rounded
        product and sum are monotonic in their inputs), so the planes inside the box form one
        run: testing from both ends of the conservative range finds it."""
        r = plane_range(origin_grid, step_grid, grid, view)
        k_first = r[0]
        k_last = r[1]
        while k_first <= k_last and not S.inside_domain(
                S.sample_point(origin_grid, plane_depth[wp.max(k_first, 0)], step_grid), grid):
            k_first = k_first + 1
        while k_last >= k_first and not S.inside_domain(
                S.sample_point(origin_grid, plane_depth[wp.max(k_last, 0)], step_grid), grid):
            k_last = k_last - 1
        return wp.vec2i(k_first, k_last)

    @wp.func
    def pixel_ray(view: T.ViewArg, tile: wp.vec4i, pixel: int):
        """(origin, direction) of a tile pixel's ray (SPEC 6); tile = (row0, row step, col0, col count)."""
        col = tile[2] + pixel % tile[3]
        row = tile[0] + tile[1] * (pixel / tile[3])
        ndc_x = dtype(2.0) * (dtype(col) + half) / dtype(view.width) - one
        ndc_y = one - dtype(2.0) * (dtype(row) + half) / dtype(view.height)
        film_x = ndc_x * view.half_aperture[0] + view.aperture_offset[0]
        film_y = ndc_y * view.half_aperture[1] + view.aperture_offset[1]
        origin = view.eye
        direction = view.forward
        if view.orthographic != 0:
            origin = view.eye + dtype(0.1) * (film_x * view.right + film_y * view.up)
        else:
            direction = wp.normalize(film_x / view.focal_length * view.right
                                     + film_y / view.focal_length * view.up + view.forward)
        return origin, direction

    @wp.func
    def steps(view: T.ViewArg, origin: vec3, direction: vec3):
        """Sample at depth t = origin_world + t * step_world (and the same in grid-local space)."""
        cos_fwd = wp.dot(direction, view.forward)  # > 0 for both projections
        step_world = direction * (one / cos_fwd)
        origin_world = origin - wp.dot(origin - view.eye, view.forward) * step_world
        origin_grid = view.grid_from_world * origin_world + view.grid_from_world_t
        step_grid = view.grid_from_world * step_world
        return origin_world, step_world, origin_grid, step_grid, cos_fwd

    @wp.func
    def setup_pixels(view: T.ViewArg, grid: T.GridArg, tile: wp.vec4i, pixel_count: int, worker: int, stride: int,
                     plane_depth: wp.array(dtype=dtype), origin_world_out: wp.array(dtype=vec3),
                     step_world_out: wp.array(dtype=vec3), origin_grid_out: wp.array(dtype=vec3),
                     step_grid_out: wp.array(dtype=vec3), view_dir_out: wp.array(dtype=vec3),
                     segment_ratio_out: wp.array(dtype=dtype), plane_range_out: wp.array(dtype=wp.vec2i),
                     color_out: wp.array(dtype=wp.vec3d), transmittance_out: wp.array(dtype=wp.float64)):
        """Per tile pixel, in pixel order: the ray's state and its range of planes (a worker loop)."""
        for item in range(wp.max(worker, 0), pixel_count, stride):
            pixel = wp.max(item, 0)  # no negative-index wrapping (stride's sign is unknown to the compiler)
            origin, direction = pixel_ray(view, tile, pixel)
            origin_world, step_world, origin_grid, step_grid, cos_fwd = steps(view, origin, direction)
            origin_world_out[pixel] = origin_world
            step_world_out[pixel] = step_world
            origin_grid_out[pixel] = origin_grid
            step_grid_out[pixel] = step_grid
            view_dir_out[pixel] = -direction
            # LEN = dt / cos_fwd (orthographic: cos_fwd = 1)
            segment_ratio_out[pixel] = view.dt / cos_fwd * view.inv_ref_length
            plane_range_out[pixel] = exact_plane_range(origin_grid, step_grid, grid, view, plane_depth)
            color_out[pixel] = wp.vec3d(0.0, 0.0, 0.0)
            transmittance_out[pixel] = wp.float64(1.0)

    return setup_pixels


@functools.cache
def ray_setup_kernel(dtype):
    """Process 1 as its own launch (GPUs; the CPU runs a whole tile in one launch, see sweep.py)."""
    T = types_for(dtype)
    vec3 = T.vec3
    setup_pixels = ray_setup_func(dtype)

    @wp.kernel(enable_backward=False, module="unique")
    def setup_rays(
        view: T.ViewArg,
        grid: T.GridArg,
        tile: wp.vec4i,
        pixel_count: wp.int32,
        stride: wp.int32,  # launch dim (worker loops: see p2_samples.advance_func)
        plane_depth: wp.array(dtype=dtype),  # t_k of every plane
        # outputs
        origin_world_out: wp.array(dtype=vec3),
        step_world_out: wp.array(dtype=vec3),
        origin_grid_out: wp.array(dtype=vec3),
        step_grid_out: wp.array(dtype=vec3),
        view_dir_out: wp.array(dtype=vec3),
        segment_ratio_out: wp.array(dtype=dtype),
        plane_range_out: wp.array(dtype=wp.vec2i),
        color_out: wp.array(dtype=wp.vec3d),
        transmittance_out: wp.array(dtype=wp.float64),
    ):
        setup_pixels(view, grid, tile, pixel_count, wp.tid(), stride, plane_depth, origin_world_out, step_world_out,
                     origin_grid_out, step_grid_out, view_dir_out, segment_ratio_out, plane_range_out, color_out,
                     transmittance_out)

    return setup_rays
