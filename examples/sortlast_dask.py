"""One frame of the silicon volume as 8 bricks on a Dask LocalCluster, composited sort-last.

Shows: the method docs/scale.md describes for a volume larger than one machine ("One frame larger
than a machine"): the volume cut into 2x2x2 bricks (shared faces, one ghost node layer), one Dask
task a brick on worker processes, each a slab sweep on the whole volume's planes without early
termination, the partial images composited front to back in the bricks' visibility order. Checks the
composite against one render of the whole volume (early_termination=0) and prints the cost of each
phase and of each task (the table of docs/scale.md). ``--rounds 4`` repeats the frame on the warm
workers: round 1 includes each worker's Warp start and kernel loads, rounds 1 and 2 cut and scatter
the bricks in the frame, from round 3 on they stay on the workers (scattered once between rounds 2 and
3; round 3 still makes their device copies and node gradients) and only the camera travels.
Command: python examples/sortlast_dask.py --out out/silicon_sortlast.png
"""

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

import vrwarp as vr
from vrwarp.studies import sortlast
from vrwarp.studies.scenes import silicon_scene


def _bricks(text: str) -> tuple[int, int, int]:
    counts = tuple(int(x) for x in text.lower().split("x"))
    if len(counts) != 3:
        raise argparse.ArgumentTypeError(f"expected NXxNYxNZ such as 2x2x2, got {text!r}")
    return counts


def _report(stats: dict, label: str) -> None:
    print(f"{label}: bricks cut and scattered {1e3 * stats['scatter_seconds']:.0f} ms, "
          f"render {1e3 * stats['render_seconds']:.0f} ms, gather {1e3 * stats['gather_seconds']:.0f} ms, "
          f"composite {1e3 * stats['composite_seconds']:.1f} ms, total {1e3 * stats['total_seconds']:.0f} ms "
          f"({stats['workers']} workers, {stats['threads_per_task']} thread(s) a task)")
    print("  brick      pid    render ms  task ms   samples   brick KB  image KB  worker peak RSS MB")
    for t in stats["tasks"]:
        rss = (t["peak_rss_bytes"] or 0) / 1e6
        print(f"  {str(t['index']):10s} {t['pid']:<6d} {1e3 * t['seconds']:9.1f} {1e3 * t['task_seconds']:8.1f} "
              f"{t['samples_taken']:9d} {t['brick_bytes'] / 1e3:9.1f} {t['image_bytes'] / 1e3:9.1f} {rss:8.0f}")
    secs = np.array([t["seconds"] for t in stats["tasks"]])
    samples = np.array([t["samples_taken"] for t in stats["tasks"]], dtype=float)
    if np.ptp(samples) > 0:
        slope, const = np.polyfit(samples, secs, 1)
        print(f"  fit: render ms = {1e3 * const:.1f} + {1e9 * slope:.1f} ns x samples")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("out/silicon_sortlast.png"))
    p.add_argument("--width", type=int, default=250)
    p.add_argument("--height", type=int, default=250)
    p.add_argument("--samples-per-ray", type=int, default=72)
    p.add_argument("--precision", choices=("float32", "float64"), default="float32")
    p.add_argument("--bricks", type=_bricks, default=(2, 2, 2), help="bricks per axis, NXxNYxNZ (default 2x2x2)")
    p.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes (default 2)")
    p.add_argument("--rounds", type=int, default=1, help="frames rendered on the same cluster (default 1)")
    args = p.parse_args(argv)

    scene = silicon_scene()
    settings = vr.RenderSettings(width=args.width, height=args.height, samples_per_ray=args.samples_per_ray,
                                 precision=args.precision, threads=1)
    one = dataclasses.replace(settings, early_termination=0.0)
    vr.render(scene, one)  # kernels loaded once
    start = time.perf_counter()
    stats_one = {}
    reference = vr.render(scene, one, stats=stats_one)
    print(f"one render of the whole volume (this process, 1 thread): {1e3 * (time.perf_counter() - start):.0f} ms, "
          f"{stats_one['samples_taken']:,} samples, {stats_one['planes']} planes")

    start = time.perf_counter()
    cluster, client = sortlast.local_cluster(args.workers)
    print(f"LocalCluster of {args.workers} processes up in {time.perf_counter() - start:.2f} s")
    try:
        resident, worst = None, 0.0
        for r in range(args.rounds):
            stats = {}
            image = sortlast.render_on_dask(scene, settings, args.bricks, client=client, resident=resident,
                                            stats=stats)
            if r == 1 and args.rounds > 2:  # from round 3 on the bricks stay on the workers
                resident = sortlast.scatter_bricks(client, scene, args.bricks, args.precision)
            _report(stats, f"round {r + 1}")
            worst = max(worst, float(np.abs(image - reference).max()))
            print(f"  max |composite - one render| = {np.abs(image - reference).max():.3g} "
                  f"(float32 images: ~1e-7 expected)")
    finally:
        client.close()
        cluster.close()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    vr.write_image(args.out, image, {"vrwarp:scene": "examples/sortlast_dask.py"})
    print(f"wrote {args.out}")
    return 0 if worst <= 1e-5 else 1


if __name__ == "__main__":
    raise SystemExit(main())
