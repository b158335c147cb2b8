"""Benchmark: the paper's work unit (silicon 48^3, 250x250 pixels, 72 samples per ray).

Prints the first frame (kernel compile included; ``--cold`` measures it with an
empty kernel cache in a fresh process), the warm frames (median and min of
``--frames``), and samples per second, nominal (W*H*72) and actually taken
(the live samples after the domain test and early termination).

Command: python -m vrwarp.bench [--frames 20] [--cold] [--csv bench.csv]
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

from . import scene as vs
from .render import render

REPO = Path(__file__).resolve().parents[1]
SILICON = REPO / "scenes" / "data" / "si_qe_density_cubic48.npy"


def silicon_scene(view_dir=(1.0, 0.7, 0.4), data_path: Path | None = None) -> vs.Scene:
    """The paper's picture: silicon valence density (Quantum ESPRESSO, GPL-2), ambient + one directional light.

    Grid-node units centred on the origin (1 = one node spacing = 0.2125 bohr),
    orthographic view along ``-view_dir``.
    """
    path = Path(data_path) if data_path is not None else SILICON
    if not path.exists():
        raise FileNotFoundError(f"{path}: the silicon density is shipped in the repository's scenes/data/")
    density = np.load(path, allow_pickle=False)  # e/bohr^3, arr[i, j, k] at (x_i, y_j, z_k)
    n = density.shape[0]
    grid = vs.UniformGrid(origin=(-(n - 1) / 2,) * 3, spacing=(1.0, 1.0, 1.0))
    transfer = vs.TransferFunction(
        color_positions=[0.0, 0.03, 0.06, 0.087],
        colors=[[0.05, 0.1, 0.6], [0.1, 0.7, 0.9], [0.95, 0.8, 0.2], [0.9, 0.2, 0.1]],
        opacity_positions=[0.0, 0.04, 0.06, 0.087],
        opacities=[0.0, 0.0, 0.1, 0.8],
        unit_distance=1.0,
    )
    eye = 200.0 * np.asarray(view_dir, dtype=float) / np.linalg.norm(view_dir)
    camera = vs.Camera.look_at(eye, (0.0, 0.0, 0.0), projection="orthographic",
                               horizontal_aperture=850.0, vertical_aperture=850.0)
    lights = (vs.AmbientLight(intensity=1.0), vs.DirectionalLight(direction=(-1.0, -1.0, -0.6), intensity=1.2))
    return vs.Scene(volume=vs.Volume(density, grid), transfer=transfer, camera=camera,
                    material=vs.Material(ka=0.3, kd=0.7, ks=0.3, shininess=20.0), lights=lights)


def machine() -> str:
    import warp

    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python "
            f"{platform.python_version()}, warp-lang {warp.config.version}, numpy {np.__version__}")


def time_frames(scene, settings, frames: int) -> dict:
    stats: dict = {}
    t0 = time.perf_counter()
    render(scene, settings, stats=stats)
    first = time.perf_counter() - t0
    times = []
    for _ in range(frames):
        t0 = time.perf_counter()
        render(scene, settings, stats=stats)
        times.append(time.perf_counter() - t0)
    med = statistics.median(times)
    return {"first_s": first, "median_ms": 1e3 * med, "min_ms": 1e3 * min(times),
            "nominal_per_s": stats["samples_nominal"] / med, "taken_per_s": stats["samples_taken"] / med,
            "samples_nominal": stats["samples_nominal"], "samples_taken": stats["samples_taken"],
            "variant": stats["variant"]}


def _cold_first_frame() -> float:
    """First frame in a fresh process with an empty kernel cache (compile + render + process start)."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, WARP_CACHE_PATH=cache)
        code = ("import time; t=time.perf_counter(); import vrwarp.bench as b, vrwarp as vr; "
                "vr.render(b.silicon_scene(), vr.RenderSettings(samples_per_ray=72)); "
                "print(time.perf_counter()-t)")
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        return float(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--frames", type=int, default=20, help="warm frames to time (>= 10 recommended)")
    p.add_argument("--precision", choices=("float32", "float64"), default="float32")
    p.add_argument("--cold", action="store_true", help="also time a first frame with an empty kernel cache")
    p.add_argument("--csv", type=Path, help="append the results to this CSV file")
    args = p.parse_args(argv)

    scene = silicon_scene()
    settings = vs.RenderSettings(width=250, height=250, samples_per_ray=72, precision=args.precision)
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
