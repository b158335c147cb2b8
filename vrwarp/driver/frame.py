"""One frame on the device: prepare its arguments, then render its tiles (Takei's processes).

Launch order per tile:
  1. ``setup_rays``                     all pixels, once (with brick leaping, each range cut to the ray's
                                        visible bricks); ``count_entrants``, ``scatter_entrants``: the
                                        pixels listed by first plane
  2. per plane k, front to back:
     ``advance_samples``                the active pixels whose plane range holds k -> live list of samples
                                        with their cells (atomic slots); samples in cells the TF makes
                                        fully transparent are left out
     ``shade_composite_samples``        the live list only: reconstruct, TF, gradient, light, composite
  3. ``resolve_pixels_kernel``          C, T -> linear RGBA
On the CPU all of it runs in one launch per tile, ``tile_kernel`` (kernels/sweep.py).

Nothing here holds state between frames: the Renderer passes in its DeviceCache, BufferPool and Levers.
"""

from __future__ import annotations

import threading
import warnings
import weakref
from dataclasses import dataclass, replace

import numpy as np
import warp as wp

from ..device import DeviceCache, ensure_warp, precision_of
from ..device.args import fill_shading_table, shade_arg, shadowed_lights, view_arg
from ..device.precision import Precision
from ..device.warp_init import get_device
from ..effects import EffectSet, active_lights, blend_warnings, effect_set, general_form
from ..errors import BlendLightsWarning
from ..scene import Scene, check_precision
from ..settings import RenderSettings
from ..kernels.keys import GRID_UNIFORM, CodePaths
from ..kernels.launches import advance_kernel, entrant_kernels, ray_setup_kernel, resolve_kernel, shade_composite_kernel
from ..kernels.sweep import tile_kernel
from .levers import Levers
from .plan import SlabPlan, Tile, bytes_per_pixel, plan_slabs, resolve_threads, split_tiles


LEAP_VISIBLE_MAX = 0.8  # a frame leaps empty bricks only where at most this share of them is visible


@dataclass
class Frame:
    """Everything a tile needs, shared read-only by the worker threads."""

    effects: EffectSet
    plan: SlabPlan
    precision: Precision
    device: object
    grid: object
    view: object
    tf: object
    lights: object
    shade: object
    values: object
    nodes: object  # vec4 (node gradient, value) or a placeholder
    color_values: object  # the colour field's values (rendering model §13) or a placeholder
    exposure: float
    background: object
    skip_empty: bool
    kernels: tuple  # (tile_kernel,) on the CPU, else the six per-process kernels
    keep_rays: bool
    one_worker: bool  # per-process kernels: one worker loop (CPU) or one worker per item (GPU)
    rgba: object = None
    cell_visible: object = None
    shadow: object = None  # shadowed lights' transmittance at the nodes (rendering model §13) or a placeholder
    cell_bound: object = None  # mip/minip: the cells' maxima/minima, else a placeholder
    # what process 1 depends on: (camera, volume) weak references, image size, plan, device, precision,
    # jitter, crop box and, when it leaps, the brick visibility (a weak reference: a TF edit makes a new one)
    ray_inputs: tuple | None = None
    code: CodePaths = CodePaths()  # the kernels' code paths (Levers): the live list's layout follows it

    @property
    def dtype(self):
        return self.precision.dtype


@dataclass
class Prepared:
    """What a frame of one (scene, settings) needs before its tiles: the same for every frame of them."""

    effects: EffectSet
    plan: SlabPlan | None
    exposure: float
    frame: Frame | None = None
    tiles: list | None = None
    workers: int = 1


def prepare(scene: Scene, settings: RenderSettings, general: bool, levers: Levers, cache: DeviceCache,
            slab_plan: SlabPlan | None = None) -> Prepared:
    """Checks, plan, device arguments and compiled kernels of a frame of ``scene`` with ``settings``;
    ``slab_plan``: these planes instead of the scene's own (a sort-last brick on its whole volume's)."""
    if general:
        scene, effects, lights = general_form(scene, settings)
    else:
        effects, lights = effect_set(scene, settings), active_lights(scene)
    for text in blend_warnings(scene, settings):  # once per prepared frame: an animation says it once
        warnings.warn(text, BlendLightsWarning, stacklevel=5)
    check_values = not cache.values_checked(scene.volume)
    check_precision(scene, settings.precision, check_values=check_values)
    if check_values and settings.precision == "float32":
        cache.mark_values_checked(scene.volume)
    width, height = settings.width, settings.height
    plan = plan_slabs(scene, settings) if slab_plan is None else slab_plan
    exposure = scene.camera.exposure_scale
    if plan is None:
        return Prepared(effects=effects, plan=None, exposure=exposure)

    ensure_warp()
    device = get_device(settings.device)
    p = precision_of(settings.precision)
    storage = getattr(effects, "gradient_storage", "exact")
    dv = cache.volume(scene.volume, p, device, need_gradients=effects.gradients, gradient_storage=storage)
    # a sample of opacity 0 changes nothing (physical); a segment between empty cells neither (preintegrated);
    # a blend mode's v* may lie in empty space (then the pixel is the background), so it sees every sample
    skip_empty = (settings.compositing in ("physical", "preintegrated") and effects.blend == "composite"
                  and levers.empty_space_skipping)
    # brick leaping: process 1 drops the planes before the first and after the last visible brick; only
    # where a sample in an empty cell changes nothing and is never listed (not pre-integrated segments)
    # (a wp.Volume: its bricks from its tile visibility; on the CPU's tile launch only)
    leap = (skip_empty and settings.compositing == "physical" and effects.grid == GRID_UNIFORM
            and levers.brick_leaping and (dv.sparse is None or (device.is_cpu and levers.fused_sweep)))
    frame = Frame(
        effects=effects, plan=plan, precision=p, device=device,
        grid=cache.grid(scene.volume, dv, p, device),
        view=_view(scene, settings, plan, p, device),
        tf=cache.transfer(scene.transfer, p, device, settings.transfer_table if effects.transfer_table else None),
        lights=cache.lights(lights, p, device),
        shade=_shade(scene, dv.g_eps, settings, p, _value_range(dv) if effects.blend in ("mip", "minip")
                     else (0.0, 0.0), device),
        values=dv.values,
        nodes=(dv.nodes_half if storage == "float16" else dv.nodes) if effects.node_gradients and dv.sparse is None
        else cache.no_nodes(p, device, storage),
        color_values=_color_values(scene, effects, p, device, cache),
        exposure=exposure, background=p.T.vec3(*settings.background),
        skip_empty=skip_empty,
        kernels=(),  # below, once brick leaping is decided
        keep_rays=levers.keep_rays,
        one_worker=device.is_cpu and not levers.gpu_style_launches,
        ray_inputs=(weakref.ref(scene.camera), weakref.ref(scene.volume), width, height, plan, str(device),
                    p.name, settings.jitter, _crop_key(scene)),
    )
    if storage == "float16":
        frame.grid.gradient_scale = p.T.dtype(dv.gradient_scale)
    pixel_bytes = bytes_per_pixel(p.name)
    tiles = split_tiles(width, height, settings, pixel_bytes, plan.plane_count)
    workers = min(resolve_threads(settings, pixel_bytes), len(tiles)) if device.is_cpu else 1
    with wp.ScopedDevice(device):
        # empty-space skipping: with physical compositing a sample of opacity 0 changes nothing
        if frame.skip_empty:
            frame.cell_visible, boxes = cache.visibility(dv, scene.transfer, frame.tf, p, device)
            if boxes is not None:
                frame.grid.bucket_visible = boxes  # this frame's own GridArg
            frame.grid.cell_visible = frame.cell_visible  # faces: the pieces in empty cells are left out
            if not frame.cell_visible.numpy().any():  # no cell can show: say why the image is empty
                _warn_empty_transfer(scene)
            if leap:
                bricks = cache.bricks(frame.cell_visible, device, dv)
                frame.grid.brick_visible = bricks
                # where nearly every brick shows, the walk costs process 1 what it spares process 2: no leap
                leaping = cache.visible_share(bricks) <= LEAP_VISIBLE_MAX
                # the walk's code alone slows the whole tile kernel (~6 % on silicon, gated off): a volume
                # whose first frame does not leap keeps the variant without it, so a TF edit never compiles
                if dv.leap_variant is None:
                    dv.leap_variant = leaping
                leap = dv.leap_variant
                frame.grid.leap = int(leaping and leap)
                # a new TF or new data: new ranges
                frame.ray_inputs = frame.ray_inputs + (weakref.ref(bricks) if frame.grid.leap else None,)
        else:
            frame.cell_visible = cache.no_visibility(device)
        frame.code = levers.code_paths()
        frame.kernels = _kernels(effects, p, skip_empty, device.is_cpu and levers.fused_sweep, leap, frame.code)
        if effects.shading_table:  # this frame's lights and view: rebuilt with every prepared frame
            fill_shading_table(frame.shade, frame.lights, scene.camera, effects.diffuse, effects.specular, p, device)
        frame.shadow = cache.no_shadow(p, device)
        bounds = {"mip": dv.cell_max, "minip": dv.cell_min}
        frame.cell_bound = bounds[effects.blend] if effects.blend in bounds else cache.no_values(p, device)
        shadowed = shadowed_lights(lights) if effects.shadows else []
        if shadowed:
            frame.shadow = cache.shadows(dv, scene.volume, frame.grid, scene.transfer, frame.tf, shadowed,
                                         plan.ref_length_world, settings.shadow_step, settings.shadow_resolution,
                                         p, device, settings.shadow_method)
        for kernel in frame.kernels:  # every kernel loaded before any worker thread launches one
            wp.load_module(kernel.module, device=device)
    return Prepared(effects=effects, plan=plan, exposure=exposure, frame=frame, tiles=tiles, workers=workers)


def _color_values(scene: Scene, effects: EffectSet, p: Precision, device, cache: DeviceCache):
    """The colour field on the device (its own cached copy), else the 1-node placeholder."""
    if not effects.color_field:
        return cache.no_values(p, device)
    return cache.volume(scene.color_volume, p, device, need_gradients=False, keep_integers=False).values


def _crop_key(scene: Scene):
    """The crop box as a hashable value (process 1 depends on it)."""
    box = getattr(scene, "crop_box", None)
    return None if box is None else tuple(tuple(float(x) for x in corner) for corner in box)


def _warn_empty_transfer(scene: Scene) -> None:
    from ..defaults import EmptyTransferWarning, check_transfer_covers

    text = check_transfer_covers(scene.volume, scene.transfer)
    if text:
        warnings.warn(text, EmptyTransferWarning, stacklevel=5)


def _view(scene: Scene, settings: RenderSettings, plan: SlabPlan, p: Precision, device):
    return view_arg(scene.camera, scene.volume, settings.width, settings.height, plan.t_near, plan.dt,
                    plan.plane_count, plan.ref_length_world, p, settings.jitter, getattr(scene, "crop_box", None),
                    device)


def _shade(scene: Scene, g_eps: float, settings: RenderSettings, p: Precision, value_range: tuple, device):
    return shade_arg(scene.material, scene.volume, g_eps, settings.early_termination, p, value_range,
                     settings.shadow_resolution, device)


def _value_range(dv) -> tuple:
    """The device volume's (min, max), found once per version (a MIP ray that meets the max is done)."""
    if dv.value_range is None:
        cells_min, cells_max = dv.cell_min.numpy(), dv.cell_max.numpy()
        dv.value_range = (float(cells_min.min()), float(cells_max.max()))
    return dv.value_range


def _kernels(effects: EffectSet, p: Precision, skip_empty: bool, fused: bool, leap: bool = False,
             code: CodePaths = CodePaths()) -> tuple:
    """(tile_kernel,) for the CPU's one launch per tile, else
    (ray setup, count entrants, scatter entrants, advance, shade, resolve)."""
    if fused:
        return (tile_kernel(effects, skip_empty, leap, code),)
    ortho = effects.projection == "orthographic"
    segments = effects.compositing == "preintegrated"
    return (ray_setup_kernel(p.dtype, effects.clipping, leap), *entrant_kernels(p.dtype),
            advance_kernel(p.dtype, effects.grid, skip_empty, ortho, segments,
                           tuple(sorted(effects.advance_blend_keys().items())), code),
            shade_composite_kernel(effects, replace(code, packed_nodes=False), skip_empty and effects.face_split),
            resolve_kernel(p.dtype, effects.blend, effects.gradient_opacity))


# ----------------------------------------------------------------------------- tile state


def plane_depths(plan: SlabPlan) -> np.ndarray:
    """t_k = t_near + (k + 1/2) dt for every plane (float64, as SlabPlan.plane_depth)."""
    return plan.t_near + (np.arange(plan.plane_count, dtype=np.float64) + 0.5) * plan.dt


class TileBuffers:
    """One worker's per-pixel state, sized for its largest tile and reused across tiles."""

    def __init__(self, frame: Frame, pixels: int):
        T = frame.precision.T
        dev = frame.device
        self.nbytes = pixels * bytes_per_pixel(frame.precision.name)
        self.vec = [wp.empty(pixels, dtype=T.vec3, device=dev) for _ in range(5)]  # o_w, step_w, o_g, step_g, view
        self.segment_ratio = wp.empty(pixels, dtype=frame.dtype, device=dev)
        self.plane_range = wp.empty(pixels, dtype=wp.vec2i, device=dev)
        self.last_plane = wp.empty(pixels, dtype=wp.int32, device=dev)
        self.color = wp.empty(pixels, dtype=wp.vec3d, device=dev)  # accumulators: float64 at both precisions
        self.transmittance = wp.empty(pixels, dtype=wp.float64, device=dev)
        self.prev_end = wp.empty(pixels, dtype=wp.vec4d, device=dev)  # pre-integrated segments' fronts
        self.prev_gradient = wp.empty(pixels, dtype=T.vec3, device=dev)
        self.prev_plane = wp.empty(pixels, dtype=wp.int32, device=dev)
        self.prev_hidden = wp.empty(pixels, dtype=wp.vec3i, device=dev)
        # each live sample's pixel, cell and fractions: as records or as three arrays (the other layout 1 long)
        packed = frame.code.packed_list
        self.live_entry = wp.empty(pixels if packed else 1, dtype=T.LiveEntry, device=dev)
        self.live = wp.empty(1 if packed else pixels, dtype=wp.int32, device=dev)
        self.live_cell = wp.empty(1 if packed else pixels, dtype=wp.vec3i, device=dev)
        self.live_fraction = wp.empty(1 if packed else pixels, dtype=T.vec3, device=dev)
        self.active = wp.empty(2 * pixels, dtype=wp.int32, device=dev)  # two halves: even and odd planes
        self.entrants = wp.empty(pixels, dtype=wp.int32, device=dev)  # pixels sorted by first plane
        self.clamp_flag = wp.zeros(1, dtype=wp.int32, device=dev)
        planes = frame.plan.plane_count
        self.per_plane = wp.empty(planes, dtype=wp.int32, device=dev)
        self.cursor = wp.empty(planes, dtype=wp.int32, device=dev)
        self.entrants_start = wp.empty(planes + 1, dtype=wp.int32, device=dev)
        self.plane_depth = wp.array(plane_depths(frame.plan), dtype=frame.dtype, device=dev)
        self.plan = frame.plan  # the plan plane_depth holds
        self.rays_of = None  # (frame.ray_inputs, tile) whose rays the buffers hold (CPU tile launch)
        self.counts = wp.empty((planes, 2), dtype=wp.int32, device=dev)  # per plane: live samples, active pixels
        self.rays = T.RayArg()
        r = self.rays
        r.origin_world, r.step_world, r.origin_grid, r.step_grid, r.view_dir = self.vec
        r.segment_ratio, r.plane_range, r.color, r.transmittance = (self.segment_ratio, self.plane_range, self.color,
                                                                    self.transmittance)
        r.last_plane = self.last_plane
        r.prev_end, r.prev_gradient = self.prev_end, self.prev_gradient
        r.prev_plane, r.prev_hidden = self.prev_plane, self.prev_hidden
        self.lists = T.ListArg()
        lists = self.lists
        lists.plane_depth, lists.entrants, lists.entrants_start = self.plane_depth, self.entrants, self.entrants_start
        lists.active, lists.counts = self.active, self.counts
        lists.live, lists.live_cell, lists.live_fraction = self.live, self.live_cell, self.live_fraction
        lists.live_entry = self.live_entry
        lists.clamp_flag = self.clamp_flag

    def rays_ready(self, frame: Frame, tile: Tile) -> bool:
        """True when these buffers hold this tile's rays, plane ranges and entrants for this frame's view.

        Process 1 depends only on the camera, the volume's geometry, the image size and the planes, so
        frames that change only the data, the transfer function, lights or material skip it."""
        if self.rays_of is None or frame.ray_inputs is None or not frame.keep_rays:
            return False
        (camera, volume, *rest), held_tile = self.rays_of
        want_camera, want_volume, *want_rest = frame.ray_inputs
        return (held_tile == tile and camera() is not None and camera() is want_camera()
                and volume() is not None and volume() is want_volume() and rest == want_rest)


POOL_BYTES_MAX = 64 * 2**20  # tile state of earlier frame shapes kept besides the latest; the oldest go first
POOL_LATEST_MAX = 256 * 2**20  # the latest frame's tile state is kept up to this size


class BufferPool:
    """Tile state kept between frames, per frame shape (the latest shape last)."""

    def __init__(self, bytes_max: int = POOL_BYTES_MAX, latest_max: int = POOL_LATEST_MAX):
        self.bytes_max, self.latest_max = bytes_max, latest_max
        self._free: dict = {}  # (dtype, device, pixels, planes) -> free TileBuffers
        self._lock = threading.Lock()

    def clear(self) -> None:
        with self._lock:
            self._free.clear()

    @property
    def nbytes(self) -> int:
        with self._lock:
            return sum(b.nbytes for free in self._free.values() for b in free)

    @staticmethod
    def _key(frame: Frame, pixels: int) -> tuple:
        return frame.precision.name, str(frame.device), pixels, frame.plan.plane_count, frame.code.packed_list

    def take(self, frame: Frame, pixels: int, tile: Tile | None = None) -> TileBuffers:
        """A worker's tile state: reused from the last frame of the same shape (the one holding ``tile``'s
        rays if there is one), else new."""
        with self._lock:
            free = self._free.get(self._key(frame, pixels))
            buffers = None
            if free:
                held = [i for i, b in enumerate(free) if tile is not None and b.rays_ready(frame, tile)]
                buffers = free.pop(held[0] if held else -1)
        if buffers is None:
            return TileBuffers(frame, pixels)
        if buffers.plan != frame.plan:
            buffers.plane_depth.assign(plane_depths(frame.plan))
            buffers.plan = frame.plan
        return buffers

    def give_back(self, frame: Frame, pixels: int, used: list) -> None:
        """Keep the buffers for later frames: frames of a few shapes in turn (a benchmark, an interactive
        session with two views) each keep theirs, up to ``bytes_max`` in all."""
        if sum(b.nbytes for b in used) > self.latest_max:
            return  # a one-off huge frame does not keep its memory after render() returns
        key = self._key(frame, pixels)
        with self._lock:
            free = self._free.pop(key, [])
            free.extend(used)
            self._free[key] = free  # the most recent shape last (the next frame of it needs as much)
            total = sum(b.nbytes for free in self._free.values() for b in free)
            while total > self.bytes_max and len(self._free) > 1:
                total -= sum(b.nbytes for b in self._free.pop(next(iter(self._free))))


# ----------------------------------------------------------------------------- launches


def render_tile(frame: Frame, tile: Tile, b: TileBuffers) -> tuple[int, bool, int]:
    """Processes 1-4 for one tile; writes its pixels of ``frame.rgba``. Returns (samples taken, clamped,
    candidates: the (pixel, plane) pairs process 2 found active and tested)."""
    tile_vec = wp.vec4i(tile.row_start, tile.row_step, tile.col_start, tile.col_count)
    n_pix = tile.pixel_count
    if len(frame.kernels) == 1:  # the CPU: the whole tile in one launch
        ready = b.rays_ready(frame, tile)
        b.rays_of = None  # until the launch has written them
        wp.launch(frame.kernels[0], dim=1,
                  inputs=[frame.view, tile_vec, n_pix, frame.plan.plane_count, frame.grid, frame.cell_visible,
                          frame.cell_bound, frame.values, frame.nodes, frame.color_values, frame.shadow, frame.tf, frame.lights,
                          frame.shade,
                          frame.dtype(frame.exposure),
                          frame.background, b.cursor, int(ready)],
                  outputs=[b.lists, b.rays, frame.rgba])
        b.rays_of = (frame.ray_inputs, tile)
    else:
        b.rays_of = None
        _launch_tile_processes(frame, tile_vec, n_pix, b)
    counts = b.counts.numpy()
    return int(counts[:, 0].sum()), bool(b.clamp_flag.numpy()[0]), int(counts[:, 1].sum())


def _launch_tile_processes(frame: Frame, tile_vec, n_pix: int, b: TileBuffers) -> None:
    """One launch per process (and per plane for processes 2-4), with worker loops."""
    setup_k, count_entrants, scatter_entrants, advance_k, shade_k, resolve_k = frame.kernels
    workers = 1 if frame.one_worker else max(n_pix, 1)  # kernels are worker loops: 1 on the CPU, n on a GPU

    b.clamp_flag.zero_()
    # process 1: every pixel's ray and plane range; the pixels listed by first plane (a counting sort)
    wp.launch(setup_k, dim=workers, inputs=[frame.view, frame.grid, tile_vec, n_pix, workers, b.plane_depth],
              outputs=[*b.vec, b.segment_ratio, b.plane_range, b.color, b.transmittance, b.prev_plane])
    b.per_plane.zero_()
    wp.launch(count_entrants, dim=n_pix, inputs=[b.plane_range], outputs=[b.per_plane])
    per_plane = b.per_plane.numpy()
    starts = np.zeros(per_plane.size + 1, dtype=np.int64)
    np.cumsum(per_plane, out=starts[1:])
    b.entrants_start.assign(starts.astype(np.int32))
    wp.copy(b.cursor, b.entrants_start, count=per_plane.size)
    wp.launch(scatter_entrants, dim=n_pix, inputs=[b.plane_range, b.cursor], outputs=[b.entrants])

    # processes 2-4, plane by plane (the counts of each plane's lists stay on the device)
    b.counts.zero_()
    if starts[-1] > 0:  # else no ray meets the volume: background only
        advance = wp.launch(advance_k, dim=workers, inputs=[0, workers, frame.grid, b.rays, frame.cell_visible,
                                                            frame.cell_bound, frame.values, frame.color_values,
                                                            frame.shade],
                            outputs=[b.lists], record_cmd=True)
        shade = wp.launch(shade_k, dim=workers, inputs=[0, workers, frame.grid, frame.values, frame.nodes,
                                                        frame.color_values, frame.shadow, frame.tf, frame.lights,
                                                        frame.shade, b.lists],
                          outputs=[b.rays], record_cmd=True)
        launches = (advance,) if frame.effects.fused_blend else (advance, shade)  # else process 2 took them
        for k in range(frame.plan.plane_count):
            for launch in launches:
                launch.set_param_at_index(0, k)
                launch.launch()

    # process 5 (in memory): this tile's final pixels
    wp.launch(resolve_k, dim=workers, inputs=[tile_vec, frame.dtype(frame.exposure), frame.background, frame.tf,
                                              b.color,
                                              b.transmittance, n_pix, workers], outputs=[frame.rgba])
