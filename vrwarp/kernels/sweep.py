"""The plane sweep: the per-process @wp.func bodies, and a whole tile in one CPU launch.

Per tile: process 1 sets up each pixel's ray (rendering model §6: its sample position per unit
depth in world and grid-local space, the view vector, the opacity-correction exponent
``LEN / (s * L_ref)``, the range of planes whose samples lie in the closed domain (with
brick leaping, cut to the planes between its first and last visible brick), C = 0 and T = 1) and the pixels are listed by first plane (the entrants of each plane).
Then per plane, front to back, process 2 keeps the active pixels and compacts the live
samples, with their cells and fractions, into a list; one fused pass over that list
reconstructs the value, looks up colour and opacity, and, only where the opacity is not
0, the gradient and the lights (processes 3 and 4), then composites into the pixel.
Finally the tile's pixels are resolved.

Each step is a @wp.func with a worker loop, so the GPU's one launch per process and
plane (launches.py) and the CPU's one launch per tile (``tile_kernel``) run the same
code. On the CPU a launch is a serial loop anyway, so one launch only removes the launch
costs and the Python between launches (which also holds the GIL that the other tile
threads want).
"""


import functools
from types import SimpleNamespace

import warp as wp

from .batched import batched_candidates_func, batched_eligible, batched_plane_func, candidates_eligible
from .empty_space import BRICK_CELLS
from .gradient import normal_funcs, sample_gradient_func
from .interp import NANOVDB, sample_funcs, value_dtype, value_funcs
from .keys import GRID_UNIFORM, CodePaths, EffectSet
from .lighting import shade_funcs
from .powers import exp_funcs, pow_funcs
from .preintegrate import preintegrate_funcs
from .transfer import transfer_funcs
from .types import DTYPES, finite_func, types_for

# pre-integrated segments: the most cells whose emptiness process 2 tests to leave out a segment between two
# empty cells that share no node (a 4^3 box: a segment of about three cells a side, 24 samples across 48^3)
SEGMENT_BOX_MAX = 64


# ------------------------------------------------------------------ process 1: ray setup

@functools.cache
def leap_funcs(dtype, sparse: bool = False):
    """Brick leaping (process 1, uniform grids): a ray's plane range cut to its first and last visible brick.

    The ray is walked through the brick grid (``grid.brick_visible``: BRICK_CELLS^3 cells a brick, 1
    where the brick or its one-cell apron holds a visible cell) in cell coordinates
    ``c(t) = (origin_grid + t step_grid - lo) / spacing``, in float64 (a 3-D DDA): from the range's
    first plane forward to the first visible brick, from its last plane back to the last one. The
    planes before the first's entry depth and after the last's exit depth, with one plane of margin,
    are dropped; then the end samples are tested exactly as process 2 tests them (their own cell's
    visibility), from both ends. Conservative: a sample in a visible cell lies, rounded, within a
    quarter cell of the exact ray point of its depth (the ray is left alone where rounding could be
    larger), so that point is in a brick whose apron holds the cell, which the walk finds visible.
    Only samples in invisible cells are dropped: they change neither C nor T (physical compositing),
    so the image is bit-identical. ``sparse`` (a wp.Volume): the cells' test is per tile (value_funcs.cell_shows)."""
    T = types_for(dtype)
    S = sample_funcs(dtype)
    V = value_funcs(dtype, NANOVDB if sparse else "")
    vec3 = T.vec3
    f64 = wp.float64
    brick = float(BRICK_CELLS)
    inv_brick = 1.0 / brick
    # unit roundoff, doubled: what one rounding of the sample point can move it, relative to its size
    eps = 2.4e-7 if dtype == wp.float32 else 4.5e-16
    huge = 1.0e300

    @wp.func
    def brick_shows(bricks: wp.array3d(dtype=wp.uint8), bx: int, by: int, bz: int):
        """The brick (bx, by, bz), clamped into the brick grid (a point just outside is in its face brick)."""
        return bricks[wp.clamp(bx, 0, bricks.shape[0] - 1), wp.clamp(by, 0, bricks.shape[1] - 1),
                      wp.clamp(bz, 0, bricks.shape[2] - 1)] != wp.uint8(0)

    @wp.func
    def axis_walk(o: f64, s: f64, inv_s: f64, t: f64, forward: bool):
        """On one axis at depth t: (brick, depth of its next face along the walk, depth per brick, brick step);
        ``inv_s`` = 1 / s (no division here: the float64 walk's rounding is far inside the apron)."""
        b = int(wp.floor((o + t * s) * f64(inv_brick)))
        if s == f64(0.0):
            return b, f64(huge) * wp.where(forward, f64(1.0), f64(-1.0)), f64(0.0), 0
        width = f64(brick) * wp.abs(inv_s)
        up = s > f64(0.0)
        if forward == up:  # the walk moves to higher bricks: the face at (b + 1) * brick
            return b, (f64(brick) * f64(b + 1) - o) * inv_s, width, 1
        return b, (f64(brick) * f64(b) - o) * inv_s, width, -1

    @wp.func
    def walk(bricks: wp.array3d(dtype=wp.uint8), o: wp.vec3d, s: wp.vec3d, inv_s: wp.vec3d, t_start: f64,
             t_stop: f64, forward: bool):
        """From depth t_start towards t_stop (forward: increasing), the depth where the ray enters its first
        visible brick (t_start if it starts in one); (False, .) if none before t_stop."""
        bx, tx, wx, dx = axis_walk(o[0], s[0], inv_s[0], t_start, forward)
        by, ty, wy, dy = axis_walk(o[1], s[1], inv_s[1], t_start, forward)
        bz, tz, wz, dz = axis_walk(o[2], s[2], inv_s[2], t_start, forward)
        t = t_start
        sign = wp.where(forward, f64(1.0), f64(-1.0))  # compare depths along the walk: sign * t grows
        found = bool(False)  # bool(.): variables a dynamic loop changes
        going = bool(True)
        while going:
            if brick_shows(bricks, bx, by, bz):
                found = True
                going = False
            else:
                # the nearest face along the walk (ties: one axis now, the other next, through a corner brick)
                if sign * tx <= sign * ty and sign * tx <= sign * tz:
                    t = tx
                    tx = tx + sign * wx
                    bx = bx + dx
                elif sign * ty <= sign * tz:
                    t = ty
                    ty = ty + sign * wy
                    by = by + dy
                else:
                    t = tz
                    tz = tz + sign * wz
                    bz = bz + dz
                if sign * t > sign * t_stop:
                    going = False
        return found, t

    @wp.func
    def rounding_cells(origin_grid: vec3, step_grid: vec3, grid: T.GridArg, t_max: f64):
        """A bound, in cells, on how far rounding can move a sample (and its cell coordinates) off the ray."""
        reach = f64(0.0)
        inv = f64(0.0)
        for a in range(3):
            reach = reach + wp.abs(f64(origin_grid[a])) + t_max * wp.abs(f64(step_grid[a])) \
                + wp.abs(f64(grid.lo[a])) + wp.abs(f64(grid.hi[a]))
            inv = wp.max(inv, wp.abs(f64(grid.inv_spacing[a])))
        return f64(4.0 * eps) * reach * inv + f64(4.0 * eps) * f64(grid.node_count[0] + grid.node_count[1]
                                                                 + grid.node_count[2])

    @wp.func
    def planes_near(view: T.ViewArg, t_in: f64, t_out: f64):
        """Planes [k_first, k_last] near depths [t_in, t_out] (a first guess, in float64)."""
        inv_dt = f64(1.0) / f64(view.dt)
        lim = f64(view.plane_count + 4)
        f_in = wp.clamp((t_in - f64(view.t_near)) * inv_dt - f64(0.5), f64(-4.0), lim)
        f_out = wp.clamp((t_out - f64(view.t_near)) * inv_dt - f64(0.5), f64(-4.0), lim)
        return wp.vec2i(int(wp.ceil(f_in)) - 1, int(wp.floor(f_out)) + 1)

    @wp.func
    def leap_range(r: wp.vec2i, origin_grid: vec3, step_grid: vec3, grid: T.GridArg, view: T.ViewArg,
                   plane_depth: wp.array(dtype=dtype)):
        """The plane range r cut to the ray's first and last visible brick, then its ends tested exactly."""
        k_first = r[0]
        k_last = r[1]
        if k_first > k_last or grid.leap == 0:
            return r
        t0 = f64(plane_depth[wp.max(k_first, 0)])
        t1 = f64(plane_depth[wp.max(k_last, 0)])
        if rounding_cells(origin_grid, step_grid, grid, wp.max(wp.abs(t0), wp.abs(t1))) > f64(0.25):
            return r  # rounding could move a sample across the apron: no leap for this ray
        o = wp.vec3d(0.0, 0.0, 0.0)
        s = wp.vec3d(0.0, 0.0, 0.0)
        inv_s = wp.vec3d(0.0, 0.0, 0.0)
        for a in range(3):
            o[a] = (f64(origin_grid[a]) - f64(grid.lo[a])) * f64(grid.inv_spacing[a])
            s[a] = f64(step_grid[a]) * f64(grid.inv_spacing[a])
            if s[a] != f64(0.0):
                inv_s[a] = f64(1.0) / s[a]
        found, t_front = walk(grid.brick_visible, o, s, inv_s, t0, t1, True)
        if not found:
            return wp.vec2i(k_first, k_first - 1)
        found_back, t_back = walk(grid.brick_visible, o, s, inv_s, t1, t_front, False)
        if not found_back:
            t_back = t1
        # the planes of [t_front, t_back] with one plane of margin, made sure on the planes' own depths
        b = planes_near(view, t_front, t_back)
        kf = wp.min(wp.max(b[0], k_first), k_last)
        kl = wp.max(wp.min(b[1], k_last), k_first)
        while kf > k_first and f64(plane_depth[wp.max(kf, 0)]) >= t_front:
            kf = kf - 1
        while kl < k_last and f64(plane_depth[wp.max(kl, 0)]) <= t_back:
            kl = kl + 1
        # the end samples, exactly as process 2 tests them (its sample point and uniform cell lookup), on the
        # grid's fields held in registers
        lo = grid.lo
        inv_spacing = grid.inv_spacing
        node_count = grid.node_count
        cells = grid.cell_visible
        while kf <= kl:
            c = S.cell_uniform_at(S.sample_point(origin_grid, plane_depth[wp.max(kf, 0)], step_grid), lo,
                                  inv_spacing, node_count)
            if V.cell_shows(cells, grid, c):
                break
            kf = kf + 1
        while kl >= kf:
            c = S.cell_uniform_at(S.sample_point(origin_grid, plane_depth[wp.max(kl, 0)], step_grid), lo,
                                  inv_spacing, node_count)
            if V.cell_shows(cells, grid, c):
                break
            kl = kl - 1
        return wp.vec2i(kf, kl)

    return SimpleNamespace(leap_range=leap_range)


@functools.cache
def ray_setup_func(dtype, clipping: bool = False, leap: bool = False, sparse: bool = False):
    """Process 1 for a range of tile pixels, as a @wp.func (the GPU kernel and the CPU tile launch call it).

    ``clipping``: the plane range is also cut to the crop box and the camera's clipping planes
    (rendering model §13): both are convex, so what remains of a ray is one run of planes.
    ``leap`` (uniform grids, physical compositing with empty-space skipping): the range is then
    narrowed to the planes between the ray's first and last visible brick (``leap_range``)."""
    T = types_for(dtype)
    S = sample_funcs(dtype)
    L = leap_funcs(dtype, sparse)
    vec3 = T.vec3
    zero = dtype(0.0)
    one = dtype(1.0)
    half = dtype(0.5)
    big = dtype(3.0e38)

    @wp.func
    def plane_range(origin_grid: vec3, step_grid: vec3, grid: T.GridArg, view: T.ViewArg):
        """Planes [k_first, k_last] whose sample may lie in the domain; one plane of margin for rounding."""
        t_in, t_out = box_interval(origin_grid, step_grid, grid.lo, grid.hi, view.t_near - view.dt * dtype(2.0),
                                   view.t_near + view.dt * dtype(view.plane_count + 2))
        return planes_between(t_in, t_out, view)

    @wp.func
    def box_interval(origin: vec3, step: vec3, lo: vec3, hi: vec3, t_in: dtype, t_out: dtype):
        """[t_in, t_out] narrowed to where origin + t * step lies in the box [lo, hi] (t_out = -big: never)."""
        for a in range(3):
            if step[a] != zero:
                inv_step = one / step[a]
                t1 = (lo[a] - origin[a]) * inv_step
                t2 = (hi[a] - origin[a]) * inv_step
                t_in = wp.max(t_in, wp.min(t1, t2))
                t_out = wp.min(t_out, wp.max(t1, t2))
            elif origin[a] < lo[a] or origin[a] > hi[a]:
                t_out = -big
        return t_in, t_out

    @wp.func
    def camera_space(view: T.ViewArg, d: vec3):
        """A world displacement in camera space: x right, y up, z = -depth."""
        return vec3(wp.dot(d, view.right), wp.dot(d, view.up), -wp.dot(d, view.forward))

    @wp.func
    def planes_between(t_in: dtype, t_out: dtype, view: T.ViewArg):
        """The planes whose depth lies in [t_in, t_out], with one plane of margin either side."""
        # plane k sits at depth t_near + (k + 0.5) dt
        inv_dt = one / view.dt
        f_in = wp.clamp((t_in - view.t_near) * inv_dt - half, dtype(-4.0), dtype(view.plane_count + 4))
        f_out = wp.clamp((t_out - view.t_near) * inv_dt - half, dtype(-4.0), dtype(view.plane_count + 4))
        k_first = wp.max(int(wp.ceil(f_in)) - 1, 0)
        k_last = wp.min(int(wp.floor(f_out)) + 1, view.plane_count - 1)
        return wp.vec2i(k_first, k_last)

    @wp.func
    def kept(p_grid: vec3, p_world: vec3, view: T.ViewArg):
        """True where a sample is inside the crop box (grid-local, closed) and no clipping plane cuts it
        (camera space: x right, y up, z = -depth; cut where a x + b y + c z + d < 0)."""
        for a in range(3):
            if p_grid[a] < view.crop_lo[a] or p_grid[a] > view.crop_hi[a]:
                return False
        p_cam = camera_space(view, p_world - view.eye)
        for i in range(view.clip_count):
            c = view.clip_planes[wp.max(i, 0)]
            if c[0] * p_cam[0] + c[1] * p_cam[1] + c[2] * p_cam[2] + c[3] < zero:
                return False
        return True

    @wp.func
    def clip_range(r: wp.vec2i, origin_grid: vec3, step_grid: vec3, origin_world: vec3, step_world: vec3,
                   view: T.ViewArg, plane_depth: wp.array(dtype=dtype)):
        """The plane range r cut to the crop box and the clipping planes: bounded from their t-intervals,
        then narrowed from both ends by the per-sample test."""
        t_in, t_out = box_interval(origin_grid, step_grid, view.crop_lo, view.crop_hi, -big, big)
        o_cam = camera_space(view, origin_world - view.eye)
        s_cam = camera_space(view, step_world)
        for i in range(view.clip_count):
            c = view.clip_planes[wp.max(i, 0)]
            alpha = c[0] * o_cam[0] + c[1] * o_cam[1] + c[2] * o_cam[2] + c[3]  # kept where alpha + beta t >= 0
            beta = c[0] * s_cam[0] + c[1] * s_cam[1] + c[2] * s_cam[2]
            if beta > zero:
                t_in = wp.max(t_in, -alpha / beta)
            elif beta < zero:
                t_out = wp.min(t_out, -alpha / beta)
            elif alpha < zero:
                t_out = -big
        k_first = r[0]
        k_last = r[1]
        if t_out < t_in:
            return wp.vec2i(k_first, k_first - 1)
        b = planes_between(t_in, t_out, view)
        k_first = wp.max(k_first, b[0])
        k_last = wp.min(k_last, b[1])
        while k_first <= k_last:
            t = plane_depth[wp.max(k_first, 0)]
            if kept(S.sample_point(origin_grid, t, step_grid), origin_world + t * step_world, view):
                break
            k_first = k_first + 1
        while k_last >= k_first:
            t = plane_depth[wp.max(k_last, 0)]
            if kept(S.sample_point(origin_grid, t, step_grid), origin_world + t * step_world, view):
                break
            k_last = k_last - 1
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
        """(origin, direction) of a tile pixel's ray (rendering model §6); tile = (row0, row step, col0, col count)."""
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
    def jitter_offset(view: T.ViewArg, tile: wp.vec4i, pixel: int):
        """The pixel's plane offset in [-1/2, 1/2) planes: a 32-bit integer hash (C. Wellons' lowbias32)
        of its index row * width + col in the image, so it does not depend on the tiling."""
        col = tile[2] + pixel % tile[3]
        row = tile[0] + tile[1] * (pixel / tile[3])
        x = wp.uint32(row * view.width + col)
        x = x ^ (x >> wp.uint32(16))
        x = x * wp.uint32(0x21F0AAAD)
        x = x ^ (x >> wp.uint32(15))
        x = x * wp.uint32(0x735A2D97)
        x = x ^ (x >> wp.uint32(15))
        return dtype(wp.float64(x >> wp.uint32(8)) * wp.float64(1.0 / 16777216.0) - wp.float64(0.5))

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
                     color_out: wp.array(dtype=wp.vec3d), transmittance_out: wp.array(dtype=wp.float64),
                     prev_plane_out: wp.array(dtype=wp.int32)):
        """Per tile pixel, in pixel order: the ray's state and its range of planes (a worker loop)."""
        for item in range(wp.max(worker, 0), pixel_count, stride):
            pixel = wp.max(item, 0)  # no negative-index wrapping (stride's sign is unknown to the compiler)
            origin, direction = pixel_ray(view, tile, pixel)
            origin_world, step_world, origin_grid, step_grid, cos_fwd = steps(view, origin, direction)
            if view.jitter != 0:
                # the ray's planes at depth t_k + j dt: its origin moved along the ray (rendering model §12)
                shift = view.dt * jitter_offset(view, tile, pixel)
                origin_world = origin_world + shift * step_world
                origin_grid = origin_grid + shift * step_grid
            origin_world_out[pixel] = origin_world
            step_world_out[pixel] = step_world
            origin_grid_out[pixel] = origin_grid
            step_grid_out[pixel] = step_grid
            view_dir_out[pixel] = -direction
            # LEN = dt / cos_fwd (orthographic: cos_fwd = 1)
            segment_ratio_out[pixel] = view.dt / cos_fwd * view.inv_ref_length
            r = exact_plane_range(origin_grid, step_grid, grid, view, plane_depth)
            if wp.static(clipping):
                r = clip_range(r, origin_grid, step_grid, origin_world, step_world, view, plane_depth)
            if wp.static(leap):
                r = L.leap_range(r, origin_grid, step_grid, grid, view, plane_depth)
            plane_range_out[pixel] = r
            color_out[pixel] = wp.vec3d(0.0, 0.0, 0.0)
            transmittance_out[pixel] = wp.float64(1.0)
            prev_plane_out[pixel] = -1

    return setup_pixels


# ------------------------------------------------------------------ process 2: entrants and the live list

@wp.func
def sort_entrants(plane_range: wp.array(dtype=wp.vec2i), pixel_count: int, plane_count: int,
                  cursor: wp.array(dtype=wp.int32), entrants_start: wp.array(dtype=wp.int32),
                  entrants: wp.array(dtype=wp.int32)):
    """launches.entrant_kernels' counting sort by one worker (the CPU tile launch): counts, prefix sums, scatter."""
    for k in range(plane_count):
        cursor[k] = 0
    for pixel in range(pixel_count):
        r = plane_range[pixel]
        if r[0] <= r[1]:
            cursor[wp.max(r[0], 0)] = cursor[wp.max(r[0], 0)] + 1
    total = int(0)
    for k in range(plane_count):
        n = cursor[k]
        entrants_start[k] = total
        cursor[k] = total
        total = total + n
    entrants_start[plane_count] = total
    for pixel in range(pixel_count):
        r = plane_range[pixel]
        if r[0] <= r[1]:
            slot = cursor[wp.max(r[0], 0)]
            cursor[wp.max(r[0], 0)] = slot + 1
            entrants[wp.max(slot, 0)] = pixel


@functools.cache
def blend_sample_func(dtype, blend: str):
    """One sample into a blend-mode ray (rendering model §13): the ray keeps (v*, its colour-field value, its
    gradient-opacity factor) in C and its count of samples in T - 1 (T starts at 1); mip/minip keep the
    first extreme and end the ray at the volume's extreme value."""
    T = types_for(dtype)

    @wp.func
    def blend_sample(rays: T.RayArg, pixel: int, plane: int, shade: T.ShadeArg, value: dtype, color_value: dtype,
                     factor: dtype):
        n = rays.transmittance[pixel] - wp.float64(1.0)
        acc = rays.color[pixel]
        here = wp.vec3d(wp.float64(value), wp.float64(color_value), wp.float64(factor))
        if wp.static(blend == "average"):
            acc = acc + here
        elif wp.static(blend == "mip"):
            if n == wp.float64(0.0) or here[0] > acc[0]:
                acc = here
            if value >= shade.value_max:  # nothing further along can be larger: the ray is done
                rays.last_plane[pixel] = plane
        else:
            if n == wp.float64(0.0) or here[0] < acc[0]:
                acc = here
            if value <= shade.value_min:
                rays.last_plane[pixel] = plane
        rays.color[pixel] = acc
        rays.transmittance[pixel] = rays.transmittance[pixel] + wp.float64(1.0)

    return blend_sample


@functools.cache
def advance_func(dtype, grid_kind: str = GRID_UNIFORM, skip_empty: bool = True, orthographic: bool = False,
                 serial: bool = False, segments: bool = False, blend: str = "composite", fused_blend: bool = False,
                 nearest: bool = False, color_field: bool = False, value_type: str = "", face_split: bool = False,
                 code: CodePaths = CodePaths()):
    """Process 2 for plane k: keep the active pixels, list the live samples (atomic slots) and their cells.

    Candidates are last plane's active pixels plus the entrants whose plane range starts
    at k (entrants are listed by first plane, pixel order within a plane). A pixel
    stays active while k is in its plane range and T >= eps_T (process 4 moves the pixel's last
    plane up to where T fell below eps_T, so T is not read here); its sample is live when,
    with ``skip_empty``, it lies in a cell the transfer function does not make fully
    transparent (such a sample changes neither C nor T). Process 1 made the plane range
    exactly the planes whose sample lies in the closed domain, so none is tested here. Each live
    sample's cell and fractions (rendering model §2) go into the list beside it.

    A worker loop: worker w of ``stride`` takes candidates w, w + stride, ... (one worker
    on the CPU, where the arguments are then read once per launch; one per candidate on a GPU).
    ``orthographic``: every ray has the same step (pixel 0's), read once.
    ``serial``: the only worker (the CPU tile launch) counts in registers and stores the counts
    once a plane; an atomic add on the counts in memory would chain every candidate to the last
    through a store and a load.
    ``segments`` (pre-integrated compositing): a sample in an empty cell is still live when the
    segment that ends at it may not be empty: unless it is the ray's first sample or the one before
    it lay in an empty cell sharing a node with this one (then every value between the two maps to
    opacity 0: adjacent cells' value ranges overlap). Empty cells are found by the cell's own test.
    ``blend`` mip (minip): a sample whose cell's largest (smallest) value cannot beat the ray's v* so far
    is not listed (``cell_bound``: the cells' maxima, or minima); v* and what goes with it stay the same.
    ``fused_blend`` (a blend mode without gradient opacity): a live sample is not listed but taken at once,
    its value (``nearest`` node, or trilinear) and its ``color_field`` value into the ray's v*; the list
    pass then has nothing to do. The count of live samples is kept as the list's would be.
    ``code``: CodePaths (the search and the list's layout).
    """
    T = types_for(dtype)
    f = sample_funcs(dtype, grid_kind, code.unrolled_search)
    packed_list = code.packed_list
    value_t = value_dtype(dtype, value_type)  # the volume's values: the precision's float or an integer type
    V = value_funcs(dtype, value_type)  # its reads and its empty-space test (per tile for a wp.Volume)
    bucket_test = skip_empty and grid_kind != GRID_UNIFORM and not segments
    blend_sample = blend_sample_func(dtype, blend)
    batched = dtype is wp.float32 and candidates_eligible(grid_kind, skip_empty, segments, blend, fused_blend,
                                                          value_type, serial, code)
    batched_candidates = batched_candidates_func(dtype, orthographic, code.avx512) if batched else None

    @wp.func
    def segment_empty(rays: T.RayArg, pixel: int, plane: int, cell: wp.vec3i, hidden: bool,
                      cell_visible: wp.array3d(dtype=wp.uint8), grid: T.GridArg):
        """Process 2's test with ``segments``; remembers the sample's cell when it is empty space."""
        prev = rays.prev_hidden[pixel]
        if not hidden:
            rays.prev_hidden[pixel] = wp.vec3i(-1, 0, 0)
            return False
        rays.prev_hidden[pixel] = cell
        if wp.static(face_split):  # the pieces from the domain's face to the first sample, and on to the exit
            if plane == rays.plane_range[pixel][0] or plane == rays.plane_range[pixel][1]:
                return False
        if plane == rays.plane_range[pixel][0]:
            return True
        if prev[0] < 0:
            return False
        lo = wp.vec3i(wp.min(prev[0], cell[0]), wp.min(prev[1], cell[1]), wp.min(prev[2], cell[2]))
        hi = wp.vec3i(wp.max(prev[0], cell[0]), wp.max(prev[1], cell[1]), wp.max(prev[2], cell[2]))
        span = (hi[0] - lo[0] + 1) * (hi[1] - lo[1] + 1) * (hi[2] - lo[2] + 1)
        # cells sharing a node: their value ranges overlap, all of it at opacity 0
        quick = hi[0] - lo[0] <= 1 and hi[1] - lo[1] <= 1 and hi[2] - lo[2] <= 1
        if wp.static(face_split):
            # the pieces' values lie on the faces crossed: with the two cells apart on at most two axes each
            # crossed face is one of theirs (a third axis would cross a face of two other cells)
            moved = wp.where(prev[0] != cell[0], 1, 0) + wp.where(prev[1] != cell[1], 1, 0) + wp.where(
                prev[2] != cell[2], 1, 0)
            quick = quick and moved <= 2
        if quick:
            return True
        if span > SEGMENT_BOX_MAX:
            return False
        # the segment runs inside the box of cells between its ends' (a line lies in its ends' bounding
        # box), through a chain of cells each sharing a face with the next: with every cell of the box
        # empty their ranges join into one interval at opacity 0, holding every value the segment (ends:
        # linear between its two; faces: linear between its crossings) takes
        empty = bool(True)
        for i in range(lo[0], hi[0] + 1):
            for j in range(lo[1], hi[1] + 1):
                for k in range(lo[2], hi[2] + 1):
                    if V.cell_shows(cell_visible, grid, wp.vec3i(i, j, k)):
                        empty = False
        return empty

    @wp.func
    def advance_plane(plane: int, worker: int, stride: int, grid: T.GridArg, rays: T.RayArg,
                      cell_visible: wp.array3d(dtype=wp.uint8), lists: T.ListArg,
                      cell_bound: wp.array3d(dtype=dtype), values: wp.array3d(dtype=value_t),
                      color_values: wp.array3d(dtype=dtype), shade: T.ShadeArg):
        half = lists.active.shape[0] / 2  # the active list's two halves: even planes read the first
        active_in = (plane % 2) * half
        active_out = half - active_in
        active_in_count = 0
        if plane > 0:
            active_in_count = lists.counts[plane - 1, 1]
        entrants_start = lists.entrants_start[plane]
        candidates = active_in_count + lists.entrants_start[plane + 1] - entrants_start
        t_plane = lists.plane_depth[plane]
        step_same = rays.step_grid[0]  # orthographic: every pixel's step
        n_active = int(0)  # serial: the plane's counts, kept in registers
        n_live = int(0)
        if wp.static(serial):
            # the entrants join the end of last plane's active list: one list, no choice per candidate
            for e in range(candidates - active_in_count):
                pixel = wp.max(lists.entrants[wp.max(entrants_start + e, 0)], 0)
                lists.active[wp.max(active_in + active_in_count + e, 0)] = pixel
                rays.last_plane[pixel] = rays.plane_range[pixel][1]
        if wp.static(batched):  # the same loop in batches (batched.py), which gives the plane's counts
            counted = batched_candidates(plane, active_in, active_out, candidates, t_plane, step_same, grid, rays,
                                         cell_visible, lists)
            lists.counts[plane, 0] = counted[0]
            lists.counts[plane, 1] = counted[1]
            return
        for c in range(worker, candidates, stride):
            pixel = int(0)
            # max(., 0): indices the compiler can see are >= 0 need no negative-index wrapping
            if wp.static(serial):
                pixel = wp.max(lists.active[wp.max(active_in + c, 0)], 0)
            elif c < active_in_count:
                pixel = wp.max(lists.active[wp.max(active_in + c, 0)], 0)
            else:
                pixel = wp.max(lists.entrants[wp.max(entrants_start + c - active_in_count, 0)], 0)
                rays.last_plane[pixel] = rays.plane_range[pixel][1]  # entering: its range's end
            if plane > rays.last_plane[pixel]:
                continue  # done for good: past its range, or its T fell below eps_T (process 4)
            if wp.static(serial):
                lists.active[wp.max(active_out + n_active, 0)] = pixel
                n_active = n_active + 1
            else:
                lists.active[wp.max(active_out + wp.atomic_add(lists.counts, plane, 1, 1), 0)] = pixel
            step = step_same
            if wp.static(not orthographic):
                step = rays.step_grid[pixel]
            # the plane range holds exactly the planes whose sample is in the domain (process 1)
            p = f.sample_point(rays.origin_grid[pixel], t_plane, step)
            cell = wp.vec3i(0, 0, 0)
            if wp.static(bucket_test):
                # rectilinear: the test on p's bucket box (as fine as the cells) spares empty samples
                # the exact lookup; then the cell's own test, as on uniform grids
                b = f.buckets_of(p, grid)
                if not f.maybe_visible(b, grid):
                    continue
                cell = f.cell_of_buckets(p, b, grid)
                if cell_visible[cell[0], cell[1], cell[2]] == wp.uint8(0):
                    continue
            else:
                cell = f.cell_of(p, grid)
                if wp.static(blend == "mip" or blend == "minip"):
                    if rays.transmittance[pixel] > wp.float64(1.0):  # it has a v* already
                        bound = wp.float64(cell_bound[cell[0], cell[1], cell[2]])
                        if wp.static(blend == "mip"):
                            if bound <= rays.color[pixel][0]:
                                continue
                        else:
                            if bound >= rays.color[pixel][0]:
                                continue
                if wp.static(skip_empty and segments):
                    if segment_empty(rays, pixel, plane, cell, not V.cell_shows(cell_visible, grid, cell),
                                     cell_visible, grid):
                        continue
                elif wp.static(skip_empty):
                    if not V.cell_shows(cell_visible, grid, cell):
                        continue
            if wp.static(fused_blend):
                u = f.fraction_in(p, cell, grid)
                value = dtype(0.0)
                if wp.static(nearest):
                    node = f.nearest_node(cell, u)
                    value = V.node(values, node[0], node[1], node[2])
                else:
                    value = V.trilinear(values, cell, u)
                color_value = value
                if wp.static(color_field):  # colour from the second field, at the same sample
                    color_value = f.trilinear(color_values, cell, u)
                blend_sample(rays, pixel, plane, shade, value, color_value, dtype(1.0))
                if wp.static(serial):
                    n_live = n_live + 1
                else:
                    wp.atomic_add(lists.counts, plane, 0, 1)
                continue
            slot = int(0)
            if wp.static(serial):
                slot = n_live
                n_live = n_live + 1
            else:
                slot = wp.max(wp.atomic_add(lists.counts, plane, 0, 1), 0)
            if wp.static(packed_list):
                entry = T.LiveEntry()
                entry.pixel = pixel
                entry.cell = cell
                entry.fraction = f.fraction_in(p, cell, grid)
                lists.live_entry[slot] = entry
            else:
                lists.live[slot] = pixel
                lists.live_cell[slot] = cell
                lists.live_fraction[slot] = f.fraction_in(p, cell, grid)  # only for samples that stay
        if wp.static(serial):
            lists.counts[plane, 0] = n_live
            lists.counts[plane, 1] = n_active

    return advance_plane


# ------------------------------------------------------------------ processes 2-4 over the list: shade and composite

def node_dtype(effects: EffectSet):
    """The node-gradient volume's element type for ``effects``: vec4h for float16 storage, else (gradient, value)
    in the precision."""
    if getattr(effects, "gradient_storage", "exact") == "float16":
        return wp.vec4h
    return types_for(DTYPES[effects.precision]).vec4


@functools.cache
def shade_func(effects: EffectSet, code: CodePaths = CodePaths(packed_nodes=False), skip_empty: bool = False):
    """The fused list work of one plane: processes 2 (reconstruction), 3 and 4.

    ``skip_empty``: ``grid.cell_visible`` holds this frame's cell visibility, and preintegration="faces"
    leaves out the pieces inside empty cells (exactly transparent, so only their cost goes).

    The live list of process 2 carries each sample's cell and fractions; empty space was
    already left out of it. A worker loop, as process 2's (worker w of ``stride`` takes list
    entries w, w + stride, ...). ``code``: CodePaths (packed_nodes only in the CPU tile kernel).
    """
    dtype = DTYPES[effects.precision]
    T = types_for(dtype)
    vec3 = T.vec3
    zero = dtype(0.0)
    S = sample_funcs(dtype, effects.grid, code.unrolled_search)
    TF = transfer_funcs(dtype, code.unrolled_search)
    packed_list = code.packed_list
    shading_normal = normal_funcs(dtype)
    sample_gradient = sample_gradient_func(dtype, effects.grid, effects.gradient, getattr(effects, "value_type", ""))
    shade_sample = shade_funcs(effects)
    nearest = effects.interpolation == "nearest"
    paper = effects.compositing == "paper"
    preint = effects.compositing == "preintegrated"
    PI = preintegrate_funcs(dtype)
    normals = effects.normals
    blend = getattr(effects, "blend", "composite")
    gop = getattr(effects, "gradient_opacity", False)  # rendering model §13: a(v) * g(|grad v|)
    color_field = getattr(effects, "color_field", False)
    gradients = normals or gop
    fused_nodes = gradients and not nearest and effects.gradient == "paper"
    packed_nodes = code.packed_nodes
    transfer_table = getattr(effects, "transfer_table", False)  # RenderSettings.transfer_table (point samples)
    face_split = preint and getattr(effects, "face_split", False)  # RenderSettings.preintegration="faces"
    # ... whose first and last pieces run from the domain's faces (not with clipping: the ends are cut there)
    face_bounds = face_split and not getattr(effects, "clipping", False)
    skip_pieces = face_split and skip_empty
    # RenderSettings(gradient_storage="float16"): the node gradients are vec4h over grid.gradient_scale, and the
    # value comes from the values (the fused fetch would round it)
    half_nodes = getattr(effects, "gradient_storage", "exact") == "float16"
    node_t = node_dtype(effects)
    value_t = value_dtype(dtype, getattr(effects, "value_type", ""))
    V = value_funcs(dtype, getattr(effects, "value_type", ""))
    sparse = getattr(effects, "value_type", "") == NANOVDB  # a wp.Volume: node gradients found from lookups
    ortho = effects.projection == "orthographic"
    single = dtype is wp.float32
    pow32, pow64 = pow_funcs()
    exp32, exp64 = exp_funcs()
    blend_sample = blend_sample_func(dtype, blend)
    batched = batched_eligible(effects, code)  # the common entries in batches first (batched.py)
    batched_plane = batched_plane_func(
        dtype, value_t, ortho, effects.shading, normals, effects.ambient, effects.directional, effects.point,
        effects.spot, effects.diffuse, effects.specular, transfer_table,
        effects.directional and getattr(effects, "shading_table", False), node_t, code.avx512) if batched else None

    @wp.func
    def end_ray(rays: T.RayArg, pixel: int, plane: int):
        """Early ray termination (T < eps_T): the pixel's last plane is this one, so process 2 drops
        it from the next plane on without reading T (the plane range itself stays as process 1 set it)."""
        rays.last_plane[pixel] = plane

    @wp.func
    def gradient_at(grid: T.GridArg, values: wp.array3d(dtype=value_t), nodes: wp.array3d(dtype=node_t),
                    p_grid: vec3, cell: wp.vec3i, u: vec3, q: T.vec4, node: wp.vec3i):
        """The sample's grid-local gradient (rendering model §3; zero when the variant needs none)."""
        g = vec3(zero, zero, zero)
        if wp.static(gradients):
            g = vec3(q[0], q[1], q[2])
            if wp.static(nearest and sparse):
                nq = V.node_q(values, grid.node_count, node[0], node[1], node[2])
                g = vec3(nq[0], nq[1], nq[2])
            elif wp.static(nearest):
                nq = T.vec4(nodes[node[0], node[1], node[2]])
                g = vec3(nq[0], nq[1], nq[2])
            elif wp.static(not fused_nodes):
                g = sample_gradient(values, nodes, grid, cell, u, p_grid)
            if wp.static(half_nodes):
                g = g * grid.gradient_scale  # a power of two: exact
        return g

    @wp.func
    def sample_normal(grid: T.GridArg, values: wp.array3d(dtype=value_t), nodes: wp.array3d(dtype=node_t),
                      shade: T.ShadeArg, rays: T.RayArg, pixel: int, t_plane: dtype, step_grid_same: vec3,
                      cell: wp.vec3i, u: vec3, q: T.vec4, node: wp.vec3i, view_dir: vec3):
        """The sample's shading normal (rendering model §3; zero when the variant needs none)."""
        n = vec3(zero, zero, zero)
        if wp.static(normals):
            n = shading_normal(live_gradient(grid, values, nodes, rays, pixel, t_plane, step_grid_same, cell, u, q,
                                             node), view_dir, shade)
        return n

    @wp.func
    def live_gradient(grid: T.GridArg, values: wp.array3d(dtype=value_t), nodes: wp.array3d(dtype=node_t),
                      rays: T.RayArg, pixel: int, t_plane: dtype, step_grid_same: vec3, cell: wp.vec3i, u: vec3,
                      q: T.vec4, node: wp.vec3i):
        """gradient_at for a listed sample: its point is formed only where the gradient mode reads it."""
        p_grid = vec3(zero, zero, zero)
        if wp.static(not fused_nodes and not nearest):
            step_grid = step_grid_same
            if wp.static(not ortho):
                step_grid = rays.step_grid[pixel]
            p_grid = rays.origin_grid[pixel] + t_plane * step_grid
        return gradient_at(grid, values, nodes, p_grid, cell, u, q, node)

    @wp.func
    def sample_at(grid: T.GridArg, values: wp.array3d(dtype=value_t), nodes: wp.array3d(dtype=node_t), p: vec3):
        """(value, gradient) at a grid-local point in the domain, as a live sample's (process 2)."""
        cell = S.cell_of(p, grid)
        u = S.fraction_in(p, cell, grid)
        node = wp.vec3i(0, 0, 0)
        q = T.vec4(zero, zero, zero, zero)
        value = zero
        if wp.static(nearest):
            node = S.nearest_node(cell, u)
            value = V.node(values, node[0], node[1], node[2])
        elif wp.static(fused_nodes and sparse):
            q = V.trilinear_q(values, grid.node_count, cell, u)
            value = q[3]
        elif wp.static(fused_nodes and half_nodes):
            q = S.trilinear_vec4(nodes, cell, u)
            value = S.trilinear_value(values, cell, u)
        elif wp.static(fused_nodes):
            q = S.trilinear(nodes, cell, u)
            value = q[3]
        else:
            value = V.trilinear(values, cell, u)
        return value, gradient_at(grid, values, nodes, p, cell, u, q, node)

    @wp.func
    def composite_segment(rays: T.RayArg, pixel: int, alpha: wp.float64, intensity: vec3):
        """C += I (1 - A) T, T *= A (float64 accumulators)."""
        t_old = rays.transmittance[pixel]
        i64 = wp.vec3d(wp.float64(intensity[0]), wp.float64(intensity[1]), wp.float64(intensity[2]))
        rays.color[pixel] = rays.color[pixel] + i64 * (alpha * t_old)
        t_new = t_old * (wp.float64(1.0) - alpha)
        rays.transmittance[pixel] = t_new
        return t_new

    @wp.func
    def node_coord(grid: T.GridArg, axis: int, i: int):
        """x[i], y[i] or z[i]: a node coordinate of the grid (every grid kind keeps them)."""
        if axis == 0:
            return grid.x[wp.max(i, 0)]
        if axis == 1:
            return grid.y[wp.max(i, 0)]
        return grid.z[wp.max(i, 0)]

    @wp.func
    def axis_walk(a: int, b: int):
        """faces, on one axis from cell a to cell b: (the first node plane crossed, how many, which way)."""
        if b > a:
            return a + 1, b - a, 1
        if b < a:
            return a, a - b, -1
        return 0, 0, 0

    @wp.func
    def next_crossing(grid: T.GridArg, axis: int, i: int, left: int, p_front: vec3, d: vec3):
        """faces: the fraction of the segment p_front + s d at which it crosses node plane i of ``axis``
        (3 when it crosses none more)."""
        if left > 0:
            return (node_coord(grid, axis, i) - p_front[axis]) / d[axis]
        return dtype(3.0)

    @wp.func
    def piece_shows(grid: T.GridArg, cell: wp.vec3i):
        """faces: False where the piece's cell is empty (only with the frame's cell visibility at hand)."""
        if wp.static(skip_pieces):
            return V.cell_shows(grid.cell_visible, grid, cell)
        return True

    @wp.func
    def face_sample(tf: T.TransferArg, grid: T.GridArg, values: wp.array3d(dtype=value_t),
                    nodes: wp.array3d(dtype=node_t), p: vec3):
        """faces: the segment end (PI.end_at) and the gradient of the trilinear field at a crossing point."""
        v, g = sample_at(grid, values, nodes, p)
        return PI.end_at(tf, wp.float64(TF.lookup_position(tf, v))), g

    @wp.func
    def lit_at(c64: wp.vec3d, light: bool, g: vec3, p_world: vec3, view_dir: vec3, lights: T.LightsArg,
               shade: T.ShadeArg, shadow: wp.array4d(dtype=dtype), cell: wp.vec3i, u: vec3):
        """A colour lit at p_world with the normal of gradient g (``light``), or as it is."""
        c = vec3(dtype(c64[0]), dtype(c64[1]), dtype(c64[2]))
        if not light:
            return c
        n = vec3(zero, zero, zero)
        if wp.static(normals):
            n = shading_normal(g, view_dir, shade)
        return shade_sample(c, p_world, n, view_dir, lights, shade, shadow, cell, u)

    @wp.func
    def face_pieces(tf: T.TransferArg, grid: T.GridArg, values: wp.array3d(dtype=value_t),
                    nodes: wp.array3d(dtype=node_t), lights: T.LightsArg, shade: T.ShadeArg,
                    shadow: wp.array4d(dtype=dtype), view_dir: vec3, o_world: vec3, step_world: vec3, t_a: dtype,
                    t_b: dtype, p_front: vec3, p_back: vec3, front: wp.vec4d, back: wp.vec4d, g_front: vec3,
                    g_back: vec3, ratio: wp.float64):
        """(alpha, intensity) of a run of the ray from depth t_a (grid point p_front, segment end ``front``,
        gradient g_front) to t_b, split at the cell faces it crosses (preintegration="faces", rendering model
        §12): the trilinear field's value and gradient at each crossing, the value linear between crossings,
        each piece pre-integrated over its share of LEN (``ratio`` for the whole run) and lit at its middle
        with the mean of its two ends' gradients, the pieces composited front to back. A run inside one
        cell is the unsplit segment, lit at its middle."""
        c0 = S.cell_of(p_front, grid)
        c1 = S.cell_of(p_back, grid)
        d = p_back - p_front
        # per axis (scalars: a vector indexed by a variable lives in memory): the next node to cross, the
        # crossings left, which way, and the fraction of the segment at the next crossing (3: none left)
        n0, l0, w0 = axis_walk(c0[0], c1[0])
        n1, l1, w1 = axis_walk(c0[1], c1[1])
        n2, l2, w2 = axis_walk(c0[2], c1[2])
        count = l0 + l1 + l2
        s0 = next_crossing(grid, 0, n0, l0, p_front, d)
        s1 = next_crossing(grid, 1, n1, l1, p_front, d)
        s2 = next_crossing(grid, 2, n2, l2, p_front, d)
        h0 = c0[0]  # the cell the current piece lies in
        h1 = c0[1]
        h2 = c0[2]
        s_prev = zero
        e_prev = front
        g_prev = g_front
        known = bool(True)  # e_prev, g_prev are at s_prev (else found when a visible piece needs them)
        t_in = wp.float64(1.0)
        i_acc = wp.vec3d(0.0, 0.0, 0.0)
        for piece in range(count + 1):  # the pieces: one a crossing, then the last one to the back end
            last = piece == count
            s_here = dtype(1.0)
            ax = int(0)
            if not last:
                best = dtype(2.0)  # the nearest crossing; (an axis with none left holds 3)
                if s0 < best:
                    best = s0
                if s1 < best:
                    best = s1
                    ax = 1
                if s2 < best:
                    best = s2
                    ax = 2
                s_here = wp.clamp(best, s_prev, dtype(1.0))  # rounding never takes a crossing backwards
            here = wp.vec3i(h0, h1, h2)
            # a piece in an empty cell has both ends in the cell's (padded) value range, on which the
            # opacity is 0: A = 1 exactly, so it is left out with its face values
            if piece_shows(grid, here):
                if not known:
                    e_prev, g_prev = face_sample(tf, grid, values, nodes, p_front + s_prev * d)
                e = back
                g = g_back
                if not last:
                    e, g = face_sample(tf, grid, values, nodes, p_front + s_here * d)
                # both ends at u = 1 in one knot interval: u = 1 all along (A = 1 exactly), no integral
                if e_prev[1] != wp.float64(1.0) or e[1] != wp.float64(1.0) or e_prev[3] != e[3]:
                    mean, c = PI.segment(tf, e_prev, e)
                    a_piece = PI.transparency(mean, ratio * wp.float64(s_here - s_prev))
                    if a_piece < wp.float64(1.0):
                        s_mid = dtype(0.5) * (s_prev + s_here)
                        lit = lit_at(c, True, dtype(0.5) * (g_prev + g),
                                     o_world + (t_a + s_mid * (t_b - t_a)) * step_world, view_dir, lights, shade,
                                     shadow, here, S.fraction_in(p_front + s_mid * d, here, grid))
                        i_acc = i_acc + wp.vec3d(wp.float64(lit[0]), wp.float64(lit[1]), wp.float64(lit[2])) * (
                            t_in * (wp.float64(1.0) - a_piece))
                        t_in = t_in * a_piece
                e_prev = e
                g_prev = g
                known = True
            else:
                known = False
            s_prev = s_here
            if not last:  # only the axis crossed moves on: one division a crossing
                if ax == 0:
                    h0 = h0 + w0
                    n0 = n0 + w0
                    l0 = l0 - 1
                    s0 = next_crossing(grid, 0, n0, l0, p_front, d)
                elif ax == 1:
                    h1 = h1 + w1
                    n1 = n1 + w1
                    l1 = l1 - 1
                    s1 = next_crossing(grid, 1, n1, l1, p_front, d)
                else:
                    h2 = h2 + w2
                    n2 = n2 + w2
                    l2 = l2 - 1
                    s2 = next_crossing(grid, 2, n2, l2, p_front, d)
        alpha = wp.float64(1.0) - t_in
        if alpha > wp.float64(0.0):
            return alpha, i_acc / alpha
        return alpha, i_acc

    @wp.func
    def domain_span(o: vec3, step: vec3, grid: T.GridArg):
        """(t_enter, t_exit): where the ray o + t step is inside the domain box (grid-local)."""
        t0 = dtype(-1.0e30)
        t1 = dtype(1.0e30)
        for a in range(3):
            if step[a] != zero:
                ta = (grid.lo[a] - o[a]) / step[a]
                tb = (grid.hi[a] - o[a]) / step[a]
                t0 = wp.max(t0, wp.min(ta, tb))
                t1 = wp.min(t1, wp.max(ta, tb))
        return t0, t1

    @wp.func
    def plane_spacing(lists: T.ListArg, plane: int):
        """The depth between neighbouring planes (dt)."""
        n = lists.plane_depth.shape[0]
        if n < 2:
            return dtype(0.0)
        k = wp.min(wp.max(plane, 1), n - 1)
        return lists.plane_depth[k] - lists.plane_depth[k - 1]

    @wp.func
    def face_runs(plane: int, grid: T.GridArg, values: wp.array3d(dtype=value_t), nodes: wp.array3d(dtype=node_t),
                  tf: T.TransferArg, lights: T.LightsArg, shade: T.ShadeArg, shadow: wp.array4d(dtype=dtype),
                  rays: T.RayArg, lists: T.ListArg, pixel: int, t_front: dtype, t_plane: dtype, front: wp.vec4d,
                  back: wp.vec4d, g_front: vec3, g_back: vec3, step_grid: vec3, view_dir: vec3, step_world: vec3,
                  ratio: wp.float64):
        """faces: (alpha, intensity) of the sample's segment, or of the piece from where the ray enters the domain;
        (alpha, intensity) of the piece on to where it leaves, at its last sample (alpha -1 where there is
        none); and whether the segment was split (else the half segment of §12's ends)."""
        r = rays.plane_range[pixel]
        alpha = wp.float64(0.0)
        c_seg = wp.vec3d(0.0, 0.0, 0.0)
        alpha_exit = wp.float64(-1.0)
        c_exit = wp.vec3d(0.0, 0.0, 0.0)
        split = False
        o = rays.origin_grid[pixel]
        t_enter = zero
        t_leave = zero
        dt_plane = zero
        if wp.static(face_bounds):  # (with clipping the ray's ends are not the domain's faces: half segments)
            if plane == r[0] or plane == r[1]:
                t_enter, t_leave = domain_span(o, step_grid, grid)
                dt_plane = plane_spacing(lists, plane)
        # up to two runs of pieces, through one call (so that it is inlined): 0, the segment from the
        # sample before, or at the ray's first sample the piece from where it enters the domain; 1, at its
        # last sample the piece on to where it leaves; each over its share of LEN
        for run in range(2):
            t_a = t_front
            t_b = t_plane
            e_a = front
            e_b = back
            share = ratio
            pieces = False
            if run == 0:
                if plane > r[0]:
                    pieces = True
                    split = True
                elif wp.static(face_bounds) and plane == r[0]:
                    t_a = wp.clamp(t_enter, t_plane - dt_plane, t_plane)
                    split = True
                    pieces = dt_plane > zero and t_b > t_a
            elif wp.static(face_bounds) and plane == r[1]:
                t_a = t_plane
                t_b = wp.clamp(t_leave, t_plane, t_plane + dt_plane)
                alpha_exit = wp.float64(0.0)
                pieces = dt_plane > zero and t_b > t_a
            if pieces:
                p_a = o + t_a * step_grid
                p_b = o + t_b * step_grid
                g_a = g_front
                g_b = g_back
                if run == 0 and plane == r[0]:  # from the domain's face to the first sample
                    e_a, g_a = face_sample(tf, grid, values, nodes, p_a)
                    share = ratio * wp.float64((t_b - t_a) / dt_plane)
                elif run == 1:  # from the last sample to the domain's face
                    e_a = back
                    g_a = g_back
                    e_b, g_b = face_sample(tf, grid, values, nodes, p_b)
                    share = ratio * wp.float64((t_b - t_a) / dt_plane)
                a_run, i_run = face_pieces(tf, grid, values, nodes, lights, shade, shadow, view_dir,
                                           rays.origin_world[pixel], step_world, t_a, t_b, p_a, p_b, e_a, e_b,
                                           g_a, g_b, share)
                if run == 0:
                    alpha = a_run
                    c_seg = i_run
                else:
                    alpha_exit = a_run
                    c_exit = i_run
        return alpha, c_seg, alpha_exit, c_exit, split

    @wp.func
    def shade_segments(plane: int, grid: T.GridArg, values: wp.array3d(dtype=value_t), nodes: wp.array3d(dtype=node_t),
                       tf: T.TransferArg, lights: T.LightsArg, shade: T.ShadeArg, rays: T.RayArg, lists: T.ListArg,
                       pixel: int, value: dtype, color_values: wp.array3d(dtype=dtype), cell: wp.vec3i, u: vec3,
                       q: T.vec4,
                       node: wp.vec3i, view_same: vec3, ratio_same: dtype, step_world_same: vec3,
                       step_grid_same: vec3, shadow: wp.array4d(dtype=dtype)):
        """Pre-integrated compositing (rendering model §12) at the sample of ``plane``: the segment from the
        ray's previous sample to this one, lit at its middle (the mean of its ends' gradients), then a
        half segment of constant value before the ray's first sample and after its last, lit here;
        each with its extinction-weighted colour."""
        t_plane = lists.plane_depth[plane]
        r = rays.plane_range[pixel]
        step_grid = step_grid_same
        if wp.static(not ortho):
            step_grid = rays.step_grid[pixel]
        g_back = vec3(zero, zero, zero)
        if wp.static(gradients):
            g_back = gradient_at(grid, values, nodes, rays.origin_grid[pixel] + t_plane * step_grid, cell, u, q, node)
        back = PI.end_at(tf, wp.float64(TF.lookup_position(tf, value)))
        front = back
        g_seg = g_back
        g_front = g_back
        t_seg = t_plane
        length = wp.float64(0.5)  # of LEN
        t_front = t_plane
        view_dir = view_same
        if wp.static(not ortho):
            view_dir = rays.view_dir[pixel]
        step_world = step_world_same
        if wp.static(not ortho):
            step_world = rays.step_world[pixel]
        if plane > r[0]:
            length = wp.float64(1.0)
            t_front = lists.plane_depth[plane - 1]
            front = rays.prev_end[pixel]
            g_front = rays.prev_gradient[pixel]
            if rays.prev_plane[pixel] != plane - 1:  # the sample before was empty space: not reconstructed
                v_front, g_front = sample_at(grid, values, nodes, rays.origin_grid[pixel] + t_front * step_grid)
                front = PI.end_at(tf, wp.float64(TF.lookup_position(tf, v_front)))
            g_seg = dtype(0.5) * (g_front + g_back)
            t_seg = dtype(0.5) * (t_front + t_plane)
        rays.prev_end[pixel] = back
        rays.prev_plane[pixel] = plane
        if wp.static(gradients):
            rays.prev_gradient[pixel] = g_back
        segment_ratio = ratio_same
        if wp.static(not ortho):
            segment_ratio = rays.segment_ratio[pixel]
        ratio = wp.float64(segment_ratio)
        alpha = wp.float64(0.0)
        c_seg = wp.vec3d(0.0, 0.0, 0.0)
        alpha_exit = wp.float64(-1.0)  # faces: the exit piece's (alpha, colour), when this is the last sample
        c_exit = wp.vec3d(0.0, 0.0, 0.0)
        split = False  # faces: this sample's segment was split (else the segment, or half segment, of its ends)
        if wp.static(face_split):
            alpha, c_seg, alpha_exit, c_exit, split = face_runs(plane, grid, values, nodes, tf, lights, shade, shadow,
                                                                rays, lists, pixel, t_front, t_plane, front, back,
                                                                g_front, g_back, step_grid, view_dir, step_world,
                                                                ratio)
        if not split:
            mean, c_seg = PI.segment(tf, front, back)
            alpha = wp.float64(1.0) - PI.transparency(mean, ratio * length)
        alpha_last = wp.float64(0.0)
        c_last = wp.vec3d(0.0, 0.0, 0.0)
        if alpha_exit >= wp.float64(0.0):
            alpha_last = alpha_exit
            c_last = c_exit
        elif plane == r[1]:
            mean_last, c_last = PI.point(tf, back)
            alpha_last = wp.float64(1.0) - PI.transparency(mean_last, ratio * wp.float64(0.5))
        if wp.static(color_field):  # the colour at the back sample's colour-field value (rendering model §13)
            c_knot, c_w = TF.merged_interval(tf, S.trilinear(color_values, cell, u))
            c_here = TF.at_knots(tf.merged_rgb, c_knot, c_w)
            c_seg = wp.vec3d(wp.float64(c_here[0]), wp.float64(c_here[1]), wp.float64(c_here[2]))
            c_last = c_seg
        if wp.static(gop):  # the segment's opacity times g at its middle; the half segment's at the sample
            alpha = alpha * wp.float64(gradient_factor(tf, g_seg))
            alpha_last = alpha_last * wp.float64(gradient_factor(tf, g_back))
        if alpha > wp.float64(0.0) or alpha_last > wp.float64(0.0):
            t_new = rays.transmittance[pixel]
            if alpha > wp.float64(0.0):  # (faces: the pieces' runs come lit)
                t_new = composite_segment(rays, pixel, alpha, lit_at(
                    c_seg, not split, g_seg, rays.origin_world[pixel] + t_seg * step_world, view_dir, lights, shade,
                    shadow, cell, u))
            if alpha_last > wp.float64(0.0):
                t_new = composite_segment(rays, pixel, alpha_last, lit_at(
                    c_last, alpha_exit < wp.float64(0.0), g_back, rays.origin_world[pixel] + t_plane * step_world,
                    view_dir, lights, shade, shadow, cell, u))
            if t_new < wp.float64(shade.eps_t):
                end_ray(rays, pixel, plane)

    @wp.func
    def gradient_factor(tf: T.TransferArg, g: vec3):
        """g(|grad v|): the gradient-opacity knots, piecewise linear, clamped (rendering model §13)."""
        i, w = TF.knot_interval(tf.gop_x, tf.gop_inv_width, 0, tf.gop_step, wp.length(g))
        return TF.at_knots(tf.gop_g, i, w)

    @wp.func
    def point_transfer(tf: T.TransferArg, value: dtype):
        """(a, 1 - a in float64, knot interval, weight, rgba, ln(1 - a)) of a point sample: one knot search on
        the merged knots, or with RenderSettings.transfer_table the baked table (rgba and ln(1 - a) only)."""
        knot = int(0)
        w = zero
        rgba = T.vec4(zero, zero, zero, zero)
        lt = zero
        a = zero
        if wp.static(transfer_table):
            rgba, lt = TF.table_at(tf, value)
            a = rgba[3]
        else:
            knot, w = TF.merged_interval(tf, value)
            a = TF.at_knots(tf.merged_a, knot, w)
        tr = wp.float64(1.0) - wp.float64(a)
        if wp.static(not transfer_table):
            if a > dtype(0.5):  # 1 - a formed in float64 at the knots: full precision near a = 1
                tr = wp.float64(TF.at_knots(tf.merged_t, knot, w))
        return a, tr, knot, w, rgba, lt

    @wp.func
    def point_color(tf: T.TransferArg, color_values: wp.array3d(dtype=dtype), cell: wp.vec3i, u: vec3, knot: int,
                    w: dtype, rgba: T.vec4):
        """The sample's TF colour: at its own value (point_transfer's knot and weight, or table rgba), or at
        the colour field's value (rendering model §13)."""
        if wp.static(color_field and transfer_table):
            c_rgba, c_lt = TF.table_at(tf, S.trilinear(color_values, cell, u))
            return vec3(c_rgba[0], c_rgba[1], c_rgba[2])
        elif wp.static(color_field):
            c_knot, c_w = TF.merged_interval(tf, S.trilinear(color_values, cell, u))
            return TF.at_knots(tf.merged_rgb, c_knot, c_w)
        elif wp.static(transfer_table):
            return vec3(rgba[0], rgba[1], rgba[2])
        return TF.at_knots(tf.merged_rgb, knot, w)

    @wp.func
    def corrected_transparency(a: dtype, tr: wp.float64, lt: dtype, segment_ratio: dtype, ratio: wp.float64):
        """A = (1 - a)^(LEN / L_ref) (rendering model §4); from the table's ln(1 - a), exp(ratio ln(1 - a))."""
        if wp.static(transfer_table):
            x = segment_ratio * lt
            if wp.static(single):  # powers.py's exp, shared with the batched pass
                if x > dtype(-1e-3):  # faint media in float64, as below
                    return exp64(wp.float64(x))
                return wp.float64(exp32(dtype(x)))
            return wp.exp(wp.float64(x))
        if wp.static(single):
            # float32 is exact enough unless 1 - a sits within a few ulps of 1 (faint media); powers.py's
            # power, shared with the batched pass
            if a > dtype(1e-3):
                return wp.float64(pow32(dtype(tr), segment_ratio))
            return pow64(tr, ratio)
        return wp.pow(tr, ratio)

    @wp.func
    def shade_plane(plane: int, worker: int, stride: int, grid: T.GridArg, values: wp.array3d(dtype=value_t),
                    nodes: wp.array3d(dtype=node_t), tf: T.TransferArg, lights: T.LightsArg, shade: T.ShadeArg,
                    rays: T.RayArg, lists: T.ListArg, color_values: wp.array3d(dtype=dtype),
                    shadow: wp.array4d(dtype=dtype)):
        t_plane = lists.plane_depth[plane]
        eps_t = wp.float64(shade.eps_t)
        # orthographic: every ray has pixel 0's direction, step and segment ratio, read once
        view_same = rays.view_dir[0]
        ratio_same = rays.segment_ratio[0]
        step_world_same = rays.step_world[0]
        step_grid_same = rays.step_grid[0]
        count = lists.counts[plane, 0]
        if wp.static(batched):  # serial (the tile kernel): what it leaves is at the list's front
            count = batched_plane(plane, nodes, values, grid.gradient_scale, tf, lights, shade, rays, lists)
        for entry in range(wp.max(worker, 0), count, stride):
            s = wp.max(entry, 0)  # max: the compiler drops negative-index wrapping (stride's sign is unknown)
            pixel = int(0)
            c_in = wp.vec3i(0, 0, 0)
            u = vec3(zero, zero, zero)
            if wp.static(packed_list):
                record = lists.live_entry[s]
                pixel = wp.max(record.pixel, 0)
                c_in = record.cell
                u = record.fraction
            else:
                pixel = wp.max(lists.live[s], 0)
                c_in = lists.live_cell[s]
                u = lists.live_fraction[s]
            cell = wp.vec3i(wp.max(c_in[0], 0), wp.max(c_in[1], 0), wp.max(c_in[2], 0))  # as pixel above
            node = wp.vec3i(0, 0, 0)
            q = T.vec4(zero, zero, zero, zero)
            if wp.static(nearest):
                node = S.nearest_node(cell, u)
                value = V.node(values, node[0], node[1], node[2])
            elif wp.static(fused_nodes and sparse):
                q = V.trilinear_q(values, grid.node_count, cell, u)  # a wp.Volume: node gradients from lookups
                value = q[3]
            elif wp.static(fused_nodes and half_nodes):
                q = S.trilinear_vec4(nodes, cell, u)  # the float16 node gradients, widened
                value = S.trilinear_value(values, cell, u)
            elif wp.static(fused_nodes and packed_nodes):
                q = S.trilinear_packed(nodes, cell, u)  # as below, the 4 lanes in one SIMD register
                value = q[3]
            elif wp.static(fused_nodes):
                q = S.trilinear(nodes, cell, u)  # value and paper gradient from one fetch of 8 nodes
                value = q[3]
            else:
                value = V.trilinear(values, cell, u)
            if wp.static(blend != "composite"):
                color_value = value
                if wp.static(color_field):  # colour from the second field, at the same sample
                    color_value = S.trilinear(color_values, cell, u)
                factor = dtype(1.0)
                if wp.static(gop):
                    factor = gradient_factor(tf, live_gradient(grid, values, nodes, rays, pixel, t_plane,
                                                               step_grid_same, cell, u, q, node))
                blend_sample(rays, pixel, plane, shade, value, color_value, factor)
                continue
            if wp.static(preint):
                shade_segments(plane, grid, values, nodes, tf, lights, shade, rays, lists, pixel, value, color_values,
                               cell, u, q, node, view_same, ratio_same, step_world_same, step_grid_same, shadow)
                continue

            a, tr, knot, w, rgba, lt = point_transfer(tf, value)
            g = vec3(zero, zero, zero)  # gradient opacity's gradient, the normal's too
            if wp.static(gop):
                if a > zero:
                    g = live_gradient(grid, values, nodes, rays, pixel, t_plane, step_grid_same, cell, u, q, node)
                    factor = gradient_factor(tf, g)
                    if factor < dtype(1.0):
                        a = a * factor
                        tr = wp.float64(1.0) - wp.float64(a)
                        if wp.static(transfer_table):
                            lt = wp.log(dtype(tr))
            t_old = rays.transmittance[pixel]  # float64 at both precisions
            segment_ratio = ratio_same
            if wp.static(not ortho):
                segment_ratio = rays.segment_ratio[pixel]
            ratio = wp.float64(segment_ratio)
            if a > zero:
                c = point_color(tf, color_values, cell, u, knot, w, rgba)
                view_dir = view_same
                if wp.static(not ortho):
                    view_dir = rays.view_dir[pixel]
                n = vec3(zero, zero, zero)
                if wp.static(gop and normals):
                    n = shading_normal(g, view_dir, shade)
                else:
                    n = sample_normal(grid, values, nodes, shade, rays, pixel, t_plane, step_grid_same, cell, u, q,
                                      node, view_dir)
                step_world = step_world_same
                if wp.static(not ortho):
                    step_world = rays.step_world[pixel]
                p_world = rays.origin_world[pixel] + t_plane * step_world
                intensity = shade_sample(c, p_world, n, view_dir, lights, shade, shadow, cell, u)
                i64 = wp.vec3d(wp.float64(intensity[0]), wp.float64(intensity[1]), wp.float64(intensity[2]))
                if wp.static(paper):
                    rays.color[pixel] = rays.color[pixel] + i64 * (wp.float64(a) * t_old)
                else:
                    big_a = corrected_transparency(a, tr, lt, segment_ratio, ratio)
                    rays.color[pixel] = rays.color[pixel] + i64 * ((wp.float64(1.0) - big_a) * t_old)
                    t_new = t_old * big_a
                    rays.transmittance[pixel] = t_new
                    if t_new < eps_t:
                        end_ray(rays, pixel, plane)
            if wp.static(paper):
                # the seed's T <- T * A * LEN / L_ref, for every live sample; never allowed to grow
                t_new = t_old * tr * ratio
                if t_new > t_old:
                    t_new = t_old
                    lists.clamp_flag[0] = 1
                rays.transmittance[pixel] = t_new
                if t_new < eps_t:
                    end_ray(rays, pixel, plane)

    return shade_plane


# ------------------------------------------------------------------ the final pixels

@functools.cache
def resolve_func(dtype, reset: bool = False, blend: str = "composite", gop: bool = False):
    """Final pixels: linear RGB ``exposure * (C + T * background)``, alpha ``1 - T``, float32, row 0 on top.

    ``reset``: the one-worker pass also sets C = 0 and T = 1 again, for a next frame that keeps
    these rays (the CPU tile launch), while the pixel is at hand. ``blend`` (rendering model §13):
    mip, minip, average: the pixel is ``c(v*) a(v*) + (1 - a(v*)) background`` from the ray's v*."""
    T = types_for(dtype)
    vec3 = T.vec3
    TF = transfer_funcs(dtype)

    f32_max = dtype(3.4028234663852886e38)
    finite = finite_func(dtype)

    @wp.func
    def scaled_channel(exposure: dtype, x: dtype):
        y = exposure * x
        if finite(y):
            return y
        if exposure == dtype(0.0) or x == dtype(0.0):
            return dtype(0.0)
        return f32_max

    @wp.func
    def scaled(exposure: dtype, rgb: vec3):
        """exposure * rgb, where an overflow (inf) saturates and 0 * inf stays 0."""
        return vec3(scaled_channel(exposure, rgb[0]), scaled_channel(exposure, rgb[1]),
                    scaled_channel(exposure, rgb[2]))

    @wp.func
    def resolved(exposure: dtype, bg: wp.vec3d, color_in: wp.array(dtype=wp.vec3d),
                 transmittance_in: wp.array(dtype=wp.float64), pixel: int):
        """One pixel's RGBA; radiance saturates at the float32 maximum instead of becoming inf."""
        t = transmittance_in[pixel]
        return rgba(exposure, color_in[pixel] + t * bg, t)

    @wp.func
    def rgba(exposure: dtype, c: wp.vec3d, t: wp.float64):
        """exposure * c and alpha 1 - T as float32; c goes to dtype saturating (a float32 C may exceed FLT_MAX)."""
        big = wp.float64(3.4028234663852886e38)
        rgb = scaled(exposure, vec3(dtype(wp.min(c[0], big)), dtype(wp.min(c[1], big)), dtype(wp.min(c[2], big))))
        return wp.vec4f(wp.float32(wp.min(rgb[0], f32_max)), wp.float32(wp.min(rgb[1], f32_max)),
                        wp.float32(wp.min(rgb[2], f32_max)), wp.float32(dtype(wp.float64(1.0) - t)))

    @wp.func
    def blended(tf: T.TransferArg, color_in: wp.array(dtype=wp.vec3d), transmittance_in: wp.array(dtype=wp.float64),
                pixel: int):
        """(C, T) of a blend-mode ray as compositing leaves them: C = c a, T = 1 - a at its v* (raw opacity)."""
        n = transmittance_in[pixel] - wp.float64(1.0)  # samples the ray met
        if n == wp.float64(0.0):
            return wp.vec3d(0.0, 0.0, 0.0), wp.float64(1.0)
        acc = color_in[pixel]
        if wp.static(blend == "average"):
            acc = acc / n
        knot, w = TF.merged_interval(tf, dtype(acc[0]))
        a = wp.float64(TF.at_knots(tf.merged_a, knot, w))
        if wp.static(gop):
            a = a * acc[2]
        c_knot, c_w = TF.merged_interval(tf, dtype(acc[1]))
        c = TF.at_knots(tf.merged_rgb, c_knot, c_w)
        return wp.vec3d(wp.float64(c[0]), wp.float64(c[1]), wp.float64(c[2])) * a, wp.float64(1.0) - a

    @wp.func
    def resolved_blend(exposure: dtype, bg: wp.vec3d, tf: T.TransferArg, color_in: wp.array(dtype=wp.vec3d),
                       transmittance_in: wp.array(dtype=wp.float64), pixel: int):
        cc, t = blended(tf, color_in, transmittance_in, pixel)
        return rgba(exposure, cc + t * bg, t)

    @wp.func
    def pixel_rgba(exposure: dtype, bg: wp.vec3d, tf: T.TransferArg, color_in: wp.array(dtype=wp.vec3d),
                   transmittance_in: wp.array(dtype=wp.float64), pixel: int):
        if wp.static(blend != "composite"):
            return resolved_blend(exposure, bg, tf, color_in, transmittance_in, pixel)
        return resolved(exposure, bg, color_in, transmittance_in, pixel)

    @wp.func
    def resolve_pixels(tile: wp.vec4i, exposure: dtype, background: vec3, tf: T.TransferArg,
                       color_in: wp.array(dtype=wp.vec3d), transmittance_in: wp.array(dtype=wp.float64),
                       pixel_count: int, worker: int, stride: int, rgba_out: wp.array2d(dtype=wp.vec4f)):
        """Every tile pixel (a worker loop); one that met nothing has C = 0 and T = 1 (the background)."""
        bg = wp.vec3d(wp.float64(background[0]), wp.float64(background[1]), wp.float64(background[2]))
        cols = wp.max(tile[3], 1)
        if stride == 1 and worker == 0:
            # one worker: row by row (no integer division a pixel)
            for r in range(pixel_count / cols):
                row = tile[0] + tile[1] * r
                for c in range(cols):
                    pixel = wp.max(r * cols + c, 0)
                    rgba_out[row, tile[2] + c] = pixel_rgba(exposure, bg, tf, color_in, transmittance_in, pixel)
                    if wp.static(reset):
                        color_in[pixel] = wp.vec3d(0.0, 0.0, 0.0)
                        transmittance_in[pixel] = wp.float64(1.0)
        else:
            for item in range(wp.max(worker, 0), pixel_count, stride):
                pixel = wp.max(item, 0)  # no negative-index wrapping
                rgba_out[tile[0] + tile[1] * (pixel / cols), tile[2] + pixel % cols] = pixel_rgba(
                    exposure, bg, tf, color_in, transmittance_in, pixel)

    return resolve_pixels


# ------------------------------------------------------------------ a whole tile in one CPU launch

@functools.cache
def tile_kernel(effects: EffectSet, skip_empty: bool, leap: bool = False, code: CodePaths = CodePaths()):
    """Processes 1-4 for every plane of one tile, and its final pixels, in one launch (the CPU path).
    ``leap``: process 1 cuts each ray's range to its visible bricks (``leap_funcs``); ``code``: CodePaths."""
    dtype = DTYPES[effects.precision]
    T = types_for(dtype)
    setup_pixels = ray_setup_func(dtype, getattr(effects, "clipping", False), leap,
                                  leap and getattr(effects, "value_type", "") == NANOVDB)
    segments = effects.compositing == "preintegrated"
    fused_blend = effects.fused_blend
    advance_plane = advance_func(dtype, effects.grid, skip_empty, effects.projection == "orthographic", serial=True,
                                 segments=segments, **effects.advance_blend_keys(), code=code)
    shade_plane = shade_func(effects, code, skip_empty and effects.face_split)
    node_t = node_dtype(effects)
    value_t = value_dtype(dtype, getattr(effects, "value_type", ""))
    # and C = 0, T = 1 for the next frame that keeps the rays
    resolve_pixels = resolve_func(dtype, True, getattr(effects, "blend", "composite"),
                                  getattr(effects, "gradient_opacity", False))

    @wp.kernel(enable_backward=False, module="unique")
    def render_tile(
        view: T.ViewArg,
        tile: wp.vec4i,
        pixel_count: wp.int32,
        plane_count: wp.int32,
        grid: T.GridArg,
        cell_visible: wp.array3d(dtype=wp.uint8),
        cell_bound: wp.array3d(dtype=dtype),  # mip/minip: the cells' maxima/minima, else a placeholder
        values: wp.array3d(dtype=value_t),
        nodes: wp.array3d(dtype=node_t),
        color_values: wp.array3d(dtype=dtype),  # the colour field (rendering model §13), else a placeholder
        shadow: wp.array4d(dtype=dtype),  # per shadowed light, its transmittance at the nodes (§13)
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
                         rays.plane_range, rays.color, rays.transmittance, rays.prev_plane)
            sort_entrants(rays.plane_range, pixel_count, plane_count, cursor, lists.entrants_start, lists.entrants)
        elif wp.static(segments):
            for pixel in range(pixel_count):  # kept rays: no segment front from the last frame
                rays.prev_plane[pixel] = -1
        lists.clamp_flag[0] = 0
        # processes 2-4, plane by plane (process 2 stores each plane's counts, so none are zeroed here)
        for plane in range(plane_count):
            advance_plane(plane, 0, 1, grid, rays, cell_visible, lists, cell_bound, values, color_values, shade)
            if wp.static(not fused_blend):  # else process 2 took the samples
                shade_plane(plane, 0, 1, grid, values, nodes, tf, lights, shade, rays, lists, color_values, shadow)
        # the tile's final pixels
        resolve_pixels(tile, exposure, background, tf, rays.color, rays.transmittance, pixel_count, 0, 1, rgba_out)

    return render_tile
