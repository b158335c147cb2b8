"""The render driver: scene -> device arguments -> the slab sweep -> an RGBA image.

Launch order per tile (Takei's processes):
  1. ``setup_rays``                     all pixels, once; ``count_entrants``, ``scatter_entrants``: the
                                        pixels listed by first plane
  2. per plane k, front to back:
     ``advance_samples``                the active pixels whose plane range holds k -> live list of samples
                                        with their cells (atomic slots); samples in cells the TF makes
                                        fully transparent are left out
     ``shade_composite_samples``        the live list only: reconstruct, TF, gradient, light, composite
  3. ``resolve_pixels_kernel``          C, T -> linear RGBA
On the CPU all of it runs in one launch per tile, ``render_tile`` (kernels/sweep.py).
"""

from __future__ import annotations

import dataclasses
import math
import os
import threading
import time
import warnings
import weakref
from dataclasses import dataclass

import numpy as np

from .effects import EffectSet, active_lights, effect_set
from .errors import InputError
from .scene import RenderSettings, Scene, check_precision

__all__ = ["render", "effect_set", "EffectSet", "plan_slabs", "SlabPlan", "PaperClampWarning", "MAX_PLANES"]

MAX_PLANES = 10_000_000  # a sampling distance this fine is a mistake, not a render


# Benchmark hooks: switch an optimisation off to measure what it buys (vrwarp.bench --suite levers).
# None of them changes the image beyond rounding.
LEVERS = {"empty_space_skipping": True, "fused_sweep": True, "keep_rays": True,
          "gpu_style_launches": False}  # tests: one worker per item, as on a GPU (with fused_sweep off)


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


def general_form(scene: Scene, settings: RenderSettings) -> tuple[Scene, EffectSet, dict]:
    """The scene as the general kernel sees it: every term compiled in, absent ones fed zeros.

    Unshaded scenes become ambient-only with ka = 1 and E = 1 (so I = c exactly); every light
    kind gets at least one light of zero strength. Used by the benchmark and the tests to
    show that specialization changes only the time, not the image.
    """
    from .scene import AmbientLight, DirectionalLight, Material, PointLight, SpotLight

    effects = effect_set(scene, settings)
    lights = active_lights(scene)
    material = scene.material
    if not material.shading:
        material = Material(ka=1.0, kd=0.0, ks=0.0, shininess=material.shininess, shading=True)
        lights = {"ambient": [AmbientLight(color=(1, 1, 1), intensity=1.0)], "directional": [], "point": [],
                  "spot": []}
    zero = {"ambient": AmbientLight(intensity=0.0), "directional": DirectionalLight(intensity=0.0),
            "point": PointLight(intensity=0.0), "spot": SpotLight(intensity=0.0)}
    lights = {kind: ls if ls else [zero[kind]] for kind, ls in lights.items()}
    general = EffectSet(precision=effects.precision, grid=effects.grid, interpolation=effects.interpolation,
                        compositing=effects.compositing, projection=effects.projection, gradient=effects.gradient, shading=True, ambient=True,
                        diffuse=True, specular=True, directional=True, point=True, spot=True)
    return scene.replace(material=material), general, lights


def render(scene: Scene, settings: RenderSettings | None = None, stats: dict | None = None, *,
           general: bool = False) -> np.ndarray:
    """Render to float32 ``(H, W, 4)``: linear RGB and alpha, row 0 at the top (SPEC 6).

    ``stats``, when given, is filled with ``planes``, ``samples_nominal`` (W*H*planes),
    ``samples_taken`` (listed samples processed: live, and not in empty space), ``seconds`` and ``variant``.
    ``general=True`` runs the general kernel (every term, zero-valued inputs; see
    :func:`general_form`) instead of the scene's specialized variant: same image, for comparison.
    """
    settings = settings if settings is not None else RenderSettings()
    if not isinstance(scene, Scene):
        raise InputError(f"render: expected a vrwarp.Scene, got {type(scene).__name__}")
    if not isinstance(settings, RenderSettings):
        raise InputError(f"render: expected vrwarp.RenderSettings, got {type(settings).__name__}")
    start = time.perf_counter()
    if settings.threads != 1 and _pool_executor is not None:
        _wake_workers()  # while this thread prepares the frame: a CPU idle since the last frame takes a while
    prep = _prepared(scene, settings, general)
    effects, plan, width, height = prep.effects, prep.plan, settings.width, settings.height
    if plan is None:
        image = np.zeros((height, width, 4), dtype=np.float32)
        # saturate at the float32 maximum rather than overflow to inf
        image[..., :3] = np.minimum(prep.exposure * np.asarray(settings.background, dtype=np.float64),
                                    float(np.finfo(np.float32).max))
        _fill_stats(stats, 0, 0, 0, start, effects)
        return image

    import warp as wp

    frame, tiles, workers = dataclasses.replace(prep.frame), prep.tiles, prep.workers
    device = frame.device
    with wp.ScopedDevice(device):
        frame.rgba = wp.empty((height, width), dtype=wp.vec4f)  # as NumPy: float32 (H, W, 4); a new one a frame
        max_pixels = max(t.pixel_count for t in tiles)
        # the automatic bands (no tile size, no budget) each keep buffers of their own while that is
        # no more than a frame's state (then a band keeps its rays for the next frame); else each
        # worker reuses one set for its tiles
        per_tile = (len(tiles) > workers and settings.tile_size is None and settings.max_memory is None
                    and len(tiles) * max_pixels * bytes_per_pixel(settings.precision) <= _POOL_LATEST_MAX)
        held = []
        lock = threading.Lock()

        def buffers_for(tile: Tile | None, current):
            if current is not None and not per_tile:
                return current
            b = _take_buffers(frame, max_pixels, tile)
            with lock:
                held.append(b)
            return b

        if workers <= 1:
            buffers = None
            results = []
            for tile in tiles:
                buffers = buffers_for(tile if per_tile or len(tiles) == 1 else None, buffers)
                results.append(_render_tile(frame, tile, buffers))
            _give_back(frame, max_pixels, held)
        else:
            # each worker owns its buffers and counters: CPU atomics are plain read-modify-writes
            queue = list(reversed(tiles))

            def work(own: Tile | None = None):
                """``own``: this worker's one tile (as many tiles as workers: each keeps its tile, and the
                buffers holding its rays), else tiles from the queue."""
                with wp.ScopedDevice(device):
                    if own is not None:
                        return [_render_tile(frame, own, buffers_for(own, None))]
                    done = []
                    buffers = None
                    while True:
                        with lock:
                            if not queue:
                                return done
                            tile = queue.pop()
                        buffers = buffers_for(tile, buffers)
                        done.append(_render_tile(frame, tile, buffers))

            own = tiles if len(tiles) == workers else [None] * workers
            # the calling thread works too: one thread fewer to wake (a woken thread can start late)
            futures = [_executor(workers - 1).submit(work, own[i]) for i in range(1, workers)]
            results = work(own[0])
            results += [r for f in futures for r in f.result()]
            _give_back(frame, max_pixels, held)
        samples_taken = sum(r[0] for r in results)
        image = frame.rgba.numpy()
        if settings.compositing == "paper" and any(r[1] for r in results):
            warnings.warn("paper compositing: T * A * LEN / L_ref exceeded T for some samples; "
                          "transmittance was clamped so it never grows (SPEC 6)", PaperClampWarning, stacklevel=3)
    npix = width * height
    _fill_stats(stats, plan.plane_count, npix * plan.plane_count, samples_taken, start, effects)
    return image


@dataclass
class _Prepared:
    """What a frame of one (scene, settings) needs before its tiles: the same for every frame of them."""

    effects: EffectSet
    plan: SlabPlan | None
    exposure: float
    frame: _Frame | None = None
    tiles: list | None = None
    workers: int = 1


# Scenes are frozen values (their volume's data changes only with Volume.updated(), which bumps its
# version), so a scene rendered again with the same settings reuses its device arguments, checks and
# plan: a repeated frame starts its tiles at once.
_prepared_cache: weakref.WeakKeyDictionary[Scene, dict] = weakref.WeakKeyDictionary()
_PREPARED_PER_SCENE = 4


def _prepared(scene: Scene, settings: RenderSettings, general: bool) -> _Prepared:
    key = (settings, general, scene.volume.version, tuple(sorted(LEVERS.items())))
    try:
        hash(key)
    except TypeError:  # settings holding an unhashable value: prepared afresh
        return _prepare(scene, settings, general)
    with _pool_lock:
        per_scene = _prepared_cache.get(scene)
        prep = per_scene.get(key) if per_scene is not None else None
    if prep is None:
        prep = _prepare(scene, settings, general)
        with _pool_lock:
            per_scene = _prepared_cache.setdefault(scene, {})
            if len(per_scene) >= _PREPARED_PER_SCENE:
                per_scene.pop(next(iter(per_scene)))
            per_scene[key] = prep
    return prep


def _prepare(scene: Scene, settings: RenderSettings, general: bool) -> _Prepared:
    if general:
        scene, effects, lights = general_form(scene, settings)
    else:
        effects, lights = effect_set(scene, settings), active_lights(scene)
    check_precision(scene, settings.precision)
    width, height = settings.width, settings.height
    plan = plan_slabs(scene, settings)
    exposure = scene.camera.exposure_scale
    if plan is None:
        return _Prepared(effects=effects, plan=None, exposure=exposure)

    from . import device as dev

    dev.ensure_warp()
    import warp as wp

    from .kernels.types import DTYPES, types_for

    device = _device(settings.device)
    precision = settings.precision
    dtype = DTYPES[precision]
    T = types_for(dtype)

    dv = dev.device_volume(scene.volume, precision, device, need_gradients=effects.normals)
    frame = _Frame(
        effects=effects, plan=plan, dtype=dtype, device=device,
        grid=dev.grid_arg(scene.volume, dv, precision),
        view=dev.view_arg(scene.camera, scene.volume, width, height, plan.t_near, plan.dt, plan.plane_count,
                          plan.ref_length_world, precision),
        tf=dev.transfer_arg(scene.transfer, precision, device),
        lights=dev.lights_arg(lights, precision, device),
        shade=dev.shade_arg(scene.material, scene.volume, dv.g_eps, settings.early_termination, precision),
        values=dv.values,
        nodes=dv.nodes if effects.node_gradients else dev.dummy_nodes(precision, device),
        exposure=exposure, background=T.vec3(*settings.background),
        skip_empty=settings.compositing == "physical" and LEVERS["empty_space_skipping"],
        ray_inputs=(weakref.ref(scene.camera), weakref.ref(scene.volume), width, height, plan, str(device),
                    precision),
    )
    tiles = split_tiles(width, height, settings, bytes_per_pixel(precision))
    workers = min(resolve_threads(settings, bytes_per_pixel(precision)), len(tiles)) if device.is_cpu else 1
    with wp.ScopedDevice(device):
        # empty-space skipping: with physical compositing a sample of opacity 0 changes nothing
        if frame.skip_empty:
            frame.cell_visible, boxes = dev.cell_visibility(dv, scene.transfer, frame.tf, precision, device)
            if boxes is not None:
                frame.grid.bucket_visible = boxes  # this frame's own GridArg (grid_arg builds a new one)
        else:
            frame.cell_visible = dev.dummy_visibility(device)
        _compile(frame)  # every kernel loaded before any worker thread launches one
    return _Prepared(effects=effects, plan=plan, exposure=exposure, frame=frame, tiles=tiles, workers=workers)


# ----------------------------------------------------------------------------- tiles


@dataclass(frozen=True)
class Tile:
    """Pixels (row_start + row_step * i, col_start + c) for i < row_count, c < col_count."""

    row_start: int
    row_step: int
    row_count: int
    col_start: int
    col_count: int

    @property
    def pixel_count(self) -> int:
        return self.row_count * self.col_count


def bytes_per_pixel(precision: str) -> int:
    """Per-pixel state of a tile: 5 vec3 and a scalar of ray data in ``precision``, the colour and
    transmittance accumulators in float64, a plane range and last plane, an entrant slot, three
    list slots and the live list's cell (3 int32) and fractions (a vec3)."""
    s = 4 if precision == "float32" else 8
    return 16 * s + 24 + 8 + 8 + 4 + 4 + 3 * 4 + 12 + 3 * s


def resolve_threads(settings: RenderSettings, pixel_bytes: int | None = None) -> int:
    """Worker threads: as asked (None: all cores), no more than the memory budget can feed one pixel each."""
    threads = getattr(settings, "threads", None)
    threads = max(1, os.cpu_count() or 1) if threads is None else threads
    budget = getattr(settings, "max_memory", None)
    if budget is not None and pixel_bytes:
        threads = max(1, min(threads, budget // pixel_bytes))
    return threads


_BANDS_FROM_BYTES = 16 * 2**20  # a thread's row group above this: bands instead
_BAND_BYTES = 9 * 2**19  # 4.5 MB of per-pixel state a band


def split_tiles(width: int, height: int, settings: RenderSettings, pixel_bytes: int) -> list[Tile]:
    """The screen split of the paper: by explicit tile size, else interleaved row groups.

    Interleaved rows (group g takes rows g, g + G, ...) balance work between threads
    without extra tiles; G grows until the tiles the threads hold at once fit ``max_memory``.
    Without a budget, a frame whose row groups would hold over 16 MB of state each is cut into
    bands of adjacent rows (about 4.5 MB each) instead.
    """
    tile_size = getattr(settings, "tile_size", None)
    if tile_size is not None:
        tw, th = tile_size
        return [Tile(y, 1, min(th, height - y), x, min(tw, width - x))
                for y in range(0, height, th) for x in range(0, width, tw)]
    threads = resolve_threads(settings, pixel_bytes)
    # one row group a thread: per-tile work (setup, entrant sort, launches) is paid once per thread;
    # interleaved rows already give the threads the same work (two a thread measured 0.9 ms slower)
    groups = min(height, threads)
    budget = getattr(settings, "max_memory", None)
    if budget is None and width * -(-height // groups) * pixel_bytes > _BANDS_FROM_BYTES:
        # a big frame: bands of adjacent rows whose state stays in cache, taken from a queue
        # (1024x1024 at 256 samples a ray: 12 % faster than two row groups)
        rows = max(1, _BAND_BYTES // (width * pixel_bytes))
        return [Tile(y, 1, min(rows, height - y), 0, width) for y in range(0, height, rows)]
    if budget is not None:
        # the budget is the total: every worker thread holds one tile's state at a time
        max_pixels = budget // (pixel_bytes * threads)
        if max_pixels < 1:
            raise InputError(f"RenderSettings.max_memory: {budget} bytes cannot hold one pixel's state "
                             f"({pixel_bytes} bytes)")
        while groups < height and width * -(-height // groups) > max_pixels:
            groups = min(height, max(groups + 1, groups * 2))
        if width * -(-height // groups) > max_pixels:  # one row is too much: split the columns too
            cols = max_pixels
            return [Tile(y, 1, 1, x, min(cols, width - x)) for y in range(height) for x in range(0, width, cols)]
    return [Tile(g, groups, len(range(g, height, groups)), 0, width) for g in range(groups)]


@dataclass
class _Frame:
    """Everything a tile needs, shared read-only by the worker threads."""

    effects: EffectSet
    plan: SlabPlan
    dtype: object
    device: object
    grid: object
    view: object
    tf: object
    lights: object
    shade: object
    values: object
    nodes: object  # vec4 (node gradient, value) or a dummy
    exposure: float
    background: object
    skip_empty: bool
    rgba: object = None
    cell_visible: object = None
    # what process 1 depends on: (camera, volume) weak references, image size, plan, device, precision
    ray_inputs: tuple | None = None


def _fused_sweep(frame: _Frame) -> bool:
    """CPU: a whole tile in one launch (sweep.py); GPU: one launch per process and plane."""
    return frame.device.is_cpu and LEVERS["fused_sweep"]


def _kernels(frame: _Frame) -> tuple:
    """(render_tile,) for the CPU's one launch per tile, else
    (ray setup, count entrants, scatter entrants, advance, shade, resolve)."""
    from .kernels.p1_ray_setup import ray_setup_kernel
    from .kernels.p2_samples import advance_kernel, entrant_kernels
    from .kernels.p4_shade_composite import resolve_kernel, shade_composite_kernel
    from .kernels.sweep import tile_kernel

    if _fused_sweep(frame):
        return (tile_kernel(frame.effects, frame.skip_empty),)
    ortho = frame.effects.projection == "orthographic"
    return (ray_setup_kernel(frame.dtype), *entrant_kernels(frame.dtype),
            advance_kernel(frame.dtype, frame.effects.grid, frame.skip_empty, ortho),
            shade_composite_kernel(frame.effects), resolve_kernel(frame.dtype))


def _compile(frame: _Frame) -> None:
    import warp as wp

    for kernel in _kernels(frame):
        wp.load_module(kernel.module, device=frame.device)


_POOL_BYTES_MAX = 64 * 2**20  # tile state of earlier frame shapes kept besides the latest; the oldest go first
_POOL_LATEST_MAX = 256 * 2**20  # the latest frame's tile state is kept up to this size
_pool: dict = {}  # (dtype, device, pixels, planes) -> free _TileBuffers, the latest frame shape last
_pool_lock = threading.Lock()
_pool_executor = None


def _executor(workers: int):
    """The tile threads, kept between frames (starting threads every frame costs time)."""
    global _pool_executor
    from concurrent.futures import ThreadPoolExecutor

    with _pool_lock:
        if _pool_executor is None or _pool_executor._max_workers < workers:
            _pool_executor = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="vrwarp-tile")
        return _pool_executor


def _wake_workers() -> None:
    """Give the (idle) tile threads something to do now, so they are running when the tiles come."""
    executor = _pool_executor
    if executor is not None:
        for _ in range(executor._max_workers):
            executor.submit(time.sleep, 0)


def _pool_key(frame: _Frame, pixels: int) -> tuple:
    return frame.dtype, str(frame.device), pixels, frame.plan.plane_count


def _take_buffers(frame: _Frame, pixels: int, tile: Tile | None = None) -> "_TileBuffers":
    """A worker's tile state: reused from the last frame of the same shape (the one holding ``tile``'s
    rays if there is one), else new."""
    with _pool_lock:
        free = _pool.get(_pool_key(frame, pixels))
        buffers = None
        if free:
            held = [i for i, b in enumerate(free) if tile is not None and _rays_ready(b, frame, tile)]
            buffers = free.pop(held[0] if held else -1)
    if buffers is None:
        return _TileBuffers(frame, pixels)
    if buffers.plan != frame.plan:
        buffers.plane_depth.assign(_plane_depths(frame.plan))
        buffers.plan = frame.plan
    return buffers


def _give_back(frame: _Frame, pixels: int, used: list) -> None:
    """Keep the buffers for later frames: frames of a few shapes in turn (a benchmark, an
    interactive session with two views) each keep theirs, up to _POOL_BYTES_MAX in all."""
    if sum(b.nbytes for b in used) > _POOL_LATEST_MAX:
        return  # a one-off huge frame does not keep its memory after render() returns
    key = _pool_key(frame, pixels)
    with _pool_lock:
        free = _pool.pop(key, [])
        free.extend(used)
        _pool[key] = free  # the most recent shape last (the next frame of it needs as much)
        total = sum(b.nbytes for free in _pool.values() for b in free)
        while total > _POOL_BYTES_MAX and len(_pool) > 1:
            total -= sum(b.nbytes for b in _pool.pop(next(iter(_pool))))


def _plane_depths(plan: SlabPlan) -> np.ndarray:
    """t_k = t_near + (k + 1/2) dt for every plane (float64, as SlabPlan.plane_depth)."""
    return plan.t_near + (np.arange(plan.plane_count, dtype=np.float64) + 0.5) * plan.dt


class _TileBuffers:
    """One worker's per-pixel state, sized for its largest tile and reused across tiles."""

    def __init__(self, frame: _Frame, pixels: int):
        import warp as wp

        from .kernels.types import types_for

        T = types_for(frame.dtype)
        dev = frame.device
        self.nbytes = pixels * bytes_per_pixel(frame.effects.precision)
        self.vec = [wp.empty(pixels, dtype=T.vec3, device=dev) for _ in range(5)]  # o_w, step_w, o_g, step_g, view
        self.segment_ratio = wp.empty(pixels, dtype=frame.dtype, device=dev)
        self.plane_range = wp.empty(pixels, dtype=wp.vec2i, device=dev)
        self.last_plane = wp.empty(pixels, dtype=wp.int32, device=dev)
        self.color = wp.empty(pixels, dtype=wp.vec3d, device=dev)  # accumulators: float64 at both precisions
        self.transmittance = wp.empty(pixels, dtype=wp.float64, device=dev)
        self.live = wp.empty(pixels, dtype=wp.int32, device=dev)
        self.live_cell = wp.empty(pixels, dtype=wp.vec3i, device=dev)  # each live sample's cell and fractions
        self.live_fraction = wp.empty(pixels, dtype=T.vec3, device=dev)
        self.active = wp.empty(2 * pixels, dtype=wp.int32, device=dev)  # two halves: even and odd planes
        self.entrants = wp.empty(pixels, dtype=wp.int32, device=dev)  # pixels sorted by first plane
        self.clamp_flag = wp.zeros(1, dtype=wp.int32, device=dev)
        planes = frame.plan.plane_count
        self.per_plane = wp.empty(planes, dtype=wp.int32, device=dev)
        self.cursor = wp.empty(planes, dtype=wp.int32, device=dev)
        self.entrants_start = wp.empty(planes + 1, dtype=wp.int32, device=dev)
        self.plane_depth = wp.array(_plane_depths(frame.plan), dtype=frame.dtype, device=dev)
        self.plan = frame.plan  # the plan plane_depth holds
        self.rays_of = None  # (frame.ray_inputs, tile) whose rays the buffers hold (CPU tile launch)
        self.counts = wp.empty((planes, 2), dtype=wp.int32, device=dev)  # per plane: live samples, active pixels
        self.rays = T.RayArg()
        r = self.rays
        r.origin_world, r.step_world, r.origin_grid, r.step_grid, r.view_dir = self.vec
        r.segment_ratio, r.plane_range, r.color, r.transmittance = (self.segment_ratio, self.plane_range, self.color,
                                                                    self.transmittance)
        r.last_plane = self.last_plane
        self.lists = T.ListArg()
        lists = self.lists
        lists.plane_depth, lists.entrants, lists.entrants_start = self.plane_depth, self.entrants, self.entrants_start
        lists.active, lists.counts = self.active, self.counts
        lists.live, lists.live_cell, lists.live_fraction = self.live, self.live_cell, self.live_fraction
        lists.clamp_flag = self.clamp_flag


def _render_tile(frame: _Frame, tile: Tile, b: _TileBuffers) -> tuple[int, bool]:
    """Processes 1-4 for one tile; writes its pixels of ``frame.rgba``. Returns (samples taken, clamped)."""
    import warp as wp

    kernels = _kernels(frame)
    dtype = frame.dtype
    n_pix = tile.pixel_count
    tile_vec = wp.vec4i(tile.row_start, tile.row_step, tile.col_start, tile.col_count)
    planes = frame.plan.plane_count
    if len(kernels) == 1:  # the CPU: the whole tile in one launch
        ready = _rays_ready(b, frame, tile)
        b.rays_of = None  # until the launch has written them
        wp.launch(kernels[0], dim=1, inputs=[frame.view, tile_vec, n_pix, planes, frame.grid,
                                             frame.cell_visible, frame.values, frame.nodes, frame.tf, frame.lights,
                                             frame.shade, dtype(frame.exposure), frame.background, b.cursor,
                                             int(ready)],
                  outputs=[b.lists, b.rays, frame.rgba])
        b.rays_of = (frame.ray_inputs, tile)
    else:
        b.rays_of = None
        _launch_tile_processes(frame, tile_vec, n_pix, b, kernels)
    taken = int(b.counts.numpy()[:, 0].sum())
    return taken, bool(b.clamp_flag.numpy()[0])


def _rays_ready(b: _TileBuffers, frame: _Frame, tile: Tile) -> bool:
    """True when ``b`` holds this tile's rays, plane ranges and entrants for this frame's view already.

    Process 1 depends only on the camera, the volume's geometry, the image size and the planes, so
    frames that change only the data, the transfer function, lights or material skip it."""
    if b.rays_of is None or frame.ray_inputs is None or not LEVERS["keep_rays"]:
        return False
    (camera, volume, *rest), held_tile = b.rays_of
    want_camera, want_volume, *want_rest = frame.ray_inputs
    return (held_tile == tile and camera() is not None and camera() is want_camera()
            and volume() is not None and volume() is want_volume() and rest == want_rest)


def _launch_tile_processes(frame: _Frame, tile_vec, n_pix: int, b: _TileBuffers, kernels: tuple) -> None:
    """One launch per process (and per plane for processes 2-4), with worker loops of one worker per item."""
    import warp as wp

    setup_k, count_entrants, scatter_entrants, advance_k, shade_k, resolve_k = kernels
    dtype = frame.dtype
    one_worker = frame.device.is_cpu and not LEVERS["gpu_style_launches"]

    def workers(n: int) -> int:
        """Kernels are worker loops: one worker on the CPU (arguments read once per launch), n on a GPU."""
        return 1 if one_worker else max(n, 1)

    b.clamp_flag.zero_()
    # process 1: every pixel's ray and plane range; the pixels listed by first plane (a counting sort)
    wp.launch(setup_k, dim=workers(n_pix), inputs=[frame.view, frame.grid, tile_vec, n_pix, workers(n_pix),
                                                   b.plane_depth],
              outputs=[*b.vec, b.segment_ratio, b.plane_range, b.color, b.transmittance])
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
        stride = workers(n_pix)
        advance = wp.launch(advance_k, dim=stride, inputs=[0, stride, frame.grid, b.rays, frame.cell_visible],
                            outputs=[b.lists], record_cmd=True)
        shade = wp.launch(shade_k, dim=stride, inputs=[0, stride, frame.grid, frame.values, frame.nodes, frame.tf,
                                                       frame.lights, frame.shade, b.lists],
                          outputs=[b.rays], record_cmd=True)
        for k in range(frame.plan.plane_count):
            for launch in (advance, shade):
                launch.set_param_at_index(0, k)
                launch.launch()

    # process 5 (in memory): this tile's final pixels
    wp.launch(resolve_k, dim=workers(n_pix), inputs=[tile_vec, dtype(frame.exposure), frame.background, b.color,
                                                     b.transmittance, n_pix, workers(n_pix)], outputs=[frame.rgba])


def _fill_stats(stats, planes, nominal, taken, start, effects: EffectSet) -> None:
    if stats is None:
        return
    stats.update(planes=planes, samples_nominal=nominal, samples_taken=taken,
                 seconds=time.perf_counter() - start, variant=effects.variant_name())
