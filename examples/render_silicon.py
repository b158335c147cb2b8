"""The paper's picture: silicon valence density, ambient + one directional light.

Shows: a scene built in plain Python (no USD; see vrwarp.studies.scenes.silicon_scene) from the
real Quantum ESPRESSO density shipped in vrwarp/data (GPL-2, see vrwarp/data/LICENSES), rendering it with
the slab sweep at the paper's 250x250 pixels x 72 samples per ray, and writing
an sRGB PNG (or EXR, from the extension).
Command: python examples/render_silicon.py --out out/silicon.png
"""

import argparse
import time
from pathlib import Path

import vrwarp as vr
from vrwarp.studies.scenes import silicon_scene  # the paper's scene, built with the public API


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("out/silicon.png"))
    p.add_argument("--width", type=int, default=250)
    p.add_argument("--height", type=int, default=250)
    p.add_argument("--samples-per-ray", type=int, default=72)
    p.add_argument("--precision", choices=("float32", "float64"), default="float32")
    args = p.parse_args(argv)

    scene = silicon_scene()
    settings = vr.RenderSettings(width=args.width, height=args.height, samples_per_ray=args.samples_per_ray,
                                 precision=args.precision)
    stats = {}
    start = time.perf_counter()
    image = vr.render(scene, settings, stats=stats)
    seconds = time.perf_counter() - start


    args.out.parent.mkdir(parents=True, exist_ok=True)
    vr.write_image(args.out, image, {"vrwarp:scene": "examples/render_silicon.py"})
    print(f"wrote {args.out} ({args.width}x{args.height}, {stats['planes']} planes, "
          f"{stats['samples_taken']:,} samples taken) in {seconds:.2f} s (first frame includes kernel compile)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
