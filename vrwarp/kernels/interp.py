"""Reconstruction on the grid (rendering model §2): sample points, cell lookup per grid kind, trilinear and nearest.

A sample at depth t on a ray is ``origin + t * step`` (ray setup and the plane sweep
form it with the same function, so they agree bit for bit). Its cell is found by
uniform arithmetic, the paper's per-axis binary search, or an O(1) bucket table; its
fractions in the cell then weight the cell's 8 nodes (trilinear) or pick one (nearest).
"""


import functools
from types import SimpleNamespace
from typing import Any

import warp as wp

from .keys import GRID_RECTILINEAR_SEARCH, GRID_RECTILINEAR_TABLE, GRID_UNIFORM
from .search import cell_search_func
from .types import types_for


# the integer types a volume's values keep on the device (keys.EffectSet.value_type), widened in the kernels
VALUE_TYPES = {"uint8": wp.uint8, "int8": wp.int8, "uint16": wp.uint16, "int16": wp.int16}


NANOVDB = "nanovdb"  # keys.EffectSet.value_type of a wp.Volume read in place (scene.SPARSE_VALUE_TYPE)
TILE_SHIFT = 3  # a NanoVDB leaf (tile) is 2^3 = 8 voxels an axis


@wp.struct
class NanoVDBRef:
    """A wp.Volume read in place: its id and the index of the domain's node (0, 0, 0). The kernels get it as
    a 1x1x1 array in the values' place, so every kernel signature keeps ``values: array3d(value_t)``."""

    id: wp.uint64
    offset: wp.vec3i


def value_dtype(dtype, value_type: str = ""):
    """The Warp type of a volume's values on the device: the precision's ``dtype``, an integer type, or
    NanoVDBRef for a wp.Volume."""
    if value_type == NANOVDB:
        return NanoVDBRef
    return VALUE_TYPES[value_type] if value_type else dtype


def value_type_of(values) -> str:
    """The value_type key of a device array of values ("" for a float array)."""
    return next((name for name, t in VALUE_TYPES.items() if values.dtype == t), "")


def packed_trilinear_lines(scalar: str, nodes: str, cell: str, u: str, out: str, corners: str = "",
                           half: bool = False) -> str:
    """C++ statements of the packed vec4 node trilinear (clang vector types, one statement an operation: no
    contraction to FMA) that declare ``out`` (4 lanes) from the array ``nodes``, the cell ``cell`` (indices
    >= 0, the caller clamps them) and fractions ``u``; node (i, j, k) lies at data + i s0 + j s1 + k s2.
    ``corners``: the name of a caller's ``size_t[8]`` of the 8 corners' byte offsets from node (i, j, k)
    (corner c at (i + (c & 1), j + (c >> 1 & 1), k + (c >> 2))), else they are formed here; ``half`` (with
    ``corners``): the nodes are vec4h, widened to ``scalar`` lane by lane.
    Shared by trilinear_packed and kernels/batched.py, so both give the same bits."""
    if corners and half:
        fetch = f"""
    const char* at = (const char*){nodes}.data + size_t(i) * {nodes}.strides[0] + size_t(j) * {nodes}.strides[1]
                     + size_t(k) * {nodes}.strides[2];
    typedef _Float16 halves __attribute__((ext_vector_type(4)));
    for (int c = 0; c < 8; ++c) {{  // a vec4h node, each lane widened (exact, as Warp's vec4h -> vec4)
        halves h;
        __builtin_memcpy(&h, at + {corners}[c], sizeof(h));
        n[c] = __builtin_convertvector(h, lanes);
    }}
"""
    elif corners:
        fetch = f"""
    const char* at = (const char*){nodes}.data + size_t(i) * {nodes}.strides[0] + size_t(j) * {nodes}.strides[1]
                     + size_t(k) * {nodes}.strides[2];
    for (int c = 0; c < 8; ++c) __builtin_memcpy(&n[c], at + {corners}[c], sizeof(lanes));
"""
    else:
        fetch = f"""
    const char* base = (const char*){nodes}.data;
    const size_t s0 = {nodes}.strides[0], s1 = {nodes}.strides[1], s2 = {nodes}.strides[2];
    for (int c = 0; c < 8; ++c) {{
        const size_t at = size_t(i + (c & 1)) * s0 + size_t(j + ((c >> 1) & 1)) * s1 + size_t(k + (c >> 2)) * s2;
        __builtin_memcpy(&n[c], base + at, sizeof(lanes));
    }}
"""
    return f"""
    typedef {scalar} lanes __attribute__((ext_vector_type(4)));
    lanes {out};
    {{
    const int i = {cell}[0], j = {cell}[1], k = {cell}[2];
    lanes n[8];""" + fetch + f"""
    const {scalar} one = {scalar}(1.0);
    const {scalar} w0 = one - {u}[0], w1 = one - {u}[1], w2 = one - {u}[2];
    lanes a, b;
    a = n[0] * w0; b = n[1] * {u}[0]; const lanes c00 = a + b;
    a = n[2] * w0; b = n[3] * {u}[0]; const lanes c10 = a + b;
    a = n[4] * w0; b = n[5] * {u}[0]; const lanes c01 = a + b;
    a = n[6] * w0; b = n[7] * {u}[0]; const lanes c11 = a + b;
    a = c00 * w1; b = c10 * {u}[1]; const lanes c0 = a + b;
    a = c01 * w1; b = c11 * {u}[1]; const lanes c1 = a + b;
    a = c0 * w2; b = c1 * {u}[2]; {out} = a + b;
    }}
    """


def _packed_trilinear_snippet(scalar: str) -> str:
    """C++ of sample_funcs' trilinear_packed (packed_trilinear_lines)."""
    return packed_trilinear_lines(scalar, "nodes", "cell", "u", "r") + f"""
    return wp::vec_t<4, {scalar}>(r[0], r[1], r[2], r[3]);
    """


@functools.cache
def sample_funcs(dtype, grid_kind: str = GRID_UNIFORM, unrolled_search: bool = True):
    """@wp.func building blocks for ``dtype`` and a grid kind (cell lookup differs per kind);
    ``unrolled_search``: CodePaths.unrolled_search (search.py)."""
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
    def cell_uniform_at(p: vec3, lo: vec3, inv_spacing: vec3, node_count: wp.vec3i):
        """cell_uniform on the grid's fields themselves (process 1's brick leaping keeps them in registers)."""
        f = wp.cw_mul(p - lo, inv_spacing)
        # max(min(., n - 2), 0): the compiler can see the index is >= 0 and drops negative-index wrapping
        i = wp.max(wp.min(int(wp.floor(f[0])), node_count[0] - 2), 0)
        j = wp.max(wp.min(int(wp.floor(f[1])), node_count[1] - 2), 0)
        k = wp.max(wp.min(int(wp.floor(f[2])), node_count[2] - 2), 0)
        return wp.vec3i(i, j, k)

    @wp.func
    def cell_uniform(p: vec3, grid: T.GridArg):
        """Cell (i, j, k) with x[i] <= p.x < x[i+1] (the last cell takes x_last)."""
        return cell_uniform_at(p, grid.lo, grid.inv_spacing, grid.node_count)

    @wp.func
    def fraction_uniform(p: vec3, cell: wp.vec3i, grid: T.GridArg):
        """Fractions u, v, w of p in its cell (rendering model §2)."""
        f = wp.cw_mul(p - grid.lo, grid.inv_spacing)
        return vec3(wp.clamp(f[0] - dtype(cell[0]), zero, one), wp.clamp(f[1] - dtype(cell[1]), zero, one),
                    wp.clamp(f[2] - dtype(cell[2]), zero, one))

    search_axis = cell_search_func(dtype, unrolled_search)  # the paper's search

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
        """The cell holding p and p's fractions in it (rendering model §2)."""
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
    def trilinear_value(values: wp.array3d(dtype=Any), cell: wp.vec3i, u: vec3):
        """trilinear of scalar values of any type, each node widened to the precision first (for float values
        of the precision the same arithmetic as ``trilinear``)."""
        i, j, k = cell[0], cell[1], cell[2]
        c00 = dtype(values[i, j, k]) * (one - u[0]) + dtype(values[i + 1, j, k]) * u[0]
        c10 = dtype(values[i, j + 1, k]) * (one - u[0]) + dtype(values[i + 1, j + 1, k]) * u[0]
        c01 = dtype(values[i, j, k + 1]) * (one - u[0]) + dtype(values[i + 1, j, k + 1]) * u[0]
        c11 = dtype(values[i, j + 1, k + 1]) * (one - u[0]) + dtype(values[i + 1, j + 1, k + 1]) * u[0]
        c0 = c00 * (one - u[1]) + c10 * u[1]
        c1 = c01 * (one - u[1]) + c11 * u[1]
        return c0 * (one - u[2]) + c1 * u[2]

    @wp.func
    def trilinear_vec4(nodes: wp.array3d(dtype=Any), cell: wp.vec3i, u: vec3):
        """trilinear of vec4 node data stored in another float type (float16 node gradients), each node
        widened to the precision's vec4 first."""
        i, j, k = cell[0], cell[1], cell[2]
        c00 = T.vec4(nodes[i, j, k]) * (one - u[0]) + T.vec4(nodes[i + 1, j, k]) * u[0]
        c10 = T.vec4(nodes[i, j + 1, k]) * (one - u[0]) + T.vec4(nodes[i + 1, j + 1, k]) * u[0]
        c01 = T.vec4(nodes[i, j, k + 1]) * (one - u[0]) + T.vec4(nodes[i + 1, j, k + 1]) * u[0]
        c11 = T.vec4(nodes[i, j + 1, k + 1]) * (one - u[0]) + T.vec4(nodes[i + 1, j + 1, k + 1]) * u[0]
        c0 = c00 * (one - u[1]) + c10 * u[1]
        c1 = c01 * (one - u[1]) + c11 * u[1]
        return c0 * (one - u[2]) + c1 * u[2]

    @wp.func_native(_packed_trilinear_snippet("wp::float32" if dtype is wp.float32 else "wp::float64"))
    def trilinear_packed(nodes: wp.array3d(dtype=T.vec4), cell: wp.vec3i, u: vec3) -> T.vec4:
        """``trilinear`` of vec4 nodes, the 4 lanes in one SIMD vector (CodePaths.packed_nodes; CPU only).

        Warp's code is scalar per lane, and LLVM's SLP vectorizer (depth 4 in Warp's flags) does not pack
        the 7-deep lerp tree: it interpolates the value alone and sinks the gradient lanes, scalar, into the
        a > 0 branch (docs/performance.md). The same operations per lane, in the same order: bit-identical.
        """
        ...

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

    return SimpleNamespace(sample_point=sample_point, inside_domain=inside_domain, locate=locate, cell_of=cell_of,
                           cell_uniform_at=cell_uniform_at, fraction_in=fraction_in,
                           maybe_visible=maybe_visible, buckets_of=buckets_of, cell_of_buckets=cell_of_buckets,
                           trilinear=trilinear, trilinear_vec4=trilinear_vec4, trilinear_packed=trilinear_packed, trilinear_value=trilinear_value,
                           nearest_node=nearest_node)


@functools.cache
def value_funcs(dtype, value_type: str = ""):
    """How kernels read node values of a value kind (keys.EffectSet.value_type): ``node(values, i, j, k)`` in
    the precision, ``trilinear(values, cell, u)`` (sample_funcs' trilinear_value for arrays), and for a
    wp.Volume ``trilinear_q(values, node_count, cell, u)``: the paper's (node gradient, value) of the cell's 8
    nodes, found from lookups with kernels/gradient.py's formula, trilinearly interpolated (as the stored
    vec4 nodes of a dense volume are), and ``cell_shows(tile_visible, grid, cell)``: the empty-space test."""
    S = sample_funcs(dtype)
    T = types_for(dtype)
    vec3, vec4 = T.vec3, T.vec4
    one = dtype(1.0)
    value_t = value_dtype(dtype, value_type)
    if value_type != NANOVDB:
        @wp.func
        def node(values: wp.array3d(dtype=value_t), i: int, j: int, k: int):
            return dtype(values[i, j, k])

        @wp.func
        def cell_shows(visible: wp.array3d(dtype=wp.uint8), grid: T.GridArg, cell: wp.vec3i):
            return visible[cell[0], cell[1], cell[2]] != wp.uint8(0)

        return SimpleNamespace(node=node, trilinear=S.trilinear_value, cell_shows=cell_shows)

    @wp.func
    def node(values: wp.array3d(dtype=value_t), i: int, j: int, k: int):
        r = values[0, 0, 0]
        return dtype(wp.volume_lookup_f(r.id, i + r.offset[0], j + r.offset[1], k + r.offset[2]))

    @wp.func
    def trilinear(values: wp.array3d(dtype=value_t), cell: wp.vec3i, u: vec3):
        """trilinear_value's arithmetic on looked-up nodes."""
        i, j, k = cell[0], cell[1], cell[2]
        c00 = node(values, i, j, k) * (one - u[0]) + node(values, i + 1, j, k) * u[0]
        c10 = node(values, i, j + 1, k) * (one - u[0]) + node(values, i + 1, j + 1, k) * u[0]
        c01 = node(values, i, j, k + 1) * (one - u[0]) + node(values, i + 1, j, k + 1) * u[0]
        c11 = node(values, i, j + 1, k + 1) * (one - u[0]) + node(values, i + 1, j + 1, k + 1) * u[0]
        c0 = c00 * (one - u[1]) + c10 * u[1]
        c1 = c01 * (one - u[1]) + c11 * u[1]
        return c0 * (one - u[2]) + c1 * u[2]

    @wp.func
    def node_q(values: wp.array3d(dtype=value_t), n: wp.vec3i, i: int, j: int, k: int):
        """(gx, gy, gz, value) at node (i, j, k): central differences, one-sided at the domain's ends (spacing 1:
        the denominators are the index distances, as x[i+1] - x[i-1] of the dense grid)."""
        i0 = wp.max(i - 1, 0)
        i1 = wp.min(i + 1, n[0] - 1)
        j0 = wp.max(j - 1, 0)
        j1 = wp.min(j + 1, n[1] - 1)
        k0 = wp.max(k - 1, 0)
        k1 = wp.min(k + 1, n[2] - 1)
        return vec4((node(values, i1, j, k) - node(values, i0, j, k)) / dtype(i1 - i0),
                    (node(values, i, j1, k) - node(values, i, j0, k)) / dtype(j1 - j0),
                    (node(values, i, j, k1) - node(values, i, j, k0)) / dtype(k1 - k0),
                    node(values, i, j, k))

    @wp.func
    def trilinear_q(values: wp.array3d(dtype=value_t), n: wp.vec3i, cell: wp.vec3i, u: vec3):
        """sample_funcs' trilinear over the 8 nodes' (gradient, value)."""
        i, j, k = cell[0], cell[1], cell[2]
        c00 = node_q(values, n, i, j, k) * (one - u[0]) + node_q(values, n, i + 1, j, k) * u[0]
        c10 = node_q(values, n, i, j + 1, k) * (one - u[0]) + node_q(values, n, i + 1, j + 1, k) * u[0]
        c01 = node_q(values, n, i, j, k + 1) * (one - u[0]) + node_q(values, n, i + 1, j, k + 1) * u[0]
        c11 = node_q(values, n, i, j + 1, k + 1) * (one - u[0]) + node_q(values, n, i + 1, j + 1, k + 1) * u[0]
        c0 = c00 * (one - u[1]) + c10 * u[1]
        c1 = c01 * (one - u[1]) + c11 * u[1]
        return c0 * (one - u[2]) + c1 * u[2]

    @wp.func
    def cell_shows(visible: wp.array3d(dtype=wp.uint8), grid: T.GridArg, cell: wp.vec3i):
        """False only where every tile holding one of the cell's 8 nodes is invisible (``visible``: per tile of
        the domain's tile grid, whose tile (0, 0, 0) holds node ``-grid.tile_base``)."""
        a0 = (cell[0] + grid.tile_base[0]) >> TILE_SHIFT
        b0 = (cell[1] + grid.tile_base[1]) >> TILE_SHIFT
        c0 = (cell[2] + grid.tile_base[2]) >> TILE_SHIFT
        if visible[a0, b0, c0] != wp.uint8(0):
            return True
        a1 = (cell[0] + 1 + grid.tile_base[0]) >> TILE_SHIFT
        b1 = (cell[1] + 1 + grid.tile_base[1]) >> TILE_SHIFT
        c1 = (cell[2] + 1 + grid.tile_base[2]) >> TILE_SHIFT
        found = bool(False)
        if a1 != a0 or b1 != b0 or c1 != c0:
            for a in range(a0, a1 + 1):
                for b in range(b0, b1 + 1):
                    for c in range(c0, c1 + 1):
                        if visible[a, b, c] != wp.uint8(0):
                            found = True
        return found

    return SimpleNamespace(node=node, trilinear=trilinear, node_q=node_q, trilinear_q=trilinear_q,
                           cell_shows=cell_shows)
