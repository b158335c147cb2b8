"""A scripted animation in plain Python: camera orbit and transfer-function sweep, no USD.

Shows: building a vrwarp.Scene from a NumPy array (the silicon valence density
in scenes/data, GPL-2, see scenes/LICENSES), changing the camera and the
transfer function per frame with ``Scene.replace``, and writing numbered frames.
The volume object is the same in every frame, so the renderer uploads it and
computes its gradients once.
Command: python examples/orbit_animation.py --frames 1-48 --out out/orbit/orbit.####.png
"""

import argparse
import math
import time
from pathlib import Path

import numpy as np

import vrwarp as vr

DATA = Path(__file__).resolve().parents[1] / "scenes" / "data" / "si_qe_density_cubic48.npy"
FRAMES = 48


def transfer_at(phase: float) -> vr.TransferFunction:
    """An opacity window sweeping up through the density range (phase 0..1)."""
    lo, hi = 0.0014, 0.087
    centre = lo + (0.2 + 0.6 * phase) * (hi - lo)
    width = 0.15 * (hi - lo)
    return vr.TransferFunction(
        color_positions=[lo, 0.03, 0.06, hi],
        colors=[[0.05, 0.1, 0.6], [0.1, 0.7, 0.9], [0.95, 0.8, 0.2], [0.9, 0.2, 0.1]],
        opacity_positions=[lo, centre - width, centre, centre + width, hi],
        opacities=[0.0, 0.0, 0.6, 0.0, 0.0],
        unit_distance=1.0,
    )


def scene_at(base: vr.Scene, frame: int) -> vr.Scene:
    phase = (frame - 1) / FRAMES
    angle = 2.0 * math.pi * phase
    eye = (110.0 * math.sin(angle), 35.0, 110.0 * math.cos(angle))
    camera = vr.Camera.look_at(eye, (0, 0, 0), focal_length=50, horizontal_aperture=30, vertical_aperture=30,
                               clipping_range=(1, 1000))
    sweep = 0.5 - 0.5 * math.cos(angle)  # there and back again
    return base.replace(camera=camera, transfer=transfer_at(sweep))


def base_scene() -> vr.Scene:
    density = np.load(DATA, allow_pickle=False)  # arr[i, j, k] at (x_i, y_j, z_k)
    n = density.shape[0]
    volume = vr.Volume(density, vr.UniformGrid(origin=(-(n - 1) / 2,) * 3, spacing=(1, 1, 1)))
    lights = (vr.AmbientLight(intensity=0.6),
              vr.DirectionalLight(direction=(-0.5, -1.0, -0.4), intensity=1.0),
              vr.PointLight(position=(60, 40, 60), intensity=3000.0, color=(1.0, 0.9, 0.8)))
    camera = vr.Camera.look_at((0, 35, 110), (0, 0, 0))
    return vr.Scene(volume=volume, transfer=transfer_at(0.0), camera=camera,
                    material=vr.Material(ka=0.3, kd=0.7, ks=0.3, shininess=30.0), lights=lights)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--frames", default=f"1-{FRAMES}", help="frames to render, e.g. 1-48 or 1,12,24")
    p.add_argument("--out", default="out/orbit/orbit.####.png", help="file pattern; #### is the frame")
    p.add_argument("--width", type=int, default=250)
    p.add_argument("--height", type=int, default=250)
    p.add_argument("--samples-per-ray", type=int, default=96)
    args = p.parse_args(argv)

    base = base_scene()
    settings = vr.RenderSettings(width=args.width, height=args.height, samples_per_ray=args.samples_per_ray)
    start = time.perf_counter()
    frames = vr.parse_frames(args.frames)
    for frame in frames:
        image = vr.render(scene_at(base, frame), settings)
        path = vr.write_image(vr.expand_pattern(args.out, frame), image, {"frame": frame, "scene": "orbit_animation.py"})
        print(f"frame {frame}: {path}")
    print(f"{len(frames)} frames in {time.perf_counter() - start:.2f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
