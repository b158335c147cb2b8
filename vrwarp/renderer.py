"""The Renderer: one object that owns everything kept between frames.

It holds the prepared frames (checks, plan, device arguments and kernels of a (scene, settings)
pair), the tile buffers, the tile threads, the device copies of volumes and structs, and the
benchmark :class:`Levers`. ``vrwarp.render(scene, settings)`` uses a default Renderer made on
first use; a program that wants the memory back, or two independent sets of caches, makes its own:

    with vr.Renderer() as renderer:
        image = renderer.render(scene, settings)

Images do not depend on which Renderer renders them, nor on what it rendered before.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
import warnings
import weakref
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .errors import EmptyFrameWarning, InputError, PaperClampWarning, SaturatedFrameWarning
from .scene import Scene
from .driver.levers import Levers
from .settings import RenderSettings

__all__ = ["Renderer", "Levers", "render", "estimate_error", "default_renderer"]

PREPARED_PER_SCENE = 4  # (settings, ...) variants kept per scene object


class Renderer:
    """Renders scenes; owns the caches, tile buffers and threads that make repeated frames fast.

    ``levers``: a :class:`Levers` value (benchmark switches; default: all on).
    Thread-safe: several threads may render with one Renderer (their frames share its caches).
    """

    def __init__(self, levers=None):
        from .device import DeviceCache
        from .driver.frame import BufferPool

        self.levers = levers if levers is not None else Levers()
        if not isinstance(self.levers, Levers):
            raise InputError(f"Renderer: levers must be a vrwarp.Levers, got {type(levers).__name__}",
                             field="Renderer.levers")
        self.device_cache = DeviceCache()
        self.pool = BufferPool()
        self._prepared: weakref.WeakKeyDictionary[Scene, dict] = weakref.WeakKeyDictionary()
        self._lock = threading.Lock()
        self._executor: ThreadPoolExecutor | None = None
        self._executor_workers = 0
        self._closed = False

    # ------------------------------------------------------------------ lifetime

    def close(self) -> None:
        """Free the caches and buffers and stop the tile threads. A closed Renderer can still render:
        it starts afresh."""
        with self._lock:
            executor, self._executor, self._executor_workers = self._executor, None, 0
            self._prepared.clear()
        if executor is not None:
            executor.shutdown(wait=True)
        self.pool.clear()
        self.device_cache.clear()

    def __enter__(self) -> "Renderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ rendering

    def render(self, scene: Scene, settings: RenderSettings | None = None, stats: dict | None = None, *,
               general: bool = False, error_estimate: bool = False) -> np.ndarray:
        """Render to float32 ``(H, W, 4)``: linear RGB and alpha, row 0 at the top (docs/rendering-model.md).

        ``stats``, when given, is filled with ``planes``, ``samples_nominal`` (W*H*planes),
        ``samples_taken`` (listed samples processed: live, and not in empty space), ``candidates`` (the
        (pixel, plane) pairs process 2 tested; brick leaping leaves empty bricks out), ``seconds`` and
        ``variant``. ``general=True`` runs the general kernel (every term, zero-valued inputs; see
        :func:`vrwarp.effects.general_form`) instead of the scene's specialized variant: same image.
        ``error_estimate=True`` (needs ``stats``) adds the frame's estimated PSNR against its converged
        image (:func:`vrwarp.estimate.estimate_psnr`): ``psnr_estimate_db``, ``psnr_estimate_order``,
        ``psnr_estimate_samples``, ``psnr_estimate_seconds``, ``psnr_estimate_note``; ``seconds`` stays
        the frame's own.
        """
        if error_estimate and stats is None:
            raise InputError("render: error_estimate=True needs a stats dict to put the estimate in",
                             field="stats")
        image = self._render(scene, settings, stats, general)
        if error_estimate:
            stats.update(self.estimate_error(scene, settings, general=general, planes=stats["planes"]))
        return image

    def estimate_error(self, scene: Scene, settings: RenderSettings | None = None, *, general: bool = False,
                       planes: int | None = None) -> dict:
        """The estimated PSNR of ``scene`` rendered with ``settings`` (see :meth:`render`'s
        ``error_estimate``), without rendering the frame itself. ``planes``: its samples per ray, when
        known (else from the slab plan)."""
        from .estimate import estimate_psnr
        from .driver.plan import plan_slabs

        settings = _checked(scene, settings, "estimate_error")
        if planes is None:
            plan = plan_slabs(scene, settings)
            planes = 0 if plan is None else plan.plane_count
        return estimate_psnr(lambda sc, st: self._render(sc, st, None, general), scene, settings, planes)

    def _render(self, scene: Scene, settings: RenderSettings | None, stats: dict | None,
                general: bool, slab_plan=None) -> np.ndarray:
        """``slab_plan`` (internal): render on these planes instead of the scene's own (a sort-last brick
        on the whole volume's planes, vrwarp/studies/sortlast.py, docs/scale.md)."""
        settings = _checked(scene, settings, "render")
        start = time.perf_counter()
        if settings.threads != 1:
            self._wake_workers()  # while this thread prepares the frame: a CPU idle since the last frame is slow
        prep = self._prepare(scene, settings, general, slab_plan)
        plan = prep.plan
        if plan is None:
            _warn(f"the volume's box is not in the camera's view (behind it, or outside its clipping range "
                  f"{scene.camera.clipping_range}): the frame is the background", EmptyFrameWarning)
            image = np.zeros((settings.height, settings.width, 4), dtype=np.float32)
            # saturate at the float32 maximum rather than overflow to inf
            image[..., :3] = np.minimum(prep.exposure * np.asarray(settings.background, dtype=np.float64),
                                        float(np.finfo(np.float32).max))
            _fill_stats(stats, 0, 0, 0, start, prep.effects)
            return image
        image, samples_taken, clamped, thread_busy, candidates = self._run_tiles(prep, settings)
        if clamped:
            _warn_paper_clamp()
        _check_exposure(image, scene, settings)
        _fill_stats(stats, plan.plane_count, settings.width * settings.height * plan.plane_count, samples_taken,
                    start, prep.effects)
        if stats is not None:
            # how the tiles' work fell on the threads (their busy seconds; the calling thread first), and the
            # device bytes a volume node holds
            stats.update(thread_busy_s=thread_busy, bytes_per_node=_node_bytes(prep, settings),
                         candidates=candidates)
            if scene.volume.sparse:  # a wp.Volume: bytes_per_node is its footprint over the domain's nodes
                from .driver.plan import sparse_bytes

                grid, ours, voxels = sparse_bytes(scene.volume)
                stats.update(sparse_bytes=grid + ours, bytes_per_stored_voxel=(grid + ours) / max(voxels, 1))
        return image

    def _prepare(self, scene: Scene, settings: RenderSettings, general: bool, slab_plan=None):
        """The prepared frame of (scene, settings), reused while the volume's version is the same."""
        from .driver.frame import prepare

        def prepared():
            return prepare(scene, settings, general, self.levers, self.device_cache, slab_plan)

        key = (settings, general, scene.volume.version, slab_plan)
        try:
            hash(key)
        except TypeError:  # settings holding an unhashable value: prepared afresh
            return prepared()
        with self._lock:
            per_scene = self._prepared.get(scene)
            prep = per_scene.get(key) if per_scene is not None else None
        if prep is None:
            prep = prepared()
            with self._lock:
                per_scene = self._prepared.setdefault(scene, {})
                if len(per_scene) >= PREPARED_PER_SCENE:
                    per_scene.pop(next(iter(per_scene)))
                per_scene[key] = prep
        return prep

    def _run_tiles(self, prep, settings: RenderSettings) -> tuple[np.ndarray, int, bool, list, int]:
        """Every tile of the frame on ``prep.workers`` threads (the calling one included)."""
        import warp as wp

        from .driver.frame import render_tile
        from .driver.plan import bytes_per_pixel

        frame, tiles, workers = dataclasses.replace(prep.frame), prep.tiles, prep.workers
        device = frame.device
        pool = self.pool
        with wp.ScopedDevice(device):
            frame.rgba = wp.empty((settings.height, settings.width), dtype=wp.vec4f)  # a new one a frame
            max_pixels = max(t.pixel_count for t in tiles)
            # the automatic bands (no tile size, no budget) each keep buffers of their own while that is
            # no more than a frame's state (then a band keeps its rays for the next frame); else each
            # worker reuses one set for its tiles
            per_tile = (len(tiles) > workers and settings.tile_size is None and settings.max_memory is None
                        and len(tiles) * max_pixels * bytes_per_pixel(settings.precision) <= pool.latest_max)
            held, lock = [], threading.Lock()
            busy = {}  # per thread: seconds spent rendering tiles

            def timed_tile(tile, buffers):
                t0 = time.perf_counter()
                result = render_tile(frame, tile, buffers)
                seconds = time.perf_counter() - t0
                with lock:
                    me = threading.get_ident()
                    busy[me] = busy.get(me, 0.0) + seconds
                return result

            def buffers_for(tile, current):
                if current is not None and not per_tile:
                    return current
                b = pool.take(frame, max_pixels, tile)
                with lock:
                    held.append(b)
                return b

            queue = list(reversed(tiles))
            cancel = threading.Event()  # Ctrl-C in the calling thread: the others take no new tile

            def work(own=None):
                """``own``: this worker's one tile (as many tiles as workers: each keeps its tile and the
                buffers holding its rays), else tiles from the queue."""
                with wp.ScopedDevice(device):
                    if own is not None:
                        return [timed_tile(own, buffers_for(own, None))]
                    done, buffers = [], None
                    while True:
                        with lock:
                            if not queue or cancel.is_set():
                                return done
                            tile = queue.pop()
                        keep = per_tile or len(tiles) == 1 or workers > 1
                        buffers = buffers_for(tile if keep else None, buffers)
                        done.append(timed_tile(tile, buffers))

            try:
                if workers <= 1:
                    results = work()
                else:
                    # each worker owns its buffers and counters: CPU atomics are plain read-modify-writes
                    own = tiles if len(tiles) == workers else [None] * workers
                    # the calling thread works too: one thread fewer to wake (a woken thread can start late)
                    executor = self._tile_threads(workers - 1)
                    futures = [executor.submit(work, own[i]) for i in range(1, workers)]
                    try:
                        results = work(own[0])
                    except BaseException:
                        cancel.set()
                        for f in futures:  # their tiles in flight finish; the buffers must come back
                            f.exception()
                        raise
                    results += [r for f in futures for r in f.result()]
            finally:
                pool.give_back(frame, max_pixels, held)
            image = frame.rgba.numpy()
        me = threading.get_ident()  # the calling thread first
        thread_busy = [busy.get(me, 0.0)] + [v for k, v in busy.items() if k != me]
        return (image, sum(r[0] for r in results), any(r[1] for r in results), thread_busy,
                sum(r[2] for r in results))

    # ------------------------------------------------------------------ tile threads

    def _tile_threads(self, workers: int) -> ThreadPoolExecutor:
        """The tile threads, kept between frames (starting threads every frame costs time)."""
        with self._lock:
            if self._executor is None or self._executor_workers < workers:
                old = self._executor
                self._executor = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="vrwarp-tile")
                self._executor_workers = workers
                if old is not None:
                    old.shutdown(wait=False)
            return self._executor

    def _wake_workers(self) -> None:
        """Give the (idle) tile threads something to do now, so they are running when the tiles come."""
        executor, n = self._executor, self._executor_workers
        if executor is not None:
            for _ in range(n):
                executor.submit(time.sleep, 0)


SATURATED_SHARE = 0.5  # of the covered pixels with a channel at 1 or more: "mostly saturated"
# pixels the saturation share is estimated from (a regular subsample: +-1.6 % at 2 sigma around the 50 % it is
# checked against, for ~0.05 ms a frame; every pixel of a 250^2 frame took 0.3 ms, 4 % of a two-thread frame)
EXPOSURE_PIXELS = 4096


def _checked(scene, settings, what: str) -> RenderSettings:
    """``settings`` (default: RenderSettings()) after checking both arguments' types."""
    settings = settings if settings is not None else RenderSettings()
    if not isinstance(scene, Scene):
        raise InputError(f"{what}: expected a vrwarp.Scene, got {type(scene).__name__}", field="scene")
    if not isinstance(settings, RenderSettings):
        raise InputError(f"{what}: expected vrwarp.RenderSettings, got {type(settings).__name__}", field="settings")
    return settings


def _warn(text: str, category) -> None:
    """Python's usual once-per-place warning (an animation of empty frames says it once)."""
    warnings.warn(text, category, stacklevel=5)  # vrwarp.render's caller (past Renderer._render and .render)


def _check_exposure(image: np.ndarray, scene: Scene, settings: RenderSettings) -> None:
    """Say why a frame came out empty or mostly saturated (lights' E, the exposure)."""
    if not image[..., 3].max() > 1e-3:
        if not any(settings.background):
            _warn("the frame is empty: no sample of the volume in view has a non-zero opacity (check the "
                  "transfer function's opacities against the data's values, and the camera)", EmptyFrameWarning)
        return
    step = max(1, math.ceil(math.sqrt(image.shape[0] * image.shape[1] / EXPOSURE_PIXELS)))
    sample = image[::step, ::step]  # a share, not a count: a regular subsample of the pixels will do
    covered = sample[..., 3] > 1e-3
    n = int(np.count_nonzero(covered))
    # max over the colour axis by hand: numpy's reduction along a length-3 axis costs ms a frame
    brightest = np.maximum(np.maximum(sample[..., 0], sample[..., 1]), sample[..., 2])
    saturated = int(np.count_nonzero(covered & (brightest >= 1.0)))
    if n and saturated > SATURATED_SHARE * n:
        strengths = ", ".join(f"{type(l).__name__} E {tuple(round(float(x), 4) for x in l.strength)}"
                              for l in scene.lights) or "no lights (emission only)"
        _warn(f"the frame is mostly saturated ({saturated / n:.0%} of its covered pixels reach 1.0): lights "
              f"{strengths}, camera exposure x{scene.camera.exposure_scale:g}; lower the intensities or the "
              f"exposure", SaturatedFrameWarning)


def _warn_paper_clamp() -> None:
    """Once per render call (a fresh registry each time), whatever the host's filters' 'default' action."""
    warnings.warn_explicit("paper compositing: T * A * LEN / L_ref exceeded T for some samples; "
                           "transmittance was clamped so it never grows (docs/rendering-model.md, section 6)",
                           PaperClampWarning, __file__, 0, module="vrwarp.renderer", registry={})


def _node_bytes(prep, settings: RenderSettings) -> int:
    from .driver.plan import bytes_per_node

    effects = prep.effects
    if getattr(effects, "value_type", "") == "nanovdb":  # a wp.Volume: its whole footprint over the domain's nodes
        from .driver.plan import sparse_bytes

        volume = prep.frame.ray_inputs[1]()
        grid, ours, _ = sparse_bytes(volume)
        return round((grid + ours) / max(int(np.prod(volume.shape)), 1), 4)
    shadow_layers = prep.frame.shadow.shape[0] if getattr(effects, "shadows", False) else 0
    return bytes_per_node(settings.precision, effects.node_gradients, getattr(effects, "color_field", False),
                          shadow_layers, settings.shadow_resolution, getattr(effects, "gradient_storage", "exact"),
                          getattr(effects, "value_type", ""))


def _fill_stats(stats, planes, nominal, taken, start, effects) -> None:
    if stats is None:
        return
    stats.update(planes=planes, samples_nominal=nominal, samples_taken=taken,
                 seconds=time.perf_counter() - start, variant=effects.variant_name())


_default_lock = threading.Lock()
_default: list = []  # the default Renderer, made on first use (a list: no rebinding of a global)


def default_renderer() -> Renderer:
    """The Renderer that :func:`vrwarp.render` uses."""
    with _default_lock:
        if not _default:
            _default.append(Renderer())
        return _default[0]


def render(scene: Scene, settings: RenderSettings | None = None, stats: dict | None = None, *,
           general: bool = False, error_estimate: bool = False) -> np.ndarray:
    """Render ``scene`` with the default Renderer: see :meth:`Renderer.render`."""
    return default_renderer().render(scene, settings, stats, general=general, error_estimate=error_estimate)


def estimate_error(scene: Scene, settings: RenderSettings | None = None, renderer: Renderer | None = None) -> dict:
    """The estimated PSNR of ``scene`` rendered with ``settings`` against its converged image, from three
    small renders (docs/accuracy.md, "The per-frame estimate"): ``psnr_estimate_db`` (None for paper
    compositing, ``inf`` for an exact frame), ``psnr_estimate_order``, ``psnr_estimate_samples``,
    ``psnr_estimate_seconds`` and ``psnr_estimate_note``. ``renderer``: default :func:`default_renderer`."""
    return (renderer if renderer is not None else default_renderer()).estimate_error(scene, settings)
