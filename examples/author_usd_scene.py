"""Author a USD scene with pxr from a NumPy array, then render it with vrwarp.

Shows: writing a field to .npy, describing it as a UsdVol.Volume with vrwarp's
VrwarpVolumeRenderAPI and a VrwarpArrayFieldAsset (a non-cubic grid stored in
zyx order, as most .raw/.npy exports are), an orbiting camera rig, UsdLux
lights, UsdRender settings, and an animated transfer function; then reading it
back with ``vrwarp.load_usd`` frame by frame. The same file renders from the
command line: ``vrwarp render out/authored/torus.usda -o out/authored/``.
Command: python examples/author_usd_scene.py --out out/authored --frames 1-24
"""

import argparse
from pathlib import Path

import numpy as np

import vrwarp as vr
from vrwarp.usd import register_schema

register_schema()  # optional: gives the vrwarp prims their schema (docs, fallbacks) while authoring

from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdRender, UsdVol  # noqa: E402

NX, NY, NZ = 48, 40, 32
FRAMES = 24


def torus_field() -> np.ndarray:
    """A knotted-looking field: a torus plus a blob, shape (nx, ny, nz)."""
    x, y, z = np.meshgrid(np.linspace(-1.2, 1.2, NX), np.linspace(-1.0, 1.0, NY), np.linspace(-0.8, 0.8, NZ),
                          indexing="ij")
    ring = (np.sqrt(x * x + y * y) - 0.7) ** 2 + z * z
    torus = np.exp(-ring / 0.02)
    blob = 0.8 * np.exp(-((x - 0.2) ** 2 + y * y + z * z) / 0.05)
    ripple = 0.15 * np.sin(9 * np.arctan2(y, x)) * torus
    return (torus + blob + ripple).clip(0, None).astype(np.float32)


def author(folder: Path, width: int, height: int) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    field = torus_field()
    np.save(folder / "torus.npy", np.ascontiguousarray(field.transpose(2, 1, 0)))  # (nz, ny, nx): x fastest

    path = folder / "torus.usda"
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(FRAMES)
    stage.SetTimeCodesPerSecond(24)
    stage.SetFramesPerSecond(24)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())

    # camera on a rig: a time-sampled rotateY orbits it (matrices would not interpolate)
    rig = UsdGeom.Xform.Define(stage, "/World/Rig")
    spin = rig.AddRotateYOp()
    spin.Set(0.0, Usd.TimeCode(1))
    spin.Set(360.0 * (FRAMES - 1) / FRAMES, Usd.TimeCode(FRAMES))
    cam = UsdGeom.Camera.Define(stage, "/World/Rig/Camera")
    cam.CreateFocalLengthAttr(50.0)
    cam.CreateHorizontalApertureAttr(36.0)
    cam.CreateVerticalApertureAttr(36.0 * height / width)
    cam.CreateClippingRangeAttr(Gf.Vec2f(1.0, 1000.0))
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 25, 70))
    cam.AddRotateXOp().Set(-20.0)

    dome = UsdLux.DomeLight.Define(stage, "/World/Lights/Sky")
    dome.CreateIntensityAttr(0.4)
    dome.CreateColorAttr(Gf.Vec3f(0.8, 0.9, 1.0))
    sun = UsdLux.DistantLight.Define(stage, "/World/Lights/Sun")
    sun.CreateIntensityAttr(1.2)  # always author it: the default is 50000
    sun.CreateNormalizeAttr(True)
    sun.AddRotateXYZOp().Set(Gf.Vec3f(-50, 35, 0))
    bulb = UsdLux.SphereLight.Define(stage, "/World/Lights/Bulb")
    bulb.CreateRadiusAttr(0.0)
    bulb.CreateTreatAsPointAttr(True)
    bulb.CreateNormalizeAttr(True)
    bulb.CreateIntensityAttr(2500.0)
    bulb.CreateColorAttr(Gf.Vec3f(1.0, 0.7, 0.4))
    bulb.AddTranslateOp().Set(Gf.Vec3d(-50, 30, 40))

    # the volume: grid nodes 1 unit apart, centred on the origin
    vol = UsdVol.Volume.Define(stage, "/World/Torus")
    prim = vol.GetPrim()
    prim.AddAppliedSchema("VrwarpVolumeRenderAPI")  # works with or without the plugin
    half = np.array([NX - 1, NY - 1, NZ - 1]) / 2.0
    vol.CreateExtentAttr([Gf.Vec3f(*(-half)), Gf.Vec3f(*half)])
    asset = stage.DefinePrim("/World/Torus/density", "VrwarpArrayFieldAsset")
    vol.CreateFieldRelationship("density", asset.GetPath())
    fa = lambda n, t, v: asset.CreateAttribute(n, t).Set(v)  # noqa: E731
    fa("filePath", Sdf.ValueTypeNames.Asset, Sdf.AssetPath("torus.npy"))  # relative to this layer
    fa("fieldDataType", Sdf.ValueTypeNames.Token, "float")
    fa("vrwarp:axisOrder", Sdf.ValueTypeNames.Token, "zyx")
    fa("vrwarp:dimensions", Sdf.ValueTypeNames.Int3, Gf.Vec3i(NX, NY, NZ))
    fa("vrwarp:grid:type", Sdf.ValueTypeNames.Token, "uniform")
    fa("vrwarp:grid:origin", Sdf.ValueTypeNames.Double3, Gf.Vec3d(*(-half)))
    fa("vrwarp:grid:spacing", Sdf.ValueTypeNames.Double3, Gf.Vec3d(1, 1, 1))

    va = lambda n, t: prim.CreateAttribute(n, t)  # noqa: E731
    top = float(field.max())
    va("vrwarp:transfer:colorPositions", Sdf.ValueTypeNames.FloatArray).Set([0.0, 0.35 * top, 0.7 * top, top])
    va("vrwarp:transfer:colors", Sdf.ValueTypeNames.Color3fArray).Set(
        [Gf.Vec3f(0.1, 0.2, 0.7), Gf.Vec3f(0.2, 0.8, 0.7), Gf.Vec3f(1.0, 0.8, 0.3), Gf.Vec3f(1.0, 0.3, 0.2)])
    va("vrwarp:transfer:opacityPositions", Sdf.ValueTypeNames.FloatArray).Set([0.0, 0.3 * top, 0.6 * top, top])
    opac = va("vrwarp:transfer:opacities", Sdf.ValueTypeNames.FloatArray)
    opac.Set([0.0, 0.0, 0.3, 0.8], Usd.TimeCode(1))  # the opacity ramp animates: fades the shell in
    opac.Set([0.0, 0.08, 0.4, 0.9], Usd.TimeCode(FRAMES))
    va("vrwarp:transfer:opacityUnitDistance", Sdf.ValueTypeNames.Float).Set(1.0)
    for name, value in (("ka", 0.25), ("kd", 0.7), ("ks", 0.3), ("shininess", 24.0)):
        va(f"vrwarp:shading:{name}", Sdf.ValueTypeNames.Float).Set(value)

    settings = UsdRender.Settings.Define(stage, "/Render/Settings")
    settings.GetPrim().AddAppliedSchema("VrwarpRenderSettingsAPI")
    settings.CreateCameraRel().SetTargets([cam.GetPath()])
    settings.CreateResolutionAttr(Gf.Vec2i(width, height))
    settings.GetPrim().CreateAttribute("vrwarp:render:samplesPerRay", Sdf.ValueTypeNames.Int).Set(96)
    product = UsdRender.Product.Define(stage, "/Render/Settings/Beauty")
    product.CreateProductNameAttr("torus.png")
    settings.CreateProductsRel().SetTargets([product.GetPath()])
    stage.SetMetadata("renderSettingsPrimPath", "/Render/Settings")
    stage.GetRootLayer().Save()
    return path


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("out/authored"), help="folder for the scene and the frames")
    p.add_argument("--frames", default=f"1-{FRAMES}")
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=240)
    args = p.parse_args(argv)

    path = author(args.out, args.width, args.height)
    print(f"wrote {path}")
    for frame in vr.parse_frames(args.frames):
        scene, settings = vr.load_usd(path, frame)  # everything at this frame's time code
        image = vr.render(scene, settings)
        out = vr.write_image(vr.expand_pattern(str(args.out / "torus.png"), frame), image, {"frame": frame})
        print(f"frame {frame}: {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
