"""Time series of volumes and frame-by-frame animation rendering, from Python (no USD).

NumPy and the public vrwarp API only: no pxr; OpenImageIO only through
:mod:`vrwarp.io.frames` (imported when the first frame is written).

A :class:`TimeSeries` is a sequence of :class:`vrwarp.Volume` objects, one per frame, from

- a list of files: ``.npy`` (read with NumPy, a 3-D array ``(nx, ny, nz)`` on ``grid``) or
  anything :func:`vrwarp.readers.read_volume` reads (cube, CHGCAR, VTK legacy, raw + JSON;
  those carry their own grid);
- a 4-D array ``(t, nx, ny, nz)`` (NumPy, or a path to a 4-D ``.npy``, memory-mapped so only
  the slices used are read);
- a callable ``frame -> values`` (a 3-D array, a Warp ``array3d``, or a whole ``Volume``). It
  must return new data for each frame: a frame's Volume is cached, so an array that is
  overwritten later would change frames already read. For a simulation that updates one array
  in place, keep one ``Volume`` and call ``volume.updated()`` instead (``examples/insitu_smoke.py``).

Frame ``start + i`` is element ``i`` of a list or array (``start`` defaults to 0). Each
frame's data is read once: Volumes are cached (least recently used, ``cache_size`` of them)
by *source* — the resolved path plus modification time and size for files, the index for
arrays, the frame for callables — so a file listed for several frames (a held frame) is read
once and every one of those frames gets the same ``Volume`` object. That also lets the renderer
keep its device copy and gradients. ``series.reads`` counts the reads done.

:func:`render_animation` renders ``scene_for_frame(frame)`` for each frame and writes each
image atomically with :func:`vrwarp.jobs.write_rendered`::

    series = TimeSeries(sorted(glob.glob("run/density.*.npy")), grid=vr.UniformGrid(spacing=(0.5,) * 3))
    base = vr.Scene(volume=series[0], transfer=tf, camera=camera, lights=lights)
    result = render_animation(series.scene_for(base), series.frames, vr.RenderSettings(320, 240),
                              "out/run.####.png")
    print(result.paths[-1], sum(result.times))
"""

from __future__ import annotations

import os
import sys
import time
from collections import OrderedDict
from pathlib import Path
from typing import Callable, Iterable, NamedTuple

import numpy as np

from .errors import InputError
from .scene import Scene, UniformGrid, Volume, is_device_array, sparse_world_from_index
from .settings import RenderSettings

__all__ = ["AnimationResult", "TimeSeries", "render_animation"]

DEFAULT_CACHE_SIZE = 16


def _is_path(x) -> bool:
    return isinstance(x, (str, os.PathLike))


class TimeSeries:
    """Volumes per frame from files, a 4-D array or a callable (see the module docstring).

    ``grid`` and ``nonfinite`` apply to raw arrays (``.npy`` files, 4-D arrays, callables
    returning arrays); files read by :mod:`vrwarp.readers` bring their own grid.
    ``world_from_grid`` places every volume (for reader files it is applied on top of the
    file's own placement). ``format`` and ``reader_options`` go to
    :func:`vrwarp.readers.read_volume` (``"auto"``: from each file's name).
    ``frames`` is required for a callable only to give the series a length; without it any
    integer frame is accepted.
    """

    def __init__(self, source, *, grid=None, world_from_grid=None, start: int = 0, frames: Iterable[int] | None = None,
                 format: str = "auto", reader_options: dict | None = None, nonfinite: float | None = None,
                 cache_size: int | None = DEFAULT_CACHE_SIZE):
        self.grid = grid if grid is not None else UniformGrid()
        self.world_from_grid = np.eye(4) if world_from_grid is None else np.asarray(world_from_grid, dtype=np.float64)
        self.format = format
        self.reader_options = dict(reader_options or {})
        self.nonfinite = nonfinite
        if cache_size is not None and (isinstance(cache_size, bool) or int(cache_size) < 1):
            raise InputError(f"TimeSeries cache_size: expected a positive integer or None, got {cache_size!r}")
        self.cache_size = None if cache_size is None else int(cache_size)
        self.reads = 0  #: data reads done: files read, array slices taken, callable calls
        self._cache: OrderedDict = OrderedDict()
        if isinstance(start, bool) or not isinstance(start, (int, np.integer)):
            raise InputError(f"TimeSeries start: expected an integer frame, got {start!r}")
        self.start = int(start)
        self._frames = None

        if callable(source) and not isinstance(source, np.ndarray):
            self.kind = "callable"
            self._fn = source
            if frames is not None:
                self._frames = [int(f) for f in frames]
                if not self._frames:
                    raise InputError("TimeSeries frames: expected at least one frame")
            return
        if frames is not None:
            raise InputError("TimeSeries frames: only a callable source takes frames= "
                             "(files and arrays have frames start .. start + len - 1)")
        if _is_path(source) and str(source).lower().endswith(".npy"):
            path = Path(source)
            try:
                arr = np.load(path, mmap_mode="r", allow_pickle=False)
            except (OSError, ValueError) as exc:
                raise InputError(f"{path}: cannot read as .npy: {exc}") from None
            if arr.ndim != 4:
                raise InputError(f"{path}: a single .npy source must be 4-D (t, nx, ny, nz), got shape {arr.shape} "
                                 f"(pass a list of files for one volume per file)")
            source = arr
        if isinstance(source, np.ndarray) or is_device_array(source):
            if is_device_array(source):
                raise InputError("TimeSeries: a Warp array source is not supported; pass a callable "
                                 "frame -> wp.array3d, or a NumPy 4-D array")
            if source.ndim != 4:
                raise InputError(f"TimeSeries: an array source must be 4-D (t, nx, ny, nz), got shape {source.shape}")
            if source.shape[0] < 1:
                raise InputError("TimeSeries: the array has no time steps")
            self.kind = "array"
            self._array = source
            self._count = int(source.shape[0])
            return
        if _is_path(source):
            raise InputError(f"TimeSeries: {source!r} is one file; pass a list of files (or a 4-D .npy)")
        try:
            paths = [Path(p) for p in source]
        except TypeError:
            raise InputError(f"TimeSeries: expected a list of files, a 4-D array or a callable, got "
                             f"{type(source).__name__}") from None
        if not paths:
            raise InputError("TimeSeries: the list of files is empty")
        self.kind = "files"
        self._paths = paths
        self._count = len(paths)

    # ..... frames

    @property
    def frames(self) -> list[int]:
        """The frame numbers of the series (for a callable: the frames it was given)."""
        if self.kind == "callable":
            if self._frames is None:
                raise InputError("TimeSeries: a callable series built without frames= has no frame list")
            return list(self._frames)
        return list(range(self.start, self.start + self._count))

    def __len__(self) -> int:
        return len(self.frames)

    def __iter__(self):
        return (self[f] for f in self.frames)

    def __repr__(self) -> str:
        try:
            fr = self.frames
            span = f"frames {fr[0]}..{fr[-1]}" if fr else "no frames"
        except InputError:
            span = "any frame"
        return f"TimeSeries({self.kind}, {span}, {self.reads} reads)"

    def _index(self, frame) -> int:
        if isinstance(frame, bool) or not isinstance(frame, (int, np.integer)):
            raise InputError(f"TimeSeries: frames are integers, got {frame!r}")
        i = int(frame) - self.start
        if not 0 <= i < self._count:
            raise InputError(f"TimeSeries: frame {int(frame)} is outside the series "
                             f"(frames {self.start}..{self.start + self._count - 1})")
        return i

    def path(self, frame) -> Path:
        """The file of ``frame`` (a file series only)."""
        if self.kind != "files":
            raise InputError(f"TimeSeries.path: a {self.kind} series has no files")
        return self._paths[self._index(frame)]

    # ..... volumes

    def _key(self, frame):
        if self.kind == "callable":
            if isinstance(frame, bool) or not isinstance(frame, (int, np.integer)):
                raise InputError(f"TimeSeries: frames are integers, got {frame!r}")
            if self._frames is not None and int(frame) not in self._frames:
                raise InputError(f"TimeSeries: frame {int(frame)} is not one of the series' frames")
            return ("frame", int(frame))
        i = self._index(frame)
        if self.kind == "array":
            return ("index", i)
        path = self._paths[i]
        try:
            resolved = path.resolve()
            st = resolved.stat()
        except OSError as exc:
            raise InputError(f"{path}: cannot read: {exc.strerror or exc}") from None
        return ("file", str(resolved), st.st_mtime_ns, st.st_size)

    def volume(self, frame) -> Volume:
        """The Volume of ``frame``; read on first use, then from the cache."""
        key = self._key(frame)
        vol = self._cache.get(key)
        if vol is not None:
            self._cache.move_to_end(key)
            return vol
        vol = self._load(key, frame)
        self.reads += 1
        self._cache[key] = vol
        if self.cache_size is not None:
            while len(self._cache) > self.cache_size:
                self._cache.popitem(last=False)
        return vol

    __getitem__ = volume

    def _wrap(self, values, what: str) -> Volume:
        if isinstance(values, Volume):
            if values.sparse and not np.array_equal(self.world_from_grid, np.eye(4)):  # a wp.Volume: its own map kept
                return Volume(values.values, world_from_grid=self.world_from_grid
                              @ values.world_from_grid @ np.linalg.inv(sparse_world_from_index(values.values)),
                              index_bbox=values.index_bbox, value_sample=values.value_sample)
            if not np.array_equal(self.world_from_grid, np.eye(4)):
                return Volume(values.values, values.grid, world_from_grid=self.world_from_grid @ values.world_from_grid,
                              nonfinite=values.nonfinite)
            return values
        try:
            return Volume(values, self.grid, world_from_grid=self.world_from_grid, nonfinite=self.nonfinite)
        except InputError as exc:
            raise InputError(f"{what}: {exc}") from None

    def _load(self, key, frame) -> Volume:
        if self.kind == "callable":
            return self._wrap(self._fn(int(frame)), f"TimeSeries frame {int(frame)}")
        if self.kind == "array":
            i = key[1]
            return self._wrap(np.asarray(self._array[i]), f"TimeSeries array[{i}] (frame {int(frame)})")
        path = Path(key[1])
        if path.suffix.lower() == ".npy":
            try:
                values = np.load(path, allow_pickle=False)
            except (OSError, ValueError) as exc:
                raise InputError(f"{path}: cannot read as .npy: {exc}") from None
            return self._wrap(values, str(path))
        from .io.readers import read_volume

        vol = read_volume(path, self.format, **self.reader_options)
        return self._wrap(vol, str(path))

    def scene_for(self, base: Scene) -> Callable[[int], Scene]:
        """``frame -> base`` with this series' volume of that frame (for :func:`render_animation`)."""
        if not isinstance(base, Scene):
            raise InputError(f"TimeSeries.scene_for: expected a vrwarp.Scene, got {type(base).__name__}")
        return lambda frame: base.replace(volume=self.volume(frame))


class AnimationResult(NamedTuple):
    """What :func:`render_animation` wrote, in frame order: ``paths[i]`` and ``times[i]``, the seconds
    the i-th frame took (building its scene, rendering, writing; the render alone is in each file's
    ``vrwarp:render_time`` metadata)."""

    paths: list
    times: list


def render_animation(scene_for_frame: Callable[[int], Scene], frames: Iterable[int], settings: RenderSettings,
                     out_pattern, progress: bool = True, metadata=None, renderer=None) -> AnimationResult:
    """Render ``scene_for_frame(frame)`` for each frame and write it to ``expand_pattern(out_pattern, frame)``.

    ``out_pattern``: a run of ``#`` is the zero-padded frame number, ``%04d`` works too; without
    either, ``.NNNN`` goes before the extension (which picks the format: .exr, .png, .jpg, .tif).
    Files are written atomically (a killed run leaves no truncated frame). ``progress``: a tqdm
    bar on stderr when stderr is a terminal. ``metadata``: a dict, or ``frame -> dict``, added to
    each file's metadata (besides ``frame``, ``render_time``, ``samples_taken`` and ``variant``).
    ``renderer``: the :class:`vrwarp.Renderer` to use (default: the one ``vrwarp.render`` uses).
    Returns an :class:`AnimationResult` ``(paths, times)``.
    """
    from . import jobs
    from .io.names import expand_pattern

    if not callable(scene_for_frame):
        raise InputError(f"render_animation: scene_for_frame must be callable (frame -> Scene), got "
                         f"{type(scene_for_frame).__name__}")
    if not isinstance(settings, RenderSettings):
        raise InputError(f"render_animation: expected vrwarp.RenderSettings, got {type(settings).__name__}")
    frames = [int(f) for f in frames]
    pattern = os.fspath(out_pattern)
    paths, times = [], []
    bar = None
    if progress and frames and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=len(frames), unit="frame", file=sys.stderr, dynamic_ncols=True, leave=True)
    try:
        for f in frames:
            t0 = time.perf_counter()
            scene = scene_for_frame(f)
            if not isinstance(scene, Scene):
                raise InputError(f"render_animation: scene_for_frame({f}) returned {type(scene).__name__}, "
                                 f"expected a vrwarp.Scene")
            rendered = jobs.render_frame(scene, settings, f, renderer)
            extra = metadata(f) if callable(metadata) else metadata
            meta = jobs.frame_metadata(f, rendered, extra=extra)
            paths.append(jobs.write_rendered(expand_pattern(pattern, f), rendered, meta, settings))
            times.append(time.perf_counter() - t0)
            if bar is not None:
                bar.update(1)
                bar.set_postfix_str(f"{1000 * rendered.seconds:.0f} ms/frame")
    finally:
        if bar is not None:
            bar.close()
    return AnimationResult(paths, times)
