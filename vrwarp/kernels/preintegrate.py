"""Pre-integrated segments (rendering model §12): the transfer function integrated exactly over a
segment whose value varies linearly from its front to its back sample.

On the merged knots 1 - a (written u) and the colour c are linear in the lookup position x (or
constant, for "constant" TFs), so over a piece of an interval the mean of -ln u and the first
moment that weights the colour have closed forms. They are evaluated in float64 at both precisions,
with a series where the closed form would cancel. Whole intervals between the segment's ends come
from running sums (``TransferArg.pre_k0``, ``pre_kc``), so a segment costs O(1) however many knots it
spans. A segment that crosses a fully opaque interval (u = 0 over a length) is opaque.
"""

import functools
from types import SimpleNamespace

import warp as wp

from .search import cell_search_func
from .types import types_for

SERIES_BELOW = 0.1  # |u2 - u1| / mean u under which the moments use their series (closed forms cancel)
OPAQUE = 1e300  # the integral of -ln u over an opaque piece; sums of a few stay finite and above it


@functools.cache
def preintegrate_funcs(dtype):
    T = types_for(dtype)
    search = cell_search_func(wp.float64)
    opaque_at = wp.float64(OPAQUE)

    @wp.func
    def moments(u1: wp.float64, lu1: wp.float64, u2: wp.float64, lu2: wp.float64):
        """(I0, I1): the means over t in [0, 1] of -ln u and t * -ln u, u = u1 + t (u2 - u1); OPAQUE if u = 0.

        lu1, lu2: ln u1, ln u2 (any value where u = 0), carried with the segment's ends: no logarithm here."""
        if u1 == wp.float64(1.0) and u2 == wp.float64(1.0):
            return wp.float64(0.0), wp.float64(0.0)  # transparent: the common case
        um = wp.float64(0.5) * (u1 + u2)
        if um <= wp.float64(0.0):
            return opaque_at, opaque_at
        h = u2 - u1
        r = h / um
        if wp.abs(r) < wp.float64(SERIES_BELOW):  # then u1, u2 > 0
            r2 = r * r
            # ln um = (ln u1 + ln u2) / 2 - ln(1 - r^2/4) / 2, as u1 u2 = um^2 (1 - r^2/4); s^7 < 1e-18
            q = wp.float64(0.25) * r2
            log1m = q * (wp.float64(1.0) + q * (wp.float64(1.0 / 2.0) + q * (wp.float64(1.0 / 3.0) + q * (
                wp.float64(1.0 / 4.0) + q * (wp.float64(1.0 / 5.0) + q * wp.float64(1.0 / 6.0))))))
            log_um = wp.float64(0.5) * (lu1 + lu2) + wp.float64(0.5) * log1m
            i0 = -log_um + r2 * (wp.float64(1.0 / 24.0) + r2 * (wp.float64(1.0 / 320.0) + r2 * (
                wp.float64(1.0 / 2688.0) + r2 * wp.float64(1.0 / 18432.0))))
            odd = r * (wp.float64(1.0 / 12.0) + r2 * (wp.float64(1.0 / 240.0) + r2 * (
                wp.float64(1.0 / 2240.0) + r2 * wp.float64(1.0 / 16128.0))))
            return i0, wp.float64(0.5) * i0 - odd
        l1 = wp.float64(0.0)  # u ln u, 0 at u = 0
        if u1 > wp.float64(0.0):
            l1 = u1 * lu1
        l2 = wp.float64(0.0)
        if u2 > wp.float64(0.0):
            l2 = u2 * lu2
        inv_h = wp.float64(1.0) / h  # one division for both moments
        i0 = wp.float64(1.0) - (l2 - l1) * inv_h
        f1 = wp.float64(-0.5) * u1 * l1 + wp.float64(0.25) * u1 * u1 + u1 * (l1 - u1)
        f2 = wp.float64(-0.5) * u2 * l2 + wp.float64(0.25) * u2 * u2 + u1 * (l2 - u2)
        return i0, (f2 - f1) * inv_h * inv_h

    @wp.func
    def weight_in(x: wp.array(dtype=wp.float64), inv_width: wp.array(dtype=wp.float64), constant: int, i: int,
                  p: wp.float64):
        """p's weight in interval i (0 for constant TFs: the lower knot's value); ``inv_width``: 1 / the
        interval's width, 0 where that is not a finite normal number (then it divides)."""
        if constant != 0:
            return wp.float64(0.0)
        inv = inv_width[i]
        w = (p - x[i]) * inv
        if inv == wp.float64(0.0):
            w = (p - x[i]) / (x[i + 1] - x[i])
        return wp.clamp(w, wp.float64(0.0), wp.float64(1.0))

    @wp.func
    def piece(x: wp.array(dtype=wp.float64), inv_width: wp.array(dtype=wp.float64), rgb: wp.array(dtype=wp.vec3d),
              constant: int, i: int, p: wp.float64, up: wp.float64, lp: wp.float64, q: wp.float64, uq: wp.float64,
              lq: wp.float64):
        """(integral of -ln u, integral of c * -ln u) over [p, q] inside interval i, from u and ln u at its
        ends; OPAQUE if opaque there.

        Arrays, not the TransferArg struct: a struct argument is copied at every call that is not inlined."""
        i0, i1 = moments(up, lp, uq, lq)
        if i0 >= opaque_at:
            return opaque_at, wp.vec3d(0.0, 0.0, 0.0)
        if i0 == wp.float64(0.0) and i1 == wp.float64(0.0):
            return wp.float64(0.0), wp.vec3d(0.0, 0.0, 0.0)  # transparent: no colour
        c0 = rgb[i]
        c1 = rgb[i + 1]
        cp = c0 + (c1 - c0) * weight_in(x, inv_width, constant, i, p)
        cq = c0 + (c1 - c0) * weight_in(x, inv_width, constant, i, q)
        length = q - p
        return length * i0, length * (cp * (i0 - i1) + cq * i1)

    @wp.func
    def end_piece(tf: T.TransferArg, k: int, length: wp.float64):
        """The same for a length outside the knots, where the end knot k's values hold."""
        if tf.pre_u[k] <= wp.float64(0.0):
            return opaque_at, wp.vec3d(0.0, 0.0, 0.0)
        m0 = length * -tf.pre_lu[k]
        return m0, m0 * tf.pre_rgb[k]

    @wp.func
    def end_at(tf: T.TransferArg, x: wp.float64):
        """A segment end at lookup position x: (x, u, ln u, its interval) -- u clamped to the end knots,
        the interval the knot search's (0 with one knot). One search and at most one logarithm; the
        next segment takes it as its front."""
        n = tf.pre_x.shape[0]
        if n == 1 or x <= tf.pre_x[0]:
            return wp.vec4d(x, tf.pre_u[0], tf.pre_lu[0], wp.float64(0.0))
        if x >= tf.pre_x[n - 1]:
            return wp.vec4d(x, tf.pre_u[n - 1], tf.pre_lu[n - 1], wp.float64(n - 2))
        i = search(tf.pre_x, tf.merged_step, x)
        if tf.constant != 0:
            return wp.vec4d(x, tf.pre_u[i], tf.pre_lu[i], wp.float64(i))
        u = tf.pre_u[i] + (tf.pre_u[i + 1] - tf.pre_u[i]) * weight_in(tf.pre_x, tf.pre_inv_w, 0, i, x)
        lu = wp.float64(0.0)
        if u > wp.float64(0.0) and u != wp.float64(1.0):
            if dtype(u) > dtype(0.0):  # float32 variants: logf, as their point samples' powf
                lu = wp.float64(wp.log(dtype(u)))
            else:  # u underflows float32
                lu = wp.log(u)
        return wp.vec4d(x, u, lu, wp.float64(i))

    @wp.func
    def color_at(tf: T.TransferArg, e: wp.vec4d):
        """The TF colour at a segment end (clamped to the end knots)."""
        n = tf.pre_x.shape[0]
        if n == 1 or e[0] <= tf.pre_x[0]:
            return tf.pre_rgb[0]
        if e[0] >= tf.pre_x[n - 1]:
            return tf.pre_rgb[n - 1]
        i = int(e[3])
        return tf.pre_rgb[i] + (tf.pre_rgb[i + 1] - tf.pre_rgb[i]) * weight_in(tf.pre_x, tf.pre_inv_w, tf.constant, i,
                                                                              e[0])

    @wp.func
    def at_position(tf: T.TransferArg, x: wp.float64):
        """(u, c) at lookup position x (clamped to the end knots)."""
        e = end_at(tf, x)
        return e[1], color_at(tf, e)

    @wp.func
    def opaque_color(tf: T.TransferArg, x_front: wp.float64, x_back: wp.float64):
        """The colour where the segment first meets a fully opaque piece, going from front to back
        (an opaque piece ends the ray there; rare: a TF with a flat run at opacity 1)."""
        n = tf.pre_x.shape[0]
        lo = wp.min(x_front, x_back)
        hi = wp.max(x_front, x_back)
        ascending = x_back >= x_front
        found = int(0)
        hit = wp.float64(0.0)
        # pieces in ascending order: below the knots (-1), the intervals, above them (n - 1)
        for j in range(-1, n):
            a = tf.pre_x[0]
            b = tf.pre_x[0]
            opaque = False
            if j == -1:
                a = lo
                opaque = tf.pre_u[0] <= wp.float64(0.0)
            elif j == n - 1:
                a = tf.pre_x[n - 1]
                b = hi
                opaque = tf.pre_u[n - 1] <= wp.float64(0.0)
            else:
                a = tf.pre_x[j]
                b = tf.pre_x[j + 1]
                opaque = tf.pre_u[j] <= wp.float64(0.0) and (tf.constant != 0 or tf.pre_u[j + 1] <= wp.float64(0.0))
            a = wp.max(a, lo)
            b = wp.min(b, hi)
            if opaque and (b > a or (b == a and lo == hi)):
                if ascending and found == 0:
                    hit = a
                if not ascending:
                    hit = b
                found = 1
        u, c = at_position(tf, hit)
        return c

    @wp.func
    def point(tf: T.TransferArg, e: wp.vec4d):
        """(-ln u, c) at one segment end: a segment of constant value (OPAQUE where u = 0)."""
        c = color_at(tf, e)
        if e[1] <= wp.float64(0.0):
            return opaque_at, c
        if e[1] == wp.float64(1.0):
            return wp.float64(0.0), c
        return -e[2], c

    @wp.func
    def segment(tf: T.TransferArg, front: wp.vec4d, back: wp.vec4d):
        """(mean of -ln u over the segment, the colour weighted by -ln u): mean OPAQUE if it is opaque.

        ``front``, ``back``: the ends (``end_at``). A segment of zero length gives -ln u and c at its
        value, as a point sample does."""
        if front[0] == back[0]:
            return point(tf, back)
        lo_end = front
        hi_end = back
        if back[0] < front[0]:
            lo_end = back
            hi_end = front
        n = tf.pre_x.shape[0]
        lo = lo_end[0]
        hi = hi_end[0]
        x0 = tf.pre_x[0]
        xn = tf.pre_x[n - 1]
        m0 = wp.float64(0.0)
        mc = wp.vec3d(0.0, 0.0, 0.0)
        if lo < x0:
            e0, ec = end_piece(tf, 0, wp.min(hi, x0) - lo)
            m0 = m0 + e0
            mc = mc + ec
        if hi > xn:
            e0, ec = end_piece(tf, n - 1, hi - wp.max(lo, xn))
            m0 = m0 + e0
            mc = mc + ec
        a = wp.max(lo, x0)
        b = wp.min(hi, xn)
        if n > 1 and b > a:
            # the inner part's ends: the segment's own, or the end knots (an end's record holds them then)
            i = int(lo_end[3])
            j = int(hi_end[3])
            top = j + 1 - tf.constant  # the knot whose u holds at b = x_j+1 (constant TFs: x_j's)
            ub = hi_end[1]
            lb = hi_end[2]
            if hi > xn:
                ub = tf.pre_u[top]
                lb = tf.pre_lu[top]
            if i == j:
                e0, ec = piece(tf.pre_x, tf.pre_inv_w, tf.pre_rgb, tf.constant, i, a, lo_end[1], lo_end[2], b, ub, lb)
                m0 = m0 + e0
                mc = mc + ec
            else:
                k = i + 1 - tf.constant
                e0, ec = piece(tf.pre_x, tf.pre_inv_w, tf.pre_rgb, tf.constant, i, a, lo_end[1], lo_end[2],
                               tf.pre_x[i + 1], tf.pre_u[k], tf.pre_lu[k])
                f0, fc = piece(tf.pre_x, tf.pre_inv_w, tf.pre_rgb, tf.constant, j, tf.pre_x[j], tf.pre_u[j],
                               tf.pre_lu[j], b, ub, lb)
                m0 = m0 + e0 + f0 + (tf.pre_k0[j] - tf.pre_k0[i + 1])
                mc = mc + ec + fc + (tf.pre_kc[j] - tf.pre_kc[i + 1])
                if tf.pre_opaque[j] != tf.pre_opaque[i + 1]:
                    m0 = opaque_at
        if m0 >= opaque_at:
            return opaque_at, opaque_color(tf, front[0], back[0])
        if m0 > wp.float64(0.0):
            return m0 / (hi - lo), mc * (wp.float64(1.0) / m0)
        return wp.float64(0.0), wp.vec3d(0.0, 0.0, 0.0)

    @wp.func
    def transparency(mean: wp.float64, ratio: wp.float64):
        """A = exp(-ratio * mean): the segment's transparency (0 where opaque)."""
        if mean >= opaque_at:
            return wp.float64(0.0)
        if mean == wp.float64(0.0):
            return wp.float64(1.0)
        return wp.float64(wp.exp(dtype(-ratio * mean)))  # in the variant's precision, as above

    return SimpleNamespace(end_at=end_at, segment=segment, point=point, transparency=transparency)
