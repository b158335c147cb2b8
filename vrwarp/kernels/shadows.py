"""Shadows (rendering model §13): per shadowed light, the transmittance from every grid node to the light.

The shadow volume's nodes are the data's nodes, or each cell cut into ``shadow_resolution`` equal parts per
axis. Two ways to fill it, both built on :func:`segment` (a march along one segment in equal steps of at
most ``step_world``, midpoint samples of the transfer function's opacity of the trilinear value):

- ``transmittance_to_light`` (every light; the default): one thread a node marches from the node toward the
  light (against a directional light's direction to the domain's boundary; to a point or spot light, or the
  boundary, whichever comes first).
- ``sheared_kernels`` (directional lights, ``RenderSettings(shadow_method="sweep")``; not the default): rays
  parallel to the light from a uniform lattice on the domain's face toward the light, swept layer by layer
  along the grid axis most aligned with the light (one launch a layer): each ray's transmittance is the
  previous layer's times the march over the segment in between, cut to the domain; then every node is
  bilinear between the 4 rays around it on its layer. O(nodes) samples instead of O(nodes x steps), one
  resampling (no diffusion with depth), a little less accurate than the march (docs/accuracy.md).

A sample's shadow factor is then the trilinear interpolation of these node values in the sample's own cell:
the volume is made once per (data, TF, light) and reused while the camera moves.

The march multiplies the samples' transparencies ``1 - a`` and raises the product to the power ``h / L``
once at the end (``(prod(1 - a))^(h/L) = exp(h/L sum ln(1 - a))``: the same to rounding, without a log a
step). It stops at an opaque sample (transmittance 0) and where the transmittance so far is below
:data:`NEGLIGIBLE` (it gives 0: the factor of a light that is 1e-30 of its E is no light). A sample in a
cell the transfer function leaves empty (the per-cell visibility of empty-space skipping) is skipped.
"""

import functools
import math

import warp as wp

from .interp import sample_funcs, value_dtype
from .transfer import transfer_funcs
from .types import types_for

NEGLIGIBLE = 1.0e-30  # a transmittance below this is 0 (the march stops there)
_LOG_NEGLIGIBLE = math.log(NEGLIGIBLE)


@functools.cache
def segment_funcs(dtype, grid_kind: str, value_type: str = ""):
    T = types_for(dtype)
    S = sample_funcs(dtype, grid_kind)
    TF = transfer_funcs(dtype)
    value_t = value_dtype(dtype, value_type)
    vec3 = T.vec3
    big = wp.float64(1.0e300)

    @wp.func
    def segment(grid: T.GridArg, values: wp.array3d(dtype=value_t), visible: wp.array3d(dtype=wp.uint8),
                tf: T.TransferArg, p_local: vec3, dir_local: vec3, length: wp.float64, step_world: wp.float64,
                inv_ref_length: wp.float64):
        """exp(-integral of tau) over ``length`` world units from p along dir_local (local per world length);
        a sample in a cell the TF cannot make opaque anywhere (``visible`` 0) is skipped: its factor is 1."""
        steps = int(wp.ceil(length / step_world))
        t = wp.float64(1.0)
        if steps > 0:
            h = length / wp.float64(steps)
            power = h * inv_ref_length
            floor = wp.exp(wp.float64(_LOG_NEGLIGIBLE) / power)  # product below this: transmittance < NEGLIGIBLE
            prod = wp.float64(1.0)
            for m in range(steps):
                p = p_local + dtype((wp.float64(m) + wp.float64(0.5)) * h) * dir_local
                cell = S.cell_of(p, grid)
                if visible[cell[0], cell[1], cell[2]] != wp.uint8(0):
                    v = S.trilinear_value(values, cell, S.fraction_in(p, cell, grid))
                    prod = prod * (wp.float64(1.0) - wp.min(wp.float64(TF.transfer_opacity(tf, v)), wp.float64(1.0)))
                    if prod < floor:  # also an opaque sample (prod 0)
                        prod = wp.float64(0.0)
                        break
            t = wp.float64(0.0)
            if prod > wp.float64(0.0):
                t = wp.pow(prod, power)
        return t

    @wp.func
    def exit_length(grid: T.GridArg, p_local: vec3, dir_local: vec3):
        """World length from p (in the closed domain) to the domain's boundary along dir_local (big: none)."""
        exit_len = big
        for axis in range(3):
            if dir_local[axis] > dtype(0.0):
                exit_len = wp.min(exit_len, wp.float64((grid.hi[axis] - p_local[axis]) / dir_local[axis]))
            elif dir_local[axis] < dtype(0.0):
                exit_len = wp.min(exit_len, wp.float64((grid.lo[axis] - p_local[axis]) / dir_local[axis]))
        return wp.max(exit_len, wp.float64(0.0))

    return segment, exit_length


@functools.cache
def shadow_kernel(dtype, grid_kind: str, value_type: str = ""):
    T = types_for(dtype)
    segment, exit_length = segment_funcs(dtype, grid_kind, value_type)
    value_t = value_dtype(dtype, value_type)
    vec3 = T.vec3
    big = wp.float64(1.0e300)

    @wp.kernel(enable_backward=False, module="unique")
    def transmittance_to_light(grid: T.GridArg, values: wp.array3d(dtype=value_t),
                               visible: wp.array3d(dtype=wp.uint8), tf: T.TransferArg,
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
        length = wp.min(reach, exit_length(grid, p_local, dir_local))
        if length >= big:  # no direction (a light at the node): nothing in between
            length = wp.float64(0.0)
        out[layer, i, j, k] = dtype(segment(grid, values, visible, tf, p_local, dir_local, length, step_world,
                                            inv_ref_length))

    return transmittance_to_light


@functools.cache
def sheared_kernels(dtype, grid_kind: str, value_type: str = ""):
    """The sheared sweep of a directional light (rendering model §13): rays along the light, one per node of a
    uniform transverse lattice at the light's face, marched layer by layer (no resampling along the way), then
    each node's value bilinear between the 4 rays around it in its own layer."""
    T = types_for(dtype)
    segment, exit_length = segment_funcs(dtype, grid_kind, value_type)
    value_t = value_dtype(dtype, value_type)
    vec3 = T.vec3
    one = dtype(1.0)

    @wp.func
    def node_of(major: int, a: int, b: int, c: int):
        n = wp.vec3i(a, b, c)
        if major == 1:
            n = wp.vec3i(b, a, c)
        elif major == 2:
            n = wp.vec3i(b, c, a)
        return n

    @wp.func
    def point_of(major: int, a: dtype, b: dtype, c: dtype):
        p = vec3(a, b, c)
        if major == 1:
            p = vec3(b, a, c)
        elif major == 2:
            p = vec3(b, c, a)
        return p

    @wp.func
    def clip(lo: dtype, hi: dtype, q: dtype, d: dtype, t0: wp.float64, t1: wp.float64):
        """[t0, t1] cut to where lo <= q + t d <= hi (world lengths t); t1 < t0: empty."""
        r0 = t0
        r1 = t1
        if d > dtype(0.0):
            r0 = wp.max(r0, wp.float64((lo - q) / d))
            r1 = wp.min(r1, wp.float64((hi - q) / d))
        elif d < dtype(0.0):
            r0 = wp.max(r0, wp.float64((hi - q) / d))
            r1 = wp.min(r1, wp.float64((lo - q) / d))
        elif q < lo or q > hi:
            r1 = wp.float64(-1.0)
            r0 = wp.float64(0.0)
        return wp.vec2d(r0, r1)

    @wp.kernel(enable_backward=False, module="unique")
    def ray_layer(grid: T.GridArg, values: wp.array3d(dtype=value_t), visible: wp.array3d(dtype=wp.uint8),
                  tf: T.TransferArg, dir_local: vec3,
                  step_world: wp.float64, inv_ref_length: wp.float64, major: int, ax_b: int, ax_c: int,
                  x_a: dtype, to_prev: wp.float64, org_b: dtype, org_c: dtype, d_b: dtype, d_c: dtype,
                  a: int, prev: int, rays: wp.array3d(dtype=dtype)):
        jb, jc = wp.tid()
        t = wp.float64(1.0)
        if prev >= 0:
            q = point_of(major, x_a, org_b + dtype(jb) * d_b, org_c + dtype(jc) * d_c)
            r = clip(grid.lo[ax_b], grid.hi[ax_b], q[ax_b], dir_local[ax_b], wp.float64(0.0), to_prev)
            r = clip(grid.lo[ax_c], grid.hi[ax_c], q[ax_c], dir_local[ax_c], r[0], r[1])
            t = wp.float64(rays[prev, jb, jc])
            if r[1] > r[0] and t > wp.float64(0.0):
                t = t * segment(grid, values, visible, tf, q + dtype(r[0]) * dir_local, dir_local, r[1] - r[0],
                                step_world, inv_ref_length)
        rays[a, jb, jc] = dtype(t)

    @wp.kernel(enable_backward=False, module="unique")
    def resample(xs: wp.array(dtype=dtype), ys: wp.array(dtype=dtype), zs: wp.array(dtype=dtype), major: int,
                 ax_b: int, ax_c: int, x_start: wp.float64, ratio_b: wp.float64, ratio_c: wp.float64,
                 org_b: wp.float64, org_c: wp.float64, d_b: wp.float64, d_c: wp.float64,
                 rays: wp.array3d(dtype=dtype), layer: int, out: wp.array4d(dtype=dtype)):
        i, j, k = wp.tid()
        p = vec3(xs[i], ys[j], zs[k])
        n = wp.vec3i(i, j, k)
        a = n[major]
        shift = wp.float64(p[major]) - x_start  # the rays' transverse shift on this layer: shift * ratio
        base_b = org_b + shift * ratio_b  # ray 0's transverse position on this layer
        base_c = org_c + shift * ratio_c
        fb = (wp.float64(p[ax_b]) - base_b) / d_b
        fc = (wp.float64(p[ax_c]) - base_c) / d_c
        nb = rays.shape[1]
        nc = rays.shape[2]
        jb = wp.max(wp.min(int(wp.floor(fb)), nb - 2), 0)
        jc = wp.max(wp.min(int(wp.floor(fc)), nc - 2), 0)
        ub = dtype(wp.clamp(fb - wp.float64(jb), wp.float64(0.0), wp.float64(1.0)))
        uc = dtype(wp.clamp(fc - wp.float64(jc), wp.float64(0.0), wp.float64(1.0)))
        s0 = rays[a, jb, jc] * (one - ub) + rays[a, jb + 1, jc] * ub
        s1 = rays[a, jb, jc + 1] * (one - ub) + rays[a, jb + 1, jc + 1] * ub
        out[layer, i, j, k] = s0 * (one - uc) + s1 * uc

    return ray_layer, resample
