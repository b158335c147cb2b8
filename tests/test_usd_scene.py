"""The USD reader (SPEC 9): every attribute, time samples, data formats, lights, errors.

Stages are built in memory (``Usd.Stage.CreateInMemory``) around small non-cubic
data files written to ``tmp_path``, so an axis mix-up cannot hide.
"""

import json
import math
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import vrwarp as vr
from vrwarp.errors import InputError, SceneFileError
from vrwarp.usd import FIELD_DEFAULTS, SETTINGS_DEFAULTS, VOLUME_DEFAULTS, UsdScene, UsdSceneWarning, load_usd
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdRender, UsdVol  # after vrwarp.usd: plugin registered

ROOT = Path(__file__).resolve().parents[1]
SILICON = ROOT / "scenes" / "silicon.usda"
F32 = np.float32
SHAPE = (4, 5, 6)  # (nx, ny, nz), all different


def field_data(shape=SHAPE, seed=0):
    """Values that identify their index: v[i, j, k] = 100 i + 10 j + k (+ a seed offset)."""
    i, j, k = np.meshgrid(*[np.arange(n) for n in shape], indexing="ij")
    return (100 * i + 10 * j + k + seed).astype(np.float32)


# ----------------------------------------------------------------------------- stage builder


class Builder:
    """A complete valid scene in memory; tests change one thing and read it."""

    def __init__(self, tmp_path, data=None):
        self.tmp = tmp_path
        self.data = field_data() if data is None else data
        np.save(tmp_path / "d.npy", self.data)
        s = self.stage = Usd.Stage.CreateInMemory()
        s.SetStartTimeCode(1)
        s.SetEndTimeCode(3)
        s.SetTimeCodesPerSecond(24)
        UsdGeom.SetStageUpAxis(s, UsdGeom.Tokens.y)
        cam = UsdGeom.Camera.Define(s, "/World/Cam")
        cam.AddTranslateOp().Set(Gf.Vec3d(1, 2, 30))
        self.cam = cam
        vol = UsdVol.Volume.Define(s, "/World/Vol")
        vol.AddTranslateOp().Set(Gf.Vec3d(-1.5, -2, -2.5))
        self.vol = vol.GetPrim()
        self.vol.AddAppliedSchema("VrwarpVolumeRenderAPI")
        f = self.field = s.DefinePrim("/World/Vol/density", "VrwarpArrayFieldAsset")
        vol.CreateFieldRelationship("density", f.GetPath())
        self.fattr("filePath", Sdf.ValueTypeNames.Asset, Sdf.AssetPath(str(tmp_path / "d.npy")))
        self.vattr("vrwarp:transfer:colorPositions", Sdf.ValueTypeNames.FloatArray, [0.0, 250.0, 500.0])
        self.vattr("vrwarp:transfer:colors", Sdf.ValueTypeNames.Color3fArray,
                   [Gf.Vec3f(0.1, 0.2, 0.3), Gf.Vec3f(0.4, 0.5, 0.6), Gf.Vec3f(0.7, 0.8, 0.9)])
        self.vattr("vrwarp:transfer:opacityPositions", Sdf.ValueTypeNames.FloatArray, [0.0, 500.0])
        self.vattr("vrwarp:transfer:opacities", Sdf.ValueTypeNames.FloatArray, [0.0, 0.3])
        rs = UsdRender.Settings.Define(s, "/Render/Settings")
        rs.GetPrim().AddAppliedSchema("VrwarpRenderSettingsAPI")
        rs.CreateCameraRel().SetTargets([cam.GetPath()])
        rs.CreateResolutionAttr(Gf.Vec2i(32, 24))
        self.settings = rs.GetPrim()
        s.SetMetadata("renderSettingsPrimPath", "/Render/Settings")

    def fattr(self, name, typ, value=None, samples=None):
        return _set(self.field, name, typ, value, samples)

    def vattr(self, name, typ, value=None, samples=None):
        return _set(self.vol, name, typ, value, samples)

    def sattr(self, name, typ, value=None, samples=None):
        return _set(self.settings, name, typ, value, samples)

    def light(self, cls, path, **inputs):
        light = cls.Define(self.stage, path)
        api = UsdLux.LightAPI(light.GetPrim())
        for k, v in inputs.items():
            getattr(api if hasattr(api, f"Create{k}Attr") else light, f"Create{k}Attr")(v)
        return light

    def scene(self, name="mem.usda") -> UsdScene:
        return UsdScene.from_stage(self.stage, name=name)

    def read(self, frame=1):
        return self.scene().frame(frame)


def _set(prim, name, typ, value, samples):
    attr = prim.GetAttribute(name) or prim.CreateAttribute(name, typ)
    if value is not None:
        attr.Set(value)
    for t, v in (samples or {}).items():
        attr.Set(v, Usd.TimeCode(t))
    return attr


@pytest.fixture
def b(tmp_path):
    return Builder(tmp_path)


# ----------------------------------------------------------------------------- schema and defaults


def test_schema_plugin_is_registered_inside_the_package():
    reg = Usd.SchemaRegistry()
    assert reg.FindConcretePrimDefinition("VrwarpArrayFieldAsset") is not None
    assert reg.FindAppliedAPIPrimDefinition("VrwarpVolumeRenderAPI") is not None
    assert reg.FindAppliedAPIPrimDefinition("VrwarpRenderSettingsAPI") is not None


@pytest.mark.parametrize("table, kind, name", [
    (FIELD_DEFAULTS, "concrete", "VrwarpArrayFieldAsset"),
    (VOLUME_DEFAULTS, "api", "VrwarpVolumeRenderAPI"),
    (SETTINGS_DEFAULTS, "api", "VrwarpRenderSettingsAPI"),
])
def test_reader_defaults_equal_the_schema_fallbacks(table, kind, name):
    reg = Usd.SchemaRegistry()
    d = reg.FindConcretePrimDefinition(name) if kind == "concrete" else reg.FindAppliedAPIPrimDefinition(name)
    for attr, ours in table.items():
        fallback = d.GetAttributeFallbackValue(attr)
        assert fallback is not None, attr
        if isinstance(ours, str):
            assert fallback == ours, attr
        else:
            np.testing.assert_allclose(np.array(fallback, dtype=float), np.array(ours, dtype=float), rtol=1e-7,
                                       err_msg=attr)


def test_the_attribute_table_is_the_schema():
    """ONE table (vrwarp.usd.attrs.ATTRIBUTES) and schema.usda declare the same vrwarp attributes: type,
    variability, fallback and allowed tokens; every vrwarp: attribute of the schema is in the table."""
    from vrwarp.usd.attrs import ATTRIBUTES, FIELD_TYPE, SETTINGS_API, VOLUME_API

    reg = Usd.SchemaRegistry()
    defs = {FIELD_TYPE: reg.FindConcretePrimDefinition(FIELD_TYPE),
            VOLUME_API: reg.FindAppliedAPIPrimDefinition(VOLUME_API),
            SETTINGS_API: reg.FindAppliedAPIPrimDefinition(SETTINGS_API)}
    ours = [a for a in ATTRIBUTES if a.schema in defs]
    for a in ours:
        d = defs[a.schema].GetAttributeDefinition(a.name)
        assert d, a.name
        assert str(d.GetTypeName()) == a.type, a.name
        assert (d.GetVariability() == Sdf.VariabilityUniform) == a.uniform, a.name
        assert list(d.GetMetadata("allowedTokens") or []) == list(a.tokens), a.name
        fallback = d.GetFallbackValue()
        if a.fallback is None:
            assert fallback is None, a.name
        elif isinstance(a.fallback, str):
            assert fallback == a.fallback, a.name
        else:
            np.testing.assert_allclose(np.array(fallback, dtype=float), np.array(a.fallback, dtype=float),
                                       rtol=1e-7, err_msg=a.name)
    for schema, d in defs.items():
        declared = {n for n in d.GetPropertyNames() if n.startswith("vrwarp:")}
        assert declared == {a.name for a in ours if a.schema == schema and a.name.startswith("vrwarp:")}, schema


@pytest.mark.parametrize("breakage, attr, message", [
    ("opacities", "vrwarp:transfer:opacities", "/World/Vol.vrwarp:transfer:opacities[1] = 1.5: opacities must be in "
                                               "[0, 1]"),
    ("knots", "vrwarp:transfer:opacityPositions",
     "/World/Vol.vrwarp:transfer:opacityPositions: knot positions must be strictly increasing (duplicate: "
     "vrwarp:transfer:opacityPositions[0] = 5.0, vrwarp:transfer:opacityPositions[1] = 5.0)"),
    ("focal_length", "focalLength", "/World/Cam.focalLength: must be > 0, got -5.0"),
    ("softness", "inputs:shaping:cone:softness", "/World/Spot.inputs:shaping:cone:softness: must be <= 1.0, got 2.0"),
    ("background", "vrwarp:render:background", "/Render/Settings.vrwarp:render:background: values must be >= 0"),
])
def test_dataclass_errors_name_the_usd_attribute(b, breakage, attr, message):
    """A vrwarp dataclass refuses the value; the error is said of the USD prim and attribute its ``field`` maps to."""
    if breakage == "opacities":
        b.vattr("vrwarp:transfer:opacities", None, [0.0, 1.5])
    elif breakage == "knots":
        b.vattr("vrwarp:transfer:opacityPositions", None, [5.0, 5.0])
    elif breakage == "focal_length":
        b.cam.CreateFocalLengthAttr(-5.0)
    elif breakage == "softness":
        s = b.light(UsdLux.SphereLight, "/World/Spot", Intensity=1.0)
        UsdLux.ShapingAPI.Apply(s.GetPrim()).CreateShapingConeSoftnessAttr(2.0)
    elif breakage == "background":
        b.sattr("vrwarp:render:background", Sdf.ValueTypeNames.Color3f, Gf.Vec3f(-1, 0, 0))
    with pytest.raises(SceneFileError) as info:
        b.read()
    assert str(info.value).startswith(f"mem.usda: {message}")
    assert info.value.field == attr
    assert "TransferFunction" not in str(info.value) and "Camera." not in str(info.value)


def test_importing_vrwarp_imports_no_pxr_and_registers_no_plugin():
    code = ("import sys, vrwarp, vrwarp.scene, vrwarp.settings, vrwarp.readers\n"
            "assert 'pxr' not in sys.modules, 'pxr imported'\n"
            "import vrwarp.usd\n"
            "from pxr import Usd\n"
            "assert Usd.SchemaRegistry().FindConcretePrimDefinition('VrwarpArrayFieldAsset') is not None\n")
    done = _run(code)
    assert done.returncode == 0, done.stderr


def test_no_transfer_function_fallback_and_no_sampling_fallback():
    d = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition("VrwarpVolumeRenderAPI")
    assert d.GetAttributeFallbackValue("vrwarp:transfer:opacityUnitDistance") is None
    assert d.GetAttributeFallbackValue("vrwarp:render:samplingDistance") is None


# ----------------------------------------------------------------------------- the baseline scene


def test_baseline_scene_reads_every_part(b):
    scene, settings = b.read()
    np.testing.assert_array_equal(scene.volume.values, b.data)
    assert scene.volume.shape == SHAPE
    assert isinstance(scene.volume.grid, vr.UniformGrid)
    assert scene.volume.grid.origin == (0, 0, 0) and scene.volume.grid.spacing == (1, 1, 1)
    np.testing.assert_array_equal(scene.volume.world_from_grid[:3, 3], [-1.5, -2, -2.5])
    np.testing.assert_array_equal(scene.camera.world_from_camera[:3, 3], [1, 2, 30])
    np.testing.assert_array_equal(scene.transfer.colors[1], np.array([0.4, 0.5, 0.6], dtype=F32))
    assert scene.transfer.unit_distance is None and scene.transfer.interpolation == "linear"
    assert scene.material == vr.Material()
    assert scene.lights == ()
    assert settings == vr.RenderSettings(width=32, height=24)


def test_transfer_function_values_are_float32_as_stored_not_rerounded(b):
    b.vattr("vrwarp:transfer:opacities", None, [0.0, 0.1])
    scene, _ = b.read()
    assert scene.transfer.opacities[1] == float(F32(0.1)) != 0.1


def test_every_volume_render_attribute(b):
    b.vattr("vrwarp:transfer:interpolation", Sdf.ValueTypeNames.Token, "constant")
    b.vattr("vrwarp:transfer:opacityUnitDistance", Sdf.ValueTypeNames.Float, 0.5)
    b.vattr("vrwarp:shading:enable", Sdf.ValueTypeNames.Bool, False)
    for name, v in (("ka", 0.25), ("kd", 0.5), ("ks", 0.75), ("shininess", 8.0)):
        b.vattr(f"vrwarp:shading:{name}", Sdf.ValueTypeNames.Float, v)
    b.vattr("vrwarp:render:samplingDistance", Sdf.ValueTypeNames.Float, 0.25)
    scene, settings = b.read()
    assert scene.transfer.interpolation == "constant" and scene.transfer.unit_distance == 0.5
    assert scene.material == vr.Material(ka=0.25, kd=0.5, ks=0.75, shininess=8.0, shading=False)
    assert settings.sampling_distance == 0.25


def test_every_render_settings_attribute(b):
    b.sattr("vrwarp:render:compositing", Sdf.ValueTypeNames.Token, "paper")
    b.sattr("vrwarp:render:earlyTermination", Sdf.ValueTypeNames.Float, 0.0)
    b.sattr("vrwarp:render:precision", Sdf.ValueTypeNames.Token, "float64")
    b.sattr("vrwarp:render:samplesPerRay", Sdf.ValueTypeNames.Int, 17)
    b.sattr("vrwarp:render:background", Sdf.ValueTypeNames.Color3f, Gf.Vec3f(0.25, 0.5, 1.0))
    _, s = b.read()
    assert (s.compositing, s.early_termination, s.precision, s.samples_per_ray) == ("paper", 0.0, "float64", 17)
    assert s.background == (0.25, 0.5, 1.0)
    b.sattr("vrwarp:render:samplesPerRay", None, 0)
    assert b.read()[1].samples_per_ray is None


def test_settings_found_without_metadata_and_camera_without_settings(b):
    b.stage.SetMetadata("renderSettingsPrimPath", "")
    assert b.read()[1].width == 32  # the first RenderSettings prim
    b.stage.RemovePrim("/Render")
    scene, s = b.read()
    assert (s.width, s.height) == (640, 480)
    np.testing.assert_array_equal(scene.camera.world_from_camera[:3, 3], [1, 2, 30])


def test_camera_attributes_and_exposure(b):
    c = b.cam
    c.CreateProjectionAttr("orthographic")
    c.CreateFocalLengthAttr(35.0)
    c.CreateHorizontalApertureAttr(40.0)
    c.CreateVerticalApertureAttr(30.0)
    c.CreateHorizontalApertureOffsetAttr(1.5)
    c.CreateVerticalApertureOffsetAttr(-2.0)
    c.CreateClippingRangeAttr(Gf.Vec2f(0.5, 500.0))
    c.CreateExposureAttr(1.0)
    cam = b.read()[0].camera
    assert (cam.projection, cam.focal_length, cam.horizontal_aperture, cam.vertical_aperture) == (
        "orthographic", 35.0, 40.0, 30.0)
    assert (cam.horizontal_aperture_offset, cam.vertical_aperture_offset) == (1.5, -2.0)
    assert cam.clipping_range == (0.5, 500.0)
    assert cam.exposure_scale == pytest.approx(2.0)


def test_camera_matrix_is_the_transposed_gf_matrix(b):
    b.cam.AddRotateXYZOp().Set(Gf.Vec3f(10, 20, 30))
    m = b.cam.ComputeLocalToWorldTransform(Usd.TimeCode(1))
    world = b.read()[0].camera.world_from_camera
    np.testing.assert_array_equal(world, np.array(m).T)
    p = Gf.Vec3d(0.3, -0.2, 0.7)
    np.testing.assert_allclose(world @ [*p, 1.0], [*m.Transform(p), 1.0], rtol=1e-12)


def test_product_name_and_default(b):
    assert b.scene("dir/mem.usda").product_name(1) == "mem.exr"
    prod = UsdRender.Product.Define(b.stage, "/Render/Settings/Beauty")
    prod.CreateProductNameAttr().Set("beauty.png")
    UsdRender.Settings(b.settings).CreateProductsRel().SetTargets([prod.GetPath()])
    assert b.scene().product_name(2) == "beauty.png"


# ----------------------------------------------------------------------------- time samples


def test_time_sampled_values_are_read_at_the_frame_time(b):
    b.vattr("vrwarp:transfer:opacities", None, samples={1: [0.0, 0.2], 3: [0.0, 0.6]})
    b.vattr("vrwarp:shading:ka", Sdf.ValueTypeNames.Float, samples={1: 0.0, 3: 1.0})
    rig = UsdGeom.Xform.Define(b.stage, "/World/Rig")
    rot = rig.AddRotateYOp()
    rot.Set(0.0, Usd.TimeCode(1))
    rot.Set(180.0, Usd.TimeCode(3))
    cam = UsdGeom.Camera.Define(b.stage, "/World/Rig/Cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 10))
    UsdRender.Settings(b.settings).GetCameraRel().SetTargets([cam.GetPath()])
    b.light(UsdLux.DomeLight, "/World/Dome").CreateIntensityAttr().Set(1.0, Usd.TimeCode(1))
    UsdLux.DomeLight(b.stage.GetPrimAtPath("/World/Dome")).GetIntensityAttr().Set(3.0, Usd.TimeCode(3))
    sc = b.scene()
    s2, _ = sc.frame(2)
    assert s2.transfer.opacities[1] == pytest.approx(0.4)
    assert s2.material.ka == pytest.approx(0.5)
    assert s2.lights[0].intensity == pytest.approx(2.0)
    np.testing.assert_allclose(s2.camera.world_from_camera[:3, 3], [10, 0, 0], atol=1e-12)  # rotateY(90)
    s3, _ = sc.frame(3)
    np.testing.assert_allclose(s3.camera.world_from_camera[:3, 3], [0, 0, -10], atol=1e-12)


def test_time_sampled_file_path_switches_data(b, tmp_path):
    np.save(tmp_path / "d2.npy", field_data(seed=7))
    b.fattr("filePath", None, samples={1: Sdf.AssetPath(str(tmp_path / "d.npy")),
                                       3: Sdf.AssetPath(str(tmp_path / "d2.npy"))})
    sc = b.scene()
    assert sc.frame(2)[0].volume.values[0, 0, 0] == 0  # assets are held, not interpolated
    assert sc.frame(3)[0].volume.values[0, 0, 0] == 7
    assert sc.stats["data_reads"] == 2


def test_time_index_into_a_4d_array(b, tmp_path):
    np.save(tmp_path / "t.npy", np.stack([field_data(seed=s) for s in (0, 1, 2)]))
    b.fattr("filePath", None, Sdf.AssetPath(str(tmp_path / "t.npy")))
    b.fattr("vrwarp:timeIndex", Sdf.ValueTypeNames.Int, samples={1: 0, 2: 1, 3: 2})
    sc = b.scene()
    assert [sc.frame(f)[0].volume.values[0, 0, 0] for f in (1, 2, 3)] == [0, 1, 2]


def test_static_volume_is_read_once_and_reused(b):
    sc = b.scene()
    vols = [sc.frame(f)[0].volume for f in (1, 2, 3, 1)]
    assert sc.stats["data_reads"] == 1
    assert all(v is vols[0] for v in vols)


def test_frame_range_and_default_frame(b):
    sc = b.scene()
    assert list(sc.frames) == [1, 2, 3] and sc.fps == 24 and sc.has_time_range
    with pytest.raises(InputError, match="integer"):
        sc.frame(1.5)


# ----------------------------------------------------------------------------- data files


def test_zyx_axis_order_npy(b, tmp_path):
    np.save(tmp_path / "z.npy", np.ascontiguousarray(b.data.transpose(2, 1, 0)))  # (nz, ny, nx)
    b.fattr("filePath", None, Sdf.AssetPath(str(tmp_path / "z.npy")))
    b.fattr("vrwarp:axisOrder", Sdf.ValueTypeNames.Token, "zyx")
    b.fattr("vrwarp:dimensions", Sdf.ValueTypeNames.Int3, Gf.Vec3i(*SHAPE))
    np.testing.assert_array_equal(b.read()[0].volume.values, b.data)


def test_npz_with_key_and_single_array(b, tmp_path):
    np.savez(tmp_path / "m.npz", other=np.zeros(3), rho=b.data)
    b.fattr("filePath", None, Sdf.AssetPath(str(tmp_path / "m.npz")))
    b.fattr("fieldName", Sdf.ValueTypeNames.Token, "rho")
    np.testing.assert_array_equal(b.read()[0].volume.values, b.data)
    b.fattr("fieldName", None, "nope")
    with pytest.raises(SceneFileError, match=r"/World/Vol/density\.fieldName.*no array 'nope'"):
        b.read()
    b.field.GetAttribute("fieldName").Clear()
    with pytest.raises(SceneFileError, match=r"fieldName.*holds 2 arrays"):
        b.read()
    np.savez(tmp_path / "one.npz", b.data)
    b.fattr("filePath", None, Sdf.AssetPath(str(tmp_path / "one.npz")))
    np.testing.assert_array_equal(b.read()[0].volume.values, b.data)


@pytest.mark.parametrize("axis, order, dtype, offset", [
    ("xyz", "little", "float", 0), ("zyx", "little", "uint16", 16), ("zyx", "big", "int16", 3),
    ("xyz", "big", "double", 8),
])
def test_raw_files(b, tmp_path, axis, order, dtype, offset):
    npdt = np.dtype({"float": "f4", "uint16": "u2", "int16": "i2", "double": "f8"}[dtype])
    npdt = npdt.newbyteorder("<" if order == "little" else ">")
    arr = b.data if axis == "xyz" else b.data.transpose(2, 1, 0)
    (tmp_path / "v.raw").write_bytes(b"\x07" * offset + np.ascontiguousarray(arr, dtype=npdt).tobytes())
    b.fattr("filePath", None, Sdf.AssetPath(str(tmp_path / "v.raw")))
    b.fattr("fieldDataType", Sdf.ValueTypeNames.Token, dtype)
    b.fattr("vrwarp:dimensions", Sdf.ValueTypeNames.Int3, Gf.Vec3i(*SHAPE))
    b.fattr("vrwarp:axisOrder", Sdf.ValueTypeNames.Token, axis)
    b.fattr("vrwarp:byteOrder", Sdf.ValueTypeNames.Token, order)
    b.fattr("vrwarp:byteOffset", Sdf.ValueTypeNames.Int, offset)
    vals = b.read()[0].volume.values
    assert vals.dtype.isnative and vals.dtype.kind == npdt.kind
    np.testing.assert_array_equal(vals, b.data)


def test_raw_time_index_and_errors(b, tmp_path):
    frames = np.stack([field_data(seed=s) for s in (0, 1)])
    (tmp_path / "t.raw").write_bytes(frames.astype("<f4").tobytes())
    b.fattr("filePath", None, Sdf.AssetPath(str(tmp_path / "t.raw")))
    b.fattr("fieldDataType", Sdf.ValueTypeNames.Token, "float")
    b.fattr("vrwarp:dimensions", Sdf.ValueTypeNames.Int3, Gf.Vec3i(*SHAPE))
    b.fattr("vrwarp:timeIndex", Sdf.ValueTypeNames.Int, 1)
    assert b.read()[0].volume.values[0, 0, 0] == 1
    b.fattr("vrwarp:timeIndex", None, 2)
    with pytest.raises(SceneFileError, match=r"vrwarp:timeIndex.*out of range.*2 time steps"):
        b.read()
    b.fattr("vrwarp:timeIndex", None, -1)
    with pytest.raises(SceneFileError, match=r"/World/Vol/density\.vrwarp:dimensions.*needs 480"):
        b.read()
    b.field.GetAttribute("fieldDataType").Clear()
    with pytest.raises(SceneFileError, match=r"\.fieldDataType: a \.raw file needs fieldDataType"):
        b.read()


def test_dimensions_checked_against_npy(b):
    b.fattr("vrwarp:dimensions", Sdf.ValueTypeNames.Int3, Gf.Vec3i(6, 5, 4))
    with pytest.raises(SceneFileError, match=r"mem\.usda: /World/Vol/density\.vrwarp:dimensions: is \(6, 5, 4\)"):
        b.read()


def test_rectilinear_coordinates_parsed_and_validated(b):
    b.fattr("vrwarp:grid:type", Sdf.ValueTypeNames.Token, "rectilinear")
    xs, ys, zs = [0, 1, 3, 7], [0, 0.5, 1, 1.5, 4], [-1, 0, 1, 2, 3, 10]
    for axis, c in zip("xyz", (xs, ys, zs)):
        b.fattr(f"vrwarp:grid:{axis}Coords", Sdf.ValueTypeNames.DoubleArray, c)
    grid = b.read()[0].volume.grid
    assert isinstance(grid, vr.RectilinearGrid)
    for got, want in zip(grid.axes(), (xs, ys, zs)):
        np.testing.assert_array_equal(got, want)
    b.fattr("vrwarp:grid:yCoords", None, [0, 0.5, 0.4, 1.5, 4])
    with pytest.raises(SceneFileError, match=r"/World/Vol/density\.vrwarp:grid:yCoords: .*strictly increasing; "
                                             r"vrwarp:grid:yCoords\[1\] = 0\.5 >= vrwarp:grid:yCoords\[2\] = 0\.4$"):
        b.read()
    b.fattr("vrwarp:grid:yCoords", None, [0, 1, 2])
    with pytest.raises(SceneFileError, match=r"vrwarp:grid:yCoords: has 3 coordinates but the data has 5"):
        b.read()


def test_uniform_grid_origin_and_spacing(b):
    b.fattr("vrwarp:grid:origin", Sdf.ValueTypeNames.Double3, Gf.Vec3d(-1, -2, -3))
    b.fattr("vrwarp:grid:spacing", Sdf.ValueTypeNames.Double3, Gf.Vec3d(0.5, 1, 2))
    g = b.read()[0].volume.grid
    assert g.origin == (-1, -2, -3) and g.spacing == (0.5, 1, 2)
    b.fattr("vrwarp:grid:spacing", None, Gf.Vec3d(0.5, 0, 2))
    with pytest.raises(SceneFileError, match=r"vrwarp:grid:spacing: must be > 0"):
        b.read()


# ----------------------------------------------------------------------------- lights


def lights_of(b, frame=1):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UsdSceneWarning)
        return b.read(frame)[0].lights


def test_dome_light_folds_exposure_and_color_temperature(b):
    d = b.light(UsdLux.DomeLight, "/World/Dome", Intensity=0.5, Exposure=2.0, Color=Gf.Vec3f(1, 0.5, 0.25),
                EnableColorTemperature=True, ColorTemperature=4000.0)
    (amb,) = lights_of(b)
    bb = np.array(UsdLux.BlackbodyTemperatureAsRgb(4000.0), dtype=float)
    assert isinstance(amb, vr.AmbientLight) and amb.intensity == 2.0
    np.testing.assert_allclose(amb.color, np.array([1, 0.5, 0.25]) * bb, rtol=1e-7)
    d.CreateNormalizeAttr(True)  # a dome has no size factor
    assert lights_of(b)[0].intensity == 2.0


@pytest.mark.parametrize("normalize, angle, factor", [
    (True, 10.0, 1.0), (False, 0.0, 1.0), (False, 10.0, 2 * math.pi * (1 - math.cos(math.radians(5.0)))),
])
def test_distant_light_direction_and_angle_factor(b, normalize, angle, factor):
    d = b.light(UsdLux.DistantLight, "/World/Sun", Intensity=3.0, Normalize=normalize, Angle=angle,
                Diffuse=0.5, Specular=0.25)
    d.AddRotateXOp().Set(-90.0)  # -Z onto -Y: shining straight down
    (sun,) = lights_of(b)
    assert isinstance(sun, vr.DirectionalLight)
    np.testing.assert_allclose(sun.direction, (0, -1, 0), atol=1e-12)
    assert sun.intensity == pytest.approx(3.0 * factor, rel=1e-12)
    assert (sun.diffuse, sun.specular) == (0.5, 0.25)


def test_distant_light_default_intensity_is_usds(b):
    b.light(UsdLux.DistantLight, "/World/Sun")
    (sun,) = lights_of(b)
    assert sun.intensity == pytest.approx(50000 * 2 * math.pi * (1 - math.cos(math.radians(0.53 / 2))))


@pytest.mark.parametrize("normalize, radius, point, factor", [
    (False, 2.0, False, math.pi * 4.0), (True, 2.0, False, 1.0), (False, 0.0, False, 1.0), (False, 2.0, True, 1.0),
])
def test_sphere_light_radius_factor(b, normalize, radius, point, factor):
    s = b.light(UsdLux.SphereLight, "/World/Bulb", Intensity=10.0, Normalize=normalize, Radius=radius)
    s.CreateTreatAsPointAttr(point)
    s.AddTranslateOp().Set(Gf.Vec3d(4, 5, 6))
    (bulb,) = lights_of(b)
    assert type(bulb) is vr.PointLight
    assert bulb.position == (4, 5, 6) and bulb.radius == radius
    assert bulb.intensity == pytest.approx(10.0 * factor, rel=1e-12)


def test_spot_light_from_shaping_api(b):
    s = b.light(UsdLux.SphereLight, "/World/Spot", Intensity=7.0, Radius=0.0, Specular=0.5)
    sh = UsdLux.ShapingAPI.Apply(s.GetPrim())
    sh.CreateShapingConeAngleAttr(30.0)
    sh.CreateShapingConeSoftnessAttr(0.25)
    sh.CreateShapingFocusAttr(2.0)
    sh.CreateShapingFocusTintAttr(Gf.Vec3f(0.1, 0.2, 0.3))
    s.AddTranslateOp().Set(Gf.Vec3d(0, 10, 0))
    s.AddRotateXOp().Set(-90.0)
    (spot,) = lights_of(b)
    assert isinstance(spot, vr.SpotLight)
    np.testing.assert_allclose(spot.axis, (0, -1, 0), atol=1e-12)
    assert spot.position == (0, 10, 0)
    assert (spot.cone_angle, spot.softness, spot.focus, spot.specular) == (30.0, 0.25, 2.0, 0.5)
    np.testing.assert_allclose(spot.focus_tint, np.array([0.1, 0.2, 0.3], dtype=F32))


def test_invisible_and_unlinked_lights_are_skipped(b):
    b.light(UsdLux.DomeLight, "/World/Dome", Intensity=1.0)
    hidden = b.light(UsdLux.DistantLight, "/World/Hidden", Intensity=1.0)
    hidden.CreateVisibilityAttr().Set(UsdGeom.Tokens.invisible, Usd.TimeCode(2))
    hidden.GetVisibilityAttr().Set(UsdGeom.Tokens.inherited, Usd.TimeCode(1))
    other = b.light(UsdLux.SphereLight, "/World/Other", Intensity=1.0)
    link = UsdLux.LightAPI(other.GetPrim()).GetLightLinkCollectionAPI()
    link.CreateExcludesRel().AddTarget("/World/Vol")
    assert [type(l).__name__ for l in lights_of(b, 1)] == ["AmbientLight", "DirectionalLight"]
    assert [type(l).__name__ for l in lights_of(b, 2)] == ["AmbientLight"]
    report = {info.path: status for info, status, _ in b.scene().light_report(2)}
    assert report == {"/World/Dome": "on", "/World/Hidden": "invisible", "/World/Other": "unlinked"}


def test_ignored_things_warn_once(b):
    b.light(UsdLux.RectLight, "/World/Rect")
    d = b.light(UsdLux.DomeLight, "/World/Dome", Diffuse=0.5)
    d.CreateTextureFileAttr(Sdf.AssetPath("sky.exr"))
    filt = UsdLux.LightFilter.Define(b.stage, "/World/Filter")
    sun = b.light(UsdLux.DistantLight, "/World/Sun", Intensity=1.0)
    UsdLux.LightAPI(sun.GetPrim()).CreateFiltersRel().AddTarget(filt.GetPath())
    sh = UsdLux.ShadowAPI.Apply(sun.GetPrim())
    sh.CreateShadowEnableAttr(True)
    sh.CreateShadowFalloffAttr(2.0)
    with pytest.warns(UsdSceneWarning) as rec:
        sc = b.scene()
        sc.frame(1)
        sc.frame(2)
    msgs = [str(w.message) for w in rec]
    for needle in ("RectLight lights are not supported", "dome textures are ignored", "inputs:diffuse: ambient",
                   "light filters are ignored", "inputs:shadow:falloff is ignored"):
        assert sum(needle in m for m in msgs) == 1, (needle, msgs)
    assert not any("shadow:enable" in m for m in msgs)  # shadows are rendered (rendering model §13)
    assert len(sc.frame(3)[0].lights) == 2  # dome + sun; the rect light is skipped


def test_shadow_api_without_enable_does_not_warn(b):
    sun = b.light(UsdLux.DistantLight, "/World/Sun", Intensity=1.0)
    UsdLux.ShadowAPI.Apply(sun.GetPrim())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        b.read()


# ----------------------------------------------------------------------------- errors


@pytest.mark.parametrize("breakage, pattern", [
    ("missing_file", r"/World/Vol/density\.filePath: data file '.*nope\.npy' not found"),
    ("unsorted_knots", r"/World/Vol\.vrwarp:transfer:colorPositions: .*strictly increasing"),
    ("colors_length", r"/World/Vol\.vrwarp:transfer:colors: 2 colours for 3"),
    ("opacity_range", r"/World/Vol\.vrwarp:transfer:opacities\[1\] = 1\.5.*\[0, 1\]"),
    ("half_pair", r"/World/Vol\.vrwarp:transfer:opacityPositions: not authored"),
    ("nonfinite", r"/World/Vol/density\.filePath: data file .*: 2 non-finite value\(s\).*\[1, 2, 3\]"),
    ("camera_target", r"/Render/Settings\.camera: target /World/Vol is not a Camera"),
    ("no_volume", r"no volume"),
    ("two_volumes", r"2 UsdVol.Volume prims \(/World/Vol, /World/Vol2\)"),
    ("bad_token", r"/World/Vol/density\.vrwarp:axisOrder: expected one of xyz, zyx; got 'yxz'"),
    ("bad_field_name", r"/World/Vol\.field:temperature: no such field relationship"),
    ("bad_precision", r"/Render/Settings\.vrwarp:render:precision: expected one of float32, float64"),
    ("negative_ka", r"/World/Vol\.vrwarp:shading:ka: must be >= 0"),
    ("wrong_ndim", r"/World/Vol/density\.filePath: data file .*: expected a 3-D array"),
    ("bad_extension", r"\.filePath: cannot tell the format"),
    ("garbage_npy", r"\.filePath: data file .*: cannot read as \.npy"),
    ("cone_angle", r"/World/Spot\.inputs:shaping:cone:angle: must be <= 180"),
])
def test_bad_scenes_name_prim_and_attribute(b, tmp_path, breakage, pattern):
    if breakage == "missing_file":
        b.fattr("filePath", None, Sdf.AssetPath(str(tmp_path / "nope.npy")))
    elif breakage == "unsorted_knots":
        b.vattr("vrwarp:transfer:colorPositions", None, [0.0, 300.0, 200.0])
    elif breakage == "colors_length":
        b.vattr("vrwarp:transfer:colors", None, [Gf.Vec3f(0, 0, 0), Gf.Vec3f(1, 1, 1)])
    elif breakage == "opacity_range":
        b.vattr("vrwarp:transfer:opacities", None, [0.0, 1.5])
    elif breakage == "half_pair":
        b.vol.GetAttribute("vrwarp:transfer:opacityPositions").Clear()
    elif breakage == "nonfinite":
        d = field_data()
        d[1, 2, 3] = np.nan
        d[2, 0, 0] = np.inf
        np.save(tmp_path / "d.npy", d)
    elif breakage == "camera_target":
        UsdRender.Settings(b.settings).GetCameraRel().SetTargets(["/World/Vol"])
    elif breakage == "no_volume":
        b.stage.RemovePrim("/World/Vol")
    elif breakage == "two_volumes":
        UsdVol.Volume.Define(b.stage, "/World/Vol2")
    elif breakage == "bad_token":
        b.fattr("vrwarp:axisOrder", Sdf.ValueTypeNames.Token, "yxz")
    elif breakage == "bad_field_name":
        b.vattr("vrwarp:scalarField", Sdf.ValueTypeNames.Token, "temperature")
    elif breakage == "bad_precision":
        b.sattr("vrwarp:render:precision", Sdf.ValueTypeNames.Token, "float16")
    elif breakage == "negative_ka":
        b.vattr("vrwarp:shading:ka", Sdf.ValueTypeNames.Float, -0.5)
    elif breakage == "wrong_ndim":
        np.save(tmp_path / "d.npy", np.zeros((4, 5), np.float32))
    elif breakage == "bad_extension":
        b.fattr("filePath", None, Sdf.AssetPath(str(tmp_path / "d.npy")))
        (tmp_path / "d.dat").write_bytes(b"")
        b.fattr("filePath", None, Sdf.AssetPath(str(tmp_path / "d.dat")))
    elif breakage == "garbage_npy":
        (tmp_path / "d.npy").write_bytes(b"not a numpy file at all")
    elif breakage == "cone_angle":
        s = b.light(UsdLux.SphereLight, "/World/Spot", Intensity=1.0)
        UsdLux.ShapingAPI.Apply(s.GetPrim()).CreateShapingConeAngleAttr(270.0)
    with pytest.raises(SceneFileError, match=pattern):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UsdSceneWarning)
            b.read()


def test_missing_scene_file_and_unparsable_scene(tmp_path):
    with pytest.raises(SceneFileError, match="scene file not found"):
        load_usd(tmp_path / "nope.usda")
    bad = tmp_path / "bad.usda"
    bad.write_text("#usda 1.0\ndef Xform \"A\" {\n  float x = \n")
    with pytest.raises(SceneFileError, match=r"bad\.usda: cannot open the USD stage"):
        load_usd(bad)


def test_missing_transfer_function_defaults_to_a_ramp_with_a_warning(b):
    for n in ("colorPositions", "colors", "opacityPositions", "opacities"):
        b.vol.GetAttribute(f"vrwarp:transfer:{n}").Clear()
    with pytest.warns(UsdSceneWarning) as rec:
        tf = b.read()[0].transfer
    assert any("linear ramp over the data range" in str(w.message) for w in rec)
    assert any("no vrwarp:transfer:colors authored; using white" in str(w.message) for w in rec)
    np.testing.assert_array_equal(tf.opacity_positions, [b.data.min(), b.data.max()])
    np.testing.assert_array_equal(tf.opacities, [0, 1])


def test_field_transform_warns(b):
    UsdGeom.Xformable(b.field).AddTranslateOp().Set(Gf.Vec3d(1, 0, 0))
    with pytest.warns(UsdSceneWarning, match="field prims carry no transform"):
        b.read()


# ----------------------------------------------------------------------------- the shipped scene


def test_silicon_scene_contents():
    sc = UsdScene(SILICON)
    assert list(sc.frames) == list(range(1, 49)) and sc.fps == 24
    scene, settings = sc.frame(24)
    assert scene.volume.shape == (48, 48, 48)
    assert [type(l).__name__ for l in scene.lights] == ["AmbientLight", "DirectionalLight", "PointLight", "SpotLight"]
    assert (settings.width, settings.height, settings.samples_per_ray) == (250, 250, 72)
    assert sc.product_name(1) == "silicon.exr"
    assert set(sc.animated_attributes()) >= {"/World/CameraRig.xformOp:rotateY"}


_DIGEST = r"""
import json, sys, numpy as np
if sys.argv[1] == "without":  # the plugin never reaches USD
    from pxr import Plug
    Plug.Registry.RegisterPlugins = lambda *args, **kwargs: []
import vrwarp
scene, settings = vrwarp.load_usd(sys.argv[2], 30)
from pxr import Usd
assert (Usd.SchemaRegistry().FindConcretePrimDefinition("VrwarpArrayFieldAsset") is None) == (sys.argv[1] == "without")
def plain(o):
    if hasattr(o, "__dataclass_fields__"):
        return {k: plain(getattr(o, k)) for k in o.__dataclass_fields__ if k not in ("values", "kind")}
    if isinstance(o, (tuple, list)):
        return [plain(x) for x in o]
    if isinstance(o, np.ndarray):
        return o.tolist()
    return o
print(json.dumps({"scene": plain(scene), "settings": plain(settings), "grid": type(scene.volume.grid).__name__,
                  "values": float(np.sum(scene.volume.values, dtype=np.float64))}, sort_keys=True))
"""


def clean_env():
    """The environment without PXR_WORK_THREAD_LIMIT (USD prints a banner to stderr when it is set)."""
    env = dict(os.environ)
    env.pop("PXR_WORK_THREAD_LIMIT", None)
    return env


def _run(code, *args):
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, cwd=ROOT,
                          timeout=120, env=clean_env())


def test_silicon_loads_identically_without_the_plugin_and_prints_nothing():
    """A valid scene loads with no USD or vrwarp warnings on stderr, with and without the schema plugin."""
    with_plugin = _run(_DIGEST, "with", str(SILICON))
    without = _run(_DIGEST, "without", str(SILICON))
    assert with_plugin.returncode == 0, with_plugin.stderr
    assert without.returncode == 0, without.stderr
    assert with_plugin.stderr == "" and without.stderr == ""
    assert json.loads(with_plugin.stdout) == json.loads(without.stdout)


# ----------------------------------------------------------------------------- silicon.usda == the same scene by hand


def _rot(axis: str, degrees: float) -> np.ndarray:
    a = math.radians(degrees)
    c, s = math.cos(a), math.sin(a)
    m = np.eye(4)
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
    return m


def _translate(x, y, z) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def silicon_by_hand(frame: int) -> vr.Scene:
    """scenes/silicon.usda at a time-sample frame (1 or 48), written out with the API (float32 values as authored)."""
    f = lambda *v: tuple(float(F32(x)) for x in v)  # noqa: E731 - USD stores these as float32
    assert frame in (1, 48)
    data = np.load(ROOT / "scenes" / "data" / "si_qe_density_cubic48.npy")
    volume = vr.Volume(data, vr.UniformGrid(origin=(-23.5,) * 3, spacing=(1, 1, 1)))
    opacities = f(0, 0, 0.05, 0.5) if frame == 1 else f(0, 0.01, 0.15, 0.8)
    transfer = vr.TransferFunction(f(0, 0.03, 0.06, 0.087),
                                   [f(0.05, 0.1, 0.6), f(0.1, 0.7, 0.9), f(0.95, 0.8, 0.2), f(0.9, 0.2, 0.1)],
                                   f(0, 0.04, 0.06, 0.087), opacities, unit_distance=1.0)
    angle = 0.0 if frame == 1 else 352.5
    cam = _rot("y", angle) @ _translate(0, 26.45, 150) @ _rot("x", -10)
    camera = vr.Camera(cam, focal_length=50, horizontal_aperture=24, vertical_aperture=24, clipping_range=(1, 1000))
    key = _rot("z", 0) @ _rot("y", 30) @ _rot("x", -45)
    blackbody = np.array(UsdLux.BlackbodyTemperatureAsRgb(5600.0), dtype=np.float64)
    spot = _translate(0, 60, 0) @ _rot("x", -90)
    lights = [
        vr.AmbientLight(color=f(0.8, 0.85, 1.0), intensity=0.25),
        vr.DirectionalLight(direction=-key[:3, 2], color=tuple(blackbody), intensity=1.0),
        vr.PointLight(position=(-60, 30, 40), radius=0.0, color=f(1.0, 0.9, 0.8), intensity=2000.0, specular=0.5),
        vr.SpotLight(position=tuple(spot[:3, 3]), axis=-spot[:3, 2], cone_angle=20, softness=0.25, focus=0,
                     intensity=4000.0),
    ]
    material = vr.Material(*f(0.15, 0.7, 0.3, 40), shading=True)
    return vr.Scene(volume=volume, transfer=transfer, camera=camera, material=material, lights=lights)


@pytest.mark.parametrize("frame", [1, 48])
def test_silicon_renders_like_the_hand_built_scene(frame):
    import dataclasses

    scene, settings = load_usd(SILICON, frame)
    assert settings == vr.RenderSettings(width=250, height=250, samples_per_ray=72, sampling_distance=0.5,
                                         early_termination=float(F32(1e-4)), jitter=True)
    hand = silicon_by_hand(frame)
    np.testing.assert_allclose(scene.camera.world_from_camera, hand.camera.world_from_camera, atol=1e-12)
    for got, want in zip(scene.lights, hand.lights):
        assert type(got) is type(want)
        for name in got.__dataclass_fields__:
            np.testing.assert_allclose(getattr(got, name), getattr(want, name), atol=1e-12, err_msg=name)
    small = dataclasses.replace(settings, width=40, height=40)
    np.testing.assert_array_equal(vr.render(scene, small), vr.render(hand, small))
