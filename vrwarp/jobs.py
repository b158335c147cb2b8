"""One frame pipeline, used by the CLI, :mod:`vrwarp.animation` and :mod:`vrwarp.farm`:

    scene and settings -> (overrides) -> render -> metadata -> verified write

Each caller decides where frames come from and how they are scheduled; what a frame is, how it
is rendered, what its file holds and when a frame counts as already done are decided here once.
"""

from __future__ import annotations

import dataclasses
import os
import re
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import InputError, frame_failure
from .settings import RenderSettings

MAX_FRAMES = 1_000_000  # frames in one run: more is a typo, and the list is built before any check

OVERRIDE_KEYS = ("width", "height", "samples_per_ray", "sampling_distance", "precision", "compositing", "jitter",
                 "blend", "shading", "transfer_table", "gradient_storage", "preintegration", "device", "threads",
                 "tile_size", "max_memory")
# the per-frame error estimate's stats (vrwarp.estimate) that a frame file records, under these names
ESTIMATE_KEYS = ("psnr_estimate_db", "psnr_estimate_order", "psnr_estimate_correlation", "psnr_estimate_samples",
                 "psnr_estimate_seconds", "psnr_estimate_note")

# the command-line flag of each setting, for messages about overridden settings
OPTION_OF = {"RenderSettings.compositing": "--compositing", "RenderSettings.blend": "--blend",
             "RenderSettings.shading": "--shading", "RenderSettings.transfer_table": "--transfer-table",
             "RenderSettings.gradient_storage": "--gradient-storage",
             "RenderSettings.preintegration": "--preintegration",
             "RenderSettings.threads": "--threads",
             "RenderSettings.tile_size": "--tile-size", "RenderSettings.max_memory": "--max-memory",
             "RenderSettings.device": "--device"}


# ----------------------------------------------------------------------------- frame lists


def parse_frames(text: str) -> list[int]:
    """'1-48', '5', '1,3,7-9', '1-48x4' (every 4th) -> frame numbers in the order given, no repeats."""
    frames: list[int] = []
    for item in str(text).replace(" ", "").split(","):
        if not item:
            continue
        m = re.fullmatch(r"(-?\d+)(?:-(-?\d+)(?:[x:](\d+))?)?", item)
        if not m:
            raise InputError(f"--frames: cannot read {item!r}; expected N, A-B, A-BxSTEP or a comma-separated list")
        a = int(m.group(1))
        b = int(m.group(2)) if m.group(2) is not None else a
        step = int(m.group(3)) if m.group(3) else 1
        if b < a:
            raise InputError(f"--frames: range {item!r} runs backwards")
        if step < 1:
            raise InputError(f"--frames: step must be >= 1 in {item!r}")
        count = (b - a) // step + 1
        if len(frames) + count > MAX_FRAMES:
            raise InputError(f"--frames: {text!r} lists {len(frames) + count:,} frames; at most {MAX_FRAMES:,} "
                             f"in one run", field="--frames")
        frames.extend(range(a, b + 1, step))
    if not frames:
        raise InputError(f"--frames: no frames in {text!r}")
    seen: set[int] = set()
    return [f for f in frames if not (f in seen or seen.add(f))]


def format_frames(frames) -> str:
    """[1, 2, 3, 7] -> '1-3,7'."""
    frames = sorted(frames)
    runs, start, prev = [], None, None
    for f in frames:
        if start is None:
            start = prev = f
        elif f == prev + 1:
            prev = f
        else:
            runs.append((start, prev))
            start = prev = f
    if start is not None:
        runs.append((start, prev))
    return ",".join(f"{a}" if a == b else f"{a}-{b}" for a, b in runs)


# ----------------------------------------------------------------------------- settings


def apply_overrides(settings: RenderSettings, overrides: dict) -> RenderSettings:
    """``settings`` with the given changes (None: keep the scene's). A width alone keeps the aspect,
    as does a height alone; ``samples_per_ray=0`` means "use the sampling distance"."""
    o = {k: overrides.get(k) for k in OVERRIDE_KEYS}
    changes = {}
    w, h = o["width"], o["height"]
    if w is not None and h is None:
        h = max(1, round(w * settings.height / settings.width))
    elif h is not None and w is None:
        w = max(1, round(h * settings.width / settings.height))
    if w is not None:
        changes.update(width=w, height=h)
    if o["samples_per_ray"] is not None:
        changes["samples_per_ray"] = o["samples_per_ray"] or None
    if o["sampling_distance"] is not None:
        changes["sampling_distance"] = o["sampling_distance"]
        if o["samples_per_ray"] is None:
            changes["samples_per_ray"] = None  # asked for a distance: the scene's sample count must not win
    for key in ("precision", "compositing", "preintegration", "jitter", "blend", "shading", "gradient_storage",
                "device", "threads",
                "tile_size", "max_memory"):
        if o[key] is not None:
            changes[key] = o[key]
    if o["transfer_table"] is not None:
        changes["transfer_table"] = o["transfer_table"] or None  # 0: no table
    try:
        settings = dataclasses.replace(settings, **changes) if changes else settings
    except InputError as exc:
        raise InputError(_option_names(str(exc)), field=getattr(exc, "field", None)) from None
    check_budget(settings)
    return settings


def _option_names(message: str) -> str:
    for name, flag in OPTION_OF.items():
        message = message.replace(name, flag)
    return message


def check_budget(settings) -> None:
    """--max-memory must hold at least one pixel's tile state (the renderer's split_tiles rule)."""
    if settings.max_memory is None:
        return
    from .driver.plan import bytes_per_pixel

    need = bytes_per_pixel(settings.precision)
    if settings.max_memory < need:
        raise InputError(f"--max-memory: {settings.max_memory} bytes cannot hold one pixel's state ({need} bytes "
                         f"at {settings.precision}); give at least {need} bytes, e.g. --max-memory 64MB",
                         field="RenderSettings.max_memory")


# ----------------------------------------------------------------------------- metadata


def settings_metadata(settings: RenderSettings) -> dict:
    d = dataclasses.asdict(settings)
    d["samples_per_ray"] = d["samples_per_ray"] or 0
    if d["sampling_distance"] is None:
        d["sampling_distance"] = "auto"
    d["background"] = list(d["background"])
    d["transfer_table"] = d["transfer_table"] or 0
    d["approximations"] = ", ".join(settings.approximations) or "none"
    return d


def scene_metadata(scene_path, usd) -> dict:
    """What a frame of a USD scene records about where it came from."""
    return {"scene": str(Path(scene_path).resolve()), "camera": usd.camera_path, "fps": float(usd.fps)}


def frame_metadata(frame: int, rendered: "RenderedFrame", settings: RenderSettings | None = None,
                   extra: dict | None = None) -> dict:
    """The metadata stored in every frame file (CLI, farm and animation alike); with the error estimate's
    ``psnr_estimate_*`` values when the frame was rendered with one."""
    meta = {"frame": int(frame), "render_time": float(rendered.seconds),
            "samples_taken": int(rendered.stats.get("samples_taken", 0)),
            "variant": str(rendered.stats.get("variant", ""))}
    meta.update({k: rendered.stats[k] for k in ESTIMATE_KEYS if k in rendered.stats})
    if settings is not None:
        meta["settings"] = settings_metadata(settings)
    if extra:
        meta.update(extra)
    return meta


# ----------------------------------------------------------------------------- render and write


@dataclass
class RenderedFrame:
    image: np.ndarray
    seconds: float
    stats: dict = field(default_factory=dict)

    @property
    def samples_taken(self) -> int:
        return int(self.stats.get("samples_taken", 0))

    @property
    def samples_nominal(self) -> int:
        return int(self.stats.get("samples_nominal", 0))


def render_frame(scene, settings: RenderSettings, frame: int, renderer=None, *, keep_cause: bool = True,
                 error_estimate: bool = False) -> RenderedFrame:
    """Render one frame; a failure that is not the input's becomes a RenderError naming the frame.
    ``error_estimate``: also estimate its PSNR (``stats["psnr_estimate_*"]``, timed apart: ``seconds`` is
    the frame's own render)."""
    from .renderer import default_renderer

    renderer = renderer if renderer is not None else default_renderer()
    stats: dict = {}
    t0 = time.perf_counter()
    with frame_failure(frame, keep_cause=keep_cause):
        image = renderer.render(scene, settings, stats=stats, error_estimate=error_estimate)
    seconds = time.perf_counter() - t0 - stats.get("psnr_estimate_seconds", 0.0)
    return RenderedFrame(np.asarray(image), seconds, stats)


def choose_for_target(scene, settings: RenderSettings, target_db: float, *, explicit_compositing: bool = False,
                      renderer=None) -> dict:
    """``--target-psnr``: the samples per ray (and compositing mode) whose estimated PSNR reaches
    ``target_db`` for this scene (:func:`vrwarp.estimate.choose_samples`); an InputError naming the flag
    where the estimate is not defined (paper compositing)."""
    from .estimate import choose_samples
    from .renderer import default_renderer

    renderer = renderer if renderer is not None else default_renderer()
    choice = choose_samples(renderer.render, scene, settings, target_db, explicit_compositing=explicit_compositing)
    if choice["samples_per_ray"] is None:
        raise InputError(f"--target-psnr: no estimate to aim with ({choice['note']})", field="--target-psnr")
    return choice


def premultiplied(settings: RenderSettings) -> bool:
    """RGB is premultiplied by alpha over a black background; over another it is already composited."""
    return not any(settings.background)


def write_rendered(path, rendered: RenderedFrame, meta: dict, settings: RenderSettings,
                   opaque: bool | None = None) -> Path:
    """Write a rendered frame to ``path``, verified (see :func:`vrwarp.io.frames.write_frame`).

    8/16-bit files are opaque when the render has a background (or ``opaque=True``), else they keep
    the render's alpha."""
    from .io.frames import write_frame

    return write_frame(path, rendered.image, meta, premultiplied=premultiplied(settings), opaque=opaque)


def frame_done(path, settings: RenderSettings) -> bool:
    """``--resume``: True when ``path`` holds a frame of this size that passes the writer's verification
    (its sidecar's size and SHA-256 match, and it decodes whole)."""
    from .io.frames import frame_complete

    return frame_complete(path, settings.width, settings.height)


def check_output_folders(paths, what: str = "output") -> None:
    """Every folder the frames go to exists (or is created) and is writable, before anything renders."""
    for folder in sorted({Path(p).parent for p in paths}):
        try:
            folder.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryFile(dir=folder):
                pass
        except OSError as exc:
            raise InputError(f"{what}: cannot write into {folder}/ ({exc.strerror or exc})", field=what) from None
        if not os.access(folder, os.W_OK):
            raise InputError(f"{what}: {folder}/ is not writable", field=what)


def remove_stale_temps(path) -> None:
    """Temporary files of earlier, interrupted writes of ``path`` whose writer has ended (never those of
    another live run in the same folder, nor of another host)."""
    from .io.names import stale_temps

    for stale in stale_temps(path):
        try:
            stale.unlink()
        except OSError:
            pass
