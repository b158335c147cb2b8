"""Benchmark: the paper's work unit (silicon 48^3, 250x250 pixels, 72 samples per ray).

Prints the first frame (kernel compile included; ``--cold`` measures it with an
empty kernel cache in a fresh process), the warm frames (median and min of
``--frames``), and samples per second, nominal (W*H*72) and actually taken
(the live samples after the domain test and early termination).

Command: python benchmarks/bench.py [--frames 20] [--cold] [--csv bench.csv] [--suite ...]
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import vrwarp as vr
from vrwarp import scene as vs
from vrwarp.renderer import Levers, Renderer
from vrwarp.settings import RenderSettings
from vrwarp.studies.scenes import effect_scenes, silicon_scene

render = vr.render

def machine() -> str:
    import warp

    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python "
            f"{platform.python_version()}, warp-lang {warp.config.version}, numpy {np.__version__}")


def time_frames(scene, settings, frames: int, **render_kw) -> dict:
    stats: dict = {}
    t0 = time.perf_counter()
    render(scene, settings, stats=stats, **render_kw)
    first = time.perf_counter() - t0
    times = []
    for _ in range(frames):
        t0 = time.perf_counter()
        render(scene, settings, stats=stats, **render_kw)
        times.append(time.perf_counter() - t0)
    med = statistics.median(times)
    return {"first_s": first, "median_ms": 1e3 * med, "min_ms": 1e3 * min(times),
            "nominal_per_s": stats["samples_nominal"] / med, "taken_per_s": stats["samples_taken"] / med,
            "samples_nominal": stats["samples_nominal"], "samples_taken": stats["samples_taken"],
            "variant": stats["variant"]}


def suite_effects(frames: int) -> list[dict]:
    """Specialized variant vs the general kernel (every term, zero inputs), interleaved per scene.

    One thread: the comparison is about the kernels, and two threads on a VM add wake-up noise.
    """
    settings = RenderSettings(width=250, height=250, samples_per_ray=72, threads=1)
    rows = []
    for name, scene in effect_scenes().items():
        times = _interleaved({"specialized": lambda scene=scene: render(scene, settings),
                              "general": lambda scene=scene: render(scene, settings, general=True)}, frames)
        spec, gen = (statistics.median(times[k]) for k in ("specialized", "general"))
        stats: dict = {}
        diff = float(np.max(np.abs(render(scene, settings, stats=stats) - render(scene, settings, general=True))))
        rows.append({"scene": name, "variant": stats["variant"], "specialized_ms": 1e3 * spec,
                     "general_ms": 1e3 * gen, "speedup": gen / spec, "max_abs_diff": diff})
    return rows


def _in_blocks(configs: dict, frames: int, block: int = 5) -> dict:
    """Median seconds per config, taken in blocks of ``block`` frames (A A A B B B ... A A A ...), the
    first frame of each block untimed: steady frames as in an animation, with the configs still
    alternating against drift. (Frame by frame, a two-thread frame after a one-thread one pays for
    waking the idle core on this VM.)"""
    times = {name: [] for name in configs}
    while min(len(t) for t in times.values()) < frames:
        for name, run in configs.items():
            for i in range(block + 1):
                t0 = time.perf_counter()
                run()
                if i:
                    times[name].append(time.perf_counter() - t0)
    return times


def _interleaved(configs: dict, frames: int) -> dict:
    """Median seconds per config, frames taken in rounds (A B C A B C ...) after one warm-up round."""
    times = {name: [] for name in configs}
    for rnd in range(frames + 1):
        for name, run in configs.items():
            t0 = time.perf_counter()
            run()
            if rnd:
                times[name].append(time.perf_counter() - t0)
    return times


def suite_rectilinear(frames: int) -> list[dict]:
    """The silicon data on a non-uniform grid (x_i = L (t + 0.3 t^3) / 1.3) vs the uniform grid."""
    import dataclasses

    scene = silicon_scene()
    n = scene.volume.shape[0]
    t = np.arange(n) / (n - 1)
    coords = -(n - 1) / 2 + (n - 1) * (t + 0.3 * t ** 3) / 1.3
    stretched = scene.replace(volume=vs.Volume(scene.volume.values, vs.RectilinearGrid(coords, coords, coords)))
    settings = RenderSettings(width=250, height=250, samples_per_ray=72)
    configs = {"uniform": lambda: render(scene, settings)}
    for lookup in ("search", "table"):
        st = dataclasses.replace(settings, cell_lookup=lookup)
        configs[f"rectilinear, {lookup}"] = lambda st=st: render(stretched, st)
    times = _interleaved(configs, frames)
    base = statistics.median(times["uniform"])
    return [{"grid": name, "median_ms": 1e3 * statistics.median(t), "min_ms": 1e3 * min(t),
             "vs_uniform": statistics.median(t) / base} for name, t in times.items()]


def suite_levers(frames: int) -> list[dict]:
    """The paper's work unit with each optimisation switched off in turn, in alternating blocks of frames."""
    import dataclasses

    scene = silicon_scene()
    # one thread for the levers (the second core of this VM adds noise that hides a few percent)
    full = RenderSettings(width=250, height=250, samples_per_ray=72, threads=1)
    configs = {
        "all levers (1 thread)": (full, {}),
        "both cores (2 threads)": (dataclasses.replace(full, threads=2), {}),
        "no early ray termination": (dataclasses.replace(full, early_termination=0.0), {}),
        "no empty-space skipping": (full, {"empty_space_skipping": False}),
        "rays set up every frame (none kept from the last)": (full, {"keep_rays": False}),
        "one launch per process and plane (no tile launch)": (full, {"fused_sweep": False}),
    }

    def runner(settings, levers):
        renderer = Renderer(Levers(**levers))  # each configuration with its own caches and buffers
        return lambda: renderer.render(scene, settings)

    times = _in_blocks({name: runner(*cfg) for name, cfg in configs.items()}, frames)
    base = statistics.median(times["all levers (1 thread)"])
    return [{"configuration": name, "median_ms": 1e3 * statistics.median(t), "min_ms": 1e3 * min(t),
             "vs_all_levers": statistics.median(t) / base} for name, t in times.items()]


def _print_rows(rows: list[dict]) -> None:
    keys = list(rows[0])
    print(" | ".join(keys))
    for r in rows:
        print(" | ".join(f"{v:.3g}" if isinstance(v, float) else str(v) for v in r.values()))


def _cold_first_frame() -> float:
    """First frame in a fresh process with an empty kernel cache (compile + render + process start)."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, WARP_CACHE_PATH=cache)
        code = ("import time; t=time.perf_counter(); import vrwarp as vr; from vrwarp.studies.scenes import "
                "silicon_scene; vr.render(silicon_scene(), vr.RenderSettings(samples_per_ray=72)); "
                "print(time.perf_counter()-t)")
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        return float(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--frames", type=int, default=20, help="warm frames to time (>= 10 recommended)")
    p.add_argument("--precision", choices=("float32", "float64"), default="float32")
    p.add_argument("--cold", action="store_true", help="also time a first frame with an empty kernel cache")
    p.add_argument("--csv", type=Path, help="append the results to this CSV file")
    p.add_argument("--suite", choices=("paper", "effects", "rectilinear", "levers"), default="paper",
                   help="paper: the paper's work unit; effects: specialized vs general kernel per effect set; "
                        "rectilinear: non-uniform grid lookups vs the uniform grid; "
                        "levers: each optimisation switched off in turn")
    args = p.parse_args(argv)
    if args.suite != "paper":
        print(f"machine: {machine()}")
        rows = {"effects": suite_effects, "rectilinear": suite_rectilinear, "levers": suite_levers}[args.suite](
            args.frames)
        _print_rows(rows)
        if args.csv:
            with args.csv.open("w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=list(rows[0]))
                w.writeheader()
                w.writerows(rows)
        return 0

    scene = silicon_scene()
    settings = RenderSettings(width=250, height=250, samples_per_ray=72, precision=args.precision)
    r = time_frames(scene, settings, args.frames)
    print(f"machine: {machine()}")
    print(f"scene: silicon 48^3, 250x250, 72 samples/ray, ambient + directional, {args.precision}, "
          f"variant {r['variant']}")
    print(f"first frame in this process: {r['first_s'] * 1e3:.0f} ms (kernels from the cache or compiled)")
    if args.cold:
        r["cold_s"] = _cold_first_frame()
        print(f"cold first frame (fresh process, empty kernel cache): {r['cold_s']:.2f} s")
    print(f"warm frames: median {r['median_ms']:.1f} ms, min {r['min_ms']:.1f} ms over {args.frames}")
    print(f"samples/s: nominal {r['nominal_per_s'] / 1e6:.1f} M ({r['samples_nominal']:,} per frame), "
          f"taken {r['taken_per_s'] / 1e6:.1f} M ({r['samples_taken']:,} per frame)")
    if args.csv:
        new = not args.csv.exists()
        with args.csv.open("a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=["machine", "precision", *r.keys()])
            if new:
                w.writeheader()
            w.writerow({"machine": machine(), "precision": args.precision, **r})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
