"""Binary search over sorted coordinates: the paper's cell search, shared by grids and transfer functions."""

import functools

import warp as wp

# double steps of the unrolled search: top_step <= 2^30 for any int32 count, and 2^30 halves to 1 in 15
SEARCH_DEPTH = 15


@functools.cache
def cell_search_func(dtype, unrolled: bool = True):
    """``search_cell(x, top_step, v)``; ``unrolled`` (CodePaths.unrolled_search): the double steps unrolled to
    SEARCH_DEPTH guarded steps and each probe without a branch, else the loop (the same result)."""

    @wp.func
    def at_or_below(x: wp.array(dtype=dtype), j: int, last: int, v: dtype):
        """1 if node j exists in [0, last] and x[j] <= v, else 0 (positions past last count as above v)."""
        return wp.where(j <= last and x[wp.max(wp.min(j, last), 0)] <= v, 1, 0)  # max: no index wrapping

    @wp.func
    def probe(x: wp.array(dtype=dtype), j: int, last: int, v: dtype):
        """at_or_below without its branch: the clamped node is always read (a valid index: a probe runs only
        for n >= 3) and the two tests are joined as integers, not by a short-circuit ``and``."""
        return wp.where(j <= last, 1, 0) & wp.where(x[wp.max(wp.min(j, last), 0)] <= v, 1, 0)

    @wp.func
    def search_loop(x: wp.array(dtype=dtype), top_step: int, v: dtype):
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

    @wp.func
    def search_unrolled(x: wp.array(dtype=dtype), top_step: int, v: dtype):
        last = x.shape[0] - 2
        i = int(0)
        step = top_step
        # the depth is fixed, not the TF's: a step past the search's own depth is skipped by its guard (the
        # guards after the first failed one are known to fail, and the compiler jumps past them)
        for _d in range(wp.static(SEARCH_DEPTH)):
            if step >= 2:
                h = step / 2
                i = i + h * (probe(x, i + h, last, v) + probe(x, i + step, last, v) + probe(x, i + step + h, last, v))
                step = h / 2
        if step == 1:
            i = i + probe(x, i + 1, last, v)
        return wp.max(i, 0)

    inner = search_unrolled if unrolled else search_loop

    @wp.func
    def search_cell(x: wp.array(dtype=dtype), top_step: int, v: dtype):
        """The largest i in [0, n-2] with x[i] <= v (0 if none): rendering model §2's cell, the last one taking x_last.

        A binary search by halving steps (top_step: the largest power of two <= n - 2), two
        steps at a time: the three probes of a double step do not depend on each other (the
        node coordinates are sorted, so i + h * (probes at or below v) is where two single
        steps would land). The same number of steps for every point and no data-dependent
        branch: nothing is mispredicted and the dependent-load chain is half as long.
        """
        return inner(x, top_step, v)

    return search_cell
