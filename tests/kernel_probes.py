"""Test-only kernels: drive one building block of vrwarp.kernels at given points (not used by the renderer).

Each is a cached factory like the package's, specialized the same way, so a probe
compiles once per variant and runs the very @wp.func the renderer runs.
"""

import functools

import warp as wp

from vrwarp.kernels.gradient import sample_gradient_func
from vrwarp.kernels.interp import sample_funcs
from vrwarp.kernels.keys import EffectSet
from vrwarp.kernels.lighting import shade_funcs
from vrwarp.kernels.powers import acos_func, exp_funcs, pow_funcs
from vrwarp.kernels.types import DTYPES, types_for


@functools.cache
def interpolate_kernel(dtype, grid_kind: str, nearest: bool):
    """Reconstruct the field at grid-local points (SPEC 2)."""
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


@functools.cache
def locate_kernel(dtype, grid_kind: str):
    """The cell (SPEC 2) holding each grid-local point."""
    T = types_for(dtype)
    f = sample_funcs(dtype, grid_kind)

    @wp.kernel(enable_backward=False, module="unique")
    def locate_points(
        grid: T.GridArg,
        points_in: wp.array(dtype=T.vec3),
        # outputs
        cells_out: wp.array(dtype=wp.vec3i),
    ):
        s = wp.tid()
        cell, u = f.locate(points_in[s], grid)
        cells_out[s] = cell

    return locate_points


@functools.cache
def gradient_points_kernel(dtype, grid_kind: str, mode: str):
    """The grid-local sample gradient at points, by mode."""
    T = types_for(dtype)
    S = sample_funcs(dtype, grid_kind)
    sample_gradient = sample_gradient_func(dtype, grid_kind, mode)

    @wp.kernel(enable_backward=False, module="unique")
    def gradient_points(
        grid: T.GridArg,
        values: wp.array3d(dtype=dtype),
        nodes: wp.array3d(dtype=T.vec4),
        points_in: wp.array(dtype=T.vec3),
        # outputs
        gradients_out: wp.array(dtype=T.vec3),
    ):
        s = wp.tid()
        p = points_in[s]
        cell, u = S.locate(p, grid)
        gradients_out[s] = sample_gradient(values, nodes, grid, cell, u, p)

    return gradient_points


@functools.cache
def light_terms_kernel(effects: EffectSet):
    """The shaded colour for given (colour, position, normal, view) samples."""
    dtype = DTYPES[effects.precision]
    T = types_for(dtype)
    vec3 = T.vec3
    shade_sample = shade_funcs(effects)

    @wp.kernel(enable_backward=False, module="unique")
    def shade_points(
        lights: T.LightsArg,
        shade: T.ShadeArg,
        color_in: wp.array(dtype=vec3),
        position_in: wp.array(dtype=vec3),
        normal_in: wp.array(dtype=vec3),
        view_dir_in: wp.array(dtype=vec3),
        shadow: wp.array4d(dtype=dtype),  # unread: these variants have no shadows
        # outputs
        intensity_out: wp.array(dtype=vec3),
    ):
        s = wp.tid()
        intensity_out[s] = shade_sample(color_in[s], position_in[s], normal_in[s], view_dir_in[s], lights, shade,
                                        shadow, wp.vec3i(0, 0, 0), vec3(dtype(0.0), dtype(0.0), dtype(0.0)))

    return shade_points


@functools.cache
def power_kernel():
    """The opacity correction's x^y of float32 frames (kernels/powers.py): both widths at once."""
    pow32, pow64 = pow_funcs()

    @wp.kernel(enable_backward=False, module="unique")
    def powers(x32: wp.array(dtype=wp.float32), y32: wp.array(dtype=wp.float32), x64: wp.array(dtype=wp.float64),
               y64: wp.array(dtype=wp.float64),
               # outputs
               out32: wp.array(dtype=wp.float32), out64: wp.array(dtype=wp.float64)):
        s = wp.tid()
        out32[s] = pow32(x32[s], y32[s])
        out64[s] = pow64(x64[s], y64[s])

    return powers


@functools.cache
def exp_kernel():
    """The transfer table's exp(ratio ln(1 - a)) of float32 frames (kernels/powers.py): both widths at once."""
    exp32, exp64 = exp_funcs()

    @wp.kernel(enable_backward=False, module="unique")
    def exps(x32: wp.array(dtype=wp.float32), x64: wp.array(dtype=wp.float64),
             # outputs
             out32: wp.array(dtype=wp.float32), out64: wp.array(dtype=wp.float64)):
        s = wp.tid()
        out32[s] = exp32(x32[s])
        out64[s] = exp64(x64[s])

    return exps


@functools.cache
def acos_kernel():
    """A spot light's soft-edge angle of float32 frames (kernels/powers.py vr_acos)."""
    acos32 = acos_func()

    @wp.kernel(enable_backward=False, module="unique")
    def acoses(x32: wp.array(dtype=wp.float32),
               # outputs
               out32: wp.array(dtype=wp.float32)):
        s = wp.tid()
        out32[s] = acos32(x32[s])

    return acoses
