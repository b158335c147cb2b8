"""Process 2: the samples of one plane, the live list, and reconstruction at listed samples.

Per plane, front to back: each pixel's sample point (depth t_k on its ray), the
live test (inside the closed domain, transmittance >= eps_T, and not in a cell the
transfer function leaves empty), the cell lookup (uniform arithmetic, the paper's
binary search or an O(1) bucket table; SPEC 2) and atomic compaction of the live
samples, with their cells and fractions, into a list. Interpolation (trilinear or
nearest) then runs over the list only.
"""


import functools
from types import SimpleNamespace
from typing import Any

import warp as wp

from ..effects import GRID_RECTILINEAR_SEARCH, GRID_RECTILINEAR_TABLE, GRID_UNIFORM
from .search import cell_search_func
from .transfer import transfer_funcs
from .types import types_for

@functools.cache
def sample_funcs(dtype, grid_kind: str = GRID_UNIFORM):
    """@wp.func building blocks for ``dtype`` and a grid kind (cell lookup differs per kind)."""
    T = types_for(dtype)
    vec3 = T.vec3
    zero = dtype(0.0)
    one = dtype(1.0)
    half = dtype(0.5)

    @wp.func
    def sample_point(origin: vec3, t: dtype, step: vec3):
        """A ray's sample at depth t; processes 1 and 2 both form it here, so they agree bit for bit."""
        return origin + t * step

    @wp.func
    def inside_domain(p: vec3, grid: T.GridArg):
        return (p[0] >= grid.lo[0] and p[0] <= grid.hi[0] and p[1] >= grid.lo[1] and p[1] <= grid.hi[1]
                and p[2] >= grid.lo[2] and p[2] <= grid.hi[2])

    @wp.func
    def cell_uniform(p: vec3, grid: T.GridArg):
        """Cell (i, j, k) with x[i] <= p.x < x[i+1] (the last cell takes x_last)."""
        f = wp.cw_mul(p - grid.lo, grid.inv_spacing)
        # max(min(., n - 2), 0): the compiler can see the index is >= 0 and drops negative-index wrapping
        i = wp.max(wp.min(int(wp.floor(f[0])), grid.node_count[0] - 2), 0)
        j = wp.max(wp.min(int(wp.floor(f[1])), grid.node_count[1] - 2), 0)
        k = wp.max(wp.min(int(wp.floor(f[2])), grid.node_count[2] - 2), 0)
        return wp.vec3i(i, j, k)

    @wp.func
    def fraction_uniform(p: vec3, cell: wp.vec3i, grid: T.GridArg):
        """Fractions u, v, w of p in its cell (SPEC 2)."""
        f = wp.cw_mul(p - grid.lo, grid.inv_spacing)
        return vec3(wp.clamp(f[0] - dtype(cell[0]), zero, one), wp.clamp(f[1] - dtype(cell[1]), zero, one),
                    wp.clamp(f[2] - dtype(cell[2]), zero, one))

    search_axis = cell_search_func(dtype)  # the paper's search

    @wp.func
    def buckets_of(p: vec3, grid: T.GridArg):
        """p's bucket on each rectilinear axis (device.BucketTable: the host uses the same arithmetic).

        Written as the uniform cell lookup, so the compiler vectorizes it; for points in the domain."""
        f = wp.cw_mul(p - grid.lo, grid.bucket_inv_width)
        return wp.vec3i(wp.max(wp.min(int(wp.floor(f[0])), grid.bucket_count[0] - 1), 0),
                        wp.max(wp.min(int(wp.floor(f[1])), grid.bucket_count[1] - 1), 0),
                        wp.max(wp.min(int(wp.floor(f[2])), grid.bucket_count[2] - 1), 0))

    @wp.func
    def maybe_visible(b: wp.vec3i, grid: T.GridArg):
        """Rectilinear empty-space pre-test on p's buckets b: False only if every cell their box touches is empty."""
        return grid.bucket_visible[b[0] >> grid.bucket_shift[0], b[1] >> grid.bucket_shift[1],
                                   b[2] >> grid.bucket_shift[2]] != wp.uint8(0)

    @wp.func
    def table_axis(buckets: wp.array(dtype=wp.types.vector(2, dtype)), b: int, x: wp.array(dtype=dtype), v: dtype):
        """O(1) lookup (device.BucketTable): the bucket's base, plus one if v is at or past its node."""
        rec = buckets[b]  # (split, base)
        base = int(rec[1])
        i = base + wp.where(v >= rec[0], 1, 0)
        if base < -1:  # a bucket with several nodes (past the table's size cap): walk them
            i = -2 - base - 1
            while i < x.shape[0] - 2 and x[i + 1] <= v:
                i = i + 1
        return wp.max(i, 0)

    @wp.func
    def fraction(cells: wp.array(dtype=wp.types.vector(2, dtype)), i: int, v: dtype):
        c = cells[i]  # (x[i], 1 / width)
        return wp.clamp((v - c[0]) * c[1], zero, one)

    @wp.func
    def cell_search_b(p: vec3, b: wp.vec3i, grid: T.GridArg):
        """The paper's search (the buckets b are not used)."""
        return wp.vec3i(search_axis(grid.x, grid.search_step[0], p[0]), search_axis(grid.y, grid.search_step[1], p[1]),
                        search_axis(grid.z, grid.search_step[2], p[2]))

    @wp.func
    def cell_table_b(p: vec3, b: wp.vec3i, grid: T.GridArg):
        """The O(1) lookup from p's buckets b."""
        return wp.vec3i(table_axis(grid.x_bucket, b[0], grid.x, p[0]), table_axis(grid.y_bucket, b[1], grid.y, p[1]),
                        table_axis(grid.z_bucket, b[2], grid.z, p[2]))

    @wp.func
    def cell_search(p: vec3, grid: T.GridArg):
        return cell_search_b(p, wp.vec3i(0, 0, 0), grid)

    @wp.func
    def cell_table(p: vec3, grid: T.GridArg):
        return cell_table_b(p, buckets_of(p, grid), grid)

    @wp.func
    def fraction_rectilinear(p: vec3, cell: wp.vec3i, grid: T.GridArg):
        return vec3(fraction(grid.x_cell, cell[0], p[0]), fraction(grid.y_cell, cell[1], p[1]),
                    fraction(grid.z_cell, cell[2], p[2]))

    cell_of = {GRID_UNIFORM: cell_uniform, GRID_RECTILINEAR_SEARCH: cell_search,
               GRID_RECTILINEAR_TABLE: cell_table}[grid_kind]
    cell_of_buckets = cell_table_b if grid_kind == GRID_RECTILINEAR_TABLE else cell_search_b
    fraction_in = fraction_uniform if grid_kind == GRID_UNIFORM else fraction_rectilinear

    @wp.func
    def locate(p: vec3, grid: T.GridArg):
        """The cell holding p and p's fractions in it (SPEC 2)."""
        cell = cell_of(p, grid)
        return cell, fraction_in(p, cell, grid)


    @wp.func
    def trilinear(values: wp.array3d(dtype=Any), cell: wp.vec3i, u: vec3):
        """Trilinear interpolation of node data (scalars, or vec3 node gradients) in a cell."""
        i, j, k = cell[0], cell[1], cell[2]
        c00 = values[i, j, k] * (one - u[0]) + values[i + 1, j, k] * u[0]
        c10 = values[i, j + 1, k] * (one - u[0]) + values[i + 1, j + 1, k] * u[0]
        c01 = values[i, j, k + 1] * (one - u[0]) + values[i + 1, j, k + 1] * u[0]
        c11 = values[i, j + 1, k + 1] * (one - u[0]) + values[i + 1, j + 1, k + 1] * u[0]
        c0 = c00 * (one - u[1]) + c10 * u[1]
        c1 = c01 * (one - u[1]) + c11 * u[1]
        return c0 * (one - u[2]) + c1 * u[2]

    @wp.func
    def nearest_node(cell: wp.vec3i, u: vec3):
        """The nearest node of the cell; ties go to the lower index."""
        i = cell[0]
        j = cell[1]
        k = cell[2]
        if u[0] > half:
            i = i + 1
        if u[1] > half:
            j = j + 1
        if u[2] > half:
            k = k + 1
        return wp.vec3i(i, j, k)

    return SimpleNamespace(sample_point=sample_point, inside_domain=inside_domain, locate=locate, cell_of=cell_of, fraction_in=fraction_in,
                           maybe_visible=maybe_visible, buckets_of=buckets_of, cell_of_buckets=cell_of_buckets,
                           trilinear=trilinear,
                           nearest_node=nearest_node)


@functools.cache
def cell_range_kernel(dtype):
    """Min and max of each cell's 8 node values (once per volume, for empty-space skipping)."""

    @wp.kernel(enable_backward=False, module="unique")
    def cell_value_range(
        values: wp.array3d(dtype=dtype),
        # outputs
        min_out: wp.array3d(dtype=dtype),
        max_out: wp.array3d(dtype=dtype),
    ):
        i, j, k = wp.tid()
        lo = values[i, j, k]
        hi = lo
        for di in range(2):
            for dj in range(2):
                for dk in range(2):
                    v = values[i + di, j + dj, k + dk]
                    lo = wp.min(lo, v)
                    hi = wp.max(hi, v)
        min_out[i, j, k] = lo
        max_out[i, j, k] = hi

    return cell_value_range


@functools.cache
def cell_visibility_kernel(dtype):
    """Per cell: 1 if the transfer function gives any opacity > 0 on its node value range."""
    T = types_for(dtype)
    TF = transfer_funcs(dtype)

    @wp.kernel(enable_backward=False, module="unique")
    def cell_visibility(
        tf: T.TransferArg,
        min_in: wp.array3d(dtype=dtype),
        max_in: wp.array3d(dtype=dtype),
        # outputs
        visible_out: wp.array3d(dtype=wp.uint8),
    ):
        i, j, k = wp.tid()
        lo = min_in[i, j, k]
        hi = max_in[i, j, k]
        # widen by a few ulps: a trilinear value may round just outside its nodes' range
        pad = (wp.abs(lo) + wp.abs(hi)) * dtype(1e-5)
        visible = wp.uint8(0)
        if TF.max_opacity(tf, lo - pad, hi + pad) > dtype(0.0):
            visible = wp.uint8(1)
        visible_out[i, j, k] = visible

    return cell_visibility


@functools.cache
def bucket_visibility_kernel():
    """Per bucket box: 1 if any cell it touches is visible (OR over the box's cell range)."""

    @wp.kernel(enable_backward=False, module="unique")
    def bucket_visibility(
        cell_visible: wp.array3d(dtype=wp.uint8),
        x_lo: wp.array(dtype=wp.int32),
        y_lo: wp.array(dtype=wp.int32),
        z_lo: wp.array(dtype=wp.int32),
        x_hi: wp.array(dtype=wp.int32),
        y_hi: wp.array(dtype=wp.int32),
        z_hi: wp.array(dtype=wp.int32),
        # outputs
        visible_out: wp.array3d(dtype=wp.uint8),
    ):
        i, j, k = wp.tid()
        visible = wp.uint8(0)
        for a in range(x_lo[i], x_hi[i] + 1):
            for b in range(y_lo[j], y_hi[j] + 1):
                for c in range(z_lo[k], z_hi[k] + 1):
                    if cell_visible[a, b, c] != wp.uint8(0):
                        visible = wp.uint8(1)
        visible_out[i, j, k] = visible

    return bucket_visibility


@functools.cache
def interpolate_kernel(dtype, grid_kind: str, nearest: bool):
    """Test/utility kernel: reconstruct the field at grid-local points (SPEC 2)."""
    T = types_for(dtype)
    vec3 = T.vec3
    f = sample_funcs(dtype, grid_kind)

    @wp.kernel(enable_backward=False, module="unique")
    def interpolate_points(
        grid: T.GridArg,
        values: wp.array3d(dtype=dtype),
        points_in: wp.array(dtype=vec3),
        # outputs
        values_out: wp.array(dtype=dtype),
    ):
        s = wp.tid()
        cell, u = f.locate(points_in[s], grid)
        if wp.static(nearest):
            n = f.nearest_node(cell, u)
            values_out[s] = values[n[0], n[1], n[2]]
        else:
            values_out[s] = f.trilinear(values, cell, u)

    return interpolate_points


@functools.cache
def locate_kernel(dtype, grid_kind: str):
    """Test/utility kernel: the cell (SPEC 2) holding each grid-local point."""
    T = types_for(dtype)
    f = sample_funcs(dtype, grid_kind)

    @wp.kernel(enable_backward=False, module="unique")
    def locate_points(
        grid: T.GridArg,
        points_in: wp.array(dtype=T.vec3),
        # outputs
        cells_out: wp.array(dtype=wp.vec3i),
    ):
        s = wp.tid()
        cell, u = f.locate(points_in[s], grid)
        cells_out[s] = cell

    return locate_points


@wp.func
def sort_entrants(plane_range: wp.array(dtype=wp.vec2i), pixel_count: int, plane_count: int,
                  cursor: wp.array(dtype=wp.int32), entrants_start: wp.array(dtype=wp.int32),
                  entrants: wp.array(dtype=wp.int32)):
    """entrant_kernels' counting sort by one worker (the CPU tile launch): counts, prefix sums, scatter."""
    for k in range(plane_count):
        cursor[k] = 0
    for pixel in range(pixel_count):
        r = plane_range[pixel]
        if r[0] <= r[1]:
            cursor[wp.max(r[0], 0)] = cursor[wp.max(r[0], 0)] + 1
    total = int(0)
    for k in range(plane_count):
        n = cursor[k]
        entrants_start[k] = total
        cursor[k] = total
        total = total + n
    entrants_start[plane_count] = total
    for pixel in range(pixel_count):
        r = plane_range[pixel]
        if r[0] <= r[1]:
            slot = cursor[wp.max(r[0], 0)]
            cursor[wp.max(r[0], 0)] = slot + 1
            entrants[wp.max(slot, 0)] = pixel


@functools.cache
def entrant_kernels(dtype):
    """Bucket pixels by the first plane of their range (a counting sort in two launches)."""

    @wp.kernel(enable_backward=False, module="unique")
    def count_entrants(
        plane_range_in: wp.array(dtype=wp.vec2i),
        # outputs
        per_plane_out: wp.array(dtype=wp.int32),
    ):
        pixel = wp.tid()
        r = plane_range_in[pixel]
        if r[0] <= r[1]:
            wp.atomic_add(per_plane_out, r[0], 1)

    @wp.kernel(enable_backward=False, module="unique")
    def scatter_entrants(
        plane_range_in: wp.array(dtype=wp.vec2i),
        cursor: wp.array(dtype=wp.int32),  # exclusive prefix sum of the counts; advanced here
        # outputs
        entrants_out: wp.array(dtype=wp.int32),
    ):
        pixel = wp.tid()
        r = plane_range_in[pixel]
        if r[0] <= r[1]:
            slot = wp.atomic_add(cursor, r[0], 1)
            entrants_out[slot] = pixel

    return count_entrants, scatter_entrants


@functools.cache
def advance_func(dtype, grid_kind: str = GRID_UNIFORM, skip_empty: bool = True, orthographic: bool = False,
                 serial: bool = False):
    """Process 2 for plane k: keep the active pixels, list the live samples (atomic slots) and their cells.

    Candidates are last plane's active pixels plus the entrants whose plane range starts
    at k (entrants are listed by first plane, pixel order within a plane). A pixel
    stays active while k is in its plane range and T >= eps_T (process 4 moves the pixel's last
    plane up to where T fell below eps_T, so T is not read here); its sample is live when,
    with ``skip_empty``, it lies in a cell the transfer function does not make fully
    transparent (such a sample changes neither C nor T). Process 1 made the plane range
    exactly the planes whose sample lies in the closed domain, so none is tested here. Each live
    sample's cell and fractions (SPEC 2) go into the list beside it.

    A worker loop: worker w of ``stride`` takes candidates w, w + stride, ... (one worker
    on the CPU, where the arguments are then read once per launch; one per candidate on a GPU).
    ``orthographic``: every ray has the same step (pixel 0's), read once.
    ``serial``: the only worker (the CPU tile launch) counts in registers and stores the counts
    once a plane; an atomic add on the counts in memory would chain every candidate to the last
    through a store and a load.
    """
    T = types_for(dtype)
    f = sample_funcs(dtype, grid_kind)

    @wp.func
    def advance_plane(plane: int, worker: int, stride: int, grid: T.GridArg, rays: T.RayArg,
                      cell_visible: wp.array3d(dtype=wp.uint8), lists: T.ListArg):
        half = lists.live.shape[0]  # the active list's two halves: even planes read the first
        active_in = (plane % 2) * half
        active_out = half - active_in
        active_in_count = 0
        if plane > 0:
            active_in_count = lists.counts[plane - 1, 1]
        entrants_start = lists.entrants_start[plane]
        candidates = active_in_count + lists.entrants_start[plane + 1] - entrants_start
        t_plane = lists.plane_depth[plane]
        step_same = rays.step_grid[0]  # orthographic: every pixel's step
        n_active = int(0)  # serial: the plane's counts, kept in registers
        n_live = int(0)
        if wp.static(serial):
            # the entrants join the end of last plane's active list: one list, no choice per candidate
            for e in range(candidates - active_in_count):
                pixel = wp.max(lists.entrants[wp.max(entrants_start + e, 0)], 0)
                lists.active[wp.max(active_in + active_in_count + e, 0)] = pixel
                rays.last_plane[pixel] = rays.plane_range[pixel][1]
        for c in range(worker, candidates, stride):
            pixel = int(0)
            # max(., 0): indices the compiler can see are >= 0 need no negative-index wrapping
            if wp.static(serial):
                pixel = wp.max(lists.active[wp.max(active_in + c, 0)], 0)
            elif c < active_in_count:
                pixel = wp.max(lists.active[wp.max(active_in + c, 0)], 0)
            else:
                pixel = wp.max(lists.entrants[wp.max(entrants_start + c - active_in_count, 0)], 0)
                rays.last_plane[pixel] = rays.plane_range[pixel][1]  # entering: its range's end
            if plane > rays.last_plane[pixel]:
                continue  # done for good: past its range, or its T fell below eps_T (process 4)
            if wp.static(serial):
                lists.active[wp.max(active_out + n_active, 0)] = pixel
                n_active = n_active + 1
            else:
                lists.active[wp.max(active_out + wp.atomic_add(lists.counts, plane, 1, 1), 0)] = pixel
            step = step_same
            if wp.static(not orthographic):
                step = rays.step_grid[pixel]
            # the plane range holds exactly the planes whose sample is in the domain (process 1)
            p = f.sample_point(rays.origin_grid[pixel], t_plane, step)
            cell = wp.vec3i(0, 0, 0)
            if wp.static(skip_empty and grid_kind != GRID_UNIFORM):
                # rectilinear: the test on p's bucket box (as fine as the cells) spares empty samples
                # the exact lookup; then the cell's own test, as on uniform grids
                b = f.buckets_of(p, grid)
                if not f.maybe_visible(b, grid):
                    continue
                cell = f.cell_of_buckets(p, b, grid)
                if cell_visible[cell[0], cell[1], cell[2]] == wp.uint8(0):
                    continue
            else:
                cell = f.cell_of(p, grid)
                if wp.static(skip_empty):
                    if cell_visible[cell[0], cell[1], cell[2]] == wp.uint8(0):
                        continue
            slot = int(0)
            if wp.static(serial):
                slot = n_live
                n_live = n_live + 1
            else:
                slot = wp.max(wp.atomic_add(lists.counts, plane, 0, 1), 0)
            lists.live[slot] = pixel
            lists.live_cell[slot] = cell
            lists.live_fraction[slot] = f.fraction_in(p, cell, grid)  # only for samples that stay
        if wp.static(serial):
            lists.counts[plane, 0] = n_live
            lists.counts[plane, 1] = n_active

    return advance_plane


@functools.cache
def advance_kernel(dtype, grid_kind: str = GRID_UNIFORM, skip_empty: bool = True, orthographic: bool = False):
    """One plane of process 2 as its own launch (GPUs; the CPU runs the whole sweep in one, see sweep.py)."""
    T = types_for(dtype)
    advance_plane = advance_func(dtype, grid_kind, skip_empty, orthographic)

    @wp.kernel(enable_backward=False, module="unique")
    def advance_samples(
        plane: wp.int32,
        stride: wp.int32,  # the launch dim
        grid: T.GridArg,
        rays: T.RayArg,
        cell_visible: wp.array3d(dtype=wp.uint8),  # read only with skip_empty
        # outputs
        lists: T.ListArg,
    ):
        advance_plane(plane, wp.tid(), stride, grid, rays, cell_visible, lists)

    return advance_samples
