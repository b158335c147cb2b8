"""Process 2: the samples of one plane, the live list, and reconstruction at listed samples.

Per plane, front to back: each pixel's sample point (depth t_k on its ray), the
live test (inside the closed domain and transmittance >= eps_T), and atomic
compaction of the live pixels into a list. Interpolation (trilinear or nearest,
SPEC 2) then runs over the list only.
"""


import functools
from types import SimpleNamespace

import warp as wp

from ..effects import GRID_UNIFORM
from .types import types_for


@functools.cache
def sample_funcs(dtype, grid_kind: str = GRID_UNIFORM):
    """@wp.func building blocks for ``dtype`` and a grid kind (cell lookup differs per kind)."""
    T = types_for(dtype)
    vec3 = T.vec3
    zero = dtype(0.0)
    one = dtype(1.0)
    half = dtype(0.5)

    @wp.func
    def inside_domain(p: vec3, grid: T.GridArg):
        return (p[0] >= grid.lo[0] and p[0] <= grid.hi[0] and p[1] >= grid.lo[1] and p[1] <= grid.hi[1]
                and p[2] >= grid.lo[2] and p[2] <= grid.hi[2])

    @wp.func
    def locate_uniform(p: vec3, grid: T.GridArg):
        """Cell (i, j, k) with x[i] <= p.x < x[i+1] (last cell takes x_last) and fractions u, v, w."""
        f = wp.cw_mul(p - grid.lo, grid.inv_spacing)
        i = wp.clamp(int(wp.floor(f[0])), 0, grid.node_count[0] - 2)
        j = wp.clamp(int(wp.floor(f[1])), 0, grid.node_count[1] - 2)
        k = wp.clamp(int(wp.floor(f[2])), 0, grid.node_count[2] - 2)
        u = vec3(wp.clamp(f[0] - dtype(i), zero, one), wp.clamp(f[1] - dtype(j), zero, one),
                 wp.clamp(f[2] - dtype(k), zero, one))
        return wp.vec3i(i, j, k), u

    locate = locate_uniform

    @wp.func
    def trilinear(values: wp.array3d(dtype=dtype), cell: wp.vec3i, u: vec3):
        i, j, k = cell[0], cell[1], cell[2]
        c00 = values[i, j, k] * (one - u[0]) + values[i + 1, j, k] * u[0]
        c10 = values[i, j + 1, k] * (one - u[0]) + values[i + 1, j + 1, k] * u[0]
        c01 = values[i, j, k + 1] * (one - u[0]) + values[i + 1, j, k + 1] * u[0]
        c11 = values[i, j + 1, k + 1] * (one - u[0]) + values[i + 1, j + 1, k + 1] * u[0]
        c0 = c00 * (one - u[1]) + c10 * u[1]
        c1 = c01 * (one - u[1]) + c11 * u[1]
        return c0 * (one - u[2]) + c1 * u[2]

    @wp.func
    def trilinear_vec3(values: wp.array3d(dtype=vec3), cell: wp.vec3i, u: vec3):
        i, j, k = cell[0], cell[1], cell[2]
        c00 = values[i, j, k] * (one - u[0]) + values[i + 1, j, k] * u[0]
        c10 = values[i, j + 1, k] * (one - u[0]) + values[i + 1, j + 1, k] * u[0]
        c01 = values[i, j, k + 1] * (one - u[0]) + values[i + 1, j, k + 1] * u[0]
        c11 = values[i, j + 1, k + 1] * (one - u[0]) + values[i + 1, j + 1, k + 1] * u[0]
        c0 = c00 * (one - u[1]) + c10 * u[1]
        c1 = c01 * (one - u[1]) + c11 * u[1]
        return c0 * (one - u[2]) + c1 * u[2]

    @wp.func
    def nearest_node(cell: wp.vec3i, u: vec3):
        """The nearest node of the cell; ties go to the lower index."""
        i = cell[0]
        j = cell[1]
        k = cell[2]
        if u[0] > half:
            i = i + 1
        if u[1] > half:
            j = j + 1
        if u[2] > half:
            k = k + 1
        return wp.vec3i(i, j, k)

    return SimpleNamespace(inside_domain=inside_domain, locate=locate, trilinear=trilinear,
                           trilinear_vec3=trilinear_vec3, nearest_node=nearest_node)


@functools.cache
def compact_kernel(dtype):
    """Gather the live pixels of plane k into ``live_out[0:count]`` (atomic slot per pixel)."""
    T = types_for(dtype)
    vec3 = T.vec3
    f = sample_funcs(dtype)

    @wp.kernel(enable_backward=False, module="unique")
    def compact_live_samples(
        plane: wp.int32,
        t_plane: dtype,
        eps_t: dtype,
        grid: T.GridArg,
        origin_grid_in: wp.array(dtype=vec3),
        step_grid_in: wp.array(dtype=vec3),
        plane_range_in: wp.array(dtype=wp.vec2i),
        transmittance_in: wp.array(dtype=dtype),
        # outputs
        live_count_out: wp.array(dtype=wp.int32),
        live_out: wp.array(dtype=wp.int32),
    ):
        pixel = wp.tid()
        r = plane_range_in[pixel]
        if plane < r[0] or plane > r[1]:
            return
        if transmittance_in[pixel] < eps_t:
            return
        p = origin_grid_in[pixel] + t_plane * step_grid_in[pixel]
        if not f.inside_domain(p, grid):
            return
        slot = wp.atomic_add(live_count_out, 0, 1)
        live_out[slot] = pixel

    return compact_live_samples


@functools.cache
def interpolate_kernel(dtype, grid_kind: str, nearest: bool):
    """Test/utility kernel: reconstruct the field at grid-local points (SPEC 2)."""
    T = types_for(dtype)
    vec3 = T.vec3
    f = sample_funcs(dtype, grid_kind)

    @wp.kernel(enable_backward=False, module="unique")
    def interpolate_points(
        grid: T.GridArg,
        values: wp.array3d(dtype=dtype),
        points_in: wp.array(dtype=vec3),
        # outputs
        values_out: wp.array(dtype=dtype),
    ):
        s = wp.tid()
        cell, u = f.locate(points_in[s], grid)
        if wp.static(nearest):
            n = f.nearest_node(cell, u)
            values_out[s] = values[n[0], n[1], n[2]]
        else:
            values_out[s] = f.trilinear(values, cell, u)

    return interpolate_points
