"""Device-side arguments: scene dataclasses -> Warp arrays and argument structs.

The volume's values and node gradients live on the render device and are
cached per (Volume object, precision, device); gradients are computed only
when a render first needs normals.
"""

from __future__ import annotations

import math
import os
import sys
import threading
import weakref
from dataclasses import dataclass

import numpy as np
import warp as wp

from .kernels.p2_samples import bucket_visibility_kernel, cell_range_kernel, cell_visibility_kernel
from .kernels.p3_gradient import max_norm_kernel, node_gradient_kernel
from .kernels.types import cast_kernel, nonfinite_kernel, replace_nonfinite_kernel
from .kernels.types import DTYPES, types_for
from .errors import InputError
from .scene import Camera, Material, TransferFunction, Volume, is_device_array

_init_lock = threading.Lock()
_initialized = False


def ensure_warp() -> None:
    """Initialise Warp once, quietly unless VRWARP_VERBOSE is set."""
    global _initialized
    if _initialized:
        return
    with _init_lock:
        if not _initialized:
            if os.environ.get("VRWARP_VERBOSE"):
                wp.init()
            else:
                wp.config.log_level = wp.LOG_WARNING
                _init_filtering_stderr()
            _initialized = True


def _init_filtering_stderr() -> None:
    """wp.init(), dropping the native "no CUDA driver" notice a CPU-only machine prints on every run."""
    import tempfile

    sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:  # no usable fd 2 (embedded interpreters): nothing to filter
        wp.init()
        return
    with tempfile.TemporaryFile() as captured:
        os.dup2(captured.fileno(), 2)
        try:
            wp.init()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        captured.seek(0)
        text = captured.read().decode(errors="replace")
    kept = [line for line in text.splitlines(keepends=True) if "Could not find or load the NVIDIA CUDA driver" not in line]
    if kept:
        sys.stderr.write("".join(kept))


def np_dtype(precision: str):
    return np.float32 if precision == "float32" else np.float64


# ----------------------------------------------------------------------------- volume


BUCKETS_PER_NODE_MAX = 16  # bounds the rectilinear lookup table at 16 buckets (128 bytes) per node and axis


@dataclass(frozen=True)
class BucketTable:
    """O(1) exact cell lookup on one axis (SPEC 2), built in the device's precision.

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
    dt = np_dtype(precision)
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
    split[before == n - 1] = np.inf  # the last node's bucket: the last cell also takes x_last (SPEC 2)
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


def bucket_walk_worst_case(coords: np.ndarray, precision: str = "float64") -> int:
    """The most nodes in one bucket of this axis's table: comparisons of the worst lookup."""
    return bucket_table(coords, precision).worst_case


@dataclass
class DeviceVolume:
    values: wp.array
    axes: tuple  # wp.array per axis: node coordinates
    buckets: tuple  # per axis: device array of (split, base) per bucket, and the BucketTable
    cells: tuple  # per axis: wp.array of vec2 (x[i], 1 / (x[i+1] - x[i])) per cell
    cell_min: wp.array  # per cell: its 8 nodes' value range, for empty-space skipping
    cell_max: wp.array
    nodes: wp.array | None = None  # vec4 per node: (gx, gy, gz, value), node gradients of SPEC 3
    gradients: wp.array | None = None  # vec3 view of nodes' gradient part
    g_eps: float = 0.0
    version: int = 0  # Volume.version these were computed from
    visible: wp.array | None = None  # uint8 per cell, for the transfer function of visible_key
    visible_boxes: wp.array | None = None  # uint8 per bucket box (rectilinear), same key
    visible_key: tuple | None = None
    bucket_boxes: tuple | None = None  # rectilinear: (shifts, device arrays: per-axis first cells, then last cells)


_volume_cache: "weakref.WeakKeyDictionary[Volume, dict]" = weakref.WeakKeyDictionary()
_volume_lock = threading.Lock()


def _values_on(volume: Volume, precision: str, device) -> wp.array:
    """The volume's values as a contiguous ``precision`` array on ``device``; no copy when they already are."""
    dtype = DTYPES[precision]
    src = volume.values
    if not is_device_array(src):
        return wp.array(np.ascontiguousarray(src, dtype=np_dtype(precision)), dtype=dtype, device=device)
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


def device_volume(volume: Volume, precision: str, device: str, need_gradients: bool) -> DeviceVolume:
    """Values (and node gradients when asked) of ``volume`` on ``device``, cached per object and version."""
    key = (precision, str(device))
    with _volume_lock:
        per_volume = _volume_cache.setdefault(volume, {})
        dv = per_volume.get(key)
        if dv is not None and dv.version != volume.version:
            dv = None
        if dv is None:
            dt = np_dtype(precision)
            values = _values_on(volume, precision, device)
            axes = tuple(wp.array(a.astype(dt), dtype=DTYPES[precision], device=device) for a in volume.axes())
            cells = tuple(n - 1 for n in volume.shape)
            cell_min = wp.empty(cells, dtype=DTYPES[precision], device=device)
            cell_max = wp.empty(cells, dtype=DTYPES[precision], device=device)
            wp.launch(cell_range_kernel(DTYPES[precision]), dim=cells, inputs=[values],
                      outputs=[cell_min, cell_max], device=device)
            tables = [bucket_table(a, precision) for a in volume.axes()]
            vec2 = wp.types.vector(2, DTYPES[precision])
            # one record per bucket: (split, base); base as a float is exact (axes have < 2^24 nodes)
            buckets = tuple((wp.array(np.stack([t.split, t.base.astype(dt)], axis=1), dtype=vec2, device=device), t)
                            for t in tables)
            cells = tuple(wp.array(np.stack([a[:-1], 1.0 / np.diff(a)], axis=1).astype(dt), dtype=vec2, device=device)
                          for a in volume.axes())
            boxes = None
            if volume.grid.kind.value != "uniform":
                shifts, lo, hi = bucket_boxes(tables, [n - 1 for n in volume.shape])
                boxes = (shifts, [wp.array(a, dtype=wp.int32, device=device) for a in lo + hi])
            dv = per_volume[key] = DeviceVolume(values=values, axes=axes, buckets=buckets, cells=cells,
                                                bucket_boxes=boxes,
                                                cell_min=cell_min, cell_max=cell_max, version=volume.version)
        if need_gradients and dv.gradients is None:
            dtype = DTYPES[precision]
            T = types_for(dtype)
            nodes = wp.empty(volume.shape, dtype=T.vec4, device=device)
            wp.launch(node_gradient_kernel(dtype), dim=volume.shape, inputs=[dv.values, *dv.axes],
                      outputs=[nodes], device=device)
            grads = wp.array(ptr=nodes.ptr, dtype=T.vec3, shape=nodes.shape, strides=nodes.strides, device=device)
            max_sq = wp.zeros(1, dtype=wp.float64, device=device)
            wp.launch(max_norm_kernel(dtype), dim=volume.shape, inputs=[grads], outputs=[max_sq], device=device)
            dv.g_eps = 1e-6 * math.sqrt(float(max_sq.numpy()[0]))
            dv.nodes, dv.gradients = nodes, grads
        return dv


def cell_visibility(dv: DeviceVolume, tf: TransferFunction, tf_arg, precision: str, device) -> tuple:
    """(per cell, per bucket box) uint8: 1 where the TF's opacity is above 0 somewhere on the value range.

    The bucket boxes (rectilinear grids only; else None) give a cheap conservative test
    before the exact cell lookup. Rebuilt only when the opacity knots change (new arrays
    each time: renders in flight keep theirs).
    """
    key = (tf.interpolation, tf.scale, tf.opacity_positions.tobytes(), tf.opacities.tobytes())
    with _volume_lock:
        if dv.visible_key != key:
            visible = wp.empty(dv.cell_min.shape, dtype=wp.uint8, device=device)
            wp.launch(cell_visibility_kernel(DTYPES[precision]), dim=dv.cell_min.shape,
                      inputs=[tf_arg, dv.cell_min, dv.cell_max], outputs=[visible], device=device)
            boxes = None
            if dv.bucket_boxes is not None:
                shifts, ranges = dv.bucket_boxes
                boxes = wp.empty(tuple(a.shape[0] for a in ranges[:3]), dtype=wp.uint8, device=device)
                wp.launch(bucket_visibility_kernel(), dim=boxes.shape, inputs=[visible, *ranges], outputs=[boxes],
                          device=device)
            dv.visible, dv.visible_boxes, dv.visible_key = visible, boxes, key
        return dv.visible, dv.visible_boxes


_dummy_cache: dict = {}


def dummy_nodes(precision: str, device: str) -> wp.array:
    """A 1-node (gradient, value) volume for variants that never read it."""
    key = (precision, str(device))
    if key not in _dummy_cache:
        _dummy_cache[key] = wp.zeros((1, 1, 1), dtype=types_for(DTYPES[precision]).vec4, device=device)
    return _dummy_cache[key]


def dummy_visibility(device: str) -> wp.array:
    """A 1-cell visibility grid for variants that do not skip empty space (never read)."""
    key = ("visibility", str(device))
    if key not in _dummy_cache:
        _dummy_cache[key] = wp.ones((1, 1, 1), dtype=wp.uint8, device=device)
    return _dummy_cache[key]


# ----------------------------------------------------------------------------- structs


def search_step(n: int) -> int:
    """First step of the binary search over n sorted coordinates: the largest power of two <= n - 2."""
    return 1 << (n - 2).bit_length() - 1 if n > 2 else 0


def grid_arg(volume: Volume, dv: DeviceVolume, precision: str):
    T = types_for(DTYPES[precision])
    lo, hi = volume.bounds()
    g = T.GridArg()
    g.lo = T.vec3(*lo)
    g.hi = T.vec3(*hi)
    spacing = getattr(volume.grid, "spacing", (1.0, 1.0, 1.0))
    g.inv_spacing = T.vec3(*(1.0 / s for s in spacing))
    g.node_count = wp.vec3i(*volume.shape)
    g.x, g.y, g.z = dv.axes
    g.x_bucket, g.y_bucket, g.z_bucket = (b[0] for b in dv.buckets)
    g.x_cell, g.y_cell, g.z_cell = dv.cells
    g.bucket_inv_width = T.vec3(*(b[1].inv_width for b in dv.buckets))
    g.bucket_count = wp.vec3i(*(b[0].shape[0] for b in dv.buckets))
    g.bucket_shift = wp.vec3i(*(dv.bucket_boxes[0] if dv.bucket_boxes is not None else (0, 0, 0)))
    g.bucket_visible = dummy_visibility(dv.values.device)
    g.search_step = wp.vec3i(*(search_step(n) for n in volume.shape))
    return g


_arg_lock = threading.Lock()
_transfer_args: "weakref.WeakKeyDictionary[TransferFunction, dict]" = weakref.WeakKeyDictionary()
_lights_args: dict = {}  # (kinds and lights, precision, device) -> LightsArg; lights are frozen values
_LIGHTS_ARGS_MAX = 32


def transfer_arg(tf: TransferFunction, precision: str, device: str):
    """The TF's device struct, built once per TransferFunction object, precision and device."""
    with _arg_lock:
        per_tf = _transfer_args.setdefault(tf, {})
        key = (precision, str(device))
        if key not in per_tf:
            per_tf[key] = _transfer_arg(tf, precision, device)
        return per_tf[key]


def _inverse_widths(x: np.ndarray, dt) -> np.ndarray:
    """1 / (x[i+1] - x[i]) per knot interval, in float64 then rounded; 0 where it is not a finite normal
    number in ``dt`` (the kernel then divides). One entry for a single knot."""
    if x.size < 2:
        return np.ones(1, dtype=dt)
    with np.errstate(over="ignore", divide="ignore"):
        inv = (1.0 / np.diff(x.astype(dt).astype(np.float64))).astype(dt)
    inv[~(np.isfinite(inv) & (inv >= np.finfo(dt).tiny))] = 0
    return inv


def _transfer_arg(tf: TransferFunction, precision: str, device: str):
    T = types_for(DTYPES[precision])
    dt = np_dtype(precision)
    a = T.TransferArg()
    a.opacity_x = wp.array(tf.opacity_positions.astype(dt), dtype=T.dtype, device=device)
    a.opacity_a = wp.array(tf.opacities.astype(dt), dtype=T.dtype, device=device)
    a.constant = 1 if tf.interpolation == "constant" else 0
    a.opacity_step = search_step(tf.opacity_positions.size)
    a.opacity_inv_width = wp.array(_inverse_widths(tf.opacity_positions, dt), dtype=T.dtype, device=device)
    a.log10 = 1 if tf.scale == "log10" else 0
    x, rgb, opacity, transparency = _merged_knots(tf, dt)
    a.merged_x = wp.array(x, dtype=T.dtype, device=device)
    a.merged_inv_width = wp.array(_inverse_widths(x, dt), dtype=T.dtype, device=device)
    a.merged_rgb = wp.array(rgb, dtype=T.vec3, device=device)
    a.merged_a = wp.array(opacity, dtype=T.dtype, device=device)
    a.merged_t = wp.array(transparency, dtype=T.dtype, device=device)
    a.merged_step = search_step(x.size)
    return a


def _merged_knots(tf: TransferFunction, dt) -> tuple:
    """The colour and opacity knots merged: (positions, colours, opacities, 1 - opacities) at every knot
    of either list, positions rounded to ``dt`` as the kernel's, values formed in float64 on those
    rounded knots and then rounded. Between merged knots each function is linear (or constant)."""
    cx = tf.color_positions.astype(dt).astype(np.float64)
    ox = tf.opacity_positions.astype(dt).astype(np.float64)
    x = np.unique(np.concatenate([cx, ox]).astype(dt)).astype(np.float64)

    def at(knots, values):
        if tf.interpolation == "constant" or knots.size == 1:
            return values[np.clip(np.searchsorted(knots, x, side="right") - 1, 0, knots.size - 1)]
        i = np.clip(np.searchsorted(knots, x, side="right") - 1, 0, knots.size - 2)
        num, den = x - knots[i], knots[i + 1] - knots[i]
        wide = ~(np.isfinite(num) & np.isfinite(den))  # knots near the float range's ends: halved first
        num[wide] = x[wide] * 0.5 - knots[i][wide] * 0.5
        den[wide] = knots[i + 1][wide] * 0.5 - knots[i][wide] * 0.5
        w = np.clip(num / den, 0.0, 1.0)  # (np.interp's slope form overflows for subnormal knot gaps)
        if values.ndim > 1:
            w = w[:, None]
        return values[i] * (1.0 - w) + values[i + 1] * w

    opacities = np.asarray(tf.opacities, dtype=np.float64)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        out = (x, at(cx, np.asarray(tf.colors, dtype=np.float64)), at(ox, opacities), at(ox, 1.0 - opacities))
    return tuple(np.ascontiguousarray(v.astype(dt)) for v in out)


def _arr(values, n_cols: int, dtype, vec, device):
    """A device array with at least one row (absent kinds are compiled out, never read)."""
    arr = np.asarray(values, dtype=np.float64).reshape(-1, n_cols) if len(values) else np.zeros((1, n_cols))
    if n_cols == 1:
        return wp.array(arr[:, 0], dtype=dtype, device=device)
    return wp.array(arr, dtype=vec, device=device)


def lights_arg(active: dict, precision: str, device: str):
    """The lights' device struct, built once per set of light values (lights are frozen dataclasses)."""
    key = (tuple((kind, tuple(ls)) for kind, ls in sorted(active.items())), precision, str(device))
    try:
        hash(key)
    except TypeError:  # a light built around an unhashable value: no caching
        return _lights_arg(active, precision, device)
    with _arg_lock:
        arg = _lights_args.get(key)
        if arg is None:
            if len(_lights_args) >= _LIGHTS_ARGS_MAX:
                _lights_args.pop(next(iter(_lights_args)))
            arg = _lights_args[key] = _lights_arg(active, precision, device)
        return arg


def _lights_arg(active: dict, precision: str, device: str):
    T = types_for(DTYPES[precision])
    dt, vec = T.dtype, T.vec3
    a = T.LightsArg()
    amb = np.zeros(3)
    for light in active["ambient"]:
        amb += light.strength
    a.ambient_e = vec(*amb)

    d = active["directional"]
    a.dir_count = len(d)
    a.dir_to_light = _arr([-np.asarray(l.direction) for l in d], 3, dt, vec, device)
    a.dir_e = _arr([l.strength for l in d], 3, dt, vec, device)
    a.dir_kd = _arr([l.diffuse for l in d], 1, dt, vec, device)
    a.dir_ks = _arr([l.specular for l in d], 1, dt, vec, device)

    for kind, prefix in (("point", "point"), ("spot", "spot")):
        ls = active[kind]
        setattr(a, f"{prefix}_count", len(ls))
        setattr(a, f"{prefix}_pos", _arr([l.position for l in ls], 3, dt, vec, device))
        setattr(a, f"{prefix}_e", _arr([l.strength for l in ls], 3, dt, vec, device))
        setattr(a, f"{prefix}_rmin", _arr([max(l.radius, 1e-6) for l in ls], 1, dt, vec, device))
        setattr(a, f"{prefix}_kd", _arr([l.diffuse for l in ls], 1, dt, vec, device))
        setattr(a, f"{prefix}_ks", _arr([l.specular for l in ls], 1, dt, vec, device))
    s = active["spot"]
    a.spot_axis = _arr([l.axis for l in s], 3, dt, vec, device)
    a.spot_cone = _arr([math.radians(l.cone_angle) for l in s], 1, dt, vec, device)
    a.spot_softness = _arr([l.softness for l in s], 1, dt, vec, device)
    # cosines of the cone and inner-cone angles as the kernel forms them (in its precision)
    p = np_dtype(precision)
    cones = np.asarray([math.radians(l.cone_angle) for l in s], dtype=p)
    inner = cones * (p(1.0) - np.asarray([l.softness for l in s], dtype=p))
    a.spot_cos_cone = _arr(np.cos(cones.astype(np.float64)), 1, dt, vec, device)
    a.spot_cos_inner = _arr(np.cos(inner.astype(np.float64)), 1, dt, vec, device)
    a.spot_focus = _arr([l.focus for l in s], 1, dt, vec, device)
    a.spot_tint = _arr([l.focus_tint for l in s], 3, dt, vec, device)
    return a


def shade_arg(material: Material, volume: Volume, g_eps: float, eps_t: float, precision: str):
    T = types_for(DTYPES[precision])
    s = T.ShadeArg()
    s.ka, s.kd, s.ks, s.shininess = (T.dtype(v) for v in (material.ka, material.kd, material.ks, material.shininess))
    n = material.shininess
    s.shininess_int = int(n) if n == int(n) and 0 <= n <= 1024 else -1
    normal_from_grid = np.linalg.inv(volume.world_from_grid[:3, :3]).T
    s.normal_from_grid = T.mat33(*normal_from_grid.reshape(-1))
    c = normal_from_grid[0, 0]
    s.normal_map_scalar = 1 if c > 0 and np.array_equal(normal_from_grid, c * np.eye(3)) else 0
    s.g_eps = T.dtype(g_eps)
    s.g_eps_sq = T.dtype(g_eps * g_eps)
    s.eps_t = T.dtype(eps_t)
    return s


def view_arg(camera: Camera, volume: Volume, width: int, height: int, t_near: float, dt: float,
             plane_count: int, ref_length_world: float, precision: str):
    T = types_for(DTYPES[precision])
    eye, right, up, forward = camera.basis()
    hap, vap = camera.conformed_apertures(width, height)
    grid_from_world = np.linalg.inv(volume.world_from_grid)
    v = T.ViewArg()
    v.eye, v.right, v.up, v.forward = (T.vec3(*a) for a in (eye, right, up, forward))
    v.half_aperture = wp.types.vector(2, T.dtype)(hap / 2.0, vap / 2.0)
    v.aperture_offset = wp.types.vector(2, T.dtype)(camera.horizontal_aperture_offset,
                                                    camera.vertical_aperture_offset)
    v.focal_length = T.dtype(camera.focal_length)
    v.orthographic = 1 if camera.projection == "orthographic" else 0
    v.width, v.height = width, height
    v.grid_from_world = T.mat33(*grid_from_world[:3, :3].reshape(-1))
    v.grid_from_world_t = T.vec3(*grid_from_world[:3, 3])
    v.t_near = T.dtype(t_near)
    v.dt = T.dtype(dt)
    v.plane_count = plane_count
    v.inv_ref_length = T.dtype(1.0 / ref_length_world)
    return v
