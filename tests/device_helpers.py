"""Tests' view of the device side, with precisions as strings: what a Renderer has cached, and the
argument structs built directly (the package's builders take a Precision object)."""

from __future__ import annotations

import warp as wp

from vrwarp.device import args as _args
from vrwarp.device import ensure_warp, precision_of
from vrwarp.device.volume import BUCKETS_PER_NODE_MAX, bucket_table  # noqa: F401 (re-exported)
from vrwarp.renderer import default_renderer

__all__ = ["BUCKETS_PER_NODE_MAX", "bucket_table", "bucket_walk_worst_case", "device_volume", "dummy_visibility",
           "ensure_warp", "grid_arg", "lights_arg", "merged_knots", "shade_arg", "view_arg"]


def _cache(renderer=None):
    ensure_warp()
    return (renderer or default_renderer()).device_cache


def device_volume(volume, precision: str = "float32", device: str = "cpu", need_gradients: bool = False,
                  renderer=None):
    """The device volume ``renderer`` (default: the one ``vr.render`` uses) holds for ``volume``."""
    return _cache(renderer).volume(volume, precision_of(precision), wp.get_device(device), need_gradients)


def grid_arg(volume, dv, precision: str):
    return _cache().grid(volume, dv, precision_of(precision), dv.values.device)


def view_arg(camera, volume, width, height, t_near, dt, plane_count, ref_length_world, precision: str):
    return _args.view_arg(camera, volume, width, height, t_near, dt, plane_count, ref_length_world,
                          precision_of(precision))


def lights_arg(active: dict, precision: str, device: str = "cpu"):
    return _args.lights_arg(active, precision_of(precision), device)


def shade_arg(material, volume, g_eps: float, eps_t: float, precision: str):
    return _args.shade_arg(material, volume, g_eps, eps_t, precision_of(precision))


def dummy_visibility(device: str = "cpu"):
    return _cache().no_visibility(wp.get_device(device))


def merged_knots(tf, dt):
    return _args.merged_knots(tf, dt)


def bucket_walk_worst_case(coords, precision: str = "float64") -> int:
    """The most nodes in one bucket of this axis's table: comparisons of the worst lookup."""
    return bucket_table(coords, precision).worst_case
