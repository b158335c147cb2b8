"""The ``vrwarp`` command: ``vrwarp render SCENE.usda`` and ``vrwarp info SCENE.usda``.

Exit status: 0 on success, 2 for a bad scene or bad arguments (one line on
stderr naming the prim and attribute, no traceback), 1 when the render itself
fails. Importing this module is cheap: pxr, Warp and OpenImageIO load only when
a command needs them.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import re
import sys
import time
import warnings
from pathlib import Path

from .errors import InputError, RenderError, VrwarpError, frame_failure

PROG = "vrwarp"
FORMAT_CHOICES = ("exr", "png", "jpeg", "jpg", "tiff", "tif")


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


# ----------------------------------------------------------------------------- messages


class _Console:
    """stderr messages that do not tear the progress bar; warnings deduplicated per run."""

    def __init__(self):
        self.bar = None
        self._seen: set[str] = set()

    def write(self, text: str) -> None:
        if self.bar is not None:
            self.bar.write(text, file=sys.stderr)
        else:
            print(text, file=sys.stderr, flush=True)

    def showwarning(self, message, category, filename, lineno, file=None, line=None) -> None:
        text = str(message)
        if text not in self._seen:
            self._seen.add(text)
            self.write(f"{PROG}: warning: {text}")


# ----------------------------------------------------------------------------- output names


def _output_plan(args, usd, frames, fmt_arg):
    """(paths per frame, format) from -o / --format / the RenderProduct name."""
    from . import p5_frames as io

    fmt = io.format_of("", fmt_arg) if fmt_arg else None
    out = args.output
    from_product = out is None or out.endswith(("/", os.sep)) or Path(out).is_dir()
    paths = {}
    for f in frames:
        if from_product:
            base = Path(out) if out is not None else Path(".")
            name = usd.product_name(f)
            pattern = str(base / name) if not Path(name).is_absolute() else name
            if fmt is not None:
                pattern = str(Path(pattern).with_suffix(io.EXTENSIONS[fmt]))
            elif Path(pattern).suffix.lower().lstrip(".") not in io.FORMATS:
                pattern = str(Path(pattern).with_suffix(".exr"))
            token = True
        else:
            pattern = out
            ext = Path(pattern).suffix.lower().lstrip(".")
            if fmt is not None:
                if ext in io.FORMATS and io.FORMATS[ext] != fmt:
                    raise InputError(f"-o {out!r} names a .{ext} file but --format is {fmt_arg}")
                if ext not in io.FORMATS:
                    pattern = pattern + io.EXTENSIONS[fmt]
            elif ext not in io.FORMATS:
                raise InputError(f"-o {out!r}: cannot tell the image format from the extension; "
                                 f"use .exr, .png, .jpg or .tif, or --format")
            token = len(frames) > 1 or io.has_frame_token(pattern)
        paths[f] = Path(io.expand_pattern(pattern, f) if token else pattern)
    if len(set(paths.values())) != len(paths):
        raise InputError(f"-o {out!r}: several frames map to the same file name; put #### or %04d in it")
    formats = {io.format_of(p, fmt_arg) for p in paths.values()}
    return paths, formats.pop() if len(formats) == 1 else None


OVERRIDE_KEYS = ("width", "height", "samples_per_ray", "sampling_distance", "precision", "device",
                 "threads", "tile_size", "max_memory")


def overrides_from_args(args) -> dict:
    """The render-setting options of ``vrwarp render`` as a plain dict (None: keep the scene's)."""
    return {k: getattr(args, k, None) for k in OVERRIDE_KEYS}


def apply_overrides(settings, overrides: dict):
    """The scene's RenderSettings with the command line's changes (also used by farm workers)."""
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
    for key in ("precision", "device", "threads", "tile_size", "max_memory"):
        if o[key] is not None:
            changes[key] = o[key]
    try:
        settings = dataclasses.replace(settings, **changes) if changes else settings
    except InputError as exc:
        raise InputError(_option_names(str(exc))) from None
    _check_budget(settings)
    return settings


def _override(settings, args):
    return apply_overrides(settings, overrides_from_args(args))


_OPTION_OF = {"RenderSettings.threads": "--threads", "RenderSettings.tile_size": "--tile-size",
              "RenderSettings.max_memory": "--max-memory", "RenderSettings.device": "--device"}


def _option_names(message: str) -> str:
    for field, flag in _OPTION_OF.items():
        message = message.replace(field, flag)
    return message


def _check_budget(settings) -> None:
    """--max-memory must hold at least one pixel's tile state (the renderer's split_tiles rule)."""
    if settings.max_memory is None:
        return
    from .render import bytes_per_pixel

    need = bytes_per_pixel(settings.precision)
    if settings.max_memory < need:
        raise InputError(f"--max-memory: {settings.max_memory} bytes cannot hold one pixel's state ({need} bytes "
                         f"at {settings.precision}); give at least {need} bytes, e.g. --max-memory 64MB")


def _settings_metadata(settings) -> dict:
    d = dataclasses.asdict(settings)
    d["samples_per_ray"] = d["samples_per_ray"] or 0
    if d["sampling_distance"] is None:
        d["sampling_distance"] = "auto"
    d["background"] = list(d["background"])
    return d


def frame_metadata(scene_path, usd, frame: int, seconds: float, stats: dict, settings) -> dict:
    """The metadata stored in every frame file (serial and farm renders alike)."""
    return {
        "frame": int(frame),
        "scene": str(Path(scene_path).resolve()),
        "camera": usd.camera_path,
        "render_time": float(seconds),
        "fps": float(usd.fps),
        "samples_taken": int(stats.get("samples_taken", 0)),
        "variant": str(stats.get("variant", "")),
        "settings": _settings_metadata(settings),
    }


# ----------------------------------------------------------------------------- commands


def cmd_render(args, console: _Console) -> int:
    from . import p5_frames as io
    from .usd_scene import UsdScene

    scene_path = Path(args.scene)
    t_open = time.perf_counter()
    usd = UsdScene(scene_path)
    open_seconds = time.perf_counter() - t_open
    frames = parse_frames(args.frames) if args.frames else list(usd.frames)
    if usd.has_time_range:
        outside = [f for f in frames if not usd.frames[0] <= f <= usd.frames[-1]]
        if outside:
            raise InputError(f"--frames: {format_frames(outside)} outside the scene's frame range "
                             f"{usd.frames[0]}-{usd.frames[-1]} ({args.scene})")
    paths, fmt = _output_plan(args, usd, frames, args.format)
    movie = None
    if args.movie:
        if not io.movie_available():
            raise InputError("--movie needs PyAV, which is not installed: pip install 'vrwarp[movie]' "
                             "(or pip install av); the frames themselves render without it")

    if args.workers is not None or args.scheduler is not None:
        return _render_farm(args, console, usd, scene_path, frames, paths, open_seconds)

    import numpy as np

    from .render import render

    from concurrent.futures import ThreadPoolExecutor

    quiet = args.quiet
    show_bar = not quiet and sys.stderr.isatty()
    totals = {"read": 0.0, "render": 0.0, "write": 0.0, "taken": 0, "nominal": 0}
    rendered, skipped = [], []
    pending = None
    wall0 = time.perf_counter()

    def write_job(frame, path, image, meta, premultiplied, movie_image):
        t0 = time.perf_counter()
        if image is not None:
            io.write_frame(path, image, meta, premultiplied=premultiplied)
        if movie is not None:
            movie.add(movie_image if movie_image is not None else image)
        totals["write"] += time.perf_counter() - t0

    bar = None
    if show_bar:
        from tqdm import tqdm

        bar = tqdm(total=len(frames), unit="frame", file=sys.stderr, dynamic_ncols=True, leave=True)
        console.bar = bar
    pool = ThreadPoolExecutor(max_workers=1)
    try:
        for f in frames:
            path = paths[f]
            t0 = time.perf_counter()
            scene, settings = usd.frame(f)
            settings = _override(settings, args)
            totals["read"] += time.perf_counter() - t0
            premultiplied = not any(settings.background)
            if movie is None and args.movie:
                movie = io.MovieWriter(args.movie, usd.fps, settings.width, settings.height)
            if args.resume and io.image_size(path) == (settings.width, settings.height):
                skipped.append(f)
                movie_image = io.read_linear(path) if movie is not None else None
                if movie is not None:
                    if pending is not None:
                        pending.result()
                    pending = pool.submit(write_job, f, path, None, None, premultiplied, movie_image)
                if bar is not None:
                    bar.update(1)
                continue
            for stale in io.stale_temps(path):
                try:
                    stale.unlink()
                except OSError:
                    pass
            stats: dict = {}
            t1 = time.perf_counter()
            with frame_failure(f):
                image = render(scene, settings, stats=stats)
            seconds = time.perf_counter() - t1
            totals["render"] += seconds
            totals["taken"] += int(stats.get("samples_taken", 0))
            totals["nominal"] += int(stats.get("samples_nominal", 0))
            meta = frame_metadata(scene_path, usd, f, seconds, stats, settings)
            if pending is not None:
                pending.result()  # the previous frame's write; errors surface here
            pending = pool.submit(write_job, f, path, np.asarray(image), meta, premultiplied, None)
            rendered.append(f)
            if bar is not None:
                bar.update(1)
                bar.set_postfix_str(f"{1000 * seconds:.0f} ms/frame")
        if pending is not None:
            pending.result()
        if movie is not None:
            movie.close()
            movie_done = movie.path
            movie = None
        else:
            movie_done = None
    except BaseException:
        if movie is not None:
            movie.abort()
        raise
    finally:
        pool.shutdown(wait=True)
        if bar is not None:
            bar.close()
            console.bar = None
    wall = time.perf_counter() - wall0
    if not quiet:
        n = len(rendered)
        where = os.path.commonpath([str(paths[f].parent) for f in frames]) or "."
        parts = [f"{PROG}: {n} frame{'s' if n != 1 else ''} rendered"]
        if skipped:
            parts.append(f", {len(skipped)} skipped (already complete)")
        parts.append(f" into {where}/ in {wall:.2f} s")
        print("".join(parts))
        if n:
            per = 1000.0 / n
            rate = totals["taken"] / totals["render"] if totals["render"] > 0 else 0.0
            print(f"  {per * wall:.1f} ms/frame: read {per * (totals['read']):.1f} ms "
                  f"(+{1000 * open_seconds:.0f} ms to open the stage), render {per * totals['render']:.1f} ms, "
                  f"write {per * totals['write']:.1f} ms (overlapped with rendering)")
            print(f"  {totals['taken'] / n:,.0f} samples/frame of {totals['nominal'] / n:,.0f} nominal, "
                  f"{rate / 1e6:.2f} M samples/s")
        if movie_done is not None:
            print(f"  movie: {movie_done}")
    return 0


def _render_farm(args, console: _Console, usd, scene_path, frames, paths, open_seconds) -> int:
    """``render --workers N`` / ``--scheduler ADDRESS``: frames as Dask tasks, written by the workers."""
    from types import SimpleNamespace

    from . import farm
    from . import p5_frames as io

    flag = "--scheduler" if args.scheduler is not None else "--workers"
    farm.require(flag)
    warnings.filterwarnings("ignore", category=ResourceWarning)  # Dask's sockets, not the user's business
    if args.max_memory is not None:  # fail before a cluster starts (the workers check it exactly)
        _check_budget(SimpleNamespace(max_memory=args.max_memory, precision=args.precision or "float32"))
    job = farm.FrameJob(scene=os.path.abspath(scene_path), overrides=overrides_from_args(args), resume=args.resume)
    abs_paths = {f: Path(os.path.abspath(paths[f])) for f in frames}
    quiet = args.quiet
    totals = {"read": 0.0, "render": 0.0, "write": 0.0, "taken": 0, "nominal": 0}
    rendered, skipped, threads_used = [], [], set()
    bar = None
    wall0 = time.perf_counter()
    movie_done = None
    with farm.Farm(workers=args.workers, scheduler=args.scheduler) as cluster:
        started = time.perf_counter() - wall0
        if not quiet and sys.stderr.isatty():
            from tqdm import tqdm

            bar = tqdm(total=len(frames), unit="frame", file=sys.stderr, dynamic_ncols=True, leave=True)
            console.bar = bar

        def on_result(res):
            for text in res.get("warnings", ()):  # worded as this process words them, so shown once
                console.showwarning(text.replace(job.scene, usd.name), UserWarning, "", 0)
            (skipped if res["status"] == "skipped" else rendered).append(res["frame"])
            threads_used.add(res.get("threads"))
            for key in ("read", "render", "write"):
                totals[key] += res[key]
            totals["taken"] += res["samples_taken"]
            totals["nominal"] += res["samples_nominal"]
            if bar is not None:
                bar.update(1)
                if res["status"] == "rendered":
                    bar.set_postfix_str(f"{1000 * res['render']:.0f} ms/frame")

        try:
            workers_now = cluster.worker_count()
            cluster.run(job, abs_paths, on_result=on_result)
        finally:
            if bar is not None:
                bar.close()
                console.bar = None
        where_desc = cluster.description
    if args.movie:
        size = io.image_size(abs_paths[frames[0]])
        movie = io.MovieWriter(args.movie, usd.fps, *size)
        try:
            for f in frames:  # one frame in memory at a time, in frame order
                movie.add(io.read_linear(abs_paths[f]))
            movie_done = movie.close()
        except BaseException:
            movie.abort()
            raise
    wall = time.perf_counter() - wall0
    if not quiet:
        n = len(rendered)
        where = os.path.commonpath([str(abs_paths[f].parent) for f in frames]) or "."
        parts = [f"{PROG}: {n} frame{'s' if n != 1 else ''} rendered"]
        if skipped:
            parts.append(f", {len(skipped)} skipped (already complete)")
        parts.append(f" on {where_desc} ({workers_now} worker{'s' if workers_now != 1 else ''}) into {where}/ "
                     f"in {wall:.2f} s ({started:.2f} s to start)")
        print("".join(parts))
        if n:
            per = 1000.0 / n
            threads = ",".join(str(t) for t in sorted(t for t in threads_used if t is not None))
            rate = totals["taken"] / totals["render"] if totals["render"] > 0 else 0.0
            print(f"  {per * wall:.1f} ms/frame wall; on the workers: read {per * totals['read']:.1f} ms "
                  f"(+{1000 * open_seconds:.0f} ms to open the stage here), render {per * totals['render']:.1f} ms, "
                  f"write {per * totals['write']:.1f} ms per frame, {threads} thread(s) per frame")
            print(f"  {totals['taken'] / n:,.0f} samples/frame of {totals['nominal'] / n:,.0f} nominal, "
                  f"{rate / 1e6:.2f} M samples/s per frame in flight")
        if movie_done is not None:
            print(f"  movie: {movie_done}")
    return 0


def cmd_info(args, console: _Console) -> int:
    from .usd_scene import UsdScene

    usd = UsdScene(args.scene)
    frame = args.frame if args.frame is not None else usd.frames[0]
    scene, settings = usd.frame(frame)
    print(describe(usd, scene, settings, frame))
    return 0


def _fmt(v, digits=4) -> str:
    try:
        seq = list(v)
    except TypeError:
        return f"{float(v):.{digits}g}"
    return "(" + ", ".join(f"{float(x):.{digits}g}" for x in seq) + ")"


def describe(usd, scene, settings, frame) -> str:
    """The text of ``vrwarp info``."""
    import numpy as np

    from . import p5_frames as io

    lines = []
    add = lines.append
    fr = usd.frames
    if usd.has_time_range:
        add(f"frames      {fr[0]}-{fr[-1]} ({len(fr)} frames at {usd.fps:g} per second); shown: frame {frame}")
    else:
        add(f"frames      no time range authored: one frame ({fr[0]}); shown: frame {frame}")
    product = usd.product_name(frame)
    add(f"output      {product} -> {io.expand_pattern(product, fr[0])} ...")
    spr = settings.samples_per_ray
    sampling = f"{spr} samples per ray" if spr else (
        f"sampling distance {settings.sampling_distance:g} (local units)" if settings.sampling_distance
        else "sampling distance = opacity unit distance")
    add(f"settings    {usd.settings_path or '(no RenderSettings prim: defaults)'}: {settings.width}x{settings.height}, "
        f"{sampling}, compositing {settings.compositing}, precision {settings.precision}, "
        f"early termination {settings.early_termination:g}, background {_fmt(settings.background)}")
    cam = scene.camera
    eye, _, _, fwd = cam.basis()
    hap, vap = cam.conformed_apertures(settings.width, settings.height)
    add(f"camera      {usd.camera_path}: {cam.projection}, focal length {cam.focal_length:g}, aperture "
        f"{cam.horizontal_aperture:g} x {cam.vertical_aperture:g} (conformed {hap:.4g} x {vap:.4g}), "
        f"clipping {cam.clipping_range[0]:g}..{cam.clipping_range[1]:g}, exposure x{cam.exposure_scale:g}")
    add(f"            eye {_fmt(eye)}, looking along {_fmt(fwd)}")
    vol = scene.volume
    vals = vol.values
    lo, hi = vol.bounds()
    add(f"volume      {usd.volume_path} (field {usd.field_path})")
    add(f"  data      {usd.data_file(frame)}")
    add(f"            {vals.dtype}, (nx, ny, nz) = {vol.shape}, values {float(np.min(vals)):.6g} .. "
        f"{float(np.max(vals)):.6g} (mean {float(np.mean(vals)):.6g})")
    g = vol.grid
    if g.kind.value == "uniform":
        add(f"  grid      uniform: origin {_fmt(g.origin)}, spacing {_fmt(g.spacing)}")
    else:
        add(f"  grid      rectilinear: x {lo[0]:.4g}..{hi[0]:.4g}, y {lo[1]:.4g}..{hi[1]:.4g}, "
            f"z {lo[2]:.4g}..{hi[2]:.4g}; smallest spacing {vol.smallest_spacing():.4g}")
    add(f"            box {_fmt(lo)} .. {_fmt(hi)} (local); world scale {vol.world_scale():.4g}")
    tf = scene.transfer
    scale = "; knots in log10(value)" if tf.scale == "log10" else ""
    add(f"transfer    interpolation {tf.interpolation}{scale}; opacity unit distance "
        f"{tf.unit_distance if tf.unit_distance is not None else f'{scene.unit_distance():g} (smallest spacing)'}")
    add("  colours   " + ", ".join(f"{p:.4g}:{_fmt(c, 3)}" for p, c in zip(tf.color_positions, tf.colors)))
    add("  opacities " + ", ".join(f"{p:.4g}:{o:.3g}" for p, o in zip(tf.opacity_positions, tf.opacities)))
    m = scene.material
    add(f"material    shading {'on' if m.shading else 'off (emission-absorption)'}, ka {m.ka:.4g}, kd {m.kd:.4g}, "
        f"ks {m.ks:.4g}, shininess {m.shininess:.4g}")
    add(f"lights      {len(scene.lights)} lighting the volume at frame {frame}")
    from .scene import AmbientLight, DirectionalLight, SpotLight

    for info, status, light in usd.light_report(frame):
        if status == "skipped":
            add(f"  {info.path}: skipped ({info.usd_type} lights are not supported)")
            continue
        if status == "unlinked":
            add(f"  {info.path}: {info.kind}, not linked to the volume (collection:lightLink)")
            continue
        if status == "invisible":
            add(f"  {info.path}: {info.kind}, invisible at frame {frame}")
            continue
        e = _fmt(np.asarray(light.color) * light.intensity)
        if isinstance(light, AmbientLight):
            add(f"  {info.path}: ambient, E {e}")
        elif isinstance(light, DirectionalLight):
            add(f"  {info.path}: directional along {_fmt(light.direction)}, E {e}, diffuse {light.diffuse:g}, "
                f"specular {light.specular:g}")
        elif isinstance(light, SpotLight):
            add(f"  {info.path}: spot at {_fmt(light.position)} along {_fmt(light.axis)}, cone {light.cone_angle:g} "
                f"deg, softness {light.softness:g}, focus {light.focus:g}, E {e}/r^2, radius {light.radius:g}, "
                f"diffuse {light.diffuse:g}, specular {light.specular:g}")
        else:
            add(f"  {info.path}: point at {_fmt(light.position)}, E {e}/r^2, radius {light.radius:g}, "
                f"diffuse {light.diffuse:g}, specular {light.specular:g}")
    animated = usd.animated_attributes()
    add("animated    " + (", ".join(animated) if animated else "nothing (a still)"))
    try:
        from .render import effect_set

        add(f"effects     {effect_set(scene, settings).describe()}")
    except (ImportError, AttributeError) as exc:  # renderer not available
        add(f"effects     (renderer unavailable: {exc})")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- argument parsing


def _parser() -> argparse.ArgumentParser:
    from . import __version__

    p = argparse.ArgumentParser(prog=PROG, description="Takei's slab-sweep volume renderer on NVIDIA Warp, "
                                                       "driven by USD scenes.")
    p.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    p.add_argument("--traceback", action="store_true", help="show the Python traceback of a failure")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    r = sub.add_parser("render", help="render frames of a USD scene to image files",
                       description="Render frames of a USD scene to image files (EXR by default).")
    r.add_argument("scene", metavar="SCENE.usda")
    r.add_argument("--frames", metavar="LIST", help="frames to render: 1-48, 5, 1,3,7-9 or 1-48x4 "
                                                    "(default: the stage's start..end time codes)")
    r.add_argument("-o", "--output", metavar="PATTERN",
                   help="output file pattern; #### or %%04d is the frame number (default: the RenderProduct's "
                        "productName with .NNNN before the extension; a folder ending in / keeps that name)")
    r.add_argument("--format", choices=FORMAT_CHOICES, help="image format (default: from the file extension; EXR)")
    r.add_argument("--width", type=_positive_int, help="image width (alone: height keeps the scene's aspect)")
    r.add_argument("--height", type=_positive_int, help="image height (alone: width keeps the scene's aspect)")
    r.add_argument("--samples-per-ray", type=_nonnegative_int, metavar="N",
                   help="exactly N planes over the volume's depth (0: use the sampling distance)")
    r.add_argument("--sampling-distance", type=_positive_float, metavar="D",
                   help="plane spacing in the volume's local units")
    r.add_argument("--precision", choices=("float32", "float64"))
    r.add_argument("--device", help="cpu or cuda[:N] (default: the scene's, cpu)")
    r.add_argument("--resume", action="store_true", help="skip frames whose files are already complete")
    r.add_argument("--movie", metavar="OUT.mp4", help="also encode the frames into a movie (needs PyAV)")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress bar and no summary")
    sg = r.add_argument_group("screen split (the image is bit-identical for every choice)")
    sg.add_argument("--threads", type=_positive_int, metavar="N",
                    help="threads rendering a frame's tiles (default: all cores; with --workers/--scheduler: "
                         "a machine's cores divided by its Dask worker threads)")
    sg.add_argument("--tile-size", type=_tile_size, metavar="WxH",
                    help="split the screen into tiles of W x H pixels (or N for N x N)")
    sg.add_argument("--max-memory", type=_bytes, metavar="BYTES",
                    help="per-tile state budget, e.g. 256MB, 1GiB or plain bytes: tiles are sized to fit it")
    fg = r.add_argument_group("frames on a Dask cluster (needs pip install 'vrwarp[distributed]'; see docs/scale.md)")
    fx = fg.add_mutually_exclusive_group()
    fx.add_argument("--workers", type=_positive_int, metavar="N",
                    help="render frames on a Dask LocalCluster of N worker processes on this machine")
    fx.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                    help="render frames on an existing Dask cluster; scene, data and output folder must be "
                         "at the same paths on every worker")
    r.set_defaults(func=cmd_render)

    i = sub.add_parser("info", help="print what a scene contains and which effects it calls for")
    i.add_argument("scene", metavar="SCENE.usda")
    i.add_argument("--frame", type=int, help="frame to describe (default: the first)")
    i.set_defaults(func=cmd_info)

    from .accuracy import register as register_accuracy

    register_accuracy(sub)

    return p


def _int_at_least(minimum: int, what: str):
    """An argparse type: an integer >= minimum, else an error saying ``expected <what>``."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if v < minimum:
            raise argparse.ArgumentTypeError(f"expected {what}, got {v}")
        return v

    return parse


_positive_int = _int_at_least(1, "a positive integer")
_nonnegative_int = _int_at_least(0, "an integer >= 0")


def _tile_size(text: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*(?:[xX*,]\s*(\d+)\s*)?", text)
    if not m:
        raise argparse.ArgumentTypeError(f"expected WxH in pixels (e.g. 64x32) or N, got {text!r}")
    w = int(m.group(1))
    h = int(m.group(2)) if m.group(2) is not None else w
    if w < 1 or h < 1:
        raise argparse.ArgumentTypeError(f"tiles must be at least 1x1 pixel, got {text!r}")
    return (w, h)


def _bytes(text: str) -> int:
    from .scene import parse_bytes

    try:
        return parse_bytes(text, "--max-memory")
    except InputError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--max-memory: ")) from None


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}") from None
    if not v > 0 or v != v or v == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return v


def main(argv=None) -> int:
    """Entry point of the ``vrwarp`` command; returns the exit status."""
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help, --version (0) or a usage error (2)
        return int(exc.code or 0)
    console = _Console()
    with warnings.catch_warnings():
        warnings.simplefilter("default")
        warnings.showwarning = console.showwarning
        try:
            return args.func(args, console)
        except RenderError as exc:
            if args.traceback:
                raise
            console.write(f"{PROG}: render failed: {exc}")
            return 1
        except VrwarpError as exc:
            if args.traceback:
                raise
            console.write(f"{PROG}: error: {exc}")
            return 2
        except KeyboardInterrupt:
            console.write(f"{PROG}: interrupted")
            return 130
        except Exception as exc:  # noqa: BLE001 - anything else is our failure, not the user's
            if args.traceback:
                raise
            console.write(f"{PROG}: render failed: {type(exc).__name__}: {exc} (run with --traceback for details)")
            return 1


if __name__ == "__main__":
    raise SystemExit(main())
