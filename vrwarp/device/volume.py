"""The volume on the render device: values, node coordinates, the rectilinear bucket tables, the
value range per cell and (when normals are needed) the node gradients (rendering model, sections 1-3).

Nothing here caches: :class:`vrwarp.device.cache.DeviceCache` keeps what these build.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import warp as wp

from ..errors import InputError
from ..kernels.empty_space import bucket_visibility_kernel, cell_range_kernel, cell_visibility_kernel
from ..kernels.gradient import half_nodes_kernel, max_norm_kernel, node_gradient_kernel
from ..kernels.interp import VALUE_TYPES, value_type_of
from ..kernels.types import cast_kernel, nonfinite_kernel, replace_nonfinite_kernel
from ..scene import Volume, is_device_array
from .precision import Precision, precision_of


BUCKETS_PER_NODE_MAX = 16  # bounds the rectilinear lookup table at 16 buckets (128 bytes) per node and axis


@dataclass(frozen=True)
class BucketTable:
    """O(1) exact cell lookup on one axis (rendering model §2), built in the device's precision.

    Uniform buckets over [x0, x_last]; a point's bucket is ``floor((v - x0) * inv_width)``
    clamped to [0, count - 1], computed on the host with the same float arithmetic as on
    the device. That map is monotonic in v, so the nodes of earlier buckets are all below
    v and those of later buckets all above: only the nodes in v's own bucket need a
    comparison. ``base[b]`` is the number of nodes in earlier buckets minus one and
    ``split[b]`` the bucket's node (+inf if none, or if it is the last node): the cell is
    ``base + (v >= split)``, at least 0. The count starts at the axis length over its smallest spacing
    and doubles (up to BUCKETS_PER_NODE_MAX per node) until no bucket holds two nodes; a
    bucket that still does is marked (``base = -2 - nodes before it``) and walked.
    """

    base: np.ndarray  # int32 per bucket
    split: np.ndarray  # per bucket, in the device precision
    inv_width: float  # as a value of the device precision
    worst_case: int  # most nodes in one bucket (1: every lookup is one comparison)
    cell_lo: np.ndarray  # per bucket: the first and last cell a point in it can be in
    cell_hi: np.ndarray


def bucket_table(coords: np.ndarray, precision: str = "float64") -> BucketTable:
    dt = precision_of(precision).np
    x = coords.astype(dt)
    n = x.size
    with np.errstate(over="ignore"):
        length = float(x[-1]) - float(x[0])
    smallest = float(np.min(np.diff(x.astype(np.float64))))
    cap = BUCKETS_PER_NODE_MAX * n
    if not math.isfinite(length):
        count = 1
    elif smallest <= 0:  # nodes that merged in this precision (check_precision refuses such renders)
        count = cap
    else:
        count = int(min(max(math.ceil(length / smallest), 1), cap))
    while True:
        inv = dt(count / length) if math.isfinite(length) and length > 0 else dt(0.0)
        with np.errstate(over="ignore", invalid="ignore"):
            f = (x - x[0]) * inv  # the device's arithmetic, in its precision
        b = np.clip(np.floor(np.nan_to_num(f, nan=0.0, posinf=count - 1)), 0, count - 1).astype(np.int64)
        per_bucket = np.bincount(b, minlength=count)
        if per_bucket.max() <= 1 or count >= cap or not np.isfinite(inv) or inv == 0:
            break
        count = min(2 * count, cap)
    before = np.searchsorted(b, np.arange(count), side="left")  # nodes in earlier buckets (b is sorted)
    base = (before - 1).astype(np.int64)
    first = np.minimum(before, n - 1)
    split = np.where((before < n) & (b[first] == np.arange(count)), x[first], dt(np.inf)).astype(dt)
    split[before == n - 1] = np.inf  # the last node's bucket: the last cell also takes x_last (rendering model §2)
    multi = per_bucket > 1
    base[multi] = -2 - before[multi]
    cell_lo = np.clip(before - 1, 0, max(n - 2, 0))
    cell_hi = np.clip(before - 1 + per_bucket, 0, max(n - 2, 0))
    return BucketTable(base=base.astype(np.int32), split=split, inv_width=float(inv),
                       worst_case=int(per_bucket.max()), cell_lo=cell_lo, cell_hi=cell_hi)


BUCKET_BOXES_PER_CELL_MAX = 8  # memory of the rectilinear empty-space pre-test, in uint8 per cell


def bucket_boxes(tables, cells_shape) -> tuple[tuple[int, ...], list[np.ndarray], list[np.ndarray]]:
    """Boxes of 2^shift buckets per axis for the rectilinear empty-space pre-test.

    Returns the shifts and, per axis, each box's first and last cell. Shifts grow (on the axis
    with the most boxes per cell) until there are at most BUCKET_BOXES_PER_CELL_MAX boxes a cell.
    """
    shifts = [0, 0, 0]
    counts = [t.base.size for t in tables]

    def boxes(a):
        return -(-counts[a] // (1 << shifts[a]))

    budget = max(BUCKET_BOXES_PER_CELL_MAX * int(np.prod(cells_shape)), 4096)
    while boxes(0) * boxes(1) * boxes(2) > budget:
        a = max(range(3), key=lambda a: boxes(a) / cells_shape[a])
        shifts[a] += 1
    lo, hi = [], []
    for a, t in enumerate(tables):
        first = np.arange(boxes(a)) << shifts[a]
        last = np.minimum(first + (1 << shifts[a]) - 1, counts[a] - 1)
        lo.append(t.cell_lo[first].astype(np.int32))
        hi.append(t.cell_hi[last].astype(np.int32))
    return tuple(shifts), lo, hi



@dataclass
class DeviceVolume:
    values: wp.array
    axes: tuple  # wp.array per axis: node coordinates
    buckets: tuple  # per axis: device array of (split, base) per bucket, and the BucketTable
    cells: tuple  # per axis: wp.array of vec2 (x[i], 1 / (x[i+1] - x[i])) per cell
    cell_min: wp.array  # per cell: its 8 nodes' value range, for empty-space skipping
    cell_max: wp.array
    nodes: wp.array | None = None  # vec4 per node: (gx, gy, gz, value), node gradients of rendering model §3
    gradients: wp.array | None = None  # vec3 view of nodes' gradient part
    # RenderSettings(gradient_storage="float16"): vec4h per node, (gx, gy, gz, 0) / gradient_scale
    nodes_half: wp.array | None = None
    gradient_scale: float = 1.0
    g_eps: float = 0.0
    version: int = 0  # Volume.version these were computed from
    visible: wp.array | None = None  # uint8 per cell, for the transfer function of visible_key
    visible_boxes: wp.array | None = None  # uint8 per bucket box (rectilinear), same key
    visible_key: tuple | None = None
    bucket_boxes: tuple | None = None  # rectilinear: (shifts, device arrays: per-axis first cells, then last cells)
    value_range: tuple | None = None  # (min, max) of the values, found when a blend mode asks
    value_type: str = ""  # values' type: "" (the precision's float) or an integer type (stored_value_type)
    shadow: wp.array | None = None  # per shadowed light, transmittance to it at every node (shadow_key's lights)
    shadow_key: tuple | None = None
    # brick leaping (driver/frame.py): whether frames of this volume compile process 1's brick walk in,
    # decided by its first frame that could leap (None: none yet)
    leap_variant: bool | None = None
    sparse: object | None = None  # a wp.Volume read in place: its device/sparse.py SparseTiles (else None)



def values_on(volume: Volume, p: Precision, device, keep_integers: bool = True) -> wp.array:
    """The volume's values as a contiguous array on ``device``, of the precision's float, or with
    ``keep_integers`` of ``volume.stored_type``; no copy when they already are."""
    dtype = p.dtype
    src = volume.values
    kept = volume.stored_type if keep_integers else ""
    if kept and not is_device_array(src):
        return wp.array(np.ascontiguousarray(src), dtype=VALUE_TYPES[kept], device=device)
    if not is_device_array(src):
        return wp.array(np.ascontiguousarray(src, dtype=p.np), dtype=dtype, device=device)
    if str(src.device) != str(device):
        src = wp.clone(src, device=device)
    if src.dtype != dtype or not src.is_contiguous:
        out = wp.empty(src.shape, dtype=dtype, device=device)
        wp.launch(cast_kernel(src.dtype, dtype), dim=src.shape, inputs=[src], outputs=[out], device=device)
        src = out
    count = wp.zeros(1, dtype=wp.int32, device=device)
    first = wp.full(1, 2**31 - 1, dtype=wp.int32, device=device)
    wp.launch(nonfinite_kernel(dtype), dim=src.shape, inputs=[src], outputs=[count, first], device=device)
    n = int(count.numpy()[0])
    if n:
        if volume.nonfinite is None:
            idx = np.unravel_index(int(first.numpy()[0]), volume.shape)
            raise InputError(f"Volume.values: {n} non-finite value(s) (NaN/Inf); first at index "
                             f"[{idx[0]}, {idx[1]}, {idx[2]}]; pass nonfinite=<value> to replace them")
        out = wp.empty(src.shape, dtype=dtype, device=device)
        wp.launch(replace_nonfinite_kernel(dtype), dim=src.shape, inputs=[src, dtype(volume.nonfinite)],
                  outputs=[out], device=device)
        src = out
    return src



def lookup_arrays(volume: Volume, p: Precision, device) -> tuple:
    """(axes, bucket tables, buckets, cells) of ``volume`` on ``device``: node coordinates, the O(1) cell lookup
    per axis (one record per bucket: (split, base); base as a float is exact, axes have < 2^24 nodes) and
    each cell's (x[i], 1 / width)."""
    dt, dtype = p.np, p.dtype
    axes = tuple(wp.array(a.astype(dt), dtype=dtype, device=device) for a in volume.axes())
    tables = [bucket_table(a, p.name) for a in volume.axes()]
    vec2 = wp.types.vector(2, dtype)
    buckets = tuple((wp.array(np.stack([t.split, t.base.astype(dt)], axis=1), dtype=vec2, device=device), t)
                    for t in tables)
    cells = tuple(wp.array(np.stack([a[:-1], 1.0 / np.diff(a)], axis=1).astype(dt), dtype=vec2, device=device)
                  for a in volume.axes())
    return axes, tables, buckets, cells


def build_device_volume(volume: Volume, p: Precision, device, keep_integers: bool = True) -> DeviceVolume:
    """Values, axes, bucket tables and cell value ranges of ``volume`` on ``device`` (no gradients yet);
    integer values keep their type with ``keep_integers`` (``volume.stored_type``)."""
    dt, dtype = p.np, p.dtype
    values = values_on(volume, p, device, keep_integers)
    value_type = value_type_of(values)
    cell_shape = tuple(n - 1 for n in volume.shape)
    cell_min = wp.empty(cell_shape, dtype=dtype, device=device)
    cell_max = wp.empty(cell_shape, dtype=dtype, device=device)
    wp.launch(cell_range_kernel(dtype, value_type), dim=cell_shape, inputs=[values], outputs=[cell_min, cell_max],
              device=device)
    axes, tables, buckets, cells = lookup_arrays(volume, p, device)
    boxes = None
    if volume.grid.kind.value != "uniform":
        shifts, lo, hi = bucket_boxes(tables, [n - 1 for n in volume.shape])
        boxes = (shifts, [wp.array(a, dtype=wp.int32, device=device) for a in lo + hi])
    return DeviceVolume(values=values, axes=axes, buckets=buckets, cells=cells, bucket_boxes=boxes,
                        cell_min=cell_min, cell_max=cell_max, version=volume.version, value_type=value_type)


HALF_TOP_EXPONENT = 15  # float16 node gradients: the largest component is stored below 2^15 (float16 max: 65504)


def add_node_gradients(dv: DeviceVolume, volume: Volume, p: Precision, device, storage: str = "exact") -> None:
    """The node gradients of rendering model §3 beside the values (one vec4 per node) and g_eps from their
    largest norm; ``storage="float16"`` (RenderSettings.gradient_storage) keeps them as vec4h instead, over a
    power-of-two scale (``dv.gradient_scale``), and the full-precision ones only if they were there already."""
    dtype, T = p.dtype, p.T
    nodes = dv.nodes
    if nodes is None:
        nodes = wp.empty(volume.shape, dtype=T.vec4, device=device)
        wp.launch(node_gradient_kernel(dtype, dv.value_type), dim=volume.shape, inputs=[dv.values, *dv.axes], outputs=[nodes],
                  device=device)
        grads = wp.array(ptr=nodes.ptr, dtype=T.vec3, shape=nodes.shape, strides=nodes.strides, device=device)
        max_sq = wp.zeros(1, dtype=wp.float64, device=device)
        wp.launch(max_norm_kernel(dtype), dim=volume.shape, inputs=[grads], outputs=[max_sq], device=device)
        dv.g_eps = 1e-6 * math.sqrt(float(max_sq.numpy()[0]))
        if storage == "exact":
            dv.nodes, dv.gradients = nodes, grads
    if storage == "float16" and dv.nodes_half is None:
        largest = dv.g_eps / 1e-6  # the largest norm bounds every component
        # a power of two: scaling back is exact, and the largest component lands in [2^14, 2^15)
        scale = 2.0 ** (math.frexp(largest)[1] - HALF_TOP_EXPONENT) if largest > 0 else 1.0
        half = wp.empty(volume.shape, dtype=wp.vec4h, device=device)
        wp.launch(half_nodes_kernel(dtype), dim=volume.shape, inputs=[nodes, dtype(1.0 / scale)], outputs=[half],
                  device=device)
        dv.nodes_half, dv.gradient_scale = half, scale


def visibility_key(tf) -> tuple:
    """What the per-cell visibility depends on: the opacity knots and how they are read."""
    return (tf.interpolation, tf.scale, tf.opacity_positions.tobytes(), tf.opacities.tobytes())


def shadow_axes(volume: Volume, multiple: int) -> tuple:
    """The shadow volume's node coordinates per axis: every data cell cut into ``multiple`` equal parts."""
    out = []
    for x in volume.axes():
        x = np.asarray(x, dtype=np.float64)
        if multiple == 1 or x.size == 1:
            out.append(x)
            continue
        t = np.arange(multiple) / multiple
        fine = (x[:-1, None] + (x[1:] - x[:-1])[:, None] * t[None, :]).reshape(-1)
        out.append(np.append(fine, x[-1]))
    return tuple(out)


def build_shadows(dv: DeviceVolume, volume: Volume, grid_arg, tf_arg, lights: list, ref_length_world: float,
                  step: float, multiple: int, p: Precision, device, directional: str = "march",
                  visible: wp.array | None = None) -> wp.array:
    """(lights, nx, ny, nz): each shadowed light's transmittance from every node (kernels.shadows), marched
    in steps of at most ``step * ref_length_world`` (RenderSettings.shadow_step).

    ``directional``: how directional lights' layers are filled, "march" (from every node) or "sweep"
    (the sheared sweep, device/shadow_sweep.py; RenderSettings.shadow_method). ``visible``: the cells' visibility
    under ``tf_arg`` (``build_visibility``'s; None: none, as where an axis has a single node)."""
    from ..kernels.keys import GRID_UNIFORM, GRID_RECTILINEAR_TABLE
    from ..kernels import shadows as K
    from .shadow_sweep import sheared_sweep

    if directional not in ("march", "sweep"):
        raise ValueError(f"build_shadows: directional must be 'march' or 'sweep', got {directional!r}")
    T = p.T
    m = np.asarray(volume.world_from_grid, dtype=np.float64)
    inv = np.linalg.inv(m)
    kind = GRID_UNIFORM if volume.grid.kind.value == "uniform" else GRID_RECTILINEAR_TABLE
    host_axes = shadow_axes(volume, multiple)
    axes = [wp.array(a.astype(p.np), dtype=T.dtype, device=device) for a in host_axes]
    shape = tuple(a.shape[0] for a in axes)
    out = wp.empty((len(lights), *shape), dtype=T.dtype, device=device)
    step_world, inv_ref = float(step * ref_length_world), float(1.0 / ref_length_world)
    # the samples of the march skip the cells the TF leaves empty (their factor is exactly 1)
    if visible is None:  # a single node on an axis: no cells there
        visible = wp.ones(tuple(max(c, 1) for c in dv.cell_min.shape), dtype=wp.uint8, device=device)
    for layer, light in enumerate(lights):
        point = hasattr(light, "position")
        to_light = np.zeros(3) if point else -np.asarray(light.direction, dtype=np.float64)
        if not point and directional == "sweep" and min(shape) > 1:
            sheared_sweep(dv.values, visible, grid_arg, tf_arg, host_axes, axes, inv[:3, :3] @ to_light, step_world,
                            inv_ref, kind, p.T, device, layer, out)
            continue
        pos = np.asarray(light.position, dtype=np.float64) if point else np.zeros(3)
        wp.launch(K.shadow_kernel(T.dtype, kind, dv.value_type), dim=shape,
                  inputs=[grid_arg, dv.values, visible, tf_arg, *axes, T.mat33(*m[:3, :3].reshape(-1)),
                          T.vec3(*m[:3, 3]), T.mat33(*inv[:3, :3].reshape(-1)), T.vec3(*to_light), T.vec3(*pos), int(point),
                          step_world, inv_ref, layer],
                  outputs=[out], device=device)
    return out


def build_visibility(dv: DeviceVolume, tf_arg, p: Precision, device) -> tuple:
    """(per cell, per bucket box) uint8: 1 where the TF's opacity is above 0 somewhere on the value range.

    The bucket boxes (rectilinear grids only; else None) give a cheap conservative test before the
    exact cell lookup. New arrays each time: renders in flight keep theirs.
    """
    visible = wp.empty(dv.cell_min.shape, dtype=wp.uint8, device=device)
    wp.launch(cell_visibility_kernel(p.dtype), dim=dv.cell_min.shape, inputs=[tf_arg, dv.cell_min, dv.cell_max],
              outputs=[visible], device=device)
    boxes = None
    if dv.bucket_boxes is not None:
        shifts, ranges = dv.bucket_boxes
        boxes = wp.empty(tuple(a.shape[0] for a in ranges[:3]), dtype=wp.uint8, device=device)
        wp.launch(bucket_visibility_kernel(), dim=boxes.shape, inputs=[visible, *ranges], outputs=[boxes],
                  device=device)
    return visible, boxes
