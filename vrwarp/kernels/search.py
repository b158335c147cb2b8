"""Binary search over sorted coordinates: the paper's cell search, shared by grids and transfer functions."""

import functools

import warp as wp


@functools.cache
def cell_search_func(dtype):
    @wp.func
    def at_or_below(x: wp.array(dtype=dtype), j: int, last: int, v: dtype):
        """1 if node j exists in [0, last] and x[j] <= v, else 0 (positions past last count as above v)."""
        return wp.where(j <= last and x[wp.max(wp.min(j, last), 0)] <= v, 1, 0)  # max: no index wrapping

    @wp.func
    def search_cell(x: wp.array(dtype=dtype), top_step: int, v: dtype):
        """The largest i in [0, n-2] with x[i] <= v (0 if none): rendering model §2's cell, the last one taking x_last.

        A binary search by halving steps (top_step: the largest power of two <= n - 2), two
        steps at a time: the three probes of a double step do not depend on each other (the
        node coordinates are sorted, so i + h * (probes at or below v) is where two single
        steps would land). The same number of steps for every point and no data-dependent
        branch: nothing is mispredicted and the dependent-load chain is half as long.
        """
        last = x.shape[0] - 2
        i = int(0)
        step = top_step
        while step >= 2:
            h = step / 2
            i = i + h * (at_or_below(x, i + h, last, v) + at_or_below(x, i + step, last, v)
                         + at_or_below(x, i + step + h, last, v))
            step = h / 2
        if step == 1:
            i = i + at_or_below(x, i + 1, last, v)
        return wp.max(i, 0)  # i >= 0 already; said so, the compiler drops negative-index wrapping

    return search_cell
