"""Process 4: transfer function, Phong lighting and front-to-back compositing.

One fused kernel per plane runs over the live list of process 2: reconstruct the
value, look up colour and opacity, and, only where the opacity is not 0, the
gradient (process 3) and the lights; then composite into the pixel. The
kernel is specialized on the scene's :class:`~vrwarp.effects.EffectSet`: code
for absent light kinds, specular, diffuse or normals does not exist in it.
"""


import functools
from types import SimpleNamespace

import warp as wp

from ..effects import EffectSet
from .p2_samples import sample_funcs
from .p3_gradient import normal_funcs, sample_gradient_func
from .transfer import transfer_funcs
from .types import DTYPES, finite_func, types_for


@functools.cache
def light_funcs(dtype, diffuse: bool, specular: bool):
    """Phong terms per light kind (SPEC 5); diffuse/specular parts exist only if called for."""
    T = types_for(dtype)
    vec3 = T.vec3
    big = dtype(3.4028234663852886e38 if dtype is wp.float32 else 1.7976931348623157e308)
    zero = dtype(0.0)
    one = dtype(1.0)
    two = dtype(2.0)

    @wp.func
    def saturate(v: vec3):
        """Clamp to the largest finite value: a light next to a sample is bright, never inf (SPEC 5)."""
        return vec3(wp.min(v[0], big), wp.min(v[1], big), wp.min(v[2], big))

    @wp.func
    def power(x: dtype, shade: T.ShadeArg):
        """x^shininess: by repeated squaring for whole exponents up to 2^10 (no libm call), else wp.pow."""
        if shade.shininess_int < 0:
            return wp.pow(x, shade.shininess)
        result = one
        base = x
        e = shade.shininess_int
        while e > 0:
            if e % 2 == 1:
                result = result * base
            base = base * base
            e = e / 2
        return result

    @wp.func
    def phong(n: vec3, to_light: vec3, view_dir: vec3, c: vec3, e: vec3, kd_l: dtype, ks_l: dtype,
              shade: T.ShadeArg):
        """E * (kd kd_l c max(N.L, 0) + ks ks_l max(R.V, 0)^n [N.L > 0]); zero when N.L <= 0."""
        ndl = wp.dot(n, to_light)
        out = vec3(zero, zero, zero)
        if ndl > zero:
            # each factor saturates before it meets a zero channel of e (inf * 0 would be NaN)
            if wp.static(diffuse):
                out = saturate(wp.min(shade.kd * kd_l, big) * ndl * c)
            if wp.static(specular):
                rv = wp.dot(two * ndl * n - to_light, view_dir)
                if rv > zero or shade.shininess == zero:  # else max(R.V, 0)^n = 0: no pow call
                    spec = wp.min(wp.min(shade.ks * ks_l, big) * power(wp.max(rv, zero), shade), big)
                    out = saturate(out + vec3(spec, spec, spec))
            out = saturate(wp.cw_mul(out, e))
        return out

    @wp.func
    def smoothstep(e0: dtype, e1: dtype, x: dtype):
        if e0 == e1:
            if x <= e0:
                return zero
            return one
        t = wp.clamp((x - e0) / (e1 - e0), zero, one)
        return t * t * (dtype(3.0) - two * t)

    @wp.func
    def directional_lights(lights: T.LightsArg, n: vec3, view_dir: vec3, c: vec3, shade: T.ShadeArg):
        out = vec3(zero, zero, zero)
        for light in range(lights.dir_count):
            l = wp.max(light, 0)  # an index the compiler sees is >= 0: no negative-index wrapping
            out = out + phong(n, lights.dir_to_light[l], view_dir, c, lights.dir_e[l], lights.dir_kd[l],
                              lights.dir_ks[l], shade)
        return out

    @wp.func
    def point_lights(lights: T.LightsArg, p: vec3, n: vec3, view_dir: vec3, c: vec3, shade: T.ShadeArg):
        out = vec3(zero, zero, zero)
        for light in range(lights.point_count):
            l = wp.max(light, 0)
            d = lights.point_pos[l] - p
            r = wp.length(d)
            to_light = vec3(zero, zero, zero)
            if r > zero:
                to_light = d / r
            rr = wp.max(r, lights.point_rmin[l])
            e = saturate(lights.point_e[l] / (rr * rr))
            out = out + phong(n, to_light, view_dir, c, e, lights.point_kd[l], lights.point_ks[l], shade)
        return out

    @wp.func
    def spot_factor(to_light: vec3, axis: vec3, cone: dtype, softness: dtype, focus: dtype, tint: vec3,
                    cos_cone: dtype, cos_inner: dtype):
        """Cone (1 inside, smooth edge of width softness) times focus (per channel) at this direction.

        cos_cone, cos_inner: cos(cone) and cos(cone (1 - softness)), so that only a sample in the
        soft edge needs its angle (acos is monotonic: theta > cone where cos theta < cos cone)."""
        cos_t = wp.clamp(wp.dot(-to_light, axis), -one, one)
        if cos_t < cos_cone:
            return vec3(zero, zero, zero)
        cone_f = one
        if cos_t < cos_inner:
            cone_f = one - smoothstep(cone * (one - softness), cone, wp.acos(cos_t))
        f = one  # max(cos, 0)^0 = 1: no pow call for the default focus
        if focus != zero:
            f = wp.pow(wp.max(cos_t, zero), focus)
        return cone_f * (tint + (vec3(one, one, one) - tint) * f)

    @wp.func
    def spot_lights(lights: T.LightsArg, p: vec3, n: vec3, view_dir: vec3, c: vec3, shade: T.ShadeArg):
        out = vec3(zero, zero, zero)
        for light in range(lights.spot_count):
            l = wp.max(light, 0)
            d = lights.spot_pos[l] - p
            r = wp.length(d)
            if r > zero:  # r == 0: L = 0, so no diffuse or specular (SPEC 5)
                to_light = d / r
                if wp.dot(n, to_light) > zero:
                    s = spot_factor(to_light, lights.spot_axis[l], lights.spot_cone[l], lights.spot_softness[l],
                                    lights.spot_focus[l], lights.spot_tint[l], lights.spot_cos_cone[l],
                                    lights.spot_cos_inner[l])
                    rr = wp.max(r, lights.spot_rmin[l])
                    e = saturate(wp.cw_mul(lights.spot_e[l], s) / (rr * rr))
                    out = out + phong(n, to_light, view_dir, c, e, lights.spot_kd[l], lights.spot_ks[l], shade)
        return out

    return SimpleNamespace(saturate=saturate, phong=phong, smoothstep=smoothstep, spot_factor=spot_factor,
                           directional_lights=directional_lights, point_lights=point_lights,
                           spot_lights=spot_lights)


@functools.cache
def shade_funcs(effects: EffectSet):
    """The shaded colour I of one sample (SPEC 5), specialized on the effect set."""
    dtype = DTYPES[effects.precision]
    T = types_for(dtype)
    vec3 = T.vec3
    zero = dtype(0.0)
    L = light_funcs(dtype, effects.diffuse, effects.specular)

    @wp.func
    def shade_sample(c: vec3, p_world: vec3, n: vec3, view_dir: vec3, lights: T.LightsArg, shade: T.ShadeArg):
        """n is a unit normal or zero (no normal: only the ambient term remains)."""
        if wp.static(not effects.shading):
            return c
        out = vec3(zero, zero, zero)
        if wp.static(effects.ambient):
            out = shade.ka * wp.cw_mul(c, lights.ambient_e)
        if wp.static(effects.directional):
            out = out + L.directional_lights(lights, n, view_dir, c, shade)
        if wp.static(effects.point):
            out = out + L.point_lights(lights, p_world, n, view_dir, c, shade)
        if wp.static(effects.spot):
            out = out + L.spot_lights(lights, p_world, n, view_dir, c, shade)
        return L.saturate(out)

    return shade_sample


@functools.cache
def shade_func(effects: EffectSet):
    """The fused list work of one plane: processes 2 (reconstruction), 3 and 4.

    The live list of process 2 carries each sample's cell and fractions; empty space was
    already left out of it. A worker loop, as process 2's (worker w of ``stride`` takes list
    entries w, w + stride, ...).
    """
    dtype = DTYPES[effects.precision]
    T = types_for(dtype)
    vec3 = T.vec3
    zero = dtype(0.0)
    S = sample_funcs(dtype, effects.grid)
    TF = transfer_funcs(dtype)
    shading_normal = normal_funcs(dtype)
    sample_gradient = sample_gradient_func(dtype, effects.grid, effects.gradient)
    shade_sample = shade_funcs(effects)
    nearest = effects.interpolation == "nearest"
    paper = effects.compositing == "paper"
    normals = effects.normals
    fused_nodes = normals and not nearest and effects.gradient == "paper"
    ortho = effects.projection == "orthographic"
    single = dtype is wp.float32

    @wp.func
    def end_ray(rays: T.RayArg, pixel: int, plane: int):
        """Early ray termination (T < eps_T): the pixel's last plane is this one, so process 2 drops
        it from the next plane on without reading T (the plane range itself stays as process 1 set it)."""
        rays.last_plane[pixel] = plane

    @wp.func
    def shade_plane(plane: int, worker: int, stride: int, grid: T.GridArg, values: wp.array3d(dtype=dtype),
                    nodes: wp.array3d(dtype=T.vec4), tf: T.TransferArg, lights: T.LightsArg, shade: T.ShadeArg,
                    rays: T.RayArg, lists: T.ListArg):
        t_plane = lists.plane_depth[plane]
        eps_t = wp.float64(shade.eps_t)
        # orthographic: every ray has pixel 0's direction, step and segment ratio, read once
        view_same = rays.view_dir[0]
        ratio_same = rays.segment_ratio[0]
        step_world_same = rays.step_world[0]
        step_grid_same = rays.step_grid[0]
        for entry in range(wp.max(worker, 0), lists.counts[plane, 0], stride):
            s = wp.max(entry, 0)  # max: the compiler drops negative-index wrapping (stride's sign is unknown)
            pixel = wp.max(lists.live[s], 0)
            c_in = lists.live_cell[s]
            cell = wp.vec3i(wp.max(c_in[0], 0), wp.max(c_in[1], 0), wp.max(c_in[2], 0))  # as pixel above
            u = lists.live_fraction[s]
            node = wp.vec3i(0, 0, 0)
            q = T.vec4(zero, zero, zero, zero)
            if wp.static(nearest):
                node = S.nearest_node(cell, u)
                value = values[node[0], node[1], node[2]]
            elif wp.static(fused_nodes):
                q = S.trilinear(nodes, cell, u)  # value and paper gradient from one fetch of 8 nodes
                value = q[3]
            else:
                value = S.trilinear(values, cell, u)

            # one knot search for opacity, 1 - opacity and colour (the merged knots)
            knot, w = TF.merged_interval(tf, value)
            a = TF.at_knots(tf.merged_a, knot, w)
            tr = wp.float64(1.0) - wp.float64(a)  # 1 - a
            if a > dtype(0.5):
                tr = wp.float64(TF.at_knots(tf.merged_t, knot, w))
            t_old = rays.transmittance[pixel]  # float64 at both precisions
            segment_ratio = ratio_same
            if wp.static(not ortho):
                segment_ratio = rays.segment_ratio[pixel]
            ratio = wp.float64(segment_ratio)
            if a > zero:
                c = TF.at_knots(tf.merged_rgb, knot, w)
                view_dir = view_same
                if wp.static(not ortho):
                    view_dir = rays.view_dir[pixel]
                n = vec3(zero, zero, zero)
                if wp.static(normals):
                    g = vec3(q[0], q[1], q[2])
                    if wp.static(nearest):
                        nq = nodes[node[0], node[1], node[2]]
                        g = vec3(nq[0], nq[1], nq[2])
                    elif wp.static(not fused_nodes):
                        step_grid = step_grid_same
                        if wp.static(not ortho):
                            step_grid = rays.step_grid[pixel]
                        p_grid = rays.origin_grid[pixel] + t_plane * step_grid
                        g = sample_gradient(values, nodes, grid, cell, u, p_grid)
                    n = shading_normal(g, view_dir, shade)
                step_world = step_world_same
                if wp.static(not ortho):
                    step_world = rays.step_world[pixel]
                p_world = rays.origin_world[pixel] + t_plane * step_world
                intensity = shade_sample(c, p_world, n, view_dir, lights, shade)
                i64 = wp.vec3d(wp.float64(intensity[0]), wp.float64(intensity[1]), wp.float64(intensity[2]))
                if wp.static(paper):
                    rays.color[pixel] = rays.color[pixel] + i64 * (wp.float64(a) * t_old)
                else:
                    big_a = wp.float64(0.0)
                    if wp.static(single):
                        # float32 is exact enough unless 1 - a sits within a few ulps of 1 (faint media)
                        if a > dtype(1e-3):
                            big_a = wp.float64(wp.pow(dtype(tr), segment_ratio))
                        else:
                            big_a = wp.pow(tr, ratio)
                    else:
                        big_a = wp.pow(tr, ratio)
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


@functools.cache
def shade_composite_kernel(effects: EffectSet):
    """One plane of processes 2-4 as its own launch (GPUs; the CPU runs the whole sweep in one, see sweep.py)."""
    dtype = DTYPES[effects.precision]
    T = types_for(dtype)
    shade_plane = shade_func(effects)

    @wp.kernel(enable_backward=False, module="unique")
    def shade_composite_samples(
        plane: wp.int32,
        stride: wp.int32,  # the launch dim
        grid: T.GridArg,
        values: wp.array3d(dtype=dtype),
        nodes: wp.array3d(dtype=T.vec4),  # (node gradient, value); read only by variants that need it
        tf: T.TransferArg,
        lights: T.LightsArg,
        shade: T.ShadeArg,
        lists: T.ListArg,
        # outputs
        rays: T.RayArg,  # C and T
    ):
        shade_plane(plane, wp.tid(), stride, grid, values, nodes, tf, lights, shade, rays, lists)

    return shade_composite_samples


@functools.cache
def resolve_func(dtype, reset: bool = False):
    """Final pixels: linear RGB ``exposure * (C + T * background)``, alpha ``1 - T``, float32, row 0 on top.

    ``reset``: the one-worker pass also sets C = 0 and T = 1 again, for a next frame that keeps
    these rays (the CPU tile launch), while the pixel is at hand."""
    T = types_for(dtype)
    vec3 = T.vec3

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
        big = wp.float64(3.4028234663852886e38)
        t = transmittance_in[pixel]
        c = color_in[pixel] + t * bg  # float64; to dtype saturating (a float32 C may exceed FLT_MAX here)
        rgb = scaled(exposure, vec3(dtype(wp.min(c[0], big)), dtype(wp.min(c[1], big)), dtype(wp.min(c[2], big))))
        return wp.vec4f(wp.float32(wp.min(rgb[0], f32_max)), wp.float32(wp.min(rgb[1], f32_max)),
                        wp.float32(wp.min(rgb[2], f32_max)), wp.float32(dtype(wp.float64(1.0) - t)))

    @wp.func
    def resolve_pixels(tile: wp.vec4i, exposure: dtype, background: vec3, color_in: wp.array(dtype=wp.vec3d),
                       transmittance_in: wp.array(dtype=wp.float64), pixel_count: int, worker: int, stride: int,
                       rgba_out: wp.array2d(dtype=wp.vec4f)):
        """Every tile pixel (a worker loop); one that met nothing has C = 0 and T = 1 (the background)."""
        bg = wp.vec3d(wp.float64(background[0]), wp.float64(background[1]), wp.float64(background[2]))
        cols = wp.max(tile[3], 1)
        if stride == 1 and worker == 0:
            # one worker: row by row (no integer division a pixel)
            for r in range(pixel_count / cols):
                row = tile[0] + tile[1] * r
                for c in range(cols):
                    pixel = wp.max(r * cols + c, 0)
                    rgba_out[row, tile[2] + c] = resolved(exposure, bg, color_in, transmittance_in, pixel)
                    if wp.static(reset):
                        color_in[pixel] = wp.vec3d(0.0, 0.0, 0.0)
                        transmittance_in[pixel] = wp.float64(1.0)
        else:
            for item in range(wp.max(worker, 0), pixel_count, stride):
                pixel = wp.max(item, 0)  # no negative-index wrapping
                rgba_out[tile[0] + tile[1] * (pixel / cols), tile[2] + pixel % cols] = resolved(
                    exposure, bg, color_in, transmittance_in, pixel)

    return resolve_pixels


@functools.cache
def resolve_kernel(dtype):
    """Process 5 (in memory) as its own launch (GPUs; the CPU runs a whole tile in one, see sweep.py)."""
    T = types_for(dtype)
    resolve_pixels = resolve_func(dtype)

    @wp.kernel(enable_backward=False, module="unique")
    def resolve_pixels_kernel(
        tile: wp.vec4i,
        exposure: dtype,
        background: T.vec3,
        color_in: wp.array(dtype=wp.vec3d),
        transmittance_in: wp.array(dtype=wp.float64),
        pixel_count: wp.int32,
        stride: wp.int32,  # launch dim (worker loops: see p2_samples.advance_func)
        # outputs
        rgba_out: wp.array2d(dtype=wp.vec4f),  # (H, W) RGBA
    ):
        resolve_pixels(tile, exposure, background, color_in, transmittance_in, pixel_count, wp.tid(), stride,
                       rgba_out)

    return resolve_pixels_kernel


@functools.cache
def light_terms_kernel(effects: EffectSet):
    """Test/utility kernel: the shaded colour for given (colour, position, normal, view) samples."""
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
        # outputs
        intensity_out: wp.array(dtype=vec3),
    ):
        s = wp.tid()
        intensity_out[s] = shade_sample(color_in[s], position_in[s], normal_in[s], view_dir_in[s], lights, shade)

    return shade_points
