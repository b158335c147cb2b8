"""The render driver: scene -> device arguments -> the slab sweep -> an RGBA image.

Launch order per frame (Takei's processes):
  1. ``setup_rays``                     all pixels, once
  2. per plane k, front to back:
     ``compact_live_samples``           all pixels whose plane range holds k -> live list (atomic slots);
                                        samples in macro cells the TF makes fully transparent are skipped
     ``shade_composite_samples``        the live list only: reconstruct, TF, gradient, light, composite
  3. ``resolve_pixels``                 C, T -> linear RGBA
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass

import numpy as np

from .effects import EffectSet, active_lights, effect_set
from .errors import InputError
from .scene import RenderSettings, Scene

__all__ = ["render", "effect_set", "EffectSet", "plan_slabs", "SlabPlan", "PaperClampWarning", "MAX_PLANES"]

MAX_PLANES = 10_000_000  # a sampling distance this fine is a mistake, not a render


class PaperClampWarning(UserWarning):
    """'paper' compositing would have made a transmittance grow; it was clamped (SPEC 6)."""


# once per render call, not once per process
warnings.simplefilter("always", PaperClampWarning)


@dataclass(frozen=True)
class SlabPlan:
    """The planes of a frame (SPEC 6), world units along the camera's forward axis."""

    t_near: float
    t_far: float
    dt: float
    plane_count: int
    world_scale: float  # s = |det|^(1/3)
    ref_length_world: float  # s * L_ref

    def plane_depth(self, k: int) -> float:
        return self.t_near + (k + 0.5) * self.dt


def plan_slabs(scene: Scene, settings: RenderSettings) -> SlabPlan | None:
    """Depth range of the volume's box in view, clipped; None when nothing of it is in view."""
    eye, _, _, forward = scene.camera.basis()
    depths = (scene.volume.corners_world() - eye) @ forward
    near, far = scene.camera.clipping_range
    t_near = max(float(depths.min()), near)
    t_far = min(float(depths.max()), far)
    if not t_far > t_near:
        return None
    s = scene.volume.world_scale()
    l_ref = scene.unit_distance()
    if settings.samples_per_ray is not None:
        plane_count = settings.samples_per_ray
        dt = (t_far - t_near) / plane_count
    else:
        local = settings.sampling_distance if settings.sampling_distance is not None else l_ref
        dt = local * s
        n = (t_far - t_near) / dt
        if not n <= MAX_PLANES:
            raise InputError(f"RenderSettings.sampling_distance: {local:g} (local units) gives {n:.3g} planes "
                             f"over the volume's depth; the limit is {MAX_PLANES}")
        plane_count = max(1, math.ceil(n))
    return SlabPlan(t_near=t_near, t_far=t_far, dt=dt, plane_count=plane_count, world_scale=s,
                    ref_length_world=s * l_ref)


def _device(name: str):
    import warp as wp

    try:
        return wp.get_device(name)
    except Exception as exc:  # noqa: BLE001 - Warp raises plain RuntimeError/ValueError here
        names = ", ".join(d.alias for d in wp.get_devices())
        raise InputError(f"RenderSettings.device: {name!r} is not available here (devices: {names})") from exc


def render(scene: Scene, settings: RenderSettings | None = None, stats: dict | None = None) -> np.ndarray:
    """Render to float32 ``(H, W, 4)``: linear RGB and alpha, row 0 at the top (SPEC 6).

    ``stats``, when given, is filled with ``planes``, ``samples_nominal`` (W*H*planes),
    ``samples_taken`` (listed samples processed: live, and not in empty space), ``seconds`` and ``variant``.
    """
    settings = settings if settings is not None else RenderSettings()
    if not isinstance(scene, Scene):
        raise InputError(f"render: expected a vrwarp.Scene, got {type(scene).__name__}")
    if not isinstance(settings, RenderSettings):
        raise InputError(f"render: expected vrwarp.RenderSettings, got {type(settings).__name__}")
    start = time.perf_counter()
    effects = effect_set(scene, settings)
    width, height = settings.width, settings.height
    plan = plan_slabs(scene, settings)
    exposure = scene.camera.exposure_scale
    if plan is None:
        image = np.zeros((height, width, 4), dtype=np.float32)
        image[..., :3] = exposure * np.asarray(settings.background, dtype=np.float32)
        _fill_stats(stats, 0, 0, 0, start, effects)
        return image

    from . import device as dev

    dev.ensure_warp()
    import warp as wp

    from .kernels.p1_ray_setup import ray_setup_kernel
    from .kernels.p2_samples import compact_kernel, macro_visibility_kernel
    from .kernels.p4_shade_composite import resolve_kernel, shade_composite_kernel
    from .kernels.types import DTYPES, types_for

    device = _device(settings.device)
    precision = settings.precision
    dtype = DTYPES[precision]
    T = types_for(dtype)
    npix = width * height

    dv = dev.device_volume(scene.volume, precision, device, need_gradients=effects.normals)
    grid = dev.grid_arg(scene.volume, dv, precision)
    view = dev.view_arg(scene.camera, scene.volume, width, height, plan.t_near, plan.dt, plan.plane_count,
                        plan.ref_length_world, precision)
    tf = dev.transfer_arg(scene.transfer, precision, device)
    lights = dev.lights_arg(active_lights(scene), precision, device)
    shade = dev.shade_arg(scene.material, scene.volume, dv.g_eps, settings.early_termination, precision)
    gradients = dv.gradients if effects.normals else dev.dummy_gradients(precision, device)

    with wp.ScopedDevice(device):
        origin_world = wp.empty(npix, dtype=T.vec3)
        step_world = wp.empty(npix, dtype=T.vec3)
        origin_grid = wp.empty(npix, dtype=T.vec3)
        step_grid = wp.empty(npix, dtype=T.vec3)
        view_dir = wp.empty(npix, dtype=T.vec3)
        segment_ratio = wp.empty(npix, dtype=dtype)
        plane_range = wp.empty(npix, dtype=wp.vec2i)
        color = wp.empty(npix, dtype=T.vec3)
        transmittance = wp.empty(npix, dtype=dtype)
        live = wp.empty(npix, dtype=wp.int32)
        live_count = wp.zeros(1, dtype=wp.int32)
        clamp_flag = wp.zeros(1, dtype=wp.int32)
        rgba = wp.empty((height, width, 4), dtype=wp.float32)
        # empty-space skipping: with physical compositing a sample of opacity 0 changes nothing
        skip_empty = settings.compositing == "physical"
        if skip_empty:
            macro_visible = wp.empty(dv.macro_min.shape, dtype=wp.int32)
            wp.launch(macro_visibility_kernel(dtype), dim=dv.macro_min.shape, inputs=[tf, dv.macro_min, dv.macro_max],
                      outputs=[macro_visible])
        else:
            macro_visible = wp.zeros((1, 1, 1), dtype=wp.int32)

        # process 1: every pixel's ray, once
        wp.launch(ray_setup_kernel(dtype), dim=npix, inputs=[view, grid],
                  outputs=[origin_world, step_world, origin_grid, step_grid, view_dir, segment_ratio,
                           plane_range, color, transmittance])

        # processes 2-4, plane by plane; recorded launches cut the per-plane Python overhead
        compact = wp.launch(compact_kernel(dtype, effects.grid, skip_empty), dim=npix,
                            inputs=[0, dtype(0.0), dtype(settings.early_termination), grid, origin_grid, step_grid,
                                    plane_range, transmittance, macro_visible],
                            outputs=[live_count, live], record_cmd=True)
        shade_kernel = shade_composite_kernel(effects)
        shade_launch = wp.launch(shade_kernel, dim=1,
                                 inputs=[dtype(0.0), live, grid, dv.values, gradients, tf, lights, shade,
                                         origin_world, step_world, origin_grid, step_grid, view_dir, segment_ratio],
                                 outputs=[color, transmittance, clamp_flag], record_cmd=True)
        count_host = live_count.numpy() if device.is_cpu else None  # zero-copy view on the CPU
        samples_taken = 0
        for k in range(plan.plane_count):
            t_plane = plan.plane_depth(k)
            if count_host is not None:
                count_host[0] = 0
            else:
                live_count.zero_()
            compact.set_param_at_index(0, k)
            compact.set_param_at_index(1, t_plane)
            compact.launch()
            n = int(count_host[0]) if count_host is not None else int(live_count.numpy()[0])
            if n == 0:
                continue
            samples_taken += n
            shade_launch.set_param_at_index(0, t_plane)
            shade_launch.set_dim(n)
            shade_launch.launch()

        # process 5 (in memory): final pixels
        bg = T.vec3(*settings.background)
        wp.launch(resolve_kernel(dtype), dim=npix, inputs=[width, dtype(exposure), bg, color, transmittance],
                  outputs=[rgba])
        image = rgba.numpy()
        if settings.compositing == "paper" and int(clamp_flag.numpy()[0]):
            warnings.warn("paper compositing: T * A * LEN / L_ref exceeded T for some samples; "
                          "transmittance was clamped so it never grows (SPEC 6)", PaperClampWarning, stacklevel=3)
    _fill_stats(stats, plan.plane_count, npix * plan.plane_count, samples_taken, start, effects)
    return image


def _fill_stats(stats, planes, nominal, taken, start, effects: EffectSet) -> None:
    if stats is None:
        return
    stats.update(planes=planes, samples_nominal=nominal, samples_taken=taken,
                 seconds=time.perf_counter() - start, variant=effects.variant_name())
