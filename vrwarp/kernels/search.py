"""Binary search over sorted coordinates: the paper's cell search, shared by grids and transfer functions."""

import functools

import warp as wp


@functools.cache
def bisect_func(dtype):
    @wp.func
    def bisect_cell(x: wp.array(dtype=dtype), v: dtype):
        """The i in [0, n-2] with x[i] <= v < x[i+1] (n-2 also for v >= x[n-2]); needs x[0] <= v."""
        lo = int(0)
        hi = x.shape[0] - 1
        while hi - lo > 1:
            mid = (lo + hi) / 2
            if x[mid] <= v:
                lo = mid
            else:
                hi = mid
        return lo

    return bisect_cell


@functools.cache
def cell_search_func(dtype):
    @wp.func
    def search_cell(x: wp.array(dtype=dtype), top_step: int, v: dtype):
        """The largest i in [0, n-2] with x[i] <= v (0 if none): SPEC 2's cell, the last one taking x_last.

        A binary search by halving steps (top_step: the largest power of two <= n - 2): the
        same number of steps for every point and no data-dependent branch, so nothing is
        mispredicted.
        """
        last = x.shape[0] - 2
        i = int(0)
        step = top_step
        while step > 0:
            j = i + step
            i = wp.where(j <= last and x[wp.min(j, last)] <= v, j, i)
            step = step / 2
        return i

    return search_cell
