"""Process 2's candidates and the plane's list work in batches (CodePaths.batched_candidates and
batched_shading; CPU tile kernel only; docs/performance.md, "Batches").

The fused per-sample body of ``sweep.shade_func`` is one dependency chain of ~420 instructions with
data-dependent branches, and Warp's loops do not vectorize. Here the same work runs over batches of
BATCH list entries in short stages, each a loop over the batch's lanes in structure-of-arrays form:
the nodes (one packed trilinear a lane); the transfer function (the interval counted over few knots,
no branch); the lit lanes compacted; the normal and each light's Phong terms (vectorized by the
compiler); the opacity correction (calls); compositing. A lane that leaves the common case (a knot
interval that is not a finite normal width, a gradient whose square overflows or underflows) is
written back to the front of the live list, and the generic body then renders those entries. Every
operation is the generic body's, in its order, on Warp's own inline functions, with no contraction to
FMA: the image is the same bit for bit.

Taken by (``batched_eligible``): float32, point-sampled physical compositing, trilinear; with normals
the paper's fused node gradients (vec4 nodes, or vec4h with float16 gradient storage and float32
values), or no gradient at all (unshaded or ambient-only frames, float32 values); any light kinds without shadows, either projection; the opt-in transfer and shading
tables; no other effect beyond the paper. The frame must also have a non-log, non-constant transfer
function with 2 or more merged knots (or its baked table), a normal matrix that is a positive multiple
of the identity, and a whole-number shininess where specular terms are computed; otherwise every entry
goes to the generic body. Process 2's batches (``candidates_eligible``) are taken on uniform grids
without blend modes or segments.
"""

import functools

import warp as wp

from .interp import packed_trilinear_lines
from .powers import ACOS_LAMBDA, POW_LAMBDA
from .types import types_for

BATCH = 64  # list entries a batch: enough independent lanes to fill the reorder window, few enough for L1
COUNTED_KNOTS = 16  # up to this many inner merged knots the interval is counted, not searched


def batched_eligible(effects, code) -> bool:
    """Whether ``effects`` (a keys.EffectSet) with ``code`` (keys.CodePaths) has the batched list pass."""
    e = effects
    return (code.batched_shading and code.packed_nodes and code.packed_list and e.precision == "float32"
            and e.compositing == "physical" and e.interpolation == "trilinear" and e.blend == "composite"
            # the paper's fused node gradients, or no gradient at all (then the values are read, float32 only)
            and ((e.normals and e.gradient == "paper") or (not e.gradients and e.value_type == ""))
            and not (e.shadows or e.gradient_opacity or e.color_field or e.face_split)
            # float16 node gradients: the value from the values, float32 only
            and (e.gradient_storage == "exact" or e.value_type == "") and e.value_type != "nanovdb")


# The C++ of the pass, stage by stage (str.format fields: record_type, BATCH, COUNTED_KNOTS, trilinear).

_PRELUDE = """
    typedef wp::float32 f32;
    typedef wp::float64 f64;
    typedef wp::vec_t<3, f32> v3;
    typedef wp::vec_t<3, f64> v3d;
    const int count = wp::index(lists.counts, plane, 0);
    const int n_knots = static_cast<int>(tf.merged_x.shape[0]);
    const bool knots_ok = tf.constant == 0 && n_knots >= 2 && tf.merged_x.strides[0] == sizeof(f32)
        && tf.merged_inv_width.strides[0] == sizeof(f32) && tf.merged_a.strides[0] == sizeof(f32)
        && tf.merged_t.strides[0] == sizeof(f32) && tf.merged_rgb.strides[0] == sizeof(v3)
        && tf.merged_a.shape[0] == n_knots && tf.merged_t.shape[0] == n_knots && tf.merged_rgb.shape[0] == n_knots
        && tf.merged_inv_width.shape[0] >= n_knots - 1;
    const bool table_ok = tf.table_rgba.strides[0] == sizeof(wp::vec_t<4, f32>) && tf.table_lt.strides[0] == sizeof(f32)
        && tf.table_last >= 0 && tf.table_rgba.shape[0] >= tf.table_last + 2 && tf.table_lt.shape[0] >= tf.table_last + 2;
    if (count <= 0 || shade.normal_map_scalar == 0 || tf.log10 != 0 || !(TRANSFER_TABLE ? table_ok : knots_ok)
        || (SPECULAR && !SHADING_TABLE && shade.shininess_int < 0) || (SPECULAR && (POINT || SPOT) && shade.shininess_int < 0)
        || lists.live_entry.strides[0] != sizeof({record_type}))
        return count;  // every entry to the generic body
    const f32 zero = f32(0.0), one = f32(1.0), half = f32(0.5), two = f32(2.0);
    const f32 big = f32(3.4028234663852886e38), tiny = f32(1e-30), huge = f32(1e30);
    // orthographic: every ray has pixel 0's view direction, step and segment ratio
    const v3 view = wp::index(rays.view_dir, 0);
    const v3 step_world_same = wp::index(rays.step_world, 0);
    const f32 segment_ratio_same = wp::index(rays.segment_ratio, 0);
    const f32 t_plane = wp::index(lists.plane_depth, plane);
    const f64 eps_t = f64(shade.eps_t);
    const int last = n_knots - 2;
    const int top_step = tf.merged_step;
    const {record_type}* entries = lists.live_entry.data;  // contiguous (checked above)
    size_t corner[8];  // the cell's 8 nodes' byte offsets from its node (i, j, k)
    for (int c = 0; c < 8; ++c)
        corner[c] = size_t(c & 1) * nodes.strides[0] + size_t((c >> 1) & 1) * nodes.strides[1]
                    + size_t(c >> 2) * nodes.strides[2];
    // the merged knots (contiguous, n_knots long: checked above)
    const f32* knot_x = tf.merged_x.data;
    const f32* knot_inv = tf.merged_inv_width.data;
    const f32* knot_a = tf.merged_a.data;
    const f32* knot_t = tf.merged_t.data;
    const v3* knot_rgb = tf.merged_rgb.data;
#if defined(__AVX512F__)
    // with up to 16 knot intervals, each of the 12 knot arrays the transfer stage reads (the value, 1 / width, a,
    // 1 - a and the colour at an interval's two ends) fits one 16-lane register
    typedef float vr_v16f __attribute__((vector_size(64)));
    typedef int vr_v16i __attribute__((vector_size(64)));
    const bool knots_in_registers = AVX512 && !TRANSFER_TABLE && last <= 15;
    vr_v16f knot_reg[12] = {{}};
    if (knots_in_registers)
        for (int q = 0; q < 16; ++q) {{
            const int i = wp::min(q, last), i1 = wp::min(i + 1, n_knots - 1);
            knot_reg[0][q] = knot_x[i]; knot_reg[1][q] = knot_inv[i];
            knot_reg[2][q] = knot_a[i]; knot_reg[3][q] = knot_a[i1];
            knot_reg[4][q] = knot_t[i]; knot_reg[5][q] = knot_t[i1];
            for (int c = 0; c < 3; ++c) {{ knot_reg[6 + c][q] = knot_rgb[i][c]; knot_reg[9 + c][q] = knot_rgb[i1][c]; }}
        }}
#endif
    auto probe = [&](int j, f32 v) -> int {{  // search.py probe
        const int c = wp::max(wp::min(j, last), 0);
        return (j <= last ? 1 : 0) & (knot_x[c] <= v ? 1 : 0);
    }};

"""

_BATCH_START = """
    // entries for the generic body: at each batch's end they move to the list's front, in order (a target slot
    // is never past its source, and every source is this batch's, so none is overwritten before it is read)
    int deferred = 0;
    constexpr int B = {BATCH};
    constexpr int COUNTED_KNOTS = {COUNTED_KNOTS};
    // the lanes' data, structure of arrays; zeroed once, so that a short batch's spare lanes hold finite values
    // (the lane loops run over all B lanes: no remainder loop)
    int knot_of[B] = {{}}, pixel_all[B] = {{}};
    f32 cr_of[B] = {{}}, cg_of[B] = {{}}, cb_of[B] = {{}};
    f32 v_of[B] = {{}}, qx_of[B] = {{}}, qy_of[B] = {{}}, qz_of[B] = {{}}, lane_a[B] = {{}};
    f32 nx[B] = {{}}, ny[B] = {{}}, nz[B] = {{}}, out_r[B] = {{}}, out_g[B] = {{}}, out_b[B] = {{}};
    f32 sum_r[B] = {{}}, sum_g[B] = {{}}, sum_b[B] = {{}}, ndl_of[B] = {{}}, rv_of[B] = {{}}, pw[B] = {{}}, pb[B] = {{}};
    f32 tl_x[B] = {{}}, tl_y[B] = {{}}, tl_z[B] = {{}}, e_r[B] = {{}}, e_g[B] = {{}}, e_b[B] = {{}};
    f32 px_of[B] = {{}}, py_of[B] = {{}}, pz_of[B] = {{}}, vx_of[B], vy_of[B], vz_of[B], ratio_of[B];
    for (int m = 0; m < B; ++m) {{
        vx_of[m] = view[0]; vy_of[m] = view[1]; vz_of[m] = view[2]; ratio_of[m] = segment_ratio_same;
    }}
    f64 lane_tr[B] = {{}};
    f32 lt_of[B] = {{}};
    bool keep[B] = {{}}, rare[B] = {{}}, on_of[B] = {{}}, inside_of[B] = {{}}, soft_of[B] = {{}};
    f32 cos_of[B] = {{}}, r_of[B] = {{}}, cone_of[B] = {{}}, focus_of[B] = {{}};
    int soft_lane[B];
    f32 soft_cos[B], soft_theta[B];
    for (int start = 0; start < count; start += B) {{
        const int nb = count - start < B ? count - start : B;
        int lit = 0;  // the batch's lanes with opacity a > 0, compacted
"""

_NODES = """
        // stage 1: the entries, and their value and gradient from the 8 nodes
        bool deferred_lane[B];
        int n_defer = 0;
        for (int b = 0; b < nb; ++b) {{
            const auto& record = entries[start + b];
            pixel_all[b] = wp::max(record.pixel, 0);
            deferred_lane[b] = false;
            const wp::vec_t<3, int> cell(wp::max(record.cell[0], 0), wp::max(record.cell[1], 0),
                                         wp::max(record.cell[2], 0));
            const v3 u = record.fraction;
            if (NORMALS) {{
{trilinear}
                qx_of[b] = HALF_NODES ? q4[0] * gradient_scale : q4[0];  // gradient_at: g * grid.gradient_scale
                qy_of[b] = HALF_NODES ? q4[1] * gradient_scale : q4[1];
                qz_of[b] = HALF_NODES ? q4[2] * gradient_scale : q4[2];
                v_of[b] = q4[3];
            }}
            if (!NORMALS || HALF_NODES) {{  // interp.py trilinear_value on the values (the float16 nodes' value is not)
                const int i = cell[0], j = cell[1], k = cell[2];
                auto at = [&](int di, int dj, int dk) -> f32 {{
                    return *(const f32*)((const char*)values.data + size_t(i + di) * values.strides[0]
                                         + size_t(j + dj) * values.strides[1] + size_t(k + dk) * values.strides[2]);
                }};
                const f32 w0 = wp::sub(one, u[0]), w1 = wp::sub(one, u[1]), w2 = wp::sub(one, u[2]);
                const f32 c00 = wp::add(wp::mul(at(0, 0, 0), w0), wp::mul(at(1, 0, 0), u[0]));
                const f32 c10 = wp::add(wp::mul(at(0, 1, 0), w0), wp::mul(at(1, 1, 0), u[0]));
                const f32 c01 = wp::add(wp::mul(at(0, 0, 1), w0), wp::mul(at(1, 0, 1), u[0]));
                const f32 c11 = wp::add(wp::mul(at(0, 1, 1), w0), wp::mul(at(1, 1, 1), u[0]));
                const f32 c0 = wp::add(wp::mul(c00, w1), wp::mul(c10, u[1]));
                const f32 c1 = wp::add(wp::mul(c01, w1), wp::mul(c11, u[1]));
                v_of[b] = wp::add(wp::mul(c0, w2), wp::mul(c1, u[2]));
            }}
            const int pixel = pixel_all[b];
            if (!ORTHOGRAPHIC) {{  // each ray's own view direction and segment ratio
                const v3 v = wp::index(rays.view_dir, pixel);
                vx_of[b] = v[0]; vy_of[b] = v[1]; vz_of[b] = v[2];
                ratio_of[b] = wp::index(rays.segment_ratio, pixel);
            }}
            if (POINT || SPOT) {{  // the sample's world point (sweep.py: origin + t step)
                const v3 step_world = ORTHOGRAPHIC ? step_world_same : wp::index(rays.step_world, pixel);
                const v3 pw = wp::add(wp::index(rays.origin_world, pixel), wp::mul(t_plane, step_world));
                px_of[b] = pw[0]; py_of[b] = pw[1]; pz_of[b] = pw[2];
            }}
        }}
"""

_TRANSFER = """
        if (TRANSFER_TABLE) {{
            // stage 2 from the baked table (transfer.py table_at; RenderSettings.transfer_table): no search
            const wp::vec_t<4, f32>* table_rgba = tf.table_rgba.data;
            const f32* table_lt = tf.table_lt.data;
            const int table_last = tf.table_last;
#pragma clang loop vectorize(enable)
            for (int b = 0; b < B; ++b) {{
                const f32 f = wp::clamp(wp::mul(wp::sub(v_of[b], tf.table_lo), tf.table_inv_h), zero,
                                        f32(table_last + 1));
                const int i = wp::min(static_cast<int>(f), table_last);
                const f32 w = wp::min(wp::sub(f, f32(i)), one);
                const int j = wp::max(i, 0);
                const f32 w0 = wp::sub(one, w);
                const wp::vec_t<4, f32> lo4 = table_rgba[j], hi4 = table_rgba[j + 1];
                cr_of[b] = wp::add(wp::mul(lo4[0], w0), wp::mul(hi4[0], w));
                cg_of[b] = wp::add(wp::mul(lo4[1], w0), wp::mul(hi4[1], w));
                cb_of[b] = wp::add(wp::mul(lo4[2], w0), wp::mul(hi4[2], w));
                lane_a[b] = wp::add(wp::mul(lo4[3], w0), wp::mul(hi4[3], w));
                lt_of[b] = wp::add(wp::mul(table_lt[j], w0), wp::mul(table_lt[j + 1], w));
                rare[b] = false;
            }}
        }} else {{
        // stage 2: the transfer function, lane by lane (search.py search_unrolled, transfer.py knot_interval)
        for (int b = 0; b < B; ++b) knot_of[b] = 0;
        if (last <= COUNTED_KNOTS) {{
            // few knots: the interval is the number of knots 1..last at or below v (the knots are sorted, so
            // this is search_cell's largest i with x[i] <= v), each knot a broadcast compare over the lanes
            for (int k = 1; k <= last; ++k) {{
                const f32 xk = knot_x[k];
#pragma clang loop vectorize(enable)
                for (int b = 0; b < B; ++b) knot_of[b] += v_of[b] >= xk ? 1 : 0;
            }}
        }} else {{
            int step = top_step;
            for (; step >= 2; step = (step / 2) / 2) {{
                const int h = step / 2;
                for (int b = 0; b < nb; ++b) {{
                    const int i = knot_of[b];
                    const f32 v = v_of[b];
                    knot_of[b] = i + h * (probe(i + h, v) + probe(i + step, v) + probe(i + step + h, v));
                }}
            }}
            if (step == 1)
                for (int b = 0; b < nb; ++b) knot_of[b] = knot_of[b] + probe(knot_of[b] + 1, v_of[b]);
        }}
        // each lane's interval, weight, opacity and 1 - opacity, without a branch (a = 0 at one lane in five), from
        // the knots' values at the ends of its interval (transfer.py knot_interval and at_knots)
        auto tf_lane = [&](int b, f32 x, f32 inv, f32 a0, f32 a1, f32 t0, f32 t1, f32 r0, f32 g0, f32 b0, f32 r1,
                           f32 g1, f32 b1) {{
            const f32 num = wp::sub(v_of[b], x);
            rare[b] = inv == zero || !(wp::abs(num) <= big);  // knot_interval's division: the generic body's
            const f32 w = wp::clamp(wp::mul(num, inv), zero, one);
            const f32 w0 = wp::sub(one, w);
            const f32 a = wp::add(wp::mul(a0, w0), wp::mul(a1, w));
            const f64 tr_t = f64(wp::add(wp::mul(t0, w0), wp::mul(t1, w)));  // 1 - a formed in float64 at the knots
            lane_a[b] = a;
            lane_tr[b] = a > half ? tr_t : wp::sub(f64(1.0), f64(a));
            cr_of[b] = wp::add(wp::mul(r0, w0), wp::mul(r1, w));
            cg_of[b] = wp::add(wp::mul(g0, w0), wp::mul(g1, w));
            cb_of[b] = wp::add(wp::mul(b0, w0), wp::mul(b1, w));
        }};
#if defined(__AVX512F__)
        if (knots_in_registers) {{  // the knots' values by a permute of the registers above, 16 lanes at a time
            f32 at_lo[12][B];
            for (int b0 = 0; b0 < B; b0 += 16) {{
                vr_v16i i16;
                __builtin_memcpy(&i16, knot_of + b0, sizeof(i16));
                i16 = __builtin_elementwise_max(i16, vr_v16i{{}});
                __builtin_memcpy(knot_of + b0, &i16, sizeof(i16));
                for (int q = 0; q < 12; ++q) {{
                    const vr_v16f got = __builtin_ia32_permvarsf512(knot_reg[q], i16);
                    __builtin_memcpy(&at_lo[q][b0], &got, sizeof(got));
                }}
            }}
#pragma clang loop vectorize(enable)
            for (int b = 0; b < B; ++b)
                tf_lane(b, at_lo[0][b], at_lo[1][b], at_lo[2][b], at_lo[3][b], at_lo[4][b], at_lo[5][b], at_lo[6][b],
                        at_lo[7][b], at_lo[8][b], at_lo[9][b], at_lo[10][b], at_lo[11][b]);
        }} else
#endif
        {{
#pragma clang loop vectorize(enable)
        for (int b = 0; b < B; ++b) {{  // the knots' values gathered
            const int i = wp::max(knot_of[b], 0);
            const int i1 = wp::min(i + 1, n_knots - 1);
            knot_of[b] = i;
            const v3 lo_rgb = knot_rgb[i], hi_rgb = knot_rgb[i1];
            tf_lane(b, knot_x[i], knot_inv[i], knot_a[i], knot_a[i1], knot_t[i], knot_t[i1], lo_rgb[0], lo_rgb[1],
                    lo_rgb[2], hi_rgb[0], hi_rgb[1], hi_rgb[2]);
        }}
        }}
        }}
        int lane_of[B];  // the lit lanes (a > 0), compacted without a branch
        for (int b = 0; b < nb; ++b) {{
            if (rare[b]) {{ deferred_lane[b] = true; n_defer += 1; continue; }}
            lane_of[lit] = b;
            lit += lane_a[b] > zero ? 1 : 0;
        }}
"""

_LIGHTS = """
        // stage 3, loops over all the batch's lanes in structure-of-arrays form, which the compiler vectorizes: normal
        // (gradient.py shading_normal's common case), ambient, then each light's Phong terms (lighting.py
        // shade_sample), each operation and its order as there; min/max are Warp's (selects)
#pragma clang loop vectorize(enable)
        for (int m = 0; m < B; ++m) {{  // shade_sample: c unshaded, else the ambient term to start from
            keep[m] = true;
            out_r[m] = !SHADING ? cr_of[m] : AMBIENT ? shade.ka * (cr_of[m] * lights.ambient_e[0]) : zero;
            out_g[m] = !SHADING ? cg_of[m] : AMBIENT ? shade.ka * (cg_of[m] * lights.ambient_e[1]) : zero;
            out_b[m] = !SHADING ? cb_of[m] : AMBIENT ? shade.ka * (cb_of[m] * lights.ambient_e[2]) : zero;
        }}
#pragma clang loop vectorize(enable)
        for (int m = 0; m < (NORMALS ? B : 0); ++m) {{
            const f32 gx = qx_of[m], gy = qy_of[m], gz = qz_of[m];
            const f32 l2 = gx * gx + gy * gy + gz * gz;  // wp::dot
            keep[m] = l2 > tiny && l2 < huge;
            const f32 side = (gx * vx_of[m] + gy * vy_of[m] + gz * vz_of[m]) > zero ? one : -one;
            const f32 f = side / wp::sqrt(l2);
            const bool none = l2 <= shade.g_eps_sq;  // |g| <= g_eps: no normal
            nx[m] = none ? zero : gx * f;
            ny[m] = none ? zero : gy * f;
            nz[m] = none ? zero : gz * f;
        }}
        // one light's E * (kd kd_l c max(N.L, 0) + ks ks_l max(R.V, 0)^n) at every lane (lighting.py phong), from
        // its direction (tl_*) and E (e_*) there, added to sum_* where on_of (a spot light that reaches the lane)
        auto phong_pass = [&](f32 kd_l, f32 ks_l) {{
            const f32 kd_k = wp::min(wp::mul(shade.kd, kd_l), big);
            const f32 ks_k = wp::min(wp::mul(shade.ks, ks_l), big);
#pragma clang loop vectorize(enable)
            for (int m = 0; m < B; ++m) {{
                const f32 ndl = nx[m] * tl_x[m] + ny[m] * tl_y[m] + nz[m] * tl_z[m];
                const f32 t = two * ndl;
                const f32 dx = t * nx[m] - tl_x[m], dy = t * ny[m] - tl_y[m], dz = t * nz[m] - tl_z[m];
                const f32 rv = dx * vx_of[m] + dy * vy_of[m] + dz * vz_of[m];
                ndl_of[m] = ndl;
                rv_of[m] = rv;
                pw[m] = one;  // power(max(rv, 0)): lighting.py power, by repeated squaring
                pb[m] = wp::max(rv, zero);
            }}
            if (SPECULAR) {{
                for (int e_bits = shade.shininess_int; e_bits > 0; e_bits = e_bits / 2) {{
                    const bool odd = e_bits % 2 == 1;
#pragma clang loop vectorize(enable)
                    for (int m = 0; m < B; ++m) {{
                        const f32 b = pb[m];
                        pw[m] = odd ? pw[m] * b : pw[m];
                        pb[m] = b * b;
                    }}
                }}
            }}
#pragma clang loop vectorize(enable)
            for (int m = 0; m < B; ++m) {{
                const f32 ndl = ndl_of[m];
                f32 r = zero, g = zero, b = zero;
                if (DIFFUSE) {{
                    const f32 k = kd_k * ndl;
                    r = wp::min(k * cr_of[m], big);
                    g = wp::min(k * cg_of[m], big);
                    b = wp::min(k * cb_of[m], big);
                }}
                if (SPECULAR) {{
                    const f32 spec = wp::min(ks_k * pw[m], big);
                    const bool on = rv_of[m] > zero || shade.shininess == zero;
                    r = on ? wp::min(r + spec, big) : r;
                    g = on ? wp::min(g + spec, big) : g;
                    b = on ? wp::min(b + spec, big) : b;
                }}
                const bool lit_side = ndl > zero && on_of[m];  // else phong's zero (or no call): + 0 exactly
                sum_r[m] = sum_r[m] + (lit_side ? wp::min(r * e_r[m], big) : zero);
                sum_g[m] = sum_g[m] + (lit_side ? wp::min(g * e_g[m], big) : zero);
                sum_b[m] = sum_b[m] + (lit_side ? wp::min(b * e_b[m], big) : zero);
            }}
        }};
        auto add_sums = [&]() {{  // out = out + (the kind's sum over its lights), as shade_sample adds them
            for (int m = 0; m < B; ++m) {{
                out_r[m] = out_r[m] + sum_r[m];
                out_g[m] = out_g[m] + sum_g[m];
                out_b[m] = out_b[m] + sum_b[m];
                sum_r[m] = zero;
                sum_g[m] = zero;
                sum_b[m] = zero;
            }}
        }};
        if (NORMALS && DIRECTIONAL && SHADING_TABLE) {{  // lighting.py table_shading: the frame's (D, S) at the nearest node
            const v3* table = shade.table.data;
            const f32 half_r = shade.table_half;
            const int res = shade.table_res;
            int at[B];
#pragma clang loop vectorize(enable)
            for (int m = 0; m < B; ++m) {{
                const f32 s1 = wp::abs(nx[m]) + wp::abs(ny[m]) + wp::abs(nz[m]);
                const f32 h = half_r / s1;
                const f32 px = nx[m] * h, py = ny[m] * h;
                const bool lower = nz[m] < zero;
                const f32 qx = lower ? (px < zero ? -one : one) * (half_r - wp::abs(py)) : px;
                const f32 qy = lower ? (py < zero ? -one : one) * (half_r - wp::abs(px)) : py;
                const bool some = s1 > zero;  // (n = 0: no term, and no int() of a NaN)
                const int i = wp::clamp(static_cast<int>(some ? qx + half_r + half : zero), 0, res);
                const int j = wp::clamp(static_cast<int>(some ? qy + half_r + half : zero), 0, res);
                at[m] = some ? 2 * (j * (res + 1) + i) : -1;
            }}
            for (int m = 0; m < B; ++m) {{
                v3 t(zero, zero, zero);
                if (at[m] >= 0) {{
                    if (DIFFUSE) t = wp::cw_mul(table[at[m]], v3(cr_of[m], cg_of[m], cb_of[m]));
                    if (SPECULAR) t = wp::add(t, table[at[m] + 1]);
                }}
                out_r[m] = out_r[m] + t[0];
                out_g[m] = out_g[m] + t[1];
                out_b[m] = out_b[m] + t[2];
            }}
        }}
        if (NORMALS && DIRECTIONAL && !SHADING_TABLE) {{
            for (int light = 0; light < lights.dir_count; ++light) {{
                const int l = wp::max(light, 0);
                const v3 to_light = wp::index(lights.dir_to_light, l);
                const v3 e = wp::index(lights.dir_e, l);
                for (int m = 0; m < B; ++m) {{
                    tl_x[m] = to_light[0]; tl_y[m] = to_light[1]; tl_z[m] = to_light[2];
                    e_r[m] = e[0]; e_g[m] = e[1]; e_b[m] = e[2];
                    on_of[m] = true;
                }}
                phong_pass(wp::index(lights.dir_kd, l), wp::index(lights.dir_ks, l));
            }}
            add_sums();
        }}
        if (NORMALS && POINT) {{  // lighting.py point_lights
            for (int light = 0; light < lights.point_count; ++light) {{
                const int l = wp::max(light, 0);
                const v3 pos = wp::index(lights.point_pos, l);
                const v3 pe = wp::index(lights.point_e, l);
                const f32 r_min = wp::index(lights.point_rmin, l);
#pragma clang loop vectorize(enable)
                for (int m = 0; m < B; ++m) {{
                    const f32 dx = pos[0] - px_of[m], dy = pos[1] - py_of[m], dz = pos[2] - pz_of[m];
                    const f32 r = wp::sqrt(dx * dx + dy * dy + dz * dz);  // wp::length
                    const bool away = r > zero;
                    tl_x[m] = away ? dx / r : zero;
                    tl_y[m] = away ? dy / r : zero;
                    tl_z[m] = away ? dz / r : zero;
                    const f32 rr = wp::max(r, r_min);
                    const f32 rr2 = rr * rr;
                    e_r[m] = wp::min(pe[0] / rr2, big);
                    e_g[m] = wp::min(pe[1] / rr2, big);
                    e_b[m] = wp::min(pe[2] / rr2, big);
                    on_of[m] = true;
                }}
                phong_pass(wp::index(lights.point_kd, l), wp::index(lights.point_ks, l));
            }}
            add_sums();
        }}
        if (NORMALS && SPOT) {{  // lighting.py spot_lights and spot_factor: vectorized, acos and pow lane by lane where needed
            for (int light = 0; light < lights.spot_count; ++light) {{
                const int l = wp::max(light, 0);
                const v3 pos = wp::index(lights.spot_pos, l);
                const v3 se = wp::index(lights.spot_e, l);
                const v3 axis = wp::index(lights.spot_axis, l), tint = wp::index(lights.spot_tint, l);
                const f32 cone = wp::index(lights.spot_cone, l), softness = wp::index(lights.spot_softness, l);
                const f32 focus = wp::index(lights.spot_focus, l), r_min = wp::index(lights.spot_rmin, l);
                const f32 cos_cone = wp::index(lights.spot_cos_cone, l), cos_inner = wp::index(lights.spot_cos_inner, l);
                int n_soft = 0;
#pragma clang loop vectorize(enable)
                for (int m = 0; m < B; ++m) {{
                    const f32 dx = pos[0] - px_of[m], dy = pos[1] - py_of[m], dz = pos[2] - pz_of[m];
                    const f32 r = wp::sqrt(dx * dx + dy * dy + dz * dz);  // wp::length
                    const bool away = r > zero;  // else L = 0: no diffuse or specular
                    const f32 lx = dx / r, ly = dy / r, lz = dz / r;
                    const bool reach = away && nx[m] * lx + ny[m] * ly + nz[m] * lz > zero;
                    const f32 cos_t = wp::clamp(-lx * axis[0] + -ly * axis[1] + -lz * axis[2], -one, one);
                    tl_x[m] = reach ? lx : zero;
                    tl_y[m] = reach ? ly : zero;
                    tl_z[m] = reach ? lz : zero;
                    on_of[m] = reach;
                    inside_of[m] = reach && !(cos_t < cos_cone);
                    soft_of[m] = reach && !(cos_t < cos_cone) && cos_t < cos_inner;
                    cos_of[m] = cos_t;
                    r_of[m] = r;
                    cone_of[m] = one;
                    focus_of[m] = one;  // max(cos, 0)^0 = 1: no pow call for the default focus
                }}
                for (int m = 0; m < B; ++m) {{ soft_lane[n_soft] = m; n_soft += soft_of[m] ? 1 : 0; }}
                const f32 e0 = wp::mul(cone, wp::sub(one, softness));
                for (int q = 0; q < n_soft; ++q) soft_cos[q] = cos_of[soft_lane[q]];
#pragma clang loop vectorize(enable)
                for (int q = 0; q < n_soft; ++q)  // powers.py vr_acos (vectorized), as spot_factor's
                    soft_theta[q] = static_cast<f32>(vr_acos(static_cast<f64>(soft_cos[q])));
                for (int q = 0; q < n_soft; ++q) {{  // the soft edge: 1 - smoothstep(cone (1 - softness), cone, theta)
                    const int m = soft_lane[q];
                    const f32 x = soft_theta[q];
                    f32 step_v;
                    if (e0 == cone) step_v = x <= e0 ? zero : one;
                    else {{
                        const f32 t = wp::clamp(wp::div(wp::sub(x, e0), wp::sub(cone, e0)), zero, one);
                        step_v = wp::mul(wp::mul(t, t), wp::sub(f32(3.0), wp::mul(two, t)));
                    }}
                    cone_of[m] = wp::sub(one, step_v);
                }}
                if (focus != zero)
                    for (int m = 0; m < B; ++m)
                        if (inside_of[m]) focus_of[m] = wp::pow(wp::max(cos_of[m], zero), focus);
#pragma clang loop vectorize(enable)
                for (int m = 0; m < B; ++m) {{
                    const f32 cf = cone_of[m], fo = focus_of[m];
                    const bool in = inside_of[m];
                    const f32 sr = in ? cf * (tint[0] + (one - tint[0]) * fo) : zero;
                    const f32 sg = in ? cf * (tint[1] + (one - tint[1]) * fo) : zero;
                    const f32 sb = in ? cf * (tint[2] + (one - tint[2]) * fo) : zero;
                    const f32 rr = wp::max(r_of[m], r_min);
                    const f32 rr2 = rr * rr;
                    e_r[m] = wp::min((se[0] * sr) / rr2, big);
                    e_g[m] = wp::min((se[1] * sg) / rr2, big);
                    e_b[m] = wp::min((se[2] * sb) / rr2, big);
                }}
                phong_pass(wp::index(lights.spot_kd, l), wp::index(lights.spot_ks, l));
            }}
            add_sums();
        }}
"""


_COMPOSITE = """
        // stage 4: opacity correction (sweep.py corrected_transparency), then compositing (float64)
        f64 big_a_of[B];
        if (TRANSFER_TABLE) {{  // powers.py vr_exp(ratio ln(1 - a)) at every lane (vectorized): float32 unless faint
#pragma clang loop vectorize(enable)
            for (int b = 0; b < B; ++b) {{
                const f32 x = wp::mul(ratio_of[b], lt_of[b]);
                const f64 e = vr_exp(f64(x));
                big_a_of[b] = x > f32(-1e-3) ? e : f64(static_cast<f32>(e));
            }}
        }} else {{  // powers.py vr_pow at every lane (vectorized, no gather): float32 unless the medium is faint
#pragma clang loop vectorize(enable)
            for (int b = 0; b < B; ++b) {{
                const bool coarse = lane_a[b] > f32(1e-3);
                const f64 tr = lane_tr[b];
                const f64 p = vr_pow(coarse ? f64(f32(tr)) : tr, f64(ratio_of[b]));
                big_a_of[b] = coarse ? f64(f32(p)) : p;
            }}
        }}
        for (int m = 0; m < lit; ++m) {{
            const int b = lane_of[m];
            if (!keep[b]) {{ deferred_lane[b] = true; n_defer += 1; continue; }}
            const int pixel = pixel_all[b];
            const f64 big_a = big_a_of[b];
            const f64 t_old = wp::index(rays.transmittance, pixel);
            const v3d i64 = v3d(static_cast<f64>(wp::min(out_r[b], big)), static_cast<f64>(wp::min(out_g[b], big)),
                                static_cast<f64>(wp::min(out_b[b], big)));  // lighting.py saturate
            wp::index(rays.color, pixel) = wp::add(wp::index(rays.color, pixel),
                                                   wp::mul(i64, wp::mul(wp::sub(f64(1.0), big_a), t_old)));
            const f64 t_new = wp::mul(t_old, big_a);
            wp::index(rays.transmittance, pixel) = t_new;
            if (t_new < eps_t) wp::index(rays.last_plane, pixel) = plane;  // sweep.py end_ray
        }}
        if (n_defer > 0)
            for (int b = 0; b < nb; ++b)
                if (deferred_lane[b]) {{
                    wp::index(lists.live_entry, deferred) = wp::index(lists.live_entry, start + b);
                    deferred += 1;
                }}
    }}
    return deferred;
"""

def _snippet(record_type: str, orthographic: bool, shading: bool, normals: bool, ambient: bool, directional: bool,
             point: bool, spot: bool, diffuse: bool, specular: bool, transfer_table: bool, shading_table: bool,
             half_nodes: bool = False, avx512: bool = True) -> str:
    """C++ of the batched pass (``record_type``: the C++ name of types.LiveEntry); the light terms that exist
    in the variant are compile-time constants."""
    flags = "".join(f"    constexpr bool {name} = {'true' if on else 'false'};\n" for name, on in
                    (("ORTHOGRAPHIC", orthographic), ("SHADING", shading), ("NORMALS", normals),
                     ("AMBIENT", ambient), ("DIRECTIONAL", directional),
                     ("POINT", point), ("SPOT", spot), ("DIFFUSE", diffuse), ("SPECULAR", specular),
                     ("TRANSFER_TABLE", transfer_table), ("SHADING_TABLE", shading_table),
                     ("HALF_NODES", half_nodes), ("AVX512", avx512)))
    trilinear = packed_trilinear_lines("wp::float32", "nodes", "cell", "u", "q4", corners="corner", half=half_nodes)
    return "#pragma clang fp contract(off)\n" + flags + POW_LAMBDA + ACOS_LAMBDA + "".join(
        (_PRELUDE, _BATCH_START, _NODES, _TRANSFER, _LIGHTS, _COMPOSITE)).format(
        record_type=record_type, BATCH=BATCH, COUNTED_KNOTS=COUNTED_KNOTS, trilinear=trilinear)


@functools.cache
def batched_plane_func(dtype, value_t, orthographic: bool, shading: bool, normals: bool, ambient: bool,
                       directional: bool, point: bool, spot: bool, diffuse: bool, specular: bool,
                       transfer_table: bool = False, shading_table: bool = False, node_t=None, avx512: bool = True):
    """``batched_plane(plane, nodes, values, gradient_scale, tf, lights, shade, rays, lists) -> int`` (``values``
    of type ``value_t``, read without normals or with float16 node gradients, when it is float32; ``node_t``:
    the nodes' type, the precision's vec4 or vec4h for RenderSettings.gradient_storage="float16", whose
    gradients are over ``gradient_scale``): the plane's list work for the
    entries it takes; returns how many entries it left, at the front of ``lists.live_entry``, for the
    generic body (all of them, untouched, where the frame is not one it takes)."""
    T = types_for(dtype)
    node_t = T.vec4 if node_t is None else node_t

    @wp.func_native(_snippet(T.LiveEntry.native_name, orthographic, shading, normals, ambient, directional, point,
                             spot, diffuse, specular, transfer_table, shading_table, node_t is wp.vec4h, avx512))
    def batched_plane(plane: int, nodes: wp.array3d(dtype=node_t), values: wp.array3d(dtype=value_t),
                      gradient_scale: dtype, tf: T.TransferArg, lights: T.LightsArg, shade: T.ShadeArg, rays: T.RayArg,
                      lists: T.ListArg) -> int:
        ...

    return batched_plane


# ------------------------------------------------------------------ process 2's candidates, in batches

def candidates_eligible(grid_kind: str, skip_empty: bool, segments: bool, blend: str, fused_blend: bool,
                        value_type: str, serial: bool, code) -> bool:
    """Whether sweep.advance_func's variant has the batched candidate loop (CodePaths.batched_candidates)."""
    return (code.batched_candidates and code.packed_list and serial and grid_kind == "uniform"
            and skip_empty and not segments and blend == "composite" and not fused_blend
            and value_type != "nanovdb")


_CANDIDATES = """
    constexpr bool ORTHOGRAPHIC = {orthographic}, AVX512 = {avx512};
    typedef wp::float32 f32;
    typedef wp::vec_t<3, f32> v3;
    constexpr int B = {BATCH};
    int n_live = 0, n_active = 0;
    if (candidates <= 0) return wp::vec_t<2, int>(0, 0);
    const int* active = lists.active.data;  // contiguous 1D arrays (Warp's own, made by the driver)
    int* active_w = lists.active.data;
    const int* last_plane = rays.last_plane.data;
    const v3* origin = rays.origin_grid.data;
    const v3* steps = rays.step_grid.data;
    {record_type}* live = lists.live_entry.data;
    auto write_record = [&](int slot, int pixel, int i, int j, int k, f32 u, f32 v, f32 w) {{  // a listed sample
        {record_type}& entry = live[slot];
        entry.pixel = pixel;
        entry.cell = wp::vec_t<3, int>(i, j, k);
        entry.fraction = v3(u, v, w);
    }};
    const char* visible = (const char*)cell_visible.data;
    // byte offsets in 32 bits (one vector multiply a lane): the visibility array is far below 2 GB
    const int s0 = static_cast<int>(cell_visible.strides[0]), s1 = static_cast<int>(cell_visible.strides[1]);
    const int s2 = static_cast<int>(cell_visible.strides[2]);
    const v3 lo = grid.lo, inv = grid.inv_spacing;
    const int top_i = grid.node_count[0] - 2, top_j = grid.node_count[1] - 2, top_k = grid.node_count[2] - 2;
    const f32 zero = f32(0.0), one = f32(1.0);
    // the lanes' data, zeroed once (the vectorized loop runs over all B lanes, a short batch's spare ones too)
    int pixel_of[B] = {{}}, ci[B] = {{}}, cj[B] = {{}}, ck[B] = {{}};
    f32 fu[B] = {{}}, fv[B] = {{}}, fw[B] = {{}}, ox[B] = {{}}, oy[B] = {{}}, oz[B] = {{}};
    f32 sx[B], sy[B], sz[B];
    for (int b = 0; b < B; ++b) {{ sx[b] = step[0]; sy[b] = step[1]; sz[b] = step[2]; }}
    bool alive[B] = {{}}, listed_of[B] = {{}};
    int at[B] = {{}}, listed[B];
#if defined(__AVX512F__)
    // AVX-512: 16 candidates a step as explicit vectors: the loads as gathers, the sample point, cell and fractions
    // as below (the same operations in the same order, no contraction), the visibility byte from a gathered
    // 32-bit word, and both compactions by compress and a masked store (no branch, no scalar loop but the
    // records' own writes)
    const int vis_last_word = (cell_visible.shape[0] - 1) * s0 + (cell_visible.shape[1] - 1) * s1
                              + (cell_visible.shape[2] - 1) * s2 - 3;  // the last 32-bit word a cell's byte is in
    if (AVX512 && vis_last_word >= 0 && s0 >= 0 && s1 >= 0 && s2 >= 0) {{
#pragma clang fp contract(off)
        typedef int vi16 __attribute__((vector_size(64)));
        typedef float vf16 __attribute__((vector_size(64)));
        typedef bool vb16 __attribute__((ext_vector_type(16)));
        const f32* origin_f = (const f32*)rays.origin_grid.data;  // v3: 3 packed floats
        const f32* steps_f = (const f32*)rays.step_grid.data;
        const vi16 zero_i = {{}}, plane_v = zero_i + plane, top_i_v = zero_i + top_i, top_j_v = zero_i + top_j;
        const vi16 top_k_v = zero_i + top_k, last_word_v = zero_i + vis_last_word;
        const vf16 zero_f = {{}}, one_f = zero_f + one, t_v = zero_f + t_plane;
        auto mask_of = [](vi16 x) -> unsigned short {{ return __builtin_bit_cast(unsigned short, __builtin_convertvector(x, vb16)); }};
        auto clamp01 = [&](vf16 x) -> vf16 {{  // wp::clamp(x, 0, 1) = fmin(fmax(0, x), 1), as selects (a NaN gives 0)
            const vf16 lo_x = x > zero_f ? x : zero_f;
            return lo_x < one_f ? lo_x : one_f;
        }};
        auto cell_axis = [&](vf16 o, vf16 st, f32 lo_a, f32 inv_a, vi16 top, vi16& cell, vf16& frac) {{
            const vf16 tp = t_v * st;  // interp.py sample_point: o + t step
            const vf16 pt = o + tp;
            const vf16 d = pt - lo_a;
            const vf16 f = d * inv_a;
            const vi16 fl = __builtin_convertvector(__builtin_elementwise_floor(f), vi16);
            const vi16 capped = fl < top ? fl : top;
            cell = capped > zero_i ? capped : zero_i;
            frac = clamp01(f - __builtin_convertvector(cell, vf16));
        }};
        for (int c0 = 0; c0 < candidates; c0 += 16) {{
            const int ng = candidates - c0 < 16 ? candidates - c0 : 16;
            const unsigned short in_batch = static_cast<unsigned short>(ng == 16 ? 0xffffu : (1u << ng) - 1u);
            vi16 pixel = __builtin_ia32_loaddqusi512_mask(active + active_in + c0, zero_i, in_batch);
            pixel = pixel > zero_i ? pixel : zero_i;  // wp::max(., 0)
            const vi16 lp = __builtin_ia32_gathersiv16si(zero_i, last_plane, pixel, in_batch, 4);
            const unsigned short alive_m = in_batch & mask_of(lp >= plane_v);  // else done for good
            const vi16 at3 = pixel * 3;
            const vf16 ox = __builtin_ia32_gathersiv16sf(zero_f, origin_f, at3, in_batch, 4);
            const vf16 oy = __builtin_ia32_gathersiv16sf(zero_f, origin_f + 1, at3, in_batch, 4);
            const vf16 oz = __builtin_ia32_gathersiv16sf(zero_f, origin_f + 2, at3, in_batch, 4);
            vf16 sx = zero_f + step[0], sy = zero_f + step[1], sz = zero_f + step[2];
            if (!ORTHOGRAPHIC) {{
                sx = __builtin_ia32_gathersiv16sf(zero_f, steps_f, at3, in_batch, 4);
                sy = __builtin_ia32_gathersiv16sf(zero_f, steps_f + 1, at3, in_batch, 4);
                sz = __builtin_ia32_gathersiv16sf(zero_f, steps_f + 2, at3, in_batch, 4);
            }}
            vi16 ci, cj, ck;
            vf16 fu, fv, fw;
            cell_axis(ox, sx, lo[0], inv[0], top_i_v, ci, fu);
            cell_axis(oy, sy, lo[1], inv[1], top_j_v, cj, fv);
            cell_axis(oz, sz, lo[2], inv[2], top_k_v, ck, fw);
            const vi16 at = ci * s0 + cj * s1 + ck * s2;
            const vi16 w = at < last_word_v ? at : last_word_v;
            const vi16 word = __builtin_ia32_gathersiv16si(zero_i, visible, w, alive_m, 1);
            const vi16 byte = (word >> ((at - w) * 8)) & 0xff;  // (little-endian; an arithmetic shift, masked)
            const unsigned short listed_m = alive_m & mask_of(byte != zero_i);
            // the active list: the alive lanes' pixels, in order
            const int n_alive = __builtin_popcount(alive_m);
            __builtin_ia32_storedqusi512_mask(active_w + active_out + n_active,
                                              __builtin_ia32_compresssi512_mask(pixel, zero_i, alive_m),
                                              static_cast<unsigned short>((1u << n_alive) - 1u));
            n_active += n_alive;
            // the listed lanes' records, in order
            const int n_listed = __builtin_popcount(listed_m);
            if (n_listed > 0) {{
                int p_l[16], i_l[16], j_l[16], k_l[16];
                f32 u_l[16], v_l[16], w_l[16];
                const vi16 cp = __builtin_ia32_compresssi512_mask(pixel, zero_i, listed_m);
                const vi16 cci = __builtin_ia32_compresssi512_mask(ci, zero_i, listed_m);
                const vi16 ccj = __builtin_ia32_compresssi512_mask(cj, zero_i, listed_m);
                const vi16 cck = __builtin_ia32_compresssi512_mask(ck, zero_i, listed_m);
                const vf16 cu = __builtin_ia32_compresssf512_mask(fu, zero_f, listed_m);
                const vf16 cv = __builtin_ia32_compresssf512_mask(fv, zero_f, listed_m);
                const vf16 cw = __builtin_ia32_compresssf512_mask(fw, zero_f, listed_m);
                __builtin_memcpy(p_l, &cp, 64); __builtin_memcpy(i_l, &cci, 64); __builtin_memcpy(j_l, &ccj, 64);
                __builtin_memcpy(k_l, &cck, 64); __builtin_memcpy(u_l, &cu, 64); __builtin_memcpy(v_l, &cv, 64);
                __builtin_memcpy(w_l, &cw, 64);
                for (int m = 0; m < n_listed; ++m)
                    write_record(n_live + m, p_l[m], i_l[m], j_l[m], k_l[m], u_l[m], v_l[m], w_l[m]);
                n_live += n_listed;
            }}
        }}
        return wp::vec_t<2, int>(n_live, n_active);
    }}
#endif
    for (int c0 = 0; c0 < candidates; c0 += B) {{
        const int nb = candidates - c0 < B ? candidates - c0 : B;
        for (int b = 0; b < nb; ++b) {{  // the lanes' pixels and origins (loads)
            const int pixel = wp::max(active[active_in + c0 + b], 0);
            pixel_of[b] = pixel;
            alive[b] = !(plane > last_plane[pixel]);  // else done for good (its range's end, or T < eps_T)
            const v3 o = origin[pixel];
            ox[b] = o[0];
            oy[b] = o[1];
            oz[b] = o[2];
            if (!ORTHOGRAPHIC) {{  // (orthographic: every ray has ``step``)
                const v3 s = steps[pixel];
                sx[b] = s[0];
                sy[b] = s[1];
                sz[b] = s[2];
            }}
        }}
        // interp.py sample_point, cell_uniform_at and fraction_uniform, for every lane (vectorized)
#pragma clang loop vectorize(enable)
        for (int b = 0; b < B; ++b) {{
            const f32 px = ox[b] + t_plane * sx[b], py = oy[b] + t_plane * sy[b], pz = oz[b] + t_plane * sz[b];
            const f32 f0 = (px - lo[0]) * inv[0], f1 = (py - lo[1]) * inv[1], f2 = (pz - lo[2]) * inv[2];
            const int i = wp::max(wp::min(static_cast<int>(wp::floor(f0)), top_i), 0);
            const int j = wp::max(wp::min(static_cast<int>(wp::floor(f1)), top_j), 0);
            const int k = wp::max(wp::min(static_cast<int>(wp::floor(f2)), top_k), 0);
            ci[b] = i;
            cj[b] = j;
            ck[b] = k;
            fu[b] = wp::clamp(f0 - f32(i), zero, one);
            fv[b] = wp::clamp(f1 - f32(j), zero, one);
            fw[b] = wp::clamp(f2 - f32(k), zero, one);
            at[b] = i * s0 + j * s1 + k * s2;
        }}
        // compaction without a branch: each lane is written at the next slot, which moves on only if it stays;
        // the listed lanes' indices first, then their records
        for (int b = 0; b < nb; ++b) listed_of[b] = alive[b] && visible[at[b]] != 0;
        int n_listed = 0;
        for (int b = 0; b < nb; ++b) {{
            active_w[active_out + n_active] = pixel_of[b];
            n_active += alive[b] ? 1 : 0;
            listed[n_listed] = b;
            n_listed += listed_of[b] ? 1 : 0;
        }}
        for (int m = 0; m < n_listed; ++m) {{
            const int b = listed[m];
            write_record(n_live + m, pixel_of[b], ci[b], cj[b], ck[b], fu[b], fv[b], fw[b]);
        }}
        n_live += n_listed;
    }}
    return wp::vec_t<2, int>(n_live, n_active);
"""


@functools.cache
def batched_candidates_func(dtype, orthographic: bool, avx512: bool = True):
    """``batched_candidates(plane, active_in, active_out, candidates, t_plane, step, grid, rays, cell_visible,
    lists) -> (live, active)``: process 2's candidate loop for sweep.advance_func's serial variant on a uniform
    grid, in batches without a data-dependent branch (a cell shows at 4 candidates in 10 on the paper's
    scene), the cell and fractions of every lane in one vectorized loop. ``step``: every ray's where
    ``orthographic``, else each ray's own is read."""
    T = types_for(dtype)

    @wp.func_native(_CANDIDATES.format(BATCH=BATCH, record_type=T.LiveEntry.native_name,
                                       orthographic='true' if orthographic else 'false',
                                       avx512='true' if avx512 else 'false'))
    def batched_candidates(plane: int, active_in: int, active_out: int, candidates: int, t_plane: dtype,
                           step: T.vec3, grid: T.GridArg, rays: T.RayArg, cell_visible: wp.array3d(dtype=wp.uint8),
                           lists: T.ListArg) -> wp.vec2i:
        ...

    return batched_candidates
