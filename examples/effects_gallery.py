"""The effects beyond the paper (rendering model §13) on real data: the stills of the README's effects gallery.

Shows: one USD scene (the CT head of scenes/gallery/ct_head.usda) changed in Python for each effect —
a maximum intensity projection, shadows from the key light, a cutaway by a crop box and a clipping
plane — and the in-situ smoke plume of examples/insitu_smoke.py with its opacity from the smoke's
density and its colour from the temperature field (a colour field). Each still prints its frame time.

Command: python examples/effects_gallery.py --out docs/img/
(needs the CT head: see docs/gallery.md; without it only the plume is rendered).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
import warnings
from pathlib import Path

import vrwarp as vr

ROOT = Path(__file__).resolve().parent.parent
CT_HEAD = ROOT / "scenes" / "gallery" / "ct_head.usda"


def ct_variants(scene: vr.Scene) -> dict:
    """The head as a MIP, with shadows from its key light, and cut open."""
    lo, hi = scene.volume.bounds()
    lights = tuple(dataclasses.replace(l, shadows=True) if isinstance(l, vr.DirectionalLight) and l.specular > 0
                   else l for l in scene.lights)
    mip_tf = vr.TransferFunction.from_colormap("gray", value_range=(0.0, 2500.0), opacity=[0.0, 1.0])
    # the crop box keeps the back half of the scan (grid-local: its y runs face -> back of the head)
    crop = ((lo[0], 0.5 * (lo[1] + hi[1]), lo[2]), tuple(hi))
    return {
        "mip": (scene.replace(transfer=mip_tf, lights=()), {"blend": "mip", "jitter": True}),  # jitter: no moire
        "shadows": (scene.replace(lights=lights), {}),
        "cutaway": (scene.replace(crop_box=crop), {}),
    }


def smoke_with_temperature(steps: int = 120, size: int = 48) -> vr.Scene:
    """The plume after ``steps`` steps: opacity from the density, colour from the temperature."""
    sys.path.insert(0, str(ROOT / "examples"))
    import insitu_smoke as smoke
    import warp as wp

    sim = smoke.SmokeSim(size)
    for _ in range(steps):
        sim.step()
    grid = vr.UniformGrid(origin=(-0.5, 0.0, -0.5), spacing=(sim.h,) * 3)
    density = vr.Volume(sim.density.numpy(), grid)
    temperature = vr.Volume(sim.temperature.numpy(), grid)
    wp.synchronize()
    t_max = max(float(temperature.values.max()), 1e-6)
    # colour knots in temperature units, opacity knots in density units (one TF, two fields)
    tf = vr.TransferFunction(
        color_positions=[0.0, 0.25 * t_max, 0.6 * t_max, t_max],
        colors=[[0.35, 0.38, 0.45], [0.8, 0.3, 0.08], [1.0, 0.65, 0.15], [1.0, 0.95, 0.7]],
        opacity_positions=[0.0, 0.03, 0.2, 0.6, 1.0], opacities=[0.0, 0.02, 0.1, 0.3, 0.5],
        unit_distance=1.0 / 63.0)
    lights = (vr.AmbientLight(color=(0.75, 0.8, 1.0), intensity=0.6),
              vr.DirectionalLight(direction=(-0.4, -1.0, -0.5), intensity=1.0))
    camera = vr.Camera.look_at((1.1, 0.7, 1.1), (0.0, 0.45, 0.0), focal_length=50, horizontal_aperture=24,
                               vertical_aperture=24, clipping_range=(0.1, 100.0))
    return vr.Scene(volume=density, color_volume=temperature, transfer=tf, camera=camera,
                    material=vr.Material(ka=0.6, kd=0.8, ks=0.1, shininess=10.0), lights=lights)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="out/effects/", help="folder for effects_*.png (default out/effects/)")
    p.add_argument("--size", type=int, default=320, help="image width and height (default 320)")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stills = {}
    if CT_HEAD.exists():
        try:
            scene, settings = vr.load_usd(CT_HEAD, 1)
        except vr.InputError as exc:  # the data is not there: docs/gallery.md says where to get it
            print(f"CT head skipped: {exc}")
        else:
            for name, (s, changes) in ct_variants(scene).items():
                stills[f"ct_{name}"] = (s, dataclasses.replace(settings, width=args.size, height=args.size, **changes))
    plume = smoke_with_temperature()
    stills["smoke_temperature"] = (plume, vr.RenderSettings(width=args.size, height=args.size,
                                                            sampling_distance=1.0 / 47.0))
    for name, (scene, settings) in stills.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", vr.BlendLightsWarning)
            vr.render(scene, settings)  # compiles the variant; the next frame is timed
            t0 = time.perf_counter()
            image = vr.render(scene, settings)
        seconds = time.perf_counter() - t0
        path = vr.write_image(out / f"effects_{name}.png", image)
        print(f"{path}: {1e3 * seconds:.0f} ms ({vr.effect_set(scene, settings).variant_name()})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
