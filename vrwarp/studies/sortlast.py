"""One frame of a volume cut into bricks: a slab sweep per brick, the partial images composited in
depth order (sort-last), on a Dask cluster or in this process (docs/scale.md, "One frame larger than
a machine").

- :func:`split_bricks`: the node grid cut into bricks that share their boundary node layer (every
  cell in exactly one brick), each read with one ghost node layer on its inner sides, so the node
  gradients (central differences, rendering model §3) at its own nodes are the whole volume's.
- :func:`brick_scene`: the scene of one brick: the brick's nodes in the whole volume's grid-local
  coordinates and its ``world_from_grid`` (so a sample's grid-local point is the one the whole
  volume's render forms, bit for bit), and a crop box around the cells it owns, half-open on its
  inner upper faces (closed where the whole domain's face is), so a sample on a shared face belongs
  to exactly one brick.
- :func:`render_brick`: a brick on the whole volume's planes (its :class:`~vrwarp.driver.plan.SlabPlan`),
  without early termination, on a black background: premultiplied RGBA (C, 1 - T).
- :func:`visibility_order` and :func:`composite`: the bricks front to back for this camera, and the
  over operator ``C = C_f + T_f C_b``, ``T = T_f T_b``.
- :func:`render_sortlast` (in this process) and :func:`render_on_dask` (one Dask task a brick;
  :func:`scatter_bricks` leaves the bricks on the workers for later frames).

The composite equals one render of the whole volume with ``early_termination=0`` to rounding: the
samples of a ray are the same points, their order along the ray is the bricks' visibility order, and
the brick images regroup the products of the per-sample compositing (output images are float32, so
the rounding is float32's whatever the render precision).
"""

from __future__ import annotations

import dataclasses
import os
import time
import warnings
from dataclasses import dataclass

import numpy as np

from ..errors import EmptyFrameWarning, InputError, SaturatedFrameWarning
from ..scene import RectilinearGrid, Scene, UniformGrid, Volume
from ..settings import RenderSettings

__all__ = ["Brick", "split_bricks", "brick_scene", "brick_settings", "global_plan", "render_brick",
           "visibility_order", "composite", "render_sortlast", "scatter_bricks", "render_on_dask", "local_cluster"]

# no dashboard, its HTTP server on a free port (as vrwarp.farm's LocalCluster)
_QUIET_SCHEDULER = (("dashboard", False), ("dashboard_address", "127.0.0.1:0"))


@dataclass(frozen=True)
class Brick:
    """One brick of the node grid: ``index`` in the brick grid; per axis the node range it owns
    (``owned``: first and last node, both faces shared with the neighbours) and the range it reads
    (``read``: ``owned`` plus one ghost node on every inner side), both inclusive; ``last``: the brick
    is the last along that axis (its upper face is the domain's, closed)."""

    index: tuple[int, int, int]
    owned: tuple[tuple[int, int], tuple[int, int], tuple[int, int]]
    read: tuple[tuple[int, int], tuple[int, int], tuple[int, int]]
    last: tuple[bool, bool, bool]

    @property
    def slices(self) -> tuple[slice, slice, slice]:
        """The read range as array slices of the whole volume's values."""
        return tuple(slice(lo, hi + 1) for lo, hi in self.read)

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(hi - lo + 1 for lo, hi in self.read)

    @property
    def cells(self) -> int:
        """Cells the brick owns."""
        return int(np.prod([hi - lo for lo, hi in self.owned]))


def split_bricks(shape, counts=(2, 2, 2)) -> list[Brick]:
    """The node grid of ``shape`` cut into ``counts`` bricks per axis (cells split as evenly as whole
    cells allow), in C order of their index."""
    shape, counts = tuple(int(n) for n in shape), tuple(int(c) for c in counts)
    if len(shape) != 3 or len(counts) != 3:
        raise InputError(f"split_bricks: expected 3 axes, got shape {shape} and counts {counts}", field="counts")
    for a in range(3):
        if not 1 <= counts[a] <= shape[a] - 1:
            raise InputError(f"split_bricks: {counts[a]} bricks along axis {a} of {shape[a] - 1} cells "
                             f"(a brick needs at least one cell)", field="counts")
    faces = [np.round(np.linspace(0, shape[a] - 1, counts[a] + 1)).astype(int) for a in range(3)]
    bricks = []
    for index in np.ndindex(*counts):
        owned = tuple((int(faces[a][i]), int(faces[a][i + 1])) for a, i in enumerate(index))
        read = tuple((max(lo - 1, 0), min(hi + 1, shape[a] - 1)) for a, (lo, hi) in enumerate(owned))
        last = tuple(i == counts[a] - 1 for a, i in enumerate(index))
        bricks.append(Brick(index=tuple(int(i) for i in index), owned=owned, read=read, last=last))
    return bricks


def _below(x: float, precision: str) -> float:
    """The largest number of the render precision below ``x`` (``x`` as that precision rounds it)."""
    if precision == "float32":
        return float(np.nextafter(np.float32(x), np.float32(-np.inf)))
    return float(np.nextafter(x, -np.inf))


def _brick_grid(volume: Volume, brick: Brick):
    """The brick's nodes in the whole volume's grid-local coordinates: a UniformGrid where its node
    coordinates come out bit-identical to the whole grid's, else a RectilinearGrid of them."""
    axes = volume.axes()
    want = [axes[a][lo:hi + 1] for a, (lo, hi) in enumerate(brick.read)]
    if isinstance(volume.grid, UniformGrid):
        g = volume.grid
        grid = UniformGrid(origin=tuple(g.origin[a] + brick.read[a][0] * g.spacing[a] for a in range(3)),
                           spacing=g.spacing)
        if all(np.array_equal(x, w) for x, w in zip(grid.axes(brick.shape), want)):
            return grid
    return RectilinearGrid(*want)


def brick_crop(scene: Scene, brick: Brick, precision: str):
    """The brick's crop box (grid-local): the cells it owns, its inner upper faces open (the largest
    number below the face, in the render precision), met with the scene's own crop box; None when
    that leaves nothing."""
    axes = scene.volume.axes()
    lo = [float(axes[a][brick.owned[a][0]]) for a in range(3)]
    hi = [float(axes[a][brick.owned[a][1]]) if brick.last[a] else _below(float(axes[a][brick.owned[a][1]]), precision)
          for a in range(3)]
    if scene.crop_box is not None:
        lo = [max(x, c) for x, c in zip(lo, scene.crop_box[0])]
        hi = [min(x, c) for x, c in zip(hi, scene.crop_box[1])]
    if not all(l < h for l, h in zip(lo, hi)):
        return None
    return tuple(lo), tuple(hi)


def brick_scene(scene: Scene, brick: Brick, precision: str = "float32", values=None) -> Scene | None:
    """The scene of one brick (None when the scene's crop box leaves it nothing). ``values``: the
    brick's values (read range) when the caller read them itself, else sliced from the scene's volume.
    The transfer function gets the whole volume's opacity unit distance (a brick's smallest spacing
    may differ)."""
    crop = brick_crop(scene, brick, precision)
    if crop is None:
        return None
    vol = scene.volume
    grid = _brick_grid(vol, brick)
    data = np.ascontiguousarray(vol.host_values()[brick.slices] if values is None else values)
    volume = Volume(data, grid, vol.world_from_grid, nonfinite=vol.nonfinite)
    color = None
    if scene.color_volume is not None:
        cv = scene.color_volume
        color = Volume(np.ascontiguousarray(cv.host_values()[brick.slices]), grid, cv.world_from_grid,
                       nonfinite=cv.nonfinite)
    transfer = dataclasses.replace(scene.transfer, unit_distance=scene.unit_distance())
    return scene.replace(volume=volume, transfer=transfer, crop_box=crop, color_volume=color)


def _check_exact(scene: Scene, settings: RenderSettings) -> None:
    """Refuse what sort-last cannot give exactly (docs/scale.md, limits)."""
    if settings.compositing == "preintegrated":
        raise InputError("sort-last: pre-integrated compositing integrates segments between samples, and a segment "
                         "crossing a brick face belongs to neither brick", field="RenderSettings.compositing")
    if settings.blend != "composite":
        raise InputError(f"sort-last: blend {settings.blend!r} is not front-to-back compositing",
                         field="RenderSettings.blend")
    if settings.gradient == "central":
        raise InputError("sort-last: gradient 'central' samples the field beyond the brick's ghost layer",
                         field="RenderSettings.gradient")
    if any(getattr(light, "shadows", False) for light in scene.lights):
        raise InputError("sort-last: a shadow ray sees only its own brick's matter", field="Scene.lights")


def brick_settings(settings: RenderSettings, threads: int | None = None) -> RenderSettings:
    """A brick's settings: no early termination (a ray's T is known only after its front bricks),
    black background (premultiplied RGBA); ``threads`` when given."""
    changes = dict(early_termination=0.0, background=(0.0, 0.0, 0.0))
    if threads is not None:
        changes["threads"] = threads
    return dataclasses.replace(settings, **changes)


def global_plan(scene: Scene, settings: RenderSettings):
    """The whole volume's planes (rendering model §6), which every brick renders on."""
    from ..driver.plan import plan_slabs

    return plan_slabs(scene, settings)


def render_brick(scene: Scene, settings: RenderSettings, plan, renderer=None) -> tuple[np.ndarray, dict]:
    """One brick (a :func:`brick_scene`) on ``plan`` with :func:`brick_settings`: float32 (H, W, 4)
    premultiplied RGBA, and the render's stats (``seconds``, ``samples_taken``, ...)."""
    from ..renderer import default_renderer

    renderer = renderer if renderer is not None else default_renderer()
    stats: dict = {}
    with warnings.catch_warnings():  # most bricks cover only part of the frame; an empty one is expected
        warnings.simplefilter("ignore", EmptyFrameWarning)
        warnings.simplefilter("ignore", SaturatedFrameWarning)
        image = renderer._render(scene, settings, stats, False, slab_plan=plan)
    return image, stats


def visibility_order(scene: Scene, bricks: list[Brick]) -> list[int]:
    """The bricks' positions in ``bricks``, front to back along every ray of ``scene.camera``.

    Along a ray each grid-local coordinate is monotonic, so the brick index along each axis moves
    one way only, away from the eye's slab of bricks (perspective; the eye's grid-local position) or
    in the sign of the forward axis (orthographic). The sum over axes of the index distance from the
    eye's slab therefore grows strictly from one brick of a ray to the next: sorting by it gives
    an order that is right for every ray at once."""
    vol = scene.volume
    grid_from_world = np.linalg.inv(vol.world_from_grid)
    eye, _, _, forward = scene.camera.basis()
    axes = vol.axes()
    counts = [max(b.index[a] for b in bricks) + 1 for a in range(3)]
    faces = [sorted({float(axes[a][b.owned[a][0]]) for b in bricks})[1:] for a in range(3)]  # inner faces
    if scene.camera.projection == "orthographic":
        d = grid_from_world[:3, :3] @ forward
        eye_slab = [0 if d[a] >= 0 else counts[a] - 1 for a in range(3)]
    else:
        e = grid_from_world[:3, :3] @ eye + grid_from_world[:3, 3]
        eye_slab = [int(np.searchsorted(faces[a], e[a], side="right")) for a in range(3)]
    keys = [sum(abs(b.index[a] - eye_slab[a]) for a in range(3)) for b in bricks]
    return sorted(range(len(bricks)), key=lambda i: keys[i])


def composite(images, order=None, background=(0.0, 0.0, 0.0), exposure: float = 1.0) -> np.ndarray:
    """Premultiplied RGBA images composited front to back in ``order`` (default: as given), in float64:
    ``C <- C + T c``, ``T <- T (1 - a)``; the result's RGB is ``C + exposure T background`` and alpha
    ``1 - T``, float32 (H, W, 4) as a render's."""
    images = list(images)
    order = range(len(images)) if order is None else order
    h, w = images[0].shape[:2]
    c = np.zeros((h, w, 3))
    t = np.ones((h, w))
    for i in order:
        img = np.asarray(images[i], dtype=np.float64)
        c += t[..., None] * img[..., :3]
        t *= 1.0 - img[..., 3]
    out = np.empty((h, w, 4), dtype=np.float32)
    out[..., :3] = c + exposure * t[..., None] * np.asarray(background, dtype=np.float64)
    out[..., 3] = 1.0 - t
    return out


def render_sortlast(scene: Scene, settings: RenderSettings | None = None, counts=(2, 2, 2), renderer=None,
                    stats: dict | None = None) -> np.ndarray:
    """The frame as ``counts`` bricks rendered one after another in this process and composited:
    the same image as one render with ``early_termination=0``, to float32 rounding. ``stats`` gets
    per brick its index, seconds, samples taken and bytes."""
    settings = settings if settings is not None else RenderSettings()
    _check_exact(scene, settings)
    plan, bricks = global_plan(scene, settings), split_bricks(scene.volume.shape, counts)
    if plan is None:
        return composite([np.zeros((settings.height, settings.width, 4), np.float32)],
                         background=settings.background, exposure=scene.camera.exposure_scale)
    bs = brick_settings(settings)
    images, rows = [], []
    for brick in bricks:
        sub = brick_scene(scene, brick, settings.precision)
        if sub is None:
            images.append(np.zeros((settings.height, settings.width, 4), np.float32))
            rows.append(dict(index=brick.index, seconds=0.0, samples_taken=0, brick_bytes=0))
            continue
        image, st = render_brick(sub, bs, plan, renderer)
        images.append(image)
        rows.append(dict(index=brick.index, seconds=st["seconds"], samples_taken=st["samples_taken"],
                         brick_bytes=sub.volume.values.nbytes, image_bytes=image.nbytes))
    order = visibility_order(scene, bricks)
    t0 = time.perf_counter()
    out = composite(images, order, settings.background, scene.camera.exposure_scale)
    if stats is not None:
        stats.update(bricks=rows, order=[bricks[i].index for i in order], planes=plan.plane_count,
                     composite_seconds=time.perf_counter() - t0)
    return out


def _brick_task(sub: Scene | None, camera, settings: RenderSettings, plan, shape) -> tuple[np.ndarray, dict]:
    """On a worker: one brick seen by ``camera``, with the worker process's default Renderer (a brick kept
    on the worker between frames keeps its device copy and node gradients there)."""
    start = time.perf_counter()
    if sub is None or plan is None:
        image, st = np.zeros((*shape, 4), np.float32), dict(seconds=0.0, samples_taken=0)
    else:
        image, st = render_brick(sub if sub.camera is camera else sub.replace(camera=camera), settings, plan)
    return image, dict(seconds=st["seconds"], task_seconds=time.perf_counter() - start,
                       samples_taken=st["samples_taken"], pid=os.getpid(),
                       peak_rss_bytes=_peak_rss(),
                       brick_bytes=0 if sub is None else sub.volume.values.nbytes, image_bytes=image.nbytes)


def _peak_rss() -> int | None:
    """This process's peak resident memory in bytes (Linux counts KiB), None where unknown."""
    try:
        import resource
    except ImportError:
        return None
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def scatter_bricks(client, scene: Scene, counts=(2, 2, 2), precision: str = "float32") -> list:
    """The bricks of ``scene`` cut here and sent to the workers once, spread over them: [(Brick,
    future of its scene)], for :func:`render_on_dask`'s ``resident`` (frames of other cameras reuse them)."""
    bricks = split_bricks(scene.volume.shape, counts)
    subs = [brick_scene(scene, b, precision) for b in bricks]
    return list(zip(bricks, client.scatter(subs, hash=False)))  # fresh keys: never an earlier frame's, being released


def local_cluster(workers: int = 2):
    """A LocalCluster of ``workers`` processes (one Dask thread each) on 127.0.0.1, and its client."""
    import logging

    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None, scheduler_kwargs=dict(_QUIET_SCHEDULER),
                           silence_logs=logging.CRITICAL)
    client = Client(cluster, timeout=60, set_as_default=False)
    client.wait_for_workers(workers, timeout=120)
    return cluster, client


def render_on_dask(scene: Scene, settings: RenderSettings | None = None, counts=(2, 2, 2), *, client=None,
                   workers: int = 2, resident: list | None = None, stats: dict | None = None) -> np.ndarray:
    """The frame as one Dask task a brick (``client``, else a new :func:`local_cluster` of ``workers``
    processes, shut down after). The client cuts the bricks and scatters them to the workers (or takes
    ``resident``, bricks a :func:`scatter_bricks` of the same volume left there: only the camera
    travels then), each task renders its brick on the whole volume's planes and returns its partial
    image, the client composites them in visibility order. ``stats`` gets the seconds of each phase
    and of each task."""
    from distributed import wait

    settings = settings if settings is not None else RenderSettings()
    _check_exact(scene, settings)
    plan = global_plan(scene, settings)
    own = client is None
    cluster = None
    if own:
        cluster, client = local_cluster(workers)
    try:
        nworkers = max(1, len(client.scheduler_info()["workers"]))
        threads = settings.threads or max(1, (os.cpu_count() or 1) // nworkers)
        bs = brick_settings(settings, threads)
        t0 = time.perf_counter()
        if resident is None:
            resident = scatter_bricks(client, scene, counts, settings.precision)
        bricks = [b for b, _ in resident]
        t_scatter = time.perf_counter()
        futures = [client.submit(_brick_task, s, scene.camera, bs, plan, (settings.height, settings.width),
                                 pure=False) for _, s in resident]
        with client.as_current():  # wait() finds its client there (ours is not the default)
            wait(futures)
        t_rendered = time.perf_counter()
        results = client.gather(futures)
        t_gathered = time.perf_counter()
        order = visibility_order(scene, bricks)
        out = composite([r[0] for r in results], order, settings.background, scene.camera.exposure_scale)
        t_done = time.perf_counter()
    finally:
        if own:
            client.close()
            cluster.close()
    if stats is not None:
        stats.update(tasks=[dict(index=b.index, **r[1]) for b, r in zip(bricks, results)],
                     order=[bricks[i].index for i in order], workers=nworkers, threads_per_task=threads,
                     planes=0 if plan is None else plan.plane_count, scatter_seconds=t_scatter - t0,
                     render_seconds=t_rendered - t_scatter, gather_seconds=t_gathered - t_rendered,
                     composite_seconds=t_done - t_gathered, total_seconds=t_done - t0)
    return out
