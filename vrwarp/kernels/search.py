"""Bisection over sorted coordinates: the paper's cell search, shared by grids and transfer functions."""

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
