"""The effects beyond the paper (SPEC 11.3-11.7, rendering model §13) on the host: validation, USD in and
out, the command line, the effect set, and the float64 reference's own checks. Nothing here renders with
vr.render (tests/test_beyond_render.py does, once the kernels have the effects)."""

import dataclasses
import math
import warnings

import numpy as np
import pytest

import vrwarp as vr
from vrwarp.effects import blend_warnings, check_effects, general_form
from vrwarp.errors import InputError, SceneFileError
from vrwarp.scene import check_precision
from vrwarp.usd import UsdScene, UsdSceneWarning, load_usd
from vrwarp.usd.write import write_scene
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdRender, UsdVol  # after vrwarp.usd: plugin registered

import beyond_scenes as bs
import reference
from reference import render_reference, shadow_transmittance

ROUNDING_F64 = 1e-14  # what a few float64 operations in another order can change
TWO_KNOT_ONES = 4e-16  # (1 - t) * 1 + t * 1 differs from 1 by at most an ulp or two


def _volume(shape=(4, 5, 6), grid=None):
    return vr.Volume(np.arange(np.prod(shape), dtype=float).reshape(shape) / np.prod(shape),
                     grid or vr.UniformGrid(spacing=(0.5, 0.5, 0.5)))


def _tf(**kw):
    return vr.TransferFunction([0.0, 1.0], [(1, 0, 0), (0, 0, 1)], [0.0, 1.0], [0.0, 0.5], **kw)


def _scene(**kw):
    base = dict(volume=_volume(), transfer=_tf(), camera=vr.Camera.look_at((5, 4, 6), (1, 1, 1)),
                lights=[vr.AmbientLight(), vr.DirectionalLight((-1, -1, -1))])
    base.update(kw)
    return vr.Scene(**base)


# ----------------------------------------------------------------------------- validation


@pytest.mark.parametrize("make, field, text", [
    (lambda: _tf(gradient_opacity_positions=[0, 1]), "TransferFunction.gradient_opacities", "both or neither"),
    (lambda: _tf(gradient_opacities=[1, 1]), "TransferFunction.gradient_opacity_positions", "both or neither"),
    (lambda: _tf(gradient_opacity_positions=[-1, 1], gradient_opacities=[0, 1]),
     "TransferFunction.gradient_opacity_positions", ">= 0"),
    (lambda: _tf(gradient_opacity_positions=[1, 1], gradient_opacities=[0, 1]),
     "TransferFunction.gradient_opacity_positions", "strictly increasing"),
    (lambda: _tf(gradient_opacity_positions=[], gradient_opacities=[]),
     "TransferFunction.gradient_opacity_positions", "at least one knot"),
    (lambda: _tf(gradient_opacity_positions=[0, 1], gradient_opacities=[0.5]),
     "TransferFunction.gradient_opacities", "1 values for 2"),
    (lambda: _tf(gradient_opacity_positions=[0, 1], gradient_opacities=[0.5, 1.5]),
     "TransferFunction.gradient_opacities", "[1] = 1.5: gradient opacities must be in [0, 1]"),
    (lambda: _tf(gradient_opacity_positions=[0, np.inf], gradient_opacities=[0.5, 1]),
     "TransferFunction.gradient_opacity_positions", "finite"),
    (lambda: vr.DirectionalLight(shadows=1), "DirectionalLight.shadows", "True or False"),
    (lambda: vr.PointLight(shadows="yes"), "PointLight.shadows", "True or False"),
    (lambda: vr.SpotLight(shadows=None), "SpotLight.shadows", "True or False"),
    (lambda: vr.Camera(np.eye(4), clipping_planes=[(1, 0, 0)]), "Camera.clipping_planes", "4 numbers"),
    (lambda: vr.Camera(np.eye(4), clipping_planes=(1, 0, 0, 0)), "Camera.clipping_planes", "single plane"),
    (lambda: vr.Camera(np.eye(4), clipping_planes=[(1, 0, 0, np.nan)]), "Camera.clipping_planes", "finite"),
    (lambda: vr.Camera(np.eye(4), clipping_planes=[(0, 0, 0, 1)]), "Camera.clipping_planes", "non-zero"),
    (lambda: vr.Camera(np.eye(4), clipping_planes="x"), "Camera.clipping_planes", "planes"),
    (lambda: _scene(crop_box=(0, 0, 0, 1, 1, 1)), "Scene.crop_box", "2 corners"),
    (lambda: _scene(crop_box=((0, 0, 0), (1, 0, 1))), "Scene.crop_box", "y0 < y1"),
    (lambda: _scene(crop_box=((0, 0, 0), (1, 1, np.inf))), "Scene.crop_box", "finite"),
    (lambda: _scene(crop_box="box"), "Scene.crop_box", "expected"),
    (lambda: _scene(color_volume=np.zeros((4, 5, 6))), "Scene.color_volume", "expected vrwarp.Volume"),
    (lambda: _scene(color_volume=_volume((4, 5, 7))), "Scene.color_volume", "shape (4, 5, 7) differs"),
    (lambda: _scene(color_volume=_volume(grid=vr.UniformGrid(spacing=(0.5, 0.5, 0.25)))), "Scene.color_volume",
     "spacing=(0.5, 0.5, 0.25)"),
    (lambda: _scene(volume=_volume(grid=vr.RectilinearGrid([0, 1, 2, 3], np.arange(5.0), np.arange(6.0))),
                    color_volume=_volume(grid=vr.RectilinearGrid([0, 1, 2, 4], np.arange(5.0), np.arange(6.0)))),
     "Scene.color_volume", "RectilinearGrid"),
    (lambda: _scene(color_volume=vr.Volume(np.zeros((4, 5, 6)), vr.UniformGrid(spacing=(0.5,) * 3),
                                           world_from_grid=np.diag([2.0, 2, 2, 1]))),
     "Scene.color_volume", "placement"),
    (lambda: vr.RenderSettings(blend="max"), "RenderSettings.blend", "composite, mip, minip, average"),
])
def test_bad_values_name_their_field(make, field, text):
    with pytest.raises(InputError) as info:
        make()
    assert info.value.field == field
    assert str(info.value).startswith(field) and text in str(info.value), str(info.value)


def test_values_are_normalized_frozen_and_hashable():
    tf = _tf(gradient_opacity_positions=[0, 2], gradient_opacities=[0.2, 1])
    assert tf.gradient_opacity_positions.dtype == np.float64 and not tf.gradient_opacities.flags.writeable
    np.testing.assert_allclose(tf.gradient_opacity_at([0.0, 1.0, 5.0]), [0.2, 0.6, 1.0])
    assert not _tf().has_gradient_opacity and np.all(_tf().gradient_opacity_at([3.0]) == 1.0)
    cam = vr.Camera(np.eye(4), clipping_planes=np.array([[1, 0, 0, 0.5], [0, 1, 0, 2]], dtype=np.float32))
    assert cam.clipping_planes == ((1.0, 0.0, 0.0, 0.5), (0.0, 1.0, 0.0, 2.0))
    assert vr.Camera(np.eye(4)).clipping_planes == () and vr.Camera(np.eye(4), clipping_planes=[]).clipping_planes == ()
    scene = _scene(crop_box=np.array([[0, 0, 0], [1, 2, 3]]))
    assert scene.crop_box == ((0.0, 0.0, 0.0), (1.0, 2.0, 3.0))
    for light in (vr.DirectionalLight(shadows=True), vr.PointLight(shadows=np.bool_(True)), vr.SpotLight(shadows=True)):
        assert light.shadows is True and hash(light) != hash(dataclasses.replace(light, shadows=False))
        assert light != dataclasses.replace(light, shadows=False)
        with pytest.raises(dataclasses.FrozenInstanceError):
            light.shadows = False
    # shadows is keyword-only: positional arguments keep their places (SpotLight's axis follows specular)
    spot = vr.SpotLight((0, 1, 0), 0.5, (1, 1, 1), 2.0, 1.0, 1.0, (0, 0, 1))
    assert spot.radius == 0.5 and spot.axis == (0.0, 0.0, 1.0) and spot.shadows is False
    assert vr.RenderSettings().blend == "composite" and hash(vr.RenderSettings(blend="mip"))


def test_world_clipping_planes_agree_with_camera_space():
    cam = vr.Camera.look_at((3, 2, 5), (0, 0, 0), clipping_planes=[(0.3, -0.5, 0.2, 1.0)])
    scaled = vr.Camera(cam.world_from_camera @ np.diag([2.0, 2.0, 2.0, 1.0]), clipping_planes=cam.clipping_planes)
    p = np.random.default_rng(1).normal(size=(20, 3))
    for c in (cam, scaled):
        q = (np.linalg.inv(c.world_from_camera) @ np.c_[p, np.ones(20)].T).T
        np.testing.assert_allclose(np.c_[p, np.ones(20)] @ c.world_clipping_planes().T,
                                   q @ np.array(c.clipping_planes).T, atol=1e-12)


def test_replace_carries_the_new_fields_and_checks_them_again():
    colour = _volume()
    scene = _scene(crop_box=((0, 0, 0), (1, 1, 1)), color_volume=colour)
    moved = scene.replace(camera=vr.Camera.look_at((4, 4, 6), (1, 1, 1)))
    assert moved.crop_box == scene.crop_box and moved.color_volume is colour
    with pytest.raises(InputError, match="Scene.color_volume: shape"):
        scene.replace(volume=_volume((4, 5, 7)))


def test_float32_checks_cover_the_new_fields():
    scene = _scene(transfer=_tf(gradient_opacity_positions=[1.0, 1.0 + 1e-12], gradient_opacities=[0, 1]))
    with pytest.raises(InputError) as info:
        check_precision(scene, "float32")
    assert info.value.field == "TransferFunction.gradient_opacity_positions"
    check_precision(scene, "float64")
    with pytest.raises(InputError, match="Scene.crop_box"):
        check_precision(_scene(crop_box=((0, 0, 1.0), (1, 1, 1.0 + 1e-12))), "float32")
    with pytest.raises(InputError, match="Camera.clipping_planes"):
        check_precision(_scene(camera=vr.Camera(np.eye(4), clipping_planes=[(1, 0, 0, 1e300)])), "float32")


def test_preintegrated_refuses_what_its_segments_cannot_hold():
    pre = vr.RenderSettings(compositing="preintegrated")
    go = _scene(transfer=_tf(gradient_opacity_positions=[0], gradient_opacities=[0.5]))
    for scene, what in ((go, "gradient opacity"), (_scene(color_volume=_volume()), "colour field")):
        with pytest.raises(InputError, match=what) as info:
            vr.effect_set(scene, pre)
        assert info.value.field == "RenderSettings.compositing"
        check_effects(scene, vr.RenderSettings())  # physical: fine
        check_effects(scene, dataclasses.replace(pre, blend="mip"))  # blend modes do not composite
    check_effects(_scene(crop_box=((0, 0, 0), (1, 1, 1)), lights=[vr.DirectionalLight(shadows=True)]), pre)


# ----------------------------------------------------------------------------- the effect set


def test_a_scene_without_the_effects_keeps_its_variant_name():
    full = bs.scene()
    assert vr.effect_set(full, vr.RenderSettings()).variant_name() == "32-u-t-ph-sadpPDS"
    ortho = bs.scene("rectilinear", "orthographic")
    assert vr.effect_set(ortho, vr.RenderSettings(precision="float64")).variant_name() == "64-rt-t-ph-sadpPDS-o"
    unshaded = full.replace(material=vr.Material(shading=False))
    assert vr.effect_set(unshaded, vr.RenderSettings()).variant_name() == "32-u-t-ph-ea"
    es = vr.effect_set(full, vr.RenderSettings())
    assert (es.blend, es.shadows, es.gradient_opacity, es.clipping, es.color_field) == ("composite",) + (False,) * 4
    assert "blend" not in es.describe() and es.gradients == es.normals


@pytest.mark.parametrize("kw, flag, suffix", [
    (dict(shadows=True), "shadows", "-sh"),
    (dict(gradient_opacity=True), "gradient_opacity", "-go"),
    (dict(clip=True), "clipping", "-cl"),
    (dict(color_field=True), "color_field", "-cf"),
])
def test_each_effect_has_its_flag_and_suffix(kw, flag, suffix):
    es = vr.effect_set(bs.scene(**kw), vr.RenderSettings())
    assert getattr(es, flag) and es.variant_name() == "32-u-t-ph-sadpPDS" + suffix
    assert flag in es.describe()


def test_all_effects_name_their_variant_in_a_fixed_order():
    es = vr.effect_set(bs.scene(shadows=True, gradient_opacity=True, clip=True, color_field=True),
                       vr.RenderSettings())
    assert es.variant_name() == "32-u-t-ph-sadpPDS-sh-go-cl-cf"
    crop_only = bs.scene().replace(crop_box=bs.CROP_BOX)
    planes_only = bs.scene().replace(camera=bs.camera(clipping_planes=[bs.CLIP_PLANE]))
    assert vr.effect_set(crop_only, vr.RenderSettings()).clipping
    assert vr.effect_set(planes_only, vr.RenderSettings()).clipping


def test_shadows_count_only_for_a_contributing_light():
    settings = vr.RenderSettings()
    amb = vr.AmbientLight()
    for lights in ([amb, vr.DirectionalLight(intensity=0.0, shadows=True)],
                   [amb, vr.PointLight(diffuse=0.0, specular=0.0, shadows=True)],
                   [amb, vr.SpotLight(color=(0, 0, 0), shadows=True)],
                   [amb, vr.DirectionalLight(shadows=False)]):
        assert not vr.effect_set(_scene(lights=lights), settings).shadows, lights
    lit = [amb, vr.DirectionalLight(shadows=False), vr.SpotLight(shadows=True)]
    assert vr.effect_set(_scene(lights=lit), settings).shadows
    assert not vr.effect_set(_scene(lights=lit, material=vr.Material(shading=False)), settings).shadows
    assert not vr.effect_set(_scene(lights=lit, material=vr.Material(kd=0.0, ks=0.0)), settings).shadows
    assert vr.effect_set(_scene(lights=lit, material=vr.Material(kd=0.0)), settings).shadows  # specular only


def test_gradient_opacity_needs_gradients_even_unshaded():
    go = _tf(gradient_opacity_positions=[0, 1], gradient_opacities=[0, 1])
    unshaded = _scene(transfer=go, material=vr.Material(shading=False))
    es = vr.effect_set(unshaded, vr.RenderSettings())
    assert es.gradient_opacity and es.gradients and es.node_gradients and not es.normals
    analytic = vr.effect_set(unshaded, vr.RenderSettings(gradient="analytic"))
    assert analytic.gradient == "analytic" and analytic.gradients and not analytic.node_gradients
    assert analytic.variant_name() == "32-u-t-ph-ea-ga-go"
    nearest = vr.effect_set(unshaded, vr.RenderSettings(gradient="analytic", interpolation="nearest"))
    assert nearest.node_gradients  # nearest: the node's own gradient (rendering model §2)
    plain = vr.effect_set(_scene(material=vr.Material(shading=False)), vr.RenderSettings(gradient="analytic"))
    assert not plain.gradients and not plain.node_gradients and plain.gradient == "paper"


@pytest.mark.parametrize("blend, suffix", [("mip", "-mip"), ("minip", "-minip"), ("average", "-avg")])
def test_blend_modes_are_unshaded_and_keyed_as_physical(blend, suffix):
    scene = bs.scene(shadows=True)
    es = vr.effect_set(scene, vr.RenderSettings(blend=blend, compositing="paper"))
    assert es.blend == blend and not es.shading and not es.normals and not es.gradients and not es.shadows
    assert not any((es.ambient, es.diffuse, es.specular, es.directional, es.point, es.spot))
    assert es.compositing == "physical" and es.variant_name() == "32-u-t-ph-ea" + suffix
    assert f"blend={blend}" in es.describe()
    go = vr.effect_set(bs.scene(gradient_opacity=True, clip=True, color_field=True),
                       vr.RenderSettings(blend=blend, gradient="central"))
    assert go.gradients and go.node_gradients is False and go.gradient == "central"
    assert go.variant_name() == "32-u-t-ph-ea-gc" + suffix + "-go-cl-cf"


def test_general_form_keeps_the_effects():
    scene = bs.scene(shadows=True, gradient_opacity=True, clip=True, color_field=True)
    _, general, lights = general_form(scene, vr.RenderSettings())
    assert (general.shadows, general.gradient_opacity, general.clipping, general.color_field) == (True,) * 4
    assert general.spot and general.point and all(lights[k] for k in ("ambient", "directional", "point", "spot"))
    same, blend_general, no_lights = general_form(scene, vr.RenderSettings(blend="mip"))
    assert same is scene and blend_general == vr.effect_set(scene, vr.RenderSettings(blend="mip"))
    assert not any(no_lights.values())


def test_blend_warnings_name_the_unused_lights():
    scene = bs.scene()
    (text,) = blend_warnings(scene, vr.RenderSettings(blend="mip"))
    assert "'mip'" in text and "4 lights" in text
    assert blend_warnings(scene, vr.RenderSettings()) == []
    assert blend_warnings(scene.replace(lights=[]), vr.RenderSettings(blend="average")) == []
    assert issubclass(vr.BlendLightsWarning, UserWarning)


# ----------------------------------------------------------------------------- USD


def _stage(tmp_path, shape=(4, 5, 6)):
    """A small valid stage on disk: camera, Volume with a density field, settings. Returns (stage, vol prim)."""
    np.save(tmp_path / "d.npy", np.arange(np.prod(shape), dtype=np.float32).reshape(shape) / np.prod(shape))
    stage = Usd.Stage.CreateNew(str(tmp_path / "s.usda"))
    cam = UsdGeom.Camera.Define(stage, "/World/Cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(1, 2, 30))
    vol = UsdVol.Volume.Define(stage, "/World/Vol")
    vol.GetPrim().AddAppliedSchema("VrwarpVolumeRenderAPI")
    _field(stage, vol, "density", "d.npy")
    rs = UsdRender.Settings.Define(stage, "/Render/Settings")
    rs.GetPrim().AddAppliedSchema("VrwarpRenderSettingsAPI")
    rs.CreateCameraRel().SetTargets([cam.GetPath()])
    rs.CreateResolutionAttr(Gf.Vec2i(16, 12))
    _set(vol.GetPrim(), "vrwarp:transfer:colorPositions", Sdf.ValueTypeNames.FloatArray, [0.0, 1.0])
    _set(vol.GetPrim(), "vrwarp:transfer:colors", Sdf.ValueTypeNames.Color3fArray, [Gf.Vec3f(1, 0, 0), Gf.Vec3f(0, 0, 1)])
    _set(vol.GetPrim(), "vrwarp:transfer:opacityPositions", Sdf.ValueTypeNames.FloatArray, [0.0, 1.0])
    _set(vol.GetPrim(), "vrwarp:transfer:opacities", Sdf.ValueTypeNames.FloatArray, [0.0, 0.5])
    return stage, vol.GetPrim()


def _field(stage, vol, name, file, spacing=(1.0, 1.0, 1.0)):
    f = stage.DefinePrim(f"/World/Vol/{name}", "VrwarpArrayFieldAsset")
    vol.CreateFieldRelationship(name, f.GetPath())
    f.CreateAttribute("filePath", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath(file))
    f.CreateAttribute("vrwarp:grid:spacing", Sdf.ValueTypeNames.Double3).Set(Gf.Vec3d(*spacing))
    return f


def _set(prim, name, typ, value):
    prim.CreateAttribute(name, typ).Set(value)


def _read(stage, tmp_path):
    stage.GetRootLayer().Save()
    return load_usd(tmp_path / "s.usda")


def test_usd_reads_every_new_attribute(tmp_path):
    stage, vol = _stage(tmp_path)
    np.save(tmp_path / "c.npy", np.full((4, 5, 6), 0.25, dtype=np.float32))
    _field(stage, UsdVol.Volume(vol), "temperature", "c.npy")
    _set(vol, "vrwarp:transfer:colorField", Sdf.ValueTypeNames.Token, "temperature")
    _set(vol, "vrwarp:transfer:gradientOpacityPositions", Sdf.ValueTypeNames.FloatArray, [0.0, 0.5])
    _set(vol, "vrwarp:transfer:gradientOpacities", Sdf.ValueTypeNames.FloatArray, [0.25, 1.0])
    _set(vol, "vrwarp:cropBox", Sdf.ValueTypeNames.Float3Array, [Gf.Vec3f(0, 0, 0), Gf.Vec3f(2, 3, 4.5)])
    UsdGeom.Camera(stage.GetPrimAtPath("/World/Cam")).GetClippingPlanesAttr().Set([Gf.Vec4f(1, 0, 0, 0.5)])
    _set(stage.GetPrimAtPath("/Render/Settings"), "vrwarp:render:blend", Sdf.ValueTypeNames.Token, "minip")
    sun = UsdLux.DistantLight.Define(stage, "/World/Sun")
    sun.CreateIntensityAttr(1.0)
    sun.CreateNormalizeAttr(True)
    UsdLux.ShadowAPI.Apply(sun.GetPrim())  # enable unauthored: its fallback, true
    off = UsdLux.SphereLight.Define(stage, "/World/Off")
    UsdLux.ShadowAPI.Apply(off.GetPrim()).CreateShadowEnableAttr(False)
    UsdLux.SphereLight.Define(stage, "/World/Plain")
    spot = UsdLux.SphereLight.Define(stage, "/World/Spot")
    UsdLux.ShapingAPI.Apply(spot.GetPrim())
    UsdLux.ShadowAPI.Apply(spot.GetPrim()).CreateShadowEnableAttr(True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing of it is ignored any more
        scene, settings = _read(stage, tmp_path)
    assert settings.blend == "minip"
    assert scene.camera.clipping_planes == ((1.0, 0.0, 0.0, 0.5),)
    assert scene.crop_box == ((0.0, 0.0, 0.0), (2.0, 3.0, 4.5))
    np.testing.assert_array_equal(scene.transfer.gradient_opacity_positions, [0.0, 0.5])
    np.testing.assert_array_equal(scene.transfer.gradient_opacities, [0.25, 1.0])
    assert scene.color_volume.shape == scene.volume.shape and np.all(scene.color_volume.values == 0.25)
    assert [type(l).__name__ for l in scene.lights] == ["DirectionalLight", "PointLight", "PointLight", "SpotLight"]
    assert [l.shadows for l in scene.lights] == [True, False, False, True]  # Sun, Off, Plain, Spot


def test_usd_shadow_enable_may_be_time_sampled(tmp_path):
    stage, _ = _stage(tmp_path)
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(2)
    sun = UsdLux.DistantLight.Define(stage, "/World/Sun")
    sun.CreateIntensityAttr(1.0)
    sun.CreateNormalizeAttr(True)
    enable = UsdLux.ShadowAPI.Apply(sun.GetPrim()).CreateShadowEnableAttr()
    enable.Set(False, Usd.TimeCode(1))
    enable.Set(True, Usd.TimeCode(2))
    stage.GetRootLayer().Save()
    usd = UsdScene(tmp_path / "s.usda")
    assert [usd.frame(f)[0].lights[0].shadows for f in (1, 2)] == [False, True]


def test_usd_without_the_new_attributes_reads_as_before(tmp_path):
    stage, _ = _stage(tmp_path)
    scene, settings = _read(stage, tmp_path)
    assert settings.blend == "composite" and scene.crop_box is None and scene.color_volume is None
    assert scene.camera.clipping_planes == () and not scene.transfer.has_gradient_opacity


def test_usd_color_field_equal_to_the_scalar_field_is_the_volume(tmp_path):
    stage, vol = _stage(tmp_path)
    _set(vol, "vrwarp:transfer:colorField", Sdf.ValueTypeNames.Token, "density")
    scene, _ = _read(stage, tmp_path)
    assert scene.color_volume is scene.volume


@pytest.mark.parametrize("breakage, message", [
    ("no_relationship", "/World/Vol.vrwarp:transfer:colorField: no such field relationship field:temp "
                        "(vrwarp:transfer:colorField = 'temp'; the Volume has: field:density)"),
    ("other_shape", "/World/Vol.vrwarp:transfer:colorField: shape (4, 5, 7) differs from the volume's (4, 5, 6)"),
    ("other_grid", "/World/Vol.vrwarp:transfer:colorField: grid UniformGrid(origin=(0.0, 0.0, 0.0), "
                   "spacing=(2.0, 1.0, 1.0)) differs"),
    ("crop_points", "/World/Vol.vrwarp:cropBox: expected 2 points (min, max), got 3"),
    ("crop_order", "/World/Vol.vrwarp:cropBox: expected z0 < z1, got z0 = 4.0, z1 = 1.0"),
    ("half_pair", "/World/Vol.vrwarp:transfer:gradientOpacities: not authored, but "
                  "vrwarp:transfer:gradientOpacityPositions is"),
    ("gradient_value", "/World/Vol.vrwarp:transfer:gradientOpacities[1] = 1.5: gradient opacities must be in [0, 1]"),
    ("blend_token", "/Render/Settings.vrwarp:render:blend: expected one of composite, mip, minip, average; got 'max'"),
    ("zero_plane", "/World/Cam.clippingPlanes[0] = [0.0, 0.0, 0.0, 1.0]: the normal (a, b, c) must be non-zero"),
])
def test_usd_errors_name_prim_and_attribute(tmp_path, breakage, message):
    stage, vol = _stage(tmp_path)
    if breakage in ("no_relationship", "other_shape", "other_grid"):
        np.save(tmp_path / "c.npy", np.zeros((4, 5, 7) if breakage == "other_shape" else (4, 5, 6), np.float32))
        if breakage != "no_relationship":
            _field(stage, UsdVol.Volume(vol), "temp", "c.npy", (2.0, 1.0, 1.0) if breakage == "other_grid" else
                   (1.0, 1.0, 1.0))
        _set(vol, "vrwarp:transfer:colorField", Sdf.ValueTypeNames.Token, "temp")
    elif breakage.startswith("crop"):
        pts = [(0, 0, 0), (1, 1, 1), (2, 2, 2)] if breakage == "crop_points" else [(0, 0, 4), (1, 1, 1)]
        _set(vol, "vrwarp:cropBox", Sdf.ValueTypeNames.Float3Array, [Gf.Vec3f(*p) for p in pts])
    elif breakage == "half_pair":
        _set(vol, "vrwarp:transfer:gradientOpacityPositions", Sdf.ValueTypeNames.FloatArray, [0.0, 1.0])
    elif breakage == "gradient_value":
        _set(vol, "vrwarp:transfer:gradientOpacityPositions", Sdf.ValueTypeNames.FloatArray, [0.0, 1.0])
        _set(vol, "vrwarp:transfer:gradientOpacities", Sdf.ValueTypeNames.FloatArray, [0.0, 1.5])
    elif breakage == "blend_token":
        _set(stage.GetPrimAtPath("/Render/Settings"), "vrwarp:render:blend", Sdf.ValueTypeNames.Token, "max")
    elif breakage == "zero_plane":
        UsdGeom.Camera(stage.GetPrimAtPath("/World/Cam")).GetClippingPlanesAttr().Set([Gf.Vec4f(0, 0, 0, 1)])
    with pytest.raises(SceneFileError) as info:
        _read(stage, tmp_path)
    text = str(info.value)
    assert text.startswith(f"{tmp_path / 's.usda'}: {message}"), text
    assert "Scene." not in text and "TransferFunction." not in text and "Camera." not in text


def test_usd_shadow_api_on_ambient_and_its_other_inputs_warn(tmp_path):
    stage, _ = _stage(tmp_path)
    dome = UsdLux.DomeLight.Define(stage, "/World/Dome")
    UsdLux.ShadowAPI.Apply(dome.GetPrim())
    sun = UsdLux.DistantLight.Define(stage, "/World/Sun")
    sun.CreateIntensityAttr(1.0)
    sun.CreateNormalizeAttr(True)
    UsdLux.ShadowAPI.Apply(sun.GetPrim()).CreateShadowColorAttr(Gf.Vec3f(1, 0, 0))
    with pytest.warns(UsdSceneWarning) as rec:
        scene, _ = _read(stage, tmp_path)
    msgs = [str(w.message) for w in rec]
    assert any("/World/Dome: ShadowAPI on a DomeLight is ignored" in m for m in msgs), msgs
    assert any("/World/Sun.inputs:shadow:color is ignored" in m for m in msgs), msgs
    assert scene.lights[1].shadows


def test_save_usd_round_trip(tmp_path):
    """--save-usd writes every new field; load_usd reads the same scene back (USD stores float32)."""
    scene = bs.scene("rectilinear", "orthographic", shadows=True, gradient_opacity=True, clip=True, color_field=True)
    settings = bs.settings(blend="average")
    path = write_scene(tmp_path / "out" / "s.usda", scene, settings)
    assert (tmp_path / "out" / "s_color.npy").exists()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        back, back_settings = load_usd(path)
    assert back_settings.blend == "average"
    np.testing.assert_allclose(back.camera.clipping_planes, scene.camera.clipping_planes, rtol=1e-7)
    np.testing.assert_allclose(back.crop_box, scene.crop_box, rtol=1e-7)
    np.testing.assert_allclose(back.transfer.gradient_opacity_positions, scene.transfer.gradient_opacity_positions,
                               rtol=1e-7)
    np.testing.assert_allclose(back.transfer.gradient_opacities, scene.transfer.gradient_opacities, rtol=1e-7)
    np.testing.assert_array_equal(back.color_volume.values, scene.color_volume.values)
    assert isinstance(back.color_volume.grid, vr.RectilinearGrid)
    assert [getattr(l, "shadows", None) for l in back.lights] == [None, True, True, True]
    plain, plain_settings = load_usd(write_scene(tmp_path / "plain.usda", bs.scene(), bs.settings()))
    assert plain_settings.blend == "composite" and plain.crop_box is None and plain.color_volume is None
    assert not any(getattr(l, "shadows", False) for l in plain.lights)
    stage = Usd.Stage.Open(str(tmp_path / "plain.usda"))
    assert not stage.GetPrimAtPath("/Render/Settings").GetAttribute("vrwarp:render:blend").HasAuthoredValue()
    assert not stage.GetPrimAtPath("/World/Lights/DirectionalLight1").HasAPI(UsdLux.ShadowAPI)


# ----------------------------------------------------------------------------- command line


def test_cli_blend_override_and_its_error():
    from vrwarp import jobs
    from vrwarp.cli import _parser

    args = _parser().parse_args(["render", "scene.usda", "--blend", "mip"])
    assert args.blend == "mip" and "blend" in jobs.OVERRIDE_KEYS
    settings = jobs.apply_overrides(vr.RenderSettings(), {"blend": "mip"})
    assert settings.blend == "mip"
    assert jobs.apply_overrides(settings, {}).blend == "mip"  # not given: the scene's
    with pytest.raises(InputError, match=r"^--blend: expected one of composite, mip, minip, average; got 'max'"):
        jobs.apply_overrides(vr.RenderSettings(), {"blend": "max"})


def test_info_lists_the_effects(tmp_path, capsys):
    from vrwarp.cli import main

    scene = bs.scene(shadows=True, gradient_opacity=True, clip=True, color_field=True)
    path = write_scene(tmp_path / "s.usda", scene, bs.settings())
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    for needle in ("variant=64-u-t-ph-sadpPDS-sh-go-cl-cf", "shadows, gradient_opacity, clipping, color_field",
                   "clipping plane (0.8, 0.3, 0, 0.15)", "crop box  (-0.9, -1, -0.7) .. (1, 0.75, 1)",
                   "colour    field /World/Volume/color", "gradient  opacity x", "casts shadows"):
        assert needle in out, (needle, out)
    write_scene(tmp_path / "m.usda", scene, bs.settings(blend="mip"))
    assert main(["info", str(tmp_path / "m.usda")]) == 0
    out = capsys.readouterr().out
    assert "blend mip (unshaded)" in out and "variant=64-u-t-ph-ea-mip-go-cl-cf" in out


# ----------------------------------------------------------------------------- the reference's own checks


def _mip_scene(background=(0.0, 0.0, 0.0)):
    """v = x + x y / 2 - |z - 1/2| on z in [0, 1] (11 nodes): trilinear reproduces it exactly, and an
    orthographic view down -z with 5 planes samples z = 0.9, 0.7, 0.5, 0.3, 0.1 on every ray."""
    xs, zs = np.linspace(-1.0, 1.0, 9), np.linspace(0.0, 1.0, 11)
    x, y, z = np.meshgrid(xs, xs, zs, indexing="ij")
    values = x + 0.5 * x * y - np.abs(z - 0.5)
    volume = vr.Volume(values, vr.UniformGrid(origin=(-1, -1, 0), spacing=(0.25, 0.25, 0.1)))
    tf = vr.TransferFunction([-2.5, 2.5], [(0.0, 0.2, 1.0), (1.0, 0.6, 0.0)], [-2.5, 2.5], [0.05, 0.95])
    cam = vr.Camera.look_at((0.0, 0.0, 4.0), (0.0, 0.0, 0.0), projection="orthographic",
                            horizontal_aperture=27.0, vertical_aperture=27.0)  # wider than the volume
    scene = vr.Scene(volume=volume, transfer=tf, camera=cam, lights=[vr.DirectionalLight()])
    return scene, vr.RenderSettings(width=11, height=9, samples_per_ray=5, precision="float64",
                                    background=background)


@pytest.mark.parametrize("blend, offset", [("mip", 0.0), ("minip", -0.4), ("average", -0.24)])
def test_reference_blend_modes_of_a_known_field(blend, offset):
    """(a) The ray's value is x + x y / 2 plus the max / min / mean of -|z - 1/2| over the 5 sample depths."""
    scene, settings = _mip_scene(background=(0.1, 0.2, 0.3))
    settings = dataclasses.replace(settings, blend=blend)
    img = render_reference(scene, settings)
    o, _ = reference.camera_rays(scene.camera, settings.width, settings.height)
    x, y = o[..., 0], o[..., 1]
    hit = (np.abs(x) <= 1.0) & (np.abs(y) <= 1.0)
    assert hit.any() and (~hit).any()
    v = x + 0.5 * x * y + offset
    a = np.interp(v, [-2.5, 2.5], [0.05, 0.95])
    c = np.stack([np.interp(v, [-2.5, 2.5], [lo, hi]) for lo, hi in ((0.0, 1.0), (0.2, 0.6), (1.0, 0.0))], axis=-1)
    want = c * a[..., None] + (1.0 - a[..., None]) * np.array([0.1, 0.2, 0.3])
    np.testing.assert_allclose(img[hit][:, 3], a[hit], atol=1e-12)
    np.testing.assert_allclose(img[hit][:, :3], want[hit], atol=1e-12)
    np.testing.assert_array_equal(img[~hit], np.broadcast_to([0.1, 0.2, 0.3, 0.0], img[~hit].shape))


def test_reference_blend_mode_is_unshaded_and_ignores_termination_and_compositing():
    scene, settings = _mip_scene()
    mip = dataclasses.replace(settings, blend="mip")
    img = render_reference(scene, mip)
    np.testing.assert_array_equal(img, render_reference(scene.replace(lights=[]), mip))
    for other in (dict(early_termination=0.9), dict(compositing="paper"), dict(compositing="preintegrated")):
        np.testing.assert_array_equal(img, render_reference(scene, dataclasses.replace(mip, **other)))


def _slab_volume(world_from_grid):
    """v = 0 up to z = 1, 1 from z = 2, linear between (trilinear); with a constant TF whose knot is at
    v = 1/2, the matter is exactly the homogeneous slab z >= 1.5 (local), of opacity A0."""
    zs = np.arange(5.0)
    values = np.broadcast_to(np.clip(zs - 1.0, 0.0, 1.0), (9, 9, 5)).copy()
    grid = vr.UniformGrid(origin=(-4.0, -4.0, 0.0), spacing=(1.0, 1.0, 1.0))
    return vr.Volume(values, grid, world_from_grid=world_from_grid)


SLAB_A0 = 0.3


def test_reference_shadow_of_a_homogeneous_slab():
    """(b) A sample below the slab, lit from above: T = exp(-tau * chord), to the marcher's step error
    (a jump in the opacity inside one step: at most tau * step)."""
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = 2.0 * rot, (1.0, -2.0, 3.0)  # world lengths are twice the local ones
    volume = _slab_volume(m)
    tf = vr.TransferFunction([0.0], [(1, 1, 1)], [0.0, 0.5], [0.0, SLAB_A0], interpolation="constant",
                             unit_distance=0.5)
    axes = reference.grid_axes(volume.grid, volume.shape)
    p_local = np.array([[0.3, -0.2, 0.5], [-1.0, 1.0, 0.25]])
    p_world = p_local @ m[:3, :3].T + m[:3, 3]
    d_local = np.array([0.3, 0.2, -1.0])  # travelling down, tilted; it exits through the top face z = 4
    cos_t = 1.0 / np.linalg.norm(d_local)
    light = vr.DirectionalLight(direction=tuple(m[:3, :3] @ d_local), shadows=True)
    tau_local = -math.log(1.0 - SLAB_A0) / 0.5  # per local length (unit distance 0.5)
    got = shadow_transmittance(volume.values.astype(float), axes, m, tf, 0.5, light, p_world)
    chord_local = (4.0 - 1.5) / cos_t
    step_local = reference.SHADOW_STEP_FRACTION * 1.0
    np.testing.assert_allclose(got, math.exp(-tau_local * chord_local), rtol=tau_local * step_local)
    # a point light inside the slab: the segment stops at the light
    light_local = np.array([0.3, -0.2, 0.5]) + 2.5 * np.array([0.1, -0.1, 1.0])
    point = vr.PointLight(position=tuple(m[:3, :3] @ light_local + m[:3, 3]), shadows=True)
    got = shadow_transmittance(volume.values.astype(float), axes, m, tf, 0.5, point, p_world[:1])
    chord_local = (light_local[2] - 1.5) * np.linalg.norm([0.1, -0.1, 1.0])
    np.testing.assert_allclose(got, math.exp(-tau_local * chord_local), rtol=tau_local * step_local)
    # above the slab's top, toward the light: nothing in the way; at the light itself: 1
    top = np.array([[0.0, 0.0, 4.0]]) @ m[:3, :3].T + m[:3, 3]
    assert shadow_transmittance(volume.values.astype(float), axes, m, tf, 0.5, light, top)[0] == pytest.approx(1.0)
    at_light = shadow_transmittance(volume.values.astype(float), axes, m, tf, 0.5, point, [point.position])
    assert at_light[0] == 1.0


def test_reference_shadows_darken_only_the_shadowed_lights():
    scene, settings = bs.scene("uniform", "orthographic"), bs.settings()
    plain = render_reference(scene, settings)
    shadowed = render_reference(bs.scene("uniform", "orthographic", shadows=True), settings)
    assert np.all(shadowed[..., :3] <= plain[..., :3] + ROUNDING_F64) and np.any(shadowed < plain - 1e-3)
    np.testing.assert_array_equal(shadowed[..., 3], plain[..., 3])  # shadows change light, not opacity
    ambient = render_reference(scene.replace(lights=scene.lights[:1]), settings)  # never shadowed
    assert np.all(shadowed[..., :3] >= ambient[..., :3] - ROUNDING_F64)


def test_reference_shadow_step_error_is_below_the_render_tolerance(monkeypatch):
    """The brute-force shadow rays (the accuracy measure of the transmittance volume, tests/test_beyond_render.py)
    are converged: halving the marcher's step changes a shadowed image by a fraction of the float64 tolerance."""
    from test_beyond_render import TOL_F64

    monkeypatch.setattr(reference, "SHADOW_METHOD", "rays")
    scene = bs.scene("uniform", "perspective", shadows=True, gradient_opacity=True, clip=True, color_field=True)
    settings = bs.settings()
    coarse = render_reference(scene, settings)
    monkeypatch.setattr(reference, "SHADOW_STEP_FRACTION", reference.SHADOW_STEP_FRACTION / 2.0)
    fine = render_reference(scene, settings)
    change = float(np.max(np.abs(coarse - fine)))
    assert 0.0 < change < TOL_F64 / 4.0, change  # second order: the coarse error is about 4/3 of the change


def test_reference_gradient_opacity_of_one_is_the_plain_image():
    """(c)"""
    settings = bs.settings()
    plain = bs.scene()
    one = plain.replace(transfer=dataclasses.replace(plain.transfer, gradient_opacity_positions=[0.3],
                                                     gradient_opacities=[1.0]))
    np.testing.assert_array_equal(render_reference(one, settings), render_reference(plain, settings))
    two = plain.replace(transfer=dataclasses.replace(plain.transfer, gradient_opacity_positions=[0.0, 2.0],
                                                     gradient_opacities=[1.0, 1.0]))
    np.testing.assert_allclose(render_reference(two, settings), render_reference(plain, settings),
                               atol=TWO_KNOT_ONES * 10)
    low = plain.replace(transfer=dataclasses.replace(plain.transfer, gradient_opacity_positions=[0.0],
                                                     gradient_opacities=[0.5]))
    assert render_reference(low, settings)[..., 3].max() < render_reference(plain, settings)[..., 3].max()


@pytest.mark.parametrize("blend", ["composite", "mip"])
def test_reference_clipping_that_cuts_nothing_or_everything(blend):
    """(d) camera space looks down -Z: -z > 0 holds for everything in front of the camera."""
    settings = bs.settings(blend=blend, background=(0.1, 0.2, 0.3))
    plain = bs.scene()
    want = render_reference(plain, settings)
    nothing = plain.replace(camera=bs.camera(clipping_planes=[(0.0, 0.0, -1.0, 0.0)]),
                            crop_box=((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0)))  # the closed domain box itself
    np.testing.assert_array_equal(render_reference(nothing, settings), want)
    everything = plain.replace(camera=bs.camera(clipping_planes=[(0.0, 0.0, 1.0, 0.0)]))
    background = np.broadcast_to([0.1, 0.2, 0.3, 0.0], want.shape)
    np.testing.assert_array_equal(render_reference(everything, settings), background)
    outside = plain.replace(crop_box=((2.0, 2.0, 2.0), (3.0, 3.0, 3.0)))
    np.testing.assert_array_equal(render_reference(outside, settings), background)
    assert want[..., 3].max() > 0.5


def test_reference_clipping_plane_equals_the_crop_box_it_describes():
    """An axis-aligned orthographic camera: the camera-space plane x_cam >= c - eye_x is the crop box x >= c;
    two code paths (camera space, grid-local space) give the same image."""
    scene = bs.scene()
    cam = vr.Camera.look_at((0.3, 0.2, 5.0), (0.3, 0.2, 0.0), projection="orthographic",
                            horizontal_aperture=25.0, vertical_aperture=25.0)
    settings = bs.settings(width=15, height=13)
    cut = 0.137
    by_plane = render_reference(scene.replace(camera=dataclasses.replace(cam, clipping_planes=[(1, 0, 0, 0.3 - cut)])),
                                settings)
    by_box = render_reference(scene.replace(camera=cam, crop_box=((cut, -1, -1), (1, 1, 1))), settings)
    np.testing.assert_allclose(by_plane, by_box, atol=ROUNDING_F64)
    assert 0 < np.count_nonzero(by_plane[..., 3]) < np.count_nonzero(render_reference(scene.replace(camera=cam),
                                                                                         settings)[..., 3])


@pytest.mark.parametrize("blend", ["composite", "mip", "average"])
def test_reference_color_volume_equal_to_the_volume_is_the_plain_image(blend):
    """(e)"""
    settings = bs.settings(blend=blend)
    plain = bs.scene()
    same = plain.replace(color_volume=plain.volume)
    copy = plain.replace(color_volume=vr.Volume(plain.volume.values.copy(), plain.volume.grid))
    want = render_reference(plain, settings)
    np.testing.assert_array_equal(render_reference(same, settings), want)
    np.testing.assert_array_equal(render_reference(copy, settings), want)
    other = render_reference(bs.scene(color_field=True), settings)
    assert np.abs(other - want)[..., :3].max() > 1e-2
    np.testing.assert_array_equal(other[..., 3], want[..., 3])  # the colour field changes no opacity


def test_reference_refuses_preintegrated_with_gradient_opacity():
    with pytest.raises(ValueError, match="pre-integrated"):
        render_reference(bs.scene(gradient_opacity=True), bs.settings(compositing="preintegrated"))
