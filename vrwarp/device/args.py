"""Argument structs: scene dataclasses -> the kernels' Warp structs, in one precision.

Pure builders (nothing cached here: :class:`vrwarp.device.cache.DeviceCache` keeps them).
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from ..kernels.preintegrate import SERIES_BELOW
from ..kernels.shading_table import build_table_kernel
from ..scene import Camera, Material, TransferFunction, Volume
from .precision import Precision
from .volume import DeviceVolume


def search_step(n: int) -> int:
    """First step of the binary search over n sorted coordinates: the largest power of two <= n - 2."""
    return 1 << (n - 2).bit_length() - 1 if n > 2 else 0


def grid_arg(volume: Volume, dv: DeviceVolume, p: Precision, no_boxes):
    """The grid's struct; ``no_boxes``: the 1-cell visibility array standing in for absent bucket boxes."""
    T = p.T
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
    g.bucket_visible = no_boxes
    g.brick_visible = no_boxes  # a frame that leaps empty bricks sets its own (driver/frame.py)
    g.cell_visible = no_boxes
    g.leap = 0
    g.gradient_scale = T.dtype(1.0)  # a frame of float16 node gradients sets the volume's (driver/frame.py)
    g.search_step = wp.vec3i(*(search_step(n) for n in volume.shape))
    g.tile_base = wp.vec3i(*(dv.sparse.tile_base if dv.sparse is not None else (0, 0, 0)))
    return g



def _inverse_widths(x: np.ndarray, dt) -> np.ndarray:
    """1 / (x[i+1] - x[i]) per knot interval, in float64 then rounded; 0 where it is not a finite normal
    number in ``dt`` (the kernel then divides). One entry for a single knot."""
    if x.size < 2:
        return np.ones(1, dtype=dt)
    with np.errstate(over="ignore", divide="ignore"):
        inv = (1.0 / np.diff(x.astype(dt).astype(np.float64))).astype(dt)
    inv[~(np.isfinite(inv) & (inv >= np.finfo(dt).tiny))] = 0
    return inv


TABLE_LN_FLOOR = -100.0  # ln(1 - a) of a baked table where a = 1: transparency e^-100, opaque in effect


def transfer_table(tf: TransferFunction, entries: int) -> dict:
    """RenderSettings.transfer_table: colour, opacity and ln(1 - a) at ``entries`` evenly spaced lookup
    positions over the knots' range (float64; rendering model §4's function, exactly, at each entry).
    Between entries the kernel interpolates linearly: exact where the function is, except in the
    intervals holding a knot (or a constant TF's step), which it smooths."""
    x, rgb, a, t = merged_knots(tf, np.float64)
    lo, hi = float(x[0]), float(x[-1])
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):  # one knot position: a unit range around it
        lo, hi = (lo - 0.5, lo + 0.5) if math.isfinite(lo) else (-0.5, 0.5)
    pos = np.linspace(lo, hi, entries)
    if tf.interpolation == "constant" or x.size == 1:
        i = np.clip(np.searchsorted(x, pos, side="right") - 1, 0, x.size - 1)
        rgb_t, a_t, t_t = rgb[i], a[i], t[i]
    else:
        rgb_t = np.stack([np.interp(pos, x, rgb[:, ch]) for ch in range(3)], axis=1)
        a_t, t_t = np.interp(pos, x, a), np.interp(pos, x, t)
    with np.errstate(divide="ignore"):
        # ln(1 - a) from 1 - a itself near a = 1 (formed in float64 at the knots), log1p elsewhere
        lt = np.where(a_t > 0.5, np.log(np.maximum(t_t, 0.0)), np.log1p(-np.minimum(a_t, 0.5)))
    lt = np.maximum(lt, TABLE_LN_FLOOR)
    return {"lo": lo, "inv_h": (entries - 1) / (hi - lo), "rgba": np.column_stack([rgb_t, a_t]), "lt": lt}


def transfer_arg(tf: TransferFunction, p: Precision, device, table_entries: int | None = None):
    """The TF's device struct (knots rounded to the precision; merged colour/opacity knots); with
    ``table_entries`` its baked table too (:func:`transfer_table`)."""
    T, dt = p.T, p.np
    a = T.TransferArg()
    a.opacity_x = wp.array(tf.opacity_positions.astype(dt), dtype=T.dtype, device=device)
    a.opacity_a = wp.array(tf.opacities.astype(dt), dtype=T.dtype, device=device)
    a.constant = 1 if tf.interpolation == "constant" else 0
    a.opacity_step = search_step(tf.opacity_positions.size)
    a.opacity_inv_width = wp.array(_inverse_widths(tf.opacity_positions, dt), dtype=T.dtype, device=device)
    a.log10 = 1 if tf.scale == "log10" else 0
    x, rgb, opacity, transparency = merged_knots(tf, dt)
    a.merged_x = wp.array(x, dtype=T.dtype, device=device)
    a.merged_inv_width = wp.array(_inverse_widths(x, dt), dtype=T.dtype, device=device)
    a.merged_rgb = wp.array(rgb, dtype=T.vec3, device=device)
    a.merged_a = wp.array(opacity, dtype=T.dtype, device=device)
    a.merged_t = wp.array(transparency, dtype=T.dtype, device=device)
    a.merged_step = search_step(x.size)
    pre = preintegration_tables(x, rgb, transparency, tf.interpolation == "constant")
    a.pre_x, a.pre_u, a.pre_lu, a.pre_k0, a.pre_opaque = (wp.array(v, device=device) for v in
                                                          (pre["x"], pre["u"], pre["lu"], pre["k0"], pre["opaque"]))
    a.pre_rgb, a.pre_kc = (wp.array(pre[k], dtype=wp.vec3d, device=device) for k in ("rgb", "kc"))
    a.pre_inv_w = wp.array(_inverse_widths(pre["x"], np.float64), dtype=wp.float64, device=device)
    gx = getattr(tf, "gradient_opacity_positions", None)
    gg = getattr(tf, "gradient_opacities", None)
    gx = np.zeros(1) if gx is None else np.asarray(gx, dtype=np.float64)
    gg = np.ones(1) if gg is None else np.asarray(gg, dtype=np.float64)
    a.gop_x = wp.array(gx.astype(dt), dtype=T.dtype, device=device)
    a.gop_g = wp.array(gg.astype(dt), dtype=T.dtype, device=device)
    a.gop_inv_width = wp.array(_inverse_widths(gx, dt), dtype=T.dtype, device=device)
    a.gop_step = search_step(gx.size)
    if table_entries is None:  # a placeholder: the variant without the table never reads it
        table = {"lo": 0.0, "inv_h": 0.0, "rgba": np.zeros((2, 4)), "lt": np.zeros(2)}
    else:
        table = transfer_table(tf, table_entries)
    a.table_rgba = wp.array(table["rgba"].astype(dt), dtype=T.vec4, device=device)
    a.table_lt = wp.array(table["lt"].astype(dt), dtype=T.dtype, device=device)
    a.table_lo, a.table_inv_h = T.dtype(table["lo"]), T.dtype(table["inv_h"])
    a.table_last = table["rgba"].shape[0] - 2
    return a


def interval_moments(u1: np.ndarray, u2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(I0, I1) of kernels.preintegrate.moments for whole intervals (inf where u = 0 throughout)."""
    um = 0.5 * (u1 + u2)
    h = u2 - u1
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(um > 0, h / np.where(um > 0, um, 1.0), 0.0)
        r2 = r * r
        i0s = -np.log(np.where(um > 0, um, 1.0)) + r2 * (1 / 24 + r2 * (1 / 320 + r2 * (1 / 2688 + r2 / 18432)))
        i1s = 0.5 * i0s - r * (1 / 12 + r2 * (1 / 240 + r2 * (1 / 2240 + r2 / 16128)))
        l1 = np.where(u1 > 0, u1 * np.log(np.where(u1 > 0, u1, 1.0)), 0.0)
        l2 = np.where(u2 > 0, u2 * np.log(np.where(u2 > 0, u2, 1.0)), 0.0)
        hs = np.where(h != 0, h, 1.0)
        i0c = 1.0 - (l2 - l1) / hs
        i1c = ((-0.5 * u2 * l2 + 0.25 * u2 * u2 + u1 * (l2 - u2)) - (-0.5 * u1 * l1 + 0.25 * u1 * u1 + u1 * (l1 - u1))
               ) / (hs * hs)
    series = np.abs(r) < SERIES_BELOW
    i0 = np.where(um > 0, np.where(series, i0s, i0c), np.inf)
    i1 = np.where(um > 0, np.where(series, i1s, i1c), np.inf)
    return i0, i1


def preintegration_tables(x, rgb, transparency, constant: bool) -> dict:
    """The pre-integration arrays of TransferArg (rendering model §12), float64, from the merged knots.

    ``k0[i]``, ``kc[i]``: the integrals over the whole intervals below knot i of -ln u and c * -ln u,
    the fully opaque intervals left out and counted in ``opaque[i]``."""
    x = np.asarray(x, dtype=np.float64)
    u = np.asarray(transparency, dtype=np.float64)
    c = np.asarray(rgb, dtype=np.float64).reshape(-1, 3)
    k0 = np.zeros(x.size)
    kc = np.zeros((x.size, 3))
    opaque = np.zeros(x.size, dtype=np.int32)
    if x.size > 1:
        # (inf - inf where an interval is opaque: masked out below)
        u_hi = u[:-1] if constant else u[1:]
        c_hi = c[:-1] if constant else c[1:]
        i0, i1 = interval_moments(u[:-1], u_hi)
        length = np.diff(x)
        shut = ~np.isfinite(i0)
        i0, i1 = np.where(shut, 0.0, i0), np.where(shut, 0.0, i1)
        m0 = length * i0
        mc = length[:, None] * (c[:-1] * (i0 - i1)[:, None] + c_hi * i1[:, None])
        k0[1:] = np.cumsum(m0)
        kc[1:] = np.cumsum(mc, axis=0)
        opaque[1:] = np.cumsum(shut)
    with np.errstate(divide="ignore"):
        lu = np.where(u > 0.0, np.log(np.where(u > 0.0, u, 1.0)), 0.0)
    return {"x": x, "u": u, "lu": lu, "rgb": c, "k0": k0, "kc": kc, "opaque": opaque}


def merged_knots(tf: TransferFunction, dt) -> tuple:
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



def lights_arg(active: dict, p: Precision, device):
    """The lights' device struct from ``active`` (effects.active_lights: kind -> lights)."""
    T = p.T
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
    cones = np.asarray([math.radians(l.cone_angle) for l in s], dtype=p.np)
    inner = cones * (p.np(1.0) - np.asarray([l.softness for l in s], dtype=p.np))
    a.spot_cos_cone = _arr(np.cos(cones.astype(np.float64)), 1, dt, vec, device)
    a.spot_cos_inner = _arr(np.cos(inner.astype(np.float64)), 1, dt, vec, device)
    a.spot_focus = _arr([l.focus for l in s], 1, dt, vec, device)
    a.spot_tint = _arr([l.focus_tint for l in s], 3, dt, vec, device)
    # shadowed lights take the shadow volume's layers in this order: directional, point, spot
    layer = 0
    for kind, prefix in (("directional", "dir"), ("point", "point"), ("spot", "spot")):
        index = []
        for light in active[kind]:
            index.append(layer if getattr(light, "shadows", False) else -1)
            layer += 1 if getattr(light, "shadows", False) else 0
        setattr(a, f"{prefix}_shadow", wp.array(np.asarray(index or [-1], dtype=np.int32), dtype=wp.int32,
                                                device=device))
    return a


def shadowed_lights(active: dict) -> list:
    """The shadowed lights in the order of their shadow-volume layers (lights_arg's)."""
    return [l for kind in ("directional", "point", "spot") for l in active[kind] if getattr(l, "shadows", False)]


def shade_arg(material: Material, volume: Volume, g_eps: float, eps_t: float, p: Precision,
              value_range: tuple = (0.0, 0.0), shadow_multiple: int = 1, device=None):
    """The shading constants' struct, with a placeholder shading table (:func:`fill_shading_table` builds a
    frame's own)."""
    T = p.T
    s = T.ShadeArg()
    s.table = wp.zeros(2, dtype=T.vec3, device=device)
    s.table_res = 1
    s.table_half = T.dtype(0.5)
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
    s.value_min, s.value_max = T.dtype(value_range[0]), T.dtype(value_range[1])
    s.shadow_multiple = int(shadow_multiple)
    return s


SHADING_TABLE_RESOLUTION = 64  # R: the table's octahedral map has (R + 1)^2 normal directions (docs/accuracy.md)


def fill_shading_table(shade, lights, camera: Camera, diffuse: bool, specular: bool, p: Precision, device,
                       resolution: int | None = None) -> None:
    """Build the frame's shading table (RenderSettings.shading = "table") into ``shade``: one launch over
    the (R + 1)^2 nodes, for the unshadowed directional lights of ``lights`` (the LightsArg) and the
    view direction -forward (orthographic: every ray's; perspective: the camera axis, an approximation
    off-axis). Values only: a new light or camera never compiles anything."""
    res = int(SHADING_TABLE_RESOLUTION if resolution is None else resolution)
    T = p.T
    forward = np.asarray(camera.basis()[3], dtype=np.float64)
    table = wp.empty(2 * (res + 1) ** 2, dtype=T.vec3, device=device)
    wp.launch(build_table_kernel(T.dtype, diffuse, specular), dim=(res + 1) ** 2,
              inputs=[lights, shade, T.vec3(*(-forward)), res], outputs=[table], device=device)
    shade.table, shade.table_res, shade.table_half = table, res, T.dtype(0.5 * res)


def view_arg(camera: Camera, volume: Volume, width: int, height: int, t_near: float, dt: float,
             plane_count: int, ref_length_world: float, p: Precision, jitter: bool = False, crop_box=None,
             device=None):
    T = p.T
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
    v.jitter = 1 if jitter else 0
    # clipping (rendering model §13): no crop box is the domain box; planes stay in camera space
    lo, hi = volume.bounds() if crop_box is None else (np.asarray(crop_box[0], float), np.asarray(crop_box[1], float))
    v.crop_lo, v.crop_hi = T.vec3(*lo), T.vec3(*hi)
    planes = np.asarray(getattr(camera, "clipping_planes", ()) or (), dtype=np.float64).reshape(-1, 4)
    v.clip_count = int(planes.shape[0])
    vec4 = wp.types.vector(4, T.dtype)
    v.clip_planes = wp.array(planes if planes.size else np.zeros((1, 4)), dtype=vec4, device=device)
    return v
