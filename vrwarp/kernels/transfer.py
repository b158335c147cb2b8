"""The transfer function on the device (rendering model §4): colour and opacity knots, linear or constant."""

import functools
from types import SimpleNamespace
from typing import Any

import warp as wp

from .search import cell_search_func
from .types import finite_func, types_for


@functools.cache
def transfer_funcs(dtype, unrolled_search: bool = True):
    """The transfer function's @wp.funcs; ``unrolled_search``: CodePaths.unrolled_search (search.py)."""
    T = types_for(dtype)
    one = dtype(1.0)
    half = dtype(0.5)
    below_all = dtype(-1e30 if dtype is wp.float32 else -1e300)  # log10 of a value <= 0

    finite = finite_func(dtype)
    search_cell = cell_search_func(dtype, unrolled_search)

    @wp.func
    def lookup_position(tf: T.TransferArg, v: dtype):
        """The value, or log10 of it with a log scale (values <= 0: below every knot)."""
        if tf.log10 != 0:
            if v > dtype(0.0):
                return wp.log10(v)
            return below_all
        return v

    @wp.func
    def knot_interval(x: wp.array(dtype=dtype), inv_width: wp.array(dtype=dtype), constant: int, top_step: int,
                      v: dtype):
        """(i, w): the knots' interval at v and the weight in it (constant: w = 0), so that the function
        is y[i] (1 - w) + y[i + 1] w (``at_knots``); linear or constant, clamped outside (rendering model §4).

        Branch-free in the common case: the interval is found by the grid's binary search
        (top_step: the largest power of two <= n - 2) and the ends fall out of a clamped
        weight (below the first knot w = 0, at or past the last w = 1), exactly.
        """
        n = x.shape[0]
        if n == 1:
            return 0, dtype(0.0)
        i = search_cell(x, top_step, v)
        if constant != 0:
            return i + wp.where(v >= x[i + 1], 1, 0), dtype(0.0)
        num = v - x[i]
        inv = inv_width[i]  # 1 / (x[i+1] - x[i]) formed in float64; 0 where not a normal float
        w = num * inv
        # the rare cases keep their short-circuit ``or``: joined as integers they cost 10 instructions more
        if inv == dtype(0.0) or not finite(num):  # knots near the float range's ends: divide, halved if need be
            den = x[i + 1] - x[i]
            if not (finite(num) and finite(den)):
                num = v * half - x[i] * half
                den = x[i + 1] * half - x[i] * half
            w = num / den
        return i, wp.clamp(w, dtype(0.0), one)

    @wp.func
    def at_knots(y: wp.array(dtype=Any), i: int, w: dtype):
        """y[i] (1 - w) + y[i + 1] w (y[i] exactly where w = 0, also at the last knot)."""
        j = wp.max(i, 0)
        return y[j] * (one - w) + y[wp.min(j + 1, y.shape[0] - 1)] * w

    @wp.func
    def merged_interval(tf: T.TransferArg, value: dtype):
        """knot_interval on the merged knots (colour, opacity and 1 - opacity share it)."""
        return knot_interval(tf.merged_x, tf.merged_inv_width, tf.constant, tf.merged_step, lookup_position(tf, value))

    @wp.func
    def transfer_opacity(tf: T.TransferArg, value: dtype):
        i, w = knot_interval(tf.opacity_x, tf.opacity_inv_width, tf.constant, tf.opacity_step,
                             lookup_position(tf, value))
        return at_knots(tf.opacity_a, i, w)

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

    @wp.func
    def table_at(tf: T.TransferArg, value: dtype):
        """(rgba, ln(1 - a)) from the baked table (RenderSettings.transfer_table): no search, linear between
        entries, clamped at the ends as the knots are."""
        f = wp.clamp((lookup_position(tf, value) - tf.table_lo) * tf.table_inv_h, dtype(0.0),
                     dtype(tf.table_last + 1))  # clamped first: int() of a huge float is undefined
        i = wp.min(int(f), tf.table_last)  # f >= 0: int() is floor
        w = wp.min(f - dtype(i), one)
        j = wp.max(i, 0)  # an index the compiler sees is >= 0: no negative-index wrapping
        rgba = tf.table_rgba[j] * (one - w) + tf.table_rgba[j + 1] * w
        return rgba, tf.table_lt[j] * (one - w) + tf.table_lt[j + 1] * w

    return SimpleNamespace(transfer_opacity=transfer_opacity, max_opacity=max_opacity,
                           merged_interval=merged_interval, at_knots=at_knots, lookup_position=lookup_position,
                           knot_interval=knot_interval, table_at=table_at)
