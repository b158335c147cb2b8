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
        "no brick leaping": (full, {"brick_leaping": False}),
        "rays set up every frame (none kept from the last)": (full, {"keep_rays": False}),
        "one launch per process and plane (no tile launch)": (full, {"fused_sweep": False}),
        # exact code paths (bit-identical images; docs/performance.md levers 1-3 and 5, and "Batches")
        "list work not in batches (the generic per-sample body)": (full, {"batched_shading": False}),
        "process 2's candidates not in batches": (full, {"batched_candidates": False}),
        "neither in batches": (full, {"batched_shading": False, "batched_candidates": False}),
        "batches without explicit AVX-512 vectors (the portable loops)": (full, {"avx512": False}),
        "vec4 node trilinear not packed (and so no batches)": (full, {"packed_nodes": False}),
        "knot search as a loop (not unrolled)": (full, {"unrolled_search": False}),
        "live list as three arrays, not records (and so no batches)": (full, {"packed_list": False}),
        # the opt-in approximations (docs/accuracy.md gives their PSNR), each alone
        "approximation: transfer_table=4096": (dataclasses.replace(full, transfer_table=4096), {}),
        "approximation: gradient_storage=float16": (dataclasses.replace(full, gradient_storage="float16"), {}),
        "approximation: shading=table": (dataclasses.replace(full, shading="table"), {}),
        "approximations: transfer_table=4096 and shading=table": (
            dataclasses.replace(full, transfer_table=4096, shading="table"), {}),
    }

    def runner(settings, levers):
        renderer = Renderer(Levers(**levers))  # each configuration with its own caches and buffers
        return lambda: renderer.render(scene, settings)

    times = _in_blocks({name: runner(*cfg) for name, cfg in configs.items()}, frames)
    base = statistics.median(times["all levers (1 thread)"])
    return [{"configuration": name, "median_ms": 1e3 * statistics.median(t), "min_ms": 1e3 * min(t),
             "vs_all_levers": statistics.median(t) / base} for name, t in times.items()]


def _orbit(camera: vs.Camera, centre, degrees: float) -> vs.Camera:
    """The camera turned about the vertical axis through ``centre`` (world space)."""
    import dataclasses

    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    turn = np.eye(4)
    turn[[0, 0, 2, 2], [0, 2, 0, 2]] = (c, s, -s, c)
    to_centre, back = np.eye(4), np.eye(4)
    to_centre[:3, 3], back[:3, 3] = -np.asarray(centre), centre
    return dataclasses.replace(camera, world_from_camera=back @ turn @ to_centre @ camera.world_from_camera)


def beyond_variants(scene: vs.Scene) -> dict:
    """The scene with each effect beyond the paper (rendering model §13) switched on by itself."""
    import dataclasses

    values = np.asarray(scene.volume.values, dtype=np.float64)
    lo_v, hi_v = float(values.min()), float(values.max())
    grad = np.linalg.norm(np.gradient(values), axis=0)  # |grad v| per node, value units per node step
    g50, g95 = (float(np.quantile(grad[grad > 0], q)) for q in (0.5, 0.95))
    tf = scene.transfer
    gop_tf = dataclasses.replace(tf, gradient_opacity_positions=[0.0, g50, g95], gradient_opacities=[0.2, 1.0, 1.0])
    mip_tf = vs.TransferFunction.from_colormap("gray", value_range=(lo_v, hi_v), opacity=[0.0, 1.0])
    lo, hi = scene.volume.bounds()
    crop = (tuple(lo), (hi[0], 0.5 * (lo[1] + hi[1]), hi[2]))  # the lower half in y
    clip_cam = dataclasses.replace(scene.camera, clipping_planes=((1.0, 0.0, 0.0, 0.0),))  # x >= 0 in camera space
    shadowed = tuple(dataclasses.replace(l, shadows=True) if isinstance(l, vs.DirectionalLight) else l
                     for l in scene.lights)
    second = vs.Volume(values[::-1].copy(), scene.volume.grid, scene.volume.world_from_grid)  # a second field
    return {
        "composite (no effect)": (scene, {}),
        "mip": (scene.replace(transfer=mip_tf, lights=()), {"blend": "mip"}),
        "minip": (scene.replace(transfer=mip_tf, lights=()), {"blend": "minip"}),
        "average": (scene.replace(transfer=mip_tf, lights=()), {"blend": "average"}),
        "shadows, directional (volume cached)": (scene.replace(lights=shadowed), {}),
        "shadows, directional, sweep (volume cached)": (scene.replace(lights=shadowed), {"shadow_method": "sweep"}),
        "gradient opacity": (scene.replace(transfer=gop_tf), {}),
        "crop box (half)": (scene.replace(crop_box=crop), {}),
        "clipping plane (half)": (scene.replace(camera=clip_cam), {}),
        "colour field": (scene.replace(color_volume=second), {}),
    }


def _beyond_scenes() -> dict:
    """The silicon work unit, and the gallery's CT head where its data is present (one thread each)."""
    import warnings

    scenes = {"silicon": (effect_scenes()["+ directional"],
                          RenderSettings(width=250, height=250, samples_per_ray=72, threads=1))}
    ct = Path(__file__).resolve().parent.parent / "scenes" / "gallery" / "ct_head.usda"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            scene, settings = vr.load_usd(ct, 1)
        import dataclasses

        scenes["CT head"] = (scene, dataclasses.replace(settings, width=256, height=256, threads=1))
    except vr.InputError as e:
        print(f"CT head skipped: {e}")
    return scenes


def suite_beyond(frames: int) -> list[dict]:
    """Each effect beyond the paper vs the shaded composite frame of the same scene, interleaved, one
    thread, the camera orbiting 2 degrees a frame (so shadows pay only their cached volume); the
    shadow volume's first-frame cost is timed apart, on a light it has not seen."""
    import dataclasses
    import warnings

    rows = []
    for scene_name, (scene, settings) in _beyond_scenes().items():
        lo, hi = scene.volume.bounds()
        centre = 0.5 * (np.asarray(lo) + np.asarray(hi))
        cameras = [_orbit(scene.camera, centre, 2.0 * k) for k in range(4)]
        configs = {}
        for name, (sc, kw) in beyond_variants(scene).items():
            st = dataclasses.replace(settings, **kw)
            frame = iter(range(10**9))
            renderer = Renderer()  # each its own caches (one shadow volume a volume: the methods would evict)
            configs[name] = (lambda sc=sc, st=st, frame=frame, renderer=renderer: renderer.render(
                sc.replace(camera=dataclasses.replace(cameras[next(frame) % 4],
                                                      clipping_planes=sc.camera.clipping_planes)), st))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # blend modes' "lights ignored", saturation notes
            times = _interleaved(configs, frames)
            shadow_scene = beyond_variants(scene)["shadows, directional (volume cached)"][0]
            firsts = {}
            for method in ("march", "sweep"):
                firsts[method] = []
                for k in range(3):  # a new light direction: the transmittance volume is computed again
                    lights = tuple(dataclasses.replace(l, direction=tuple(np.asarray(l.direction) + 0.01 * (k + 1)))
                                   if isinstance(l, vs.DirectionalLight) else l for l in shadow_scene.lights)
                    t0 = time.perf_counter()
                    render(shadow_scene.replace(lights=lights), dataclasses.replace(settings, shadow_method=method))
                    firsts[method].append(time.perf_counter() - t0)
        base = statistics.median(times["composite (no effect)"])
        for name, t in times.items():
            rows.append({"scene": scene_name, "effect": name, "median_ms": 1e3 * statistics.median(t),
                         "vs_composite": statistics.median(t) / base})
        for method, t in firsts.items():
            rows.append({"scene": scene_name, "effect": f"shadows, {method}: first frame (volume computed)",
                         "median_ms": 1e3 * statistics.median(t), "vs_composite": statistics.median(t) / base})
    return rows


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
    p.add_argument("--suite", choices=("paper", "effects", "beyond", "rectilinear", "levers"), default="paper",
                   help="paper: the paper's work unit; effects: specialized vs general kernel per effect set; "
                        "rectilinear: non-uniform grid lookups vs the uniform grid; "
                        "levers: each optimisation switched off in turn; "
                        "beyond: each effect beyond the paper vs the composite frame (silicon, CT head)")
    args = p.parse_args(argv)
    if args.suite != "paper":
        print(f"machine: {machine()}")
        rows = {"effects": suite_effects, "beyond": suite_beyond, "rectilinear": suite_rectilinear,
                "levers": suite_levers}[args.suite](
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
