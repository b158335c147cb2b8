"""The transfer function on the device (SPEC 4): colour and opacity knots, linear or constant."""

import functools
from types import SimpleNamespace
from typing import Any

import warp as wp

from .search import bisect_func
from .types import finite_func, types_for


@functools.cache
def transfer_funcs(dtype):
    T = types_for(dtype)
    one = dtype(1.0)
    half = dtype(0.5)
    below_all = dtype(-1e30 if dtype is wp.float32 else -1e300)  # log10 of a value <= 0

    finite = finite_func(dtype)
    bisect_cell = bisect_func(dtype)

    @wp.func
    def knot_interval(x: wp.array(dtype=dtype), v: dtype):
        """Index i with x[i] <= v < x[i+1]; -1 below the first knot, n-1 at/after the last."""
        n = x.shape[0]
        if v < x[0]:
            return -1
        if v >= x[n - 1]:
            return n - 1
        return bisect_cell(x, v)

    @wp.func
    def lookup_position(tf: T.TransferArg, v: dtype):
        """The value, or log10 of it with a log scale (values <= 0: below every knot)."""
        if tf.log10 != 0:
            if v > dtype(0.0):
                return wp.log10(v)
            return below_all
        return v

    @wp.func
    def piecewise(x: wp.array(dtype=dtype), y: wp.array(dtype=Any), constant: int, v: dtype):
        """Knots (x, y) at v: linear or constant between knots, clamped outside (SPEC 4)."""
        i = knot_interval(x, v)
        if i < 0:
            return y[0]
        if i >= x.shape[0] - 1 or constant != 0:
            return y[i]
        num = v - x[i]
        den = x[i + 1] - x[i]
        if not (finite(num) and finite(den)):  # knots near the float maximum: a difference overflowed
            num = v * half - x[i] * half
            den = x[i + 1] * half - x[i] * half
        w = num / den
        return y[i] * (one - w) + y[i + 1] * w

    @wp.func
    def transfer_opacity(tf: T.TransferArg, value: dtype):
        return piecewise(tf.opacity_x, tf.opacity_a, tf.constant, lookup_position(tf, value))

    @wp.func
    def transfer_transparency(tf: T.TransferArg, value: dtype):
        """1 - opacity from knots of 1 - a formed in float64: no cancellation near a = 1."""
        return piecewise(tf.opacity_x, tf.opacity_t, tf.constant, lookup_position(tf, value))

    @wp.func
    def transfer_color(tf: T.TransferArg, value: dtype):
        return piecewise(tf.color_x, tf.color_rgb, tf.constant, lookup_position(tf, value))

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

    return SimpleNamespace(transfer_opacity=transfer_opacity, transfer_transparency=transfer_transparency,
                           transfer_color=transfer_color, max_opacity=max_opacity)
