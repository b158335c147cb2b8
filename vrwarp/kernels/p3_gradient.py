"""Process 3: node gradients by central differences, and normals at listed samples.

Node gradients (SPEC 3) are computed once per volume, on its device, with the
per-axis denominators ``x[i+1] - x[i-1]`` (one-sided at the ends), so the same
kernel serves uniform and rectilinear grids. At a sample the gradient is the
trilinear interpolation of its cell's 8 node gradients; the normal is
``-g_w / |g_w|`` with ``g_w`` the world gradient, flipped to face the viewer.
"""


import functools

import warp as wp

from .types import types_for


@functools.cache
def node_gradient_kernel(dtype):
    T = types_for(dtype)
    vec3 = T.vec3

    @wp.func
    def axis_derivative(d_minus: dtype, d_plus: dtype, x_minus: dtype, x_plus: dtype):
        return (d_plus - d_minus) / (x_plus - x_minus)

    @wp.kernel(enable_backward=False, module="unique")
    def node_gradients(
        values: wp.array3d(dtype=dtype),
        x: wp.array(dtype=dtype),
        y: wp.array(dtype=dtype),
        z: wp.array(dtype=dtype),
        # outputs
        gradients_out: wp.array3d(dtype=vec3),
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
        gradients_out[i, j, k] = vec3(
            axis_derivative(values[i0, j, k], values[i1, j, k], x[i0], x[i1]),
            axis_derivative(values[i, j0, k], values[i, j1, k], y[j0], y[j1]),
            axis_derivative(values[i, j, k0], values[i, j, k1], z[k0], z[k1]),
        )

    return node_gradients


@functools.cache
def normal_funcs(dtype):
    T = types_for(dtype)
    vec3 = T.vec3
    zero = dtype(0.0)

    @wp.func
    def shading_normal(g_grid: vec3, view_dir: vec3, shade: T.ShadeArg):
        """Unit normal facing the viewer, or the zero vector when the sample has no normal."""
        if wp.length(g_grid) <= shade.g_eps:
            return vec3(zero, zero, zero)
        g_world = shade.normal_from_grid * g_grid
        length = wp.length(g_world)
        if length == zero:
            return vec3(zero, zero, zero)
        n = -g_world / length
        if wp.dot(n, view_dir) < zero:
            n = -n
        return n

    return shading_normal
