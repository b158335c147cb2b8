"""The shading table (RenderSettings.shading = "table", docs/accuracy.md): VTK's trade of quantized normals.

Per frame, for one view direction V, every node n of an octahedral map of unit directions
(lighting.table_direction, (R + 1)^2 nodes) gets the sums over the unshadowed directional lights of

    D(n) = sum_l E_l kd kd_l max(N.L_l, 0)        S(n) = sum_l E_l ks ks_l spec_l(n, V)

(phong's per-light terms with the sample colour c taken out: D ∘ c + S is their shading at n; each
light's terms saturate as phong's, the sums once when stored). A sample then reads D and S at the node
nearest its normal on the map (lighting.table_shading) and saturates its whole I once, as exact shading.
Specialized on kinds only (diffuse, specular): the lights, material, view and R are values.
"""

import functools

import warp as wp

from .lighting import light_funcs
from .types import types_for


@functools.cache
def build_table_kernel(dtype, diffuse: bool, specular: bool):
    """The kernel filling ``table`` (2 (R + 1)^2 entries: D, S per node) for view direction ``view_dir``
    (unit, toward the eye), one thread a node."""
    T = types_for(dtype)
    vec3 = T.vec3
    zero = dtype(0.0)
    L = light_funcs(dtype, diffuse, specular)

    @wp.kernel(enable_backward=False, module="unique")
    def build_shading_table(lights: T.LightsArg, shade: T.ShadeArg, view_dir: vec3, res: int,
                            table: wp.array(dtype=vec3)):
        node = wp.tid()
        n = L.table_direction(node % (res + 1), node / (res + 1), res)
        d = vec3(zero, zero, zero)
        s = vec3(zero, zero, zero)
        for light in range(lights.dir_count):
            l = wp.max(light, 0)
            if lights.dir_shadow[l] < 0:  # a shadowed light stays exact, per sample
                dl, sl = L.table_terms(n, lights.dir_to_light[l], view_dir, lights.dir_e[l], lights.dir_kd[l],
                                       lights.dir_ks[l], shade)
                d = d + dl
                s = s + sl
        table[2 * node] = L.saturate(d)  # finite: D ∘ c never meets inf * 0
        table[2 * node + 1] = L.saturate(s)

    return build_shading_table
