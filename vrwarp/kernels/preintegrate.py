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
    def xlogx(u: wp.float64):
        if u > wp.float64(0.0):
            return u * wp.log(u)
        return wp.float64(0.0)

    @wp.func
    def moments(u1: wp.float64, u2: wp.float64):
        """(I0, I1): the means over t in [0, 1] of -ln u and t * -ln u, u = u1 + t (u2 - u1); OPAQUE if u = 0."""
        if u1 == wp.float64(1.0) and u2 == wp.float64(1.0):
            return wp.float64(0.0), wp.float64(0.0)  # transparent: the common case, no logarithm
        um = wp.float64(0.5) * (u1 + u2)
        if um <= wp.float64(0.0):
            return opaque_at, opaque_at
        h = u2 - u1
        r = h / um
        if wp.abs(r) < wp.float64(SERIES_BELOW):
            r2 = r * r
            i0 = -wp.log(um) + r2 * (wp.float64(1.0 / 24.0) + r2 * (wp.float64(1.0 / 320.0) + r2 * (
                wp.float64(1.0 / 2688.0) + r2 * wp.float64(1.0 / 18432.0))))
            odd = r * (wp.float64(1.0 / 12.0) + r2 * (wp.float64(1.0 / 240.0) + r2 * (
                wp.float64(1.0 / 2240.0) + r2 * wp.float64(1.0 / 16128.0))))
            return i0, wp.float64(0.5) * i0 - odd
        l1 = xlogx(u1)
        l2 = xlogx(u2)
        i0 = wp.float64(1.0) - (l2 - l1) / h
        f1 = wp.float64(-0.5) * u1 * l1 + wp.float64(0.25) * u1 * u1 + u1 * (l1 - u1)
        f2 = wp.float64(-0.5) * u2 * l2 + wp.float64(0.25) * u2 * u2 + u1 * (l2 - u2)
        return i0, (f2 - f1) / (h * h)

    @wp.func
    def weight_in(x: wp.array(dtype=wp.float64), constant: int, i: int, p: wp.float64):
        """p's weight in interval i (0 for constant TFs: the lower knot's value)."""
        if constant != 0:
            return wp.float64(0.0)
        return wp.clamp((p - x[i]) / (x[i + 1] - x[i]), wp.float64(0.0), wp.float64(1.0))

    @wp.func
    def piece(x: wp.array(dtype=wp.float64), u: wp.array(dtype=wp.float64), rgb: wp.array(dtype=wp.vec3d),
              constant: int, i: int, p: wp.float64, q: wp.float64):
        """(integral of -ln u, integral of c * -ln u) over [p, q] inside interval i; OPAQUE if opaque there.

        Arrays, not the TransferArg struct: a struct argument is copied at every call that is not inlined."""
        wp_ = weight_in(x, constant, i, p)
        wq = weight_in(x, constant, i, q)
        u0 = u[i]
        u1 = u[i + 1]
        c0 = rgb[i]
        c1 = rgb[i + 1]
        up = u0 + (u1 - u0) * wp_
        uq = u0 + (u1 - u0) * wq
        cp = c0 + (c1 - c0) * wp_
        cq = c0 + (c1 - c0) * wq
        i0, i1 = moments(up, uq)
        length = q - p
        if i0 >= opaque_at:
            return opaque_at, wp.vec3d(0.0, 0.0, 0.0)
        return length * i0, length * (cp * (i0 - i1) + cq * i1)

    @wp.func
    def end_piece(tf: T.TransferArg, k: int, length: wp.float64):
        """The same for a length outside the knots, where the end knot k's values hold."""
        u = tf.pre_u[k]
        if u <= wp.float64(0.0):
            return opaque_at, wp.vec3d(0.0, 0.0, 0.0)
        m0 = length * -wp.log(u)
        return m0, m0 * tf.pre_rgb[k]

    @wp.func
    def at_position(tf: T.TransferArg, x: wp.float64):
        """(u, c) at lookup position x (clamped to the end knots)."""
        n = tf.pre_x.shape[0]
        if n == 1 or x <= tf.pre_x[0]:
            return tf.pre_u[0], tf.pre_rgb[0]
        if x >= tf.pre_x[n - 1]:
            return tf.pre_u[n - 1], tf.pre_rgb[n - 1]
        i = search(tf.pre_x, tf.merged_step, x)
        w = weight_in(tf.pre_x, tf.constant, i, x)
        return tf.pre_u[i] + (tf.pre_u[i + 1] - tf.pre_u[i]) * w, tf.pre_rgb[i] + (tf.pre_rgb[i + 1] - tf.pre_rgb[i]) * w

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
    def point(tf: T.TransferArg, x: wp.float64):
        """(-ln u, c) at one lookup position: a segment of constant value (OPAQUE where u = 0)."""
        u, c = at_position(tf, x)
        if u <= wp.float64(0.0):
            return opaque_at, c
        if u == wp.float64(1.0):
            return wp.float64(0.0), c
        return -wp.log(u), c

    @wp.func
    def segment(tf: T.TransferArg, x_front: wp.float64, x_back: wp.float64):
        """(mean of -ln u over the segment, the colour weighted by -ln u): mean OPAQUE if it is opaque.

        A segment of zero length gives -ln u and c at its value, as a point sample does."""
        if x_front == x_back:
            return point(tf, x_front)
        n = tf.pre_x.shape[0]
        lo = wp.min(x_front, x_back)
        hi = wp.max(x_front, x_back)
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
            i = search(tf.pre_x, tf.merged_step, a)
            j = search(tf.pre_x, tf.merged_step, b)
            if i == j:
                e0, ec = piece(tf.pre_x, tf.pre_u, tf.pre_rgb, tf.constant, i, a, b)
                m0 = m0 + e0
                mc = mc + ec
            else:
                e0, ec = piece(tf.pre_x, tf.pre_u, tf.pre_rgb, tf.constant, i, a, tf.pre_x[i + 1])
                f0, fc = piece(tf.pre_x, tf.pre_u, tf.pre_rgb, tf.constant, j, tf.pre_x[j], b)
                m0 = m0 + e0 + f0 + (tf.pre_k0[j] - tf.pre_k0[i + 1])
                mc = mc + ec + fc + (tf.pre_kc[j] - tf.pre_kc[i + 1])
                if tf.pre_opaque[j] != tf.pre_opaque[i + 1]:
                    m0 = opaque_at
        if m0 >= opaque_at:
            return opaque_at, opaque_color(tf, x_front, x_back)
        if m0 > wp.float64(0.0):
            return m0 / (hi - lo), mc / m0
        return wp.float64(0.0), wp.vec3d(0.0, 0.0, 0.0)

    @wp.func
    def transparency(mean: wp.float64, ratio: wp.float64):
        """A = exp(-ratio * mean): the segment's transparency (0 where opaque)."""
        if mean >= opaque_at:
            return wp.float64(0.0)
        if mean == wp.float64(0.0):
            return wp.float64(1.0)
        return wp.exp(-ratio * mean)

    return segment, point, transparency
