"""``vrwarp render SCENE``: frames of a USD scene to image files, here or on a Dask cluster."""

from __future__ import annotations

import os
import sys
import time
import warnings
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from .. import jobs
from ..errors import InputError

PROG = "vrwarp"
FORMAT_CHOICES = ("exr", "png", "jpeg", "jpg", "tiff", "tif")


def overrides_from_args(args) -> dict:
    """The render-setting options of ``vrwarp render`` as a plain dict (None: keep the scene's)."""
    return {k: getattr(args, k, None) for k in jobs.OVERRIDE_KEYS}


def check_estimate_args(args) -> None:
    """--target-psnr picks the samples per ray itself: a sampling given by hand contradicts it."""
    if getattr(args, "target_psnr", None) is None:
        return
    for flag, value in (("--samples-per-ray", args.samples_per_ray), ("--sampling-distance", args.sampling_distance)):
        if value is not None:
            raise InputError(f"--target-psnr picks the samples per ray itself: leave out {flag} (or --target-psnr)",
                             field="--target-psnr")


def _fmt_db(db) -> str:
    return "inf" if db == float("inf") else f"{db:.1f}"


def describe_choice(target_db: float, choice: dict, settings) -> str:
    """'target 40 dB: 96 samples per ray, estimated 41.2 dB (estimate took 0.3 s)'."""
    text = f"target {target_db:g} dB: {choice['samples_per_ray']} samples per ray"
    if choice["compositing"] != settings.compositing:
        text += f", {choice['compositing']} compositing"
    text += f", estimated {_fmt_db(choice['psnr_estimate_db'])} dB (estimate took {choice['seconds']:.1f} s)"
    return text + (f"; {choice['note']}" if choice["note"] else "")


def describe_estimate(stats: dict, planes: int) -> str:
    """A frame's estimate: 'estimated 41.2 dB at 24 samples per ray (order 1.30; took 0.31 s)'."""
    db = stats.get("psnr_estimate_db")
    if db is None:
        return f"no error estimate: {stats.get('psnr_estimate_note', '')}"
    order = stats.get("psnr_estimate_order")
    how = f"order {order:.2f}; " if order is not None else ""
    note = f"; {stats['psnr_estimate_note']}" if stats.get("psnr_estimate_note") else ""
    return (f"estimated {_fmt_db(db)} dB at {planes} samples per ray ({how}took "
            f"{stats.get('psnr_estimate_seconds', 0.0):.2f} s{note})")


def target_overrides(args, scene, settings) -> dict:
    """--target-psnr, chosen once on this (the first) frame: the overrides every frame renders with."""
    choice = jobs.choose_for_target(scene, settings, args.target_psnr,
                                    explicit_compositing=args.compositing is not None)
    if not args.quiet:
        print(f"{PROG}: {describe_choice(args.target_psnr, choice, settings)}", flush=True)
    return {"samples_per_ray": choice["samples_per_ray"], "compositing": choice["compositing"]}


def output_plan(args, usd, frames, fmt_arg):
    """(paths per frame, format) from -o / --format / the RenderProduct name."""
    from ..io import names

    fmt = names.format_of("", fmt_arg) if fmt_arg else None
    out = args.output
    from_product = out is None or out.endswith(("/", os.sep)) or Path(out).is_dir()
    paths = {}
    for f in frames:
        if from_product:
            base = Path(out) if out is not None else Path(".")
            name = usd.product_name(f)
            pattern = str(base / name) if not Path(name).is_absolute() else name
            if fmt is not None:
                pattern = str(Path(pattern).with_suffix(names.EXTENSIONS[fmt]))
            elif Path(pattern).suffix.lower().lstrip(".") not in names.FORMATS:
                pattern = str(Path(pattern).with_suffix(".exr"))
            token = True
        else:
            pattern = out
            ext = Path(pattern).suffix.lower().lstrip(".")
            if fmt is not None:
                if ext in names.FORMATS and names.FORMATS[ext] != fmt:
                    raise InputError(f"-o {out!r} names a .{ext} file but --format is {fmt_arg}")
                if ext not in names.FORMATS:
                    pattern = pattern + names.EXTENSIONS[fmt]
            elif ext not in names.FORMATS:
                raise InputError(f"-o {out!r}: cannot tell the image format from the extension; "
                                 f"use .exr, .png, .jpg or .tif, or --format")
            token = len(frames) > 1 or names.has_frame_token(pattern)
        paths[f] = Path(names.expand_pattern(pattern, f) if token else pattern)
    if len(set(paths.values())) != len(paths):
        raise InputError(f"-o {out!r}: several frames map to the same file name; put #### or %04d in it")
    formats = {names.format_of(p, fmt_arg) for p in paths.values()}
    return paths, formats.pop() if len(formats) == 1 else None


class _Totals:
    """Per-run sums of the frames' timings and sample counts, and the summary they print."""

    def __init__(self):
        self.read = self.render = self.write = 0.0
        self.taken = self.nominal = 0
        self.rendered: list = []
        self.skipped: list = []
        self.psnr_db: list = []  # --error-estimate: the frames' estimates (None where undefined)
        self.estimate = 0.0  # ... and the seconds they took
        self.approximations: set = set()  # the opt-in approximations the frames used (RenderSettings.approximations)

    def print_summary(self, frames, paths, wall: float, open_seconds: float, where_desc: str | None = None,
                      workers: int | None = None, threads: str | None = None, movie=None,
                      started: float = 0.0) -> None:
        """Serial runs (``where_desc`` None) and farm runs (on ``where_desc`` with ``workers``)."""
        n = len(self.rendered)
        where = os.path.commonpath([str(paths[f].parent) for f in frames]) or "."
        parts = [f"{PROG}: {n} frame{'s' if n != 1 else ''} rendered"]
        if self.skipped:
            parts.append(f", {len(self.skipped)} skipped (already complete)")
        if where_desc is None:
            parts.append(f" into {where}/ in {wall:.2f} s")
        else:
            parts.append(f" on {where_desc} ({workers} worker{'s' if workers != 1 else ''}) into {where}/ "
                         f"in {wall:.2f} s ({started:.2f} s to start)")
        print("".join(parts))
        if n:
            per = 1000.0 / n
            rate = self.taken / self.render if self.render > 0 else 0.0
            if where_desc is None:
                print(f"  {per * wall:.1f} ms/frame: read {per * self.read:.1f} ms "
                      f"(+{1000 * open_seconds:.0f} ms to open the stage), render {per * self.render:.1f} ms, "
                      f"write {per * self.write:.1f} ms (overlapped with rendering)")
                print(f"  {self.taken / n:,.0f} samples/frame of {self.nominal / n:,.0f} nominal, "
                      f"{rate / 1e6:.2f} M samples/s")
            else:
                print(f"  {per * wall:.1f} ms/frame wall; on the workers: read {per * self.read:.1f} ms "
                      f"(+{1000 * open_seconds:.0f} ms to open the stage here), render {per * self.render:.1f} ms, "
                      f"write {per * self.write:.1f} ms per frame, {threads} thread(s) per frame")
                print(f"  {self.taken / n:,.0f} samples/frame of {self.nominal / n:,.0f} nominal, "
                      f"{rate / 1e6:.2f} M samples/s per frame in flight")
        if self.approximations:
            print(f"  approximations: {', '.join(sorted(self.approximations))} (their PSNR cost: docs/accuracy.md)")
        if self.psnr_db:
            known = [db for db in self.psnr_db if db is not None]
            span = (f"{_fmt_db(min(known))}-{_fmt_db(max(known))} dB" if len(known) > 1
                    else f"{_fmt_db(known[0])} dB" if known else "not defined")
            print(f"  estimated PSNR {span} over {len(self.psnr_db)} frame{'s' if len(self.psnr_db) != 1 else ''} "
                  f"(the estimates took {self.estimate:.2f} s)")
        if movie is not None:
            print(f"  movie: {movie}")


def _progress_bar(console, total: int, quiet: bool):
    if quiet or not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    bar = tqdm(total=total, unit="frame", file=sys.stderr, dynamic_ncols=True, leave=True)
    console.bar = bar
    return bar


def cmd_render(args, console) -> int:
    from .quicklook import is_usd

    check_estimate_args(args)
    if not is_usd(args.scene) and Path(args.scene).exists():
        return _render_data(args, console)
    quick = [f for f in ("colormap", "opacity", "range", "view", "projection", "save_usd") if getattr(args, f, None)]
    if quick or getattr(args, "unshaded", False):
        raise InputError(f"--{(quick or ['unshaded'])[0].replace('_', '-')} is for data files; a USD scene sets its transfer function, "
                         f"camera and lights itself")
    from ..io.movie import movie_available
    from ..usd import UsdScene

    scene_path = Path(args.scene)
    if args.scheduler is not None:  # before anything is opened or rendered
        from ..farm import check_address

        check_address(args.scheduler)
    t_open = time.perf_counter()
    usd = UsdScene(scene_path)
    open_seconds = time.perf_counter() - t_open
    if not args.frames and len(usd.frames) > jobs.MAX_FRAMES:
        raise InputError(f"{args.scene}: the stage's time range holds {len(usd.frames):,} frames; at most "
                         f"{jobs.MAX_FRAMES:,} in one run (pick some with --frames)", field="--frames")
    frames = jobs.parse_frames(args.frames) if args.frames else list(usd.frames)
    if usd.has_time_range:
        outside = [f for f in frames if not usd.frames[0] <= f <= usd.frames[-1]]
        if outside:
            raise InputError(f"--frames: {jobs.format_frames(outside)} outside the scene's frame range "
                             f"{usd.frames[0]}-{usd.frames[-1]} ({args.scene})")
    paths, _ = output_plan(args, usd, frames, args.format)
    jobs.check_output_folders(paths.values(), "-o")
    if args.movie and not movie_available():
        raise InputError("--movie needs PyAV, which is not installed: pip install 'vrwarp[movie]' "
                         "(or pip install av); the frames themselves render without it")
    overrides = overrides_from_args(args)
    if args.target_psnr is not None:  # chosen once, on the first frame (docs/accuracy.md)
        scene, settings = usd.frame(frames[0])
        overrides.update(target_overrides(args, scene, jobs.apply_overrides(settings, overrides)))
    if args.workers is not None or args.scheduler is not None:
        return _render_farm(args, console, usd, scene_path, frames, paths, open_seconds, overrides)
    return _render_here(args, console, usd, scene_path, frames, paths, open_seconds, overrides)


def _render_data(args, console) -> int:
    """A data file's quick look (cli/quicklook.py), with --target-psnr and --error-estimate around it: the
    choice goes in through the flags the quick look reads; the estimate is printed after it (three small
    renders of their own; the quick look's file does not record it)."""
    from .quicklook import cmd_render_data, quick_scene

    one_still = not (args.frames or args.movie or args.workers is not None or args.scheduler is not None)
    if (args.target_psnr is None and not args.error_estimate) or not one_still:
        return cmd_render_data(args, console)  # (which refuses the flags of an animation)
    scene, settings = quick_scene(args)
    if args.target_psnr is not None:
        chosen = target_overrides(args, scene, settings)
        args.samples_per_ray, args.compositing = chosen["samples_per_ray"], chosen["compositing"]
        settings = jobs.apply_overrides(settings, chosen)
    code = cmd_render_data(args, console)
    if args.error_estimate and not args.quiet:
        from ..driver.plan import plan_slabs
        from ..renderer import estimate_error

        plan = plan_slabs(scene, settings)
        print(f"  {describe_estimate(estimate_error(scene, settings), plan.plane_count if plan else 0)}")
    return code


def _render_here(args, console, usd, scene_path, frames, paths, open_seconds, overrides) -> int:
    """Frames one after the other; each frame's write overlaps the next frame's render."""
    from ..io.frames import read_linear
    from ..io.movie import MovieWriter

    totals = _Totals()
    source = jobs.scene_metadata(scene_path, usd)
    movie, movie_done, pending = None, None, None
    wall0 = time.perf_counter()

    def write_job(path, rendered, meta, settings, movie_image):
        t0 = time.perf_counter()
        if rendered is not None:
            jobs.write_rendered(path, rendered, meta, settings, opaque=True if args.opaque else None)
        if movie is not None:
            movie.add(movie_image if movie_image is not None else rendered.image)
        totals.write += time.perf_counter() - t0

    bar = _progress_bar(console, len(frames), args.quiet)
    pool = ThreadPoolExecutor(max_workers=1)
    try:
        for f in frames:
            path = paths[f]
            t0 = time.perf_counter()
            scene, settings = usd.frame(f)
            settings = jobs.apply_overrides(settings, overrides)
            totals.read += time.perf_counter() - t0
            if movie is None and args.movie:
                movie = MovieWriter(args.movie, usd.fps, settings.width, settings.height)
            if args.resume and jobs.frame_done(path, settings):
                totals.skipped.append(f)
                if movie is not None:
                    movie_image = read_linear(path)
                    if pending is not None:
                        pending.result()
                    pending = pool.submit(write_job, path, None, None, settings, movie_image)
                if bar is not None:
                    bar.update(1)
                continue
            jobs.remove_stale_temps(path)
            rendered = jobs.render_frame(scene, settings, f, error_estimate=args.error_estimate)
            totals.approximations.update(settings.approximations)
            if args.error_estimate:
                _note_estimate(args, console, totals, f, rendered.stats)
            totals.render += rendered.seconds
            totals.taken += rendered.samples_taken
            totals.nominal += rendered.samples_nominal
            meta = jobs.frame_metadata(f, rendered, settings, source)
            if pending is not None:
                pending.result()  # the previous frame's write; errors surface here
            pending = pool.submit(write_job, path, rendered, meta, settings, None)
            totals.rendered.append(f)
            if bar is not None:
                bar.update(1)
                bar.set_postfix_str(f"{1000 * rendered.seconds:.0f} ms/frame")
        if pending is not None:
            pending.result()
        if movie is not None:
            movie_done, movie = movie.close(), None
    except BaseException:
        if movie is not None:
            movie.abort()
        raise
    finally:
        pool.shutdown(wait=True)
        if bar is not None:
            bar.close()
            console.bar = None
    if not args.quiet:
        totals.print_summary(frames, paths, time.perf_counter() - wall0, open_seconds, movie=movie_done)
    return 0


def _note_estimate(args, console, totals, frame: int, stats: dict) -> None:
    """--error-estimate: one line per frame (above the progress bar), and the run's totals."""
    totals.psnr_db.append(stats.get("psnr_estimate_db"))
    totals.estimate += stats.get("psnr_estimate_seconds", 0.0)
    if args.quiet:
        return
    line = f"  frame {frame}: {describe_estimate(stats, stats.get('planes', 0))}"
    if console.bar is not None:
        console.bar.write(line, file=sys.stdout)
    else:
        print(line, flush=True)


def _render_farm(args, console, usd, scene_path, frames, paths, open_seconds, overrides) -> int:
    """``render --workers N`` / ``--scheduler ADDRESS``: frames as Dask tasks, written by the workers."""
    from types import SimpleNamespace

    from .. import farm
    from ..io.frames import image_size, read_linear
    from ..io.movie import MovieWriter

    flag = "--scheduler" if args.scheduler is not None else "--workers"
    farm.require(flag)
    warnings.filterwarnings("ignore", category=ResourceWarning)  # Dask's sockets, not the user's business
    if args.max_memory is not None:  # fail before a cluster starts (the workers check it exactly)
        jobs.check_budget(SimpleNamespace(max_memory=args.max_memory, precision=args.precision or "float32"))
    job = farm.FrameJob(scene=os.path.abspath(scene_path), overrides=overrides, resume=args.resume,
                        opaque=True if args.opaque else None, error_estimate=args.error_estimate)
    abs_paths = {f: Path(os.path.abspath(paths[f])) for f in frames}
    totals, threads_used = _Totals(), set()
    bar, movie_done = None, None
    wall0 = time.perf_counter()
    with farm.Farm(workers=args.workers, scheduler=args.scheduler, connect_timeout=args.timeout) as cluster:
        started = time.perf_counter() - wall0
        bar = _progress_bar(console, len(frames), args.quiet)

        def on_result(res):
            for text in res.get("warnings", ()):  # worded as this process words them, so shown once
                console.showwarning(text.replace(job.scene, usd.name), UserWarning, "", 0)
            (totals.skipped if res["status"] == "skipped" else totals.rendered).append(res["frame"])
            threads_used.add(res.get("threads"))
            totals.read += res["read"]
            totals.render += res["render"]
            totals.write += res["write"]
            totals.taken += res["samples_taken"]
            totals.nominal += res["samples_nominal"]
            if res.get("estimate") is not None:
                _note_estimate(args, console, totals, res["frame"], res["estimate"])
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
        movie = MovieWriter(args.movie, usd.fps, *image_size(abs_paths[frames[0]]))
        try:
            for f in frames:  # one frame in memory at a time, in frame order
                movie.add(read_linear(abs_paths[f]))
            movie_done = movie.close()
        except BaseException:
            movie.abort()
            raise
    if not args.quiet:
        threads = ",".join(str(t) for t in sorted(t for t in threads_used if t is not None))
        totals.print_summary(frames, abs_paths, time.perf_counter() - wall0, open_seconds,
                             where_desc=where_desc, workers=workers_now, threads=threads, movie=movie_done,
                             started=started)
    return 0
