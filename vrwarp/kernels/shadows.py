"""Shadows (rendering model §13): per shadowed light, the transmittance from every grid node to the light.

One thread a node (the data's nodes, or each cell cut into ``shadow_resolution`` equal parts per axis)
marches from the node toward the light (against a directional light's direction
to the domain's boundary; to a point or spot light, or the boundary, whichever comes first) in equal
steps of at most ``step_world``, midpoint samples, accumulating ln(1 - a(v)) of the trilinear value
and the transfer function's opacity. A sample's shadow factor is then the trilinear interpolation of
these node values in the sample's own cell: the volume is made once per (data, TF, light) and reused
while the camera moves.
"""

import functools

import warp as wp

from .interp import sample_funcs
from .transfer import transfer_funcs
from .types import types_for


@functools.cache
def shadow_kernel(dtype, grid_kind: str):
    T = types_for(dtype)
    S = sample_funcs(dtype, grid_kind)
    TF = transfer_funcs(dtype)
    vec3 = T.vec3
    big = wp.float64(1.0e300)

    @wp.kernel(enable_backward=False, module="unique")
    def transmittance_to_light(grid: T.GridArg, values: wp.array3d(dtype=dtype), tf: T.TransferArg,
                               xs: wp.array(dtype=dtype), ys: wp.array(dtype=dtype), zs: wp.array(dtype=dtype),
                               world_from_grid: T.mat33, world_t: vec3, grid_from_world: T.mat33,
                               to_light: vec3, light_pos: vec3, is_point: int, step_world: wp.float64,
                               inv_ref_length: wp.float64, layer: int, out: wp.array4d(dtype=dtype)):
        i, j, k = wp.tid()
        p_local = vec3(xs[i], ys[j], zs[k])  # the shadow volume's node: data nodes, each cell cut in equal parts
        direction = to_light
        reach = big  # world length to the light
        if is_point != 0:
            d = light_pos - (world_from_grid * p_local + world_t)
            r = wp.length(d)
            reach = wp.float64(r)
            direction = vec3(dtype(0.0), dtype(0.0), dtype(0.0))
            if r > dtype(0.0):
                direction = d / r
        dir_local = grid_from_world * direction  # grid-local per world length
        # world length to the domain's boundary along dir_local
        exit_len = big
        for axis in range(3):
            if dir_local[axis] > dtype(0.0):
                exit_len = wp.min(exit_len, wp.float64((grid.hi[axis] - p_local[axis]) / dir_local[axis]))
            elif dir_local[axis] < dtype(0.0):
                exit_len = wp.min(exit_len, wp.float64((grid.lo[axis] - p_local[axis]) / dir_local[axis]))
        length = wp.max(wp.min(reach, exit_len), wp.float64(0.0))
        if length >= big:  # no direction (a light at the node): nothing in between
            length = wp.float64(0.0)
        steps = int(wp.ceil(length / step_world))
        h = wp.float64(0.0)
        if steps > 0:
            h = length / wp.float64(steps)
        log_t = wp.float64(0.0)
        opaque = int(0)
        for m in range(steps):
            p = p_local + dtype((wp.float64(m) + wp.float64(0.5)) * h) * dir_local
            cell = S.cell_of(p, grid)
            v = S.trilinear(values, cell, S.fraction_in(p, cell, grid))
            opacity = wp.float64(TF.transfer_opacity(tf, v))
            if opacity >= wp.float64(1.0):
                opaque = 1
                break
            log_t = log_t + wp.log(wp.float64(1.0) - opacity)
        t = wp.float64(0.0)
        if opaque == 0:
            t = wp.exp(log_t * h * inv_ref_length)
        out[layer, i, j, k] = dtype(t)

    return transmittance_to_light
