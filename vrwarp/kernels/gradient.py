"""Gradients and normals (rendering model §3): node gradients once per volume, the gradient and normal at a sample.

Node gradients are computed once per volume, on its device, by central differences
with the per-axis denominators ``x[i+1] - x[i-1]`` (one-sided at the ends), so the same
kernel serves uniform and rectilinear grids. At a sample the gradient is, by mode, the
trilinear interpolation of its cell's 8 node gradients (the paper's), the exact gradient
of the trilinear interpolant, or central differences of the reconstructed field; the
normal is ``-g_w / |g_w|`` with ``g_w`` the world gradient, flipped to face the viewer.
"""


import functools

import warp as wp

from .interp import sample_funcs, value_dtype, value_funcs
from .types import finite_func, types_for


@functools.cache
def node_gradient_kernel(dtype, value_type: str = ""):
    T = types_for(dtype)
    vec4 = T.vec4
    value_t = value_dtype(dtype, value_type)

    @wp.func
    def axis_derivative(d_minus: dtype, d_plus: dtype, x_minus: dtype, x_plus: dtype):
        return (d_plus - d_minus) / (x_plus - x_minus)

    @wp.kernel(enable_backward=False, module="unique")
    def node_gradients(
        values: wp.array3d(dtype=value_t),
        x: wp.array(dtype=dtype),
        y: wp.array(dtype=dtype),
        z: wp.array(dtype=dtype),
        # outputs
        nodes_out: wp.array3d(dtype=vec4),  # (gx, gy, gz, value): one fetch serves value and gradient
    ):
        i, j, k = wp.tid()
        nx = values.shape[0]
        ny = values.shape[1]
        nz = values.shape[2]
        i0 = wp.max(i - 1, 0)
        i1 = wp.min(i + 1, nx - 1)
        j0 = wp.max(j - 1, 0)
        j1 = wp.min(j + 1, ny - 1)
        k0 = wp.max(k - 1, 0)
        k1 = wp.min(k + 1, nz - 1)
        nodes_out[i, j, k] = vec4(
            axis_derivative(dtype(values[i0, j, k]), dtype(values[i1, j, k]), x[i0], x[i1]),
            axis_derivative(dtype(values[i, j0, k]), dtype(values[i, j1, k]), y[j0], y[j1]),
            axis_derivative(dtype(values[i, j, k0]), dtype(values[i, j, k1]), z[k0], z[k1]),
            dtype(values[i, j, k]),
        )

    return node_gradients


@functools.cache
def half_nodes_kernel(dtype):
    """Node gradients as float16 (RenderSettings.gradient_storage="float16"): (g * inv_scale, 0) per node."""
    T = types_for(dtype)

    @wp.kernel(enable_backward=False, module="unique")
    def half_nodes(nodes: wp.array3d(dtype=T.vec4), inv_scale: dtype, half_out: wp.array3d(dtype=wp.vec4h)):
        i, j, k = wp.tid()
        q = nodes[i, j, k]
        half_out[i, j, k] = wp.vec4h(wp.float16(q[0] * inv_scale), wp.float16(q[1] * inv_scale),
                                     wp.float16(q[2] * inv_scale), wp.float16(0.0))

    return half_nodes


@functools.cache
def max_norm_kernel(dtype):
    """The largest squared Euclidean norm of the node gradients (for g_eps), reduced on the device."""
    vec3 = types_for(dtype).vec3

    @wp.kernel(enable_backward=False, module="unique")
    def max_gradient_norm(gradients: wp.array3d(dtype=vec3), max_sq_out: wp.array(dtype=wp.float64)):
        i, j, k = wp.tid()
        g = gradients[i, j, k]
        # in float64: the square of a large float32 gradient must not overflow
        sq = wp.float64(g[0]) * wp.float64(g[0]) + wp.float64(g[1]) * wp.float64(g[1]) + wp.float64(g[2]) * wp.float64(g[2])
        wp.atomic_max(max_sq_out, 0, sq)  # max is order-independent

    return max_gradient_norm


@functools.cache
def normal_funcs(dtype):
    T = types_for(dtype)
    vec3 = T.vec3
    zero = dtype(0.0)
    one = dtype(1.0)

    finite = finite_func(dtype)
    tiny = dtype(1e-30 if dtype is wp.float32 else 1e-300)  # below: v.v lost precision (or is 0)
    huge = dtype(1e30 if dtype is wp.float32 else 1e300)  # above: v.v is near overflow

    @wp.func
    def max_abs(v: vec3):
        return wp.max(wp.max(wp.abs(v[0]), wp.abs(v[1])), wp.abs(v[2]))

    @wp.func
    def safe_length(v: vec3):
        """|v|, also where v.v would overflow or underflow (then scaled by the largest component)."""
        l2 = wp.dot(v, v)
        if l2 > tiny and l2 < huge:
            return wp.sqrt(l2)
        m = max_abs(v)
        if m == zero or not finite(m):
            return m
        return m * wp.length(v / m)

    @wp.func
    def shading_normal(g_grid: vec3, view_dir: vec3, shade: T.ShadeArg):
        """Unit normal facing the viewer, or the zero vector when the sample has no normal.

        Lengths are safe against g.g overflowing (|g| > ~1e19 in float32) or underflowing
        (tiny or subnormal gradients); the common case costs one dot product and a sqrt.
        """
        l2 = wp.dot(g_grid, g_grid)
        if l2 > tiny and l2 < huge:
            # common case: no overflow or underflow anywhere, one reciprocal instead of six divisions
            if l2 <= shade.g_eps_sq:  # |g| <= g_eps, without a square root
                return vec3(zero, zero, zero)
            if shade.normal_map_scalar != 0:
                # g_w = c g with c > 0 (identity or uniformly scaled transforms): N = -g / |g|, no matrix
                return g_grid * (wp.where(wp.dot(g_grid, view_dir) > zero, one, -one) / wp.sqrt(l2))
            gw = shade.normal_from_grid * g_grid
            l2w = wp.dot(gw, gw)
            if l2w > tiny and l2w < huge:
                # n = -gw / |gw|, facing the viewer: the side is chosen on gw, beside the square root
                towards = wp.where(wp.dot(gw, view_dir) > zero, one, -one)
                return gw * (towards / wp.sqrt(l2w))
        length_grid = safe_length(g_grid)
        if length_grid == zero or length_grid <= shade.g_eps:
            return vec3(zero, zero, zero)
        g_world = shade.normal_from_grid * (g_grid / length_grid)  # unit-scale: no overflow
        length = safe_length(g_world)
        if length == zero or not finite(length):
            return vec3(zero, zero, zero)
        n = -g_world / length
        if wp.dot(n, view_dir) < zero:
            n = -n
        return n

    return shading_normal


@functools.cache
def sample_gradient_func(dtype, grid_kind: str, mode: str, value_type: str = ""):
    """The grid-local gradient at a sample, by mode (rendering model §3; the accuracy study compares them).

    paper:    trilinear interpolation of the 8 node gradients of the cell (the paper's; the shading
              kernel fetches them together with the values, see sweep.shade_func)
    analytic: the exact gradient of the trilinear interpolant inside the cell
    central:  central differences of the reconstructed field at p +- one cell width per axis,
              one-sided where that leaves the domain
    """
    T = types_for(dtype)
    vec3 = T.vec3
    one = dtype(1.0)
    S = sample_funcs(dtype, grid_kind)
    value_t = value_dtype(dtype, value_type)
    V = value_funcs(dtype, value_type)  # node values of the value kind (a wp.Volume: lookups)

    @wp.func
    def cell_width(grid: T.GridArg, cell: wp.vec3i):
        return vec3(grid.x[cell[0] + 1] - grid.x[cell[0]], grid.y[cell[1] + 1] - grid.y[cell[1]],
                    grid.z[cell[2] + 1] - grid.z[cell[2]])

    @wp.func
    def paper(values: wp.array3d(dtype=value_t), nodes: wp.array3d(dtype=T.vec4), grid: T.GridArg, cell: wp.vec3i,
              u: vec3, p: vec3):
        q = S.trilinear(nodes, cell, u)
        return vec3(q[0], q[1], q[2])

    @wp.func
    def analytic(values: wp.array3d(dtype=value_t), nodes: wp.array3d(dtype=T.vec4), grid: T.GridArg,
                 cell: wp.vec3i, u: vec3, p: vec3):
        i, j, k = cell[0], cell[1], cell[2]
        a, b, c = u[0], u[1], u[2]
        d100 = V.node(values, i + 1, j, k) - V.node(values, i, j, k)
        d110 = V.node(values, i + 1, j + 1, k) - V.node(values, i, j + 1, k)
        d101 = V.node(values, i + 1, j, k + 1) - V.node(values, i, j, k + 1)
        d111 = V.node(values, i + 1, j + 1, k + 1) - V.node(values, i, j + 1, k + 1)
        gu = (one - b) * (one - c) * d100 + b * (one - c) * d110 + (one - b) * c * d101 + b * c * d111
        e010 = V.node(values, i, j + 1, k) - V.node(values, i, j, k)
        e110 = V.node(values, i + 1, j + 1, k) - V.node(values, i + 1, j, k)
        e011 = V.node(values, i, j + 1, k + 1) - V.node(values, i, j, k + 1)
        e111 = V.node(values, i + 1, j + 1, k + 1) - V.node(values, i + 1, j, k + 1)
        gv = (one - a) * (one - c) * e010 + a * (one - c) * e110 + (one - a) * c * e011 + a * c * e111
        f001 = V.node(values, i, j, k + 1) - V.node(values, i, j, k)
        f101 = V.node(values, i + 1, j, k + 1) - V.node(values, i + 1, j, k)
        f011 = V.node(values, i, j + 1, k + 1) - V.node(values, i, j + 1, k)
        f111 = V.node(values, i + 1, j + 1, k + 1) - V.node(values, i + 1, j + 1, k)
        gw = (one - a) * (one - b) * f001 + a * (one - b) * f101 + (one - a) * b * f011 + a * b * f111
        w = cell_width(grid, cell)
        return vec3(gu / w[0], gv / w[1], gw / w[2])

    @wp.func
    def field_at(values: wp.array3d(dtype=value_t), grid: T.GridArg, q: vec3):
        c, f = S.locate(q, grid)
        return V.trilinear(values, c, f)

    @wp.func
    def central_axis(values: wp.array3d(dtype=value_t), grid: T.GridArg, p: vec3, e: vec3, x: dtype, width: dtype,
                     x_lo: dtype, x_hi: dtype):
        """Difference quotient along unit axis e over [x - width, x + width] clipped to [x_lo, x_hi]."""
        a = wp.max(x - width, x_lo)
        b = wp.min(x + width, x_hi)
        return (field_at(values, grid, p + (b - x) * e) - field_at(values, grid, p + (a - x) * e)) / (b - a)

    @wp.func
    def central(values: wp.array3d(dtype=value_t), nodes: wp.array3d(dtype=T.vec4), grid: T.GridArg,
                cell: wp.vec3i, u: vec3, p: vec3):
        w = cell_width(grid, cell)
        zero = dtype(0.0)
        return vec3(central_axis(values, grid, p, vec3(one, zero, zero), p[0], w[0], grid.lo[0], grid.hi[0]),
                    central_axis(values, grid, p, vec3(zero, one, zero), p[1], w[1], grid.lo[1], grid.hi[1]),
                    central_axis(values, grid, p, vec3(zero, zero, one), p[2], w[2], grid.lo[2], grid.hi[2]))

    return {"paper": paper, "analytic": analytic, "central": central}[mode]
