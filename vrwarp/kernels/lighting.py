"""Lighting (rendering model §5): Phong terms per light kind and the shaded colour of one sample.

Specialized on the scene's :class:`~vrwarp.kernels.keys.EffectSet`: code for absent
light kinds, specular or diffuse terms does not exist in the compiled variant.
"""


import functools
from types import SimpleNamespace

import warp as wp

from .interp import sample_funcs
from .keys import EffectSet
from .powers import acos_func
from .types import DTYPES, types_for


@functools.cache
def light_funcs(dtype, diffuse: bool, specular: bool, shadows: bool = False):
    """Phong terms per light kind (rendering model §5); diffuse/specular parts exist only if called for.
    ``shadows``: a shadowed light's E is multiplied by its shadow volume at the sample (rendering model §13)."""
    T = types_for(dtype)
    S = sample_funcs(dtype)
    vec3 = T.vec3
    big = dtype(3.4028234663852886e38 if dtype is wp.float32 else 1.7976931348623157e308)
    zero = dtype(0.0)
    one = dtype(1.0)
    two = dtype(2.0)
    # float32 on the CPU: powers.py's acos, shared with the batched pass (vectorized there)
    acos_of = acos_func() if dtype is wp.float32 else wp.acos

    @wp.func
    def shadow_at(shadow: wp.array4d(dtype=dtype), layer: int, cell: wp.vec3i, u: vec3, m: int):
        """The light's transmittance at the sample: trilinear in its cell of the node values (a 1 outside
        the variants with shadows, and for a light without)."""
        t = one
        if wp.static(shadows):
            if layer >= 0:
                l = wp.max(layer, 0)
                # the shadow volume cuts each data cell into m equal parts per axis: the part and its fractions
                fm = dtype(m)
                a0 = wp.min(int(u[0] * fm), m - 1)
                a1 = wp.min(int(u[1] * fm), m - 1)
                a2 = wp.min(int(u[2] * fm), m - 1)
                part = vec3(u[0] * fm - dtype(a0), u[1] * fm - dtype(a1), u[2] * fm - dtype(a2))
                t = S.trilinear(shadow[l], wp.vec3i(cell[0] * m + a0, cell[1] * m + a1, cell[2] * m + a2), part)
        return t

    @wp.func
    def saturate(v: vec3):
        """Clamp to the largest finite value: a light next to a sample is bright, never inf (rendering model §5)."""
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
    def directional_lights(lights: T.LightsArg, n: vec3, view_dir: vec3, c: vec3, shade: T.ShadeArg,
                           shadow: wp.array4d(dtype=dtype), cell: wp.vec3i, u: vec3):
        out = vec3(zero, zero, zero)
        for light in range(lights.dir_count):
            l = wp.max(light, 0)  # an index the compiler sees is >= 0: no negative-index wrapping
            e = lights.dir_e[l]
            if wp.static(shadows):
                e = e * shadow_at(shadow, lights.dir_shadow[l], cell, u, shade.shadow_multiple)
            out = out + phong(n, lights.dir_to_light[l], view_dir, c, e, lights.dir_kd[l],
                              lights.dir_ks[l], shade)
        return out

    @wp.func
    def point_lights(lights: T.LightsArg, p: vec3, n: vec3, view_dir: vec3, c: vec3, shade: T.ShadeArg,
                     shadow: wp.array4d(dtype=dtype), cell: wp.vec3i, u: vec3):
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
            if wp.static(shadows):
                e = e * shadow_at(shadow, lights.point_shadow[l], cell, u, shade.shadow_multiple)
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
            cone_f = one - smoothstep(cone * (one - softness), cone, acos_of(cos_t))
        f = one  # max(cos, 0)^0 = 1: no pow call for the default focus
        if focus != zero:
            f = wp.pow(wp.max(cos_t, zero), focus)
        return cone_f * (tint + (vec3(one, one, one) - tint) * f)

    @wp.func
    def spot_lights(lights: T.LightsArg, p: vec3, n: vec3, view_dir: vec3, c: vec3, shade: T.ShadeArg,
                    shadow: wp.array4d(dtype=dtype), cell: wp.vec3i, u: vec3):
        out = vec3(zero, zero, zero)
        for light in range(lights.spot_count):
            l = wp.max(light, 0)
            d = lights.spot_pos[l] - p
            r = wp.length(d)
            if r > zero:  # r == 0: L = 0, so no diffuse or specular (rendering model §5)
                to_light = d / r
                if wp.dot(n, to_light) > zero:
                    s = spot_factor(to_light, lights.spot_axis[l], lights.spot_cone[l], lights.spot_softness[l],
                                    lights.spot_focus[l], lights.spot_tint[l], lights.spot_cos_cone[l],
                                    lights.spot_cos_inner[l])
                    rr = wp.max(r, lights.spot_rmin[l])
                    e = saturate(wp.cw_mul(lights.spot_e[l], s) / (rr * rr))
                    if wp.static(shadows):
                        e = e * shadow_at(shadow, lights.spot_shadow[l], cell, u, shade.shadow_multiple)
                    out = out + phong(n, to_light, view_dir, c, e, lights.spot_kd[l], lights.spot_ks[l], shade)
        return out

    # ---- the shading table (RenderSettings.shading = "table"; vrwarp/kernels/shading_table.py builds it)
    # An octahedral map of the unit sphere onto [-1, 1]^2 (p = n / |n|_1, the lower half folded onto the
    # corners), sampled at (R + 1)^2 nodes p = (2 i / R - 1, 2 j / R - 1): node (i, j) holds (D, S) at
    # entries 2 (j (R + 1) + i) and that + 1. The axes are nodes for an even R (a normal along one is
    # shaded from its own direction).

    @wp.func
    def sign_of(x: dtype):
        return wp.where(x < zero, -one, one)

    @wp.func
    def table_direction(i: int, j: int, res: int):
        """The unit direction of node (i, j) of an R = ``res`` table (table_shading maps a normal to its node)."""
        px = dtype(2 * i - res) / dtype(res)
        py = dtype(2 * j - res) / dtype(res)
        z = one - wp.abs(px) - wp.abs(py)
        x = px
        y = py
        if z < zero:
            x = (one - wp.abs(py)) * sign_of(px)
            y = (one - wp.abs(px)) * sign_of(py)
        return wp.normalize(vec3(x, y, z))

    @wp.func
    def table_terms(n: vec3, to_light: vec3, view_dir: vec3, e: vec3, kd_l: dtype, ks_l: dtype, shade: T.ShadeArg):
        """One directional light's (D, S) at normal n: phong's terms with c taken out, D ∘ c + S =
        E ∘ (kd kd_l c max(N.L, 0) + ks ks_l spec) (zero when N.L <= 0); each saturated as phong's."""
        ndl = wp.dot(n, to_light)
        d = vec3(zero, zero, zero)
        s = vec3(zero, zero, zero)
        if ndl > zero:
            if wp.static(diffuse):
                k = wp.min(wp.min(shade.kd * kd_l, big) * ndl, big)
                d = saturate(e * k)
            if wp.static(specular):
                rv = wp.dot(two * ndl * n - to_light, view_dir)
                if rv > zero or shade.shininess == zero:
                    spec = wp.min(wp.min(shade.ks * ks_l, big) * power(wp.max(rv, zero), shade), big)
                    s = saturate(e * spec)
        return d, s

    @wp.func
    def table_shading(n: vec3, c: vec3, shade: T.ShadeArg):
        """D(n) ∘ c + S(n) from the frame's table at the node nearest n on the map (nearest, not bilinear:
        as fast as one exact light, bilinear costs 4x more here; docs/accuracy.md); zero for n = 0."""
        out = vec3(zero, zero, zero)
        s1 = wp.abs(n[0]) + wp.abs(n[1]) + wp.abs(n[2])
        if s1 > zero:
            half_r = shade.table_half
            h = half_r / s1
            px = n[0] * h  # the map's point, scaled to [-R/2, R/2]
            py = n[1] * h
            # the lower half folds onto the square's corners (selects, not a branch: its side is random)
            lower = n[2] < zero
            qx = wp.where(lower, wp.where(px < zero, -one, one) * (half_r - wp.abs(py)), px)
            py = wp.where(lower, wp.where(py < zero, -one, one) * (half_r - wp.abs(px)), py)
            res = shade.table_res
            i = wp.clamp(int(qx + half_r + dtype(0.5)), 0, res)  # (a NaN normal would still index inside)
            j = wp.clamp(int(py + half_r + dtype(0.5)), 0, res)
            a = 2 * (j * (res + 1) + i)
            if wp.static(diffuse):
                out = wp.cw_mul(shade.table[a], c)
            if wp.static(specular):
                out = out + shade.table[a + 1]
        return out

    @wp.func
    def shadowed_directional_lights(lights: T.LightsArg, n: vec3, view_dir: vec3, c: vec3, shade: T.ShadeArg,
                                    shadow: wp.array4d(dtype=dtype), cell: wp.vec3i, u: vec3):
        """directional_lights over the shadowed ones only (the table holds the others)."""
        out = vec3(zero, zero, zero)
        for light in range(lights.dir_count):
            l = wp.max(light, 0)
            if lights.dir_shadow[l] >= 0:
                e = lights.dir_e[l] * shadow_at(shadow, lights.dir_shadow[l], cell, u, shade.shadow_multiple)
                out = out + phong(n, lights.dir_to_light[l], view_dir, c, e, lights.dir_kd[l],
                                  lights.dir_ks[l], shade)
        return out

    return SimpleNamespace(saturate=saturate, phong=phong, smoothstep=smoothstep, spot_factor=spot_factor,
                           directional_lights=directional_lights, point_lights=point_lights,
                           spot_lights=spot_lights, power=power, table_direction=table_direction,
                           table_terms=table_terms, table_shading=table_shading,
                           shadowed_directional_lights=shadowed_directional_lights)


@functools.cache
def shade_funcs(effects: EffectSet):
    """The shaded colour I of one sample (rendering model §5), specialized on the effect set."""
    dtype = DTYPES[effects.precision]
    T = types_for(dtype)
    vec3 = T.vec3
    zero = dtype(0.0)
    shadows = getattr(effects, "shadows", False)
    table = effects.directional and getattr(effects, "shading_table", False)
    L = light_funcs(dtype, effects.diffuse, effects.specular, shadows)

    @wp.func
    def shade_sample(c: vec3, p_world: vec3, n: vec3, view_dir: vec3, lights: T.LightsArg, shade: T.ShadeArg,
                     shadow: wp.array4d(dtype=dtype), cell: wp.vec3i, u: vec3):
        """n is a unit normal or zero (no normal: only the ambient term remains)."""
        if wp.static(not effects.shading):
            return c
        out = vec3(zero, zero, zero)
        if wp.static(effects.ambient):
            out = shade.ka * wp.cw_mul(c, lights.ambient_e)
        if wp.static(effects.directional and not table):
            out = out + L.directional_lights(lights, n, view_dir, c, shade, shadow, cell, u)
        if wp.static(table):
            # the unshadowed directional lights from the frame's table (one view direction), the shadowed exactly
            out = out + L.table_shading(n, c, shade)
            if wp.static(shadows):
                out = out + L.shadowed_directional_lights(lights, n, view_dir, c, shade, shadow, cell, u)
        if wp.static(effects.point):
            out = out + L.point_lights(lights, p_world, n, view_dir, c, shade, shadow, cell, u)
        if wp.static(effects.spot):
            out = out + L.spot_lights(lights, p_world, n, view_dir, c, shade, shadow, cell, u)
        return L.saturate(out)

    return shade_sample
