"""The transfer function on the device (SPEC 4): colour and opacity knots, linear or constant."""

import functools
from types import SimpleNamespace

import warp as wp

from .types import types_for


@functools.cache
def transfer_funcs(dtype):
    T = types_for(dtype)
    vec3 = T.vec3
    one = dtype(1.0)
    below_all = dtype(-1e30 if dtype is wp.float32 else -1e300)  # log10 of a value <= 0

    @wp.func
    def knot_interval(x: wp.array(dtype=dtype), v: dtype):
        """Index i with x[i] <= v < x[i+1], by bisection; -1 below the first knot, n-1 at/after the last."""
        n = x.shape[0]
        if v < x[0]:
            return -1
        if v >= x[n - 1]:
            return n - 1
        lo = int(0)
        hi = n - 1
        while hi - lo > 1:
            mid = (lo + hi) / 2
            if x[mid] <= v:
                lo = mid
            else:
                hi = mid
        return lo

    @wp.func
    def lookup_position(tf: T.TransferArg, v: dtype):
        """The value, or log10 of it with a log scale (values <= 0: below every knot)."""
        if tf.log10 != 0:
            if v > dtype(0.0):
                return wp.log10(v)
            return below_all
        return v

    @wp.func
    def transfer_opacity(tf: T.TransferArg, value: dtype):
        v = lookup_position(tf, value)
        i = knot_interval(tf.opacity_x, v)
        n = tf.opacity_x.shape[0]
        if i < 0:
            return tf.opacity_a[0]
        if i >= n - 1 or tf.constant != 0:
            return tf.opacity_a[i]
        w = (v - tf.opacity_x[i]) / (tf.opacity_x[i + 1] - tf.opacity_x[i])
        return tf.opacity_a[i] * (one - w) + tf.opacity_a[i + 1] * w

    @wp.func
    def transfer_color(tf: T.TransferArg, value: dtype):
        v = lookup_position(tf, value)
        i = knot_interval(tf.color_x, v)
        n = tf.color_x.shape[0]
        if i < 0:
            return tf.color_rgb[0]
        if i >= n - 1 or tf.constant != 0:
            return tf.color_rgb[i]
        w = (v - tf.color_x[i]) / (tf.color_x[i + 1] - tf.color_x[i])
        return tf.color_rgb[i] * (one - w) + tf.color_rgb[i + 1] * w

    @wp.func
    def max_opacity(tf: T.TransferArg, lo: dtype, hi: dtype):
        """The largest opacity the TF takes on the value interval [lo, hi]."""
        m = wp.max(transfer_opacity(tf, lo), transfer_opacity(tf, hi))
        x_lo = lookup_position(tf, lo)  # log10 is monotonic: the interval maps to an interval
        x_hi = lookup_position(tf, hi)
        for i in range(tf.opacity_x.shape[0]):
            if tf.opacity_x[i] > x_lo and tf.opacity_x[i] < x_hi:
                m = wp.max(m, tf.opacity_a[i])
        return m

    return SimpleNamespace(transfer_opacity=transfer_opacity, transfer_color=transfer_color, max_opacity=max_opacity)
