"""A Scene and its RenderSettings written as a USD stage that ``load_usd`` reads back as the same
scene (up to USD's float32 attributes): the quick look's way into USD (``vrwarp render FILE
--save-usd scene.usda``), to be edited and animated from there.

The values are written beside the stage as an ``.npy`` (the field asset's ``filePath``), except for
a NetCDF, Zarr or NIfTI file (:class:`FieldFile`), which the field asset reads in place with its
variable and time step: no copy of a big file, and ``vrwarp:timeIndex`` can be animated. Lights are
written with ``inputs:normalize = true`` and exposure 0, so their ``intensity`` is their E.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdRender, UsdVol

from ..errors import SceneFileError
from ..scene import AmbientLight, DirectionalLight, PointLight, Scene, SpotLight
from ..settings import RenderSettings

F, D, I = Sdf.ValueTypeNames.Float, Sdf.ValueTypeNames.Double, Sdf.ValueTypeNames.Int


def _matrix(m: np.ndarray) -> Gf.Matrix4d:
    """A 4x4 column-vector matrix as USD's row-vector Gf.Matrix4d."""
    return Gf.Matrix4d(*np.asarray(m, dtype=np.float64).T.reshape(-1).tolist())


def _set_transform(prim, world_from_local: np.ndarray) -> None:
    UsdGeom.Xformable(prim).AddTransformOp(UsdGeom.XformOp.PrecisionDouble).Set(_matrix(world_from_local))


def _facing(minus_z, position=(0.0, 0.0, 0.0)) -> np.ndarray:
    """A rigid transform whose local -Z points along ``minus_z`` (a light's direction or axis)."""
    z = -np.asarray(minus_z, dtype=np.float64)
    z /= np.linalg.norm(z)
    helper = np.array([0.0, 1.0, 0.0]) if abs(z[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, np.cross(z, x), z, position
    return m


@dataclass(frozen=True)
class FieldFile:
    """A data file the field asset reads in place instead of an ``.npy`` copy of the values.

    ``scene.volume`` must be the Volume its reader returns for ``variable`` and ``time_index`` (the
    quick look's): the file defines grid and placement, so the Volume prim gets no transform.
    """

    path: Path            # the data file (a Zarr store: its folder)
    format: str           # vrwarp:fileFormat: netcdf, zarr or nifti
    variable: str = ""    # fieldName: the NetCDF / Zarr variable ('' = the file's only volume)
    time_index: int = -1  # vrwarp:timeIndex (< 0: the reader's default)


def write_scene(path, scene: Scene, settings: RenderSettings, data_name: str | None = None,
                source: FieldFile | None = None) -> Path:
    """Write ``scene`` with ``settings`` as a stage at ``path`` and its values as ``data_name`` (an
    ``.npy`` beside it; default: the stage's stem + ``.npy``), or, with ``source``, a field asset that
    reads that file (its path relative to the stage's folder). Returns the stage's path."""
    path = Path(path)
    if path.suffix.lower() not in (".usda", ".usd", ".usdc"):
        raise SceneFileError(f"--save-usd {path}: expected a .usda, .usd or .usdc name")
    data = path.with_name(data_name or f"{path.stem}.npy")
    color_data = data.with_name(f"{data.stem}_color.npy") if scene.color_volume is not None else None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        if source is None:
            np.save(data, np.asarray(scene.volume.host_values()), allow_pickle=False)
        if color_data is not None:
            np.save(color_data, np.asarray(scene.color_volume.host_values()), allow_pickle=False)
        stage = Usd.Stage.CreateNew(str(path))
    except Exception as exc:  # noqa: BLE001 - OSError or USD's Tf errors: one message naming the file
        raise SceneFileError(f"{path}: cannot write the USD scene: {exc}") from None
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(1)
    stage.SetTimeCodesPerSecond(24)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/World").GetPrim())
    _camera(stage, scene)
    _lights(stage, scene)
    _volume(stage, scene, settings, data.name, source, path.parent)
    if color_data is not None:
        _color_field(stage, scene, color_data.name)
    _settings(stage, settings)
    stage.GetRootLayer().Save()
    return path


def _camera(stage, scene: Scene) -> None:
    c = scene.camera
    cam = UsdGeom.Camera.Define(stage, "/World/Camera")
    cam.GetProjectionAttr().Set(c.projection)
    cam.GetFocalLengthAttr().Set(float(c.focal_length))
    cam.GetHorizontalApertureAttr().Set(float(c.horizontal_aperture))
    cam.GetVerticalApertureAttr().Set(float(c.vertical_aperture))
    cam.GetHorizontalApertureOffsetAttr().Set(float(c.horizontal_aperture_offset))
    cam.GetVerticalApertureOffsetAttr().Set(float(c.vertical_aperture_offset))
    cam.GetClippingRangeAttr().Set(Gf.Vec2f(*(float(v) for v in c.clipping_range)))
    if c.exposure_scale != 1.0:
        cam.GetExposureAttr().Set(float(math.log2(c.exposure_scale)))
    if c.clipping_planes:  # camera space, as UsdGeom has them
        cam.GetClippingPlanesAttr().Set([Gf.Vec4f(*plane) for plane in c.clipping_planes])
    _set_transform(cam.GetPrim(), c.world_from_camera)


def _light_common(light, color, intensity, diffuse=None, specular=None) -> None:
    light.CreateColorAttr(Gf.Vec3f(*(float(v) for v in color)))
    light.CreateIntensityAttr(float(intensity))
    light.CreateNormalizeAttr(True)
    if diffuse is not None:
        light.CreateDiffuseAttr(float(diffuse))
        light.CreateSpecularAttr(float(specular))


def _lights(stage, scene: Scene) -> None:
    UsdGeom.Scope.Define(stage, "/World/Lights")
    for i, light in enumerate(scene.lights):
        where = f"/World/Lights/{type(light).__name__}{i}"
        if isinstance(light, AmbientLight):
            _light_common(UsdLux.DomeLight.Define(stage, where), light.color, light.intensity)
            continue
        _light(stage, where, light)
        if light.shadows:  # ShadowAPI applied means on (its enable falls back to true); authored for clarity
            UsdLux.ShadowAPI.Apply(stage.GetPrimAtPath(where)).CreateShadowEnableAttr(True)


def _light(stage, where: str, light) -> None:
    """A directional, point or spot light at ``where``."""
    if isinstance(light, DirectionalLight):
        d = UsdLux.DistantLight.Define(stage, where)
        d.CreateAngleAttr(0.0)
        _light_common(d, light.color, light.intensity, light.diffuse, light.specular)
        _set_transform(d.GetPrim(), _facing(light.direction))
        return
    if not isinstance(light, PointLight):  # pragma: no cover - the four kinds are all there is
        raise SceneFileError(f"--save-usd: cannot write a {type(light).__name__}")
    s = UsdLux.SphereLight.Define(stage, where)
    s.CreateRadiusAttr(float(light.radius))
    s.CreateTreatAsPointAttr(light.radius == 0.0)
    _light_common(s, light.color, light.intensity, light.diffuse, light.specular)
    axis = light.axis if isinstance(light, SpotLight) else (0.0, 0.0, -1.0)
    _set_transform(s.GetPrim(), _facing(axis, light.position))
    if isinstance(light, SpotLight):
        shaping = UsdLux.ShapingAPI.Apply(s.GetPrim())
        shaping.CreateShapingConeAngleAttr(float(light.cone_angle))
        shaping.CreateShapingConeSoftnessAttr(float(light.softness))
        shaping.CreateShapingFocusAttr(float(light.focus))
        shaping.CreateShapingFocusTintAttr(Gf.Vec3f(*(float(v) for v in light.focus_tint)))


def _attr(prim, name, type_name, value, uniform: bool = False):
    variability = Sdf.VariabilityUniform if uniform else Sdf.VariabilityVarying
    prim.CreateAttribute(name, type_name, custom=False, variability=variability).Set(value)


def _volume(stage, scene: Scene, settings: RenderSettings, data_file: str, source=None, folder=None) -> None:
    vol = UsdVol.Volume.Define(stage, "/World/Volume")
    prim = vol.GetPrim()
    prim.AddAppliedSchema("VrwarpVolumeRenderAPI")
    _set_transform(prim, np.eye(4) if source is not None else scene.volume.world_from_grid)
    field = stage.DefinePrim("/World/Volume/density", "VrwarpArrayFieldAsset")
    vol.CreateFieldRelationship("density", field.GetPath())
    tf, mat, v = scene.transfer, scene.material, scene.volume
    _attr(prim, "vrwarp:scalarField", Sdf.ValueTypeNames.Token, "density", uniform=True)
    _attr(prim, "vrwarp:transfer:colorPositions", Sdf.ValueTypeNames.FloatArray, tf.color_positions.tolist())
    _attr(prim, "vrwarp:transfer:colors", Sdf.ValueTypeNames.Color3fArray, [Gf.Vec3f(*c) for c in tf.colors.tolist()])
    _attr(prim, "vrwarp:transfer:opacityPositions", Sdf.ValueTypeNames.FloatArray, tf.opacity_positions.tolist())
    _attr(prim, "vrwarp:transfer:opacities", Sdf.ValueTypeNames.FloatArray, tf.opacities.tolist())
    _attr(prim, "vrwarp:transfer:interpolation", Sdf.ValueTypeNames.Token, tf.interpolation, uniform=True)
    _attr(prim, "vrwarp:transfer:scale", Sdf.ValueTypeNames.Token, tf.scale, uniform=True)
    if tf.unit_distance is not None:
        _attr(prim, "vrwarp:transfer:opacityUnitDistance", F, float(tf.unit_distance))
    _beyond(prim, scene)
    _attr(prim, "vrwarp:shading:enable", Sdf.ValueTypeNames.Bool, bool(mat.shading))
    for name in ("ka", "kd", "ks", "shininess"):
        _attr(prim, f"vrwarp:shading:{name}", F, float(getattr(mat, name)))
    if settings.sampling_distance is not None:
        _attr(prim, "vrwarp:render:samplingDistance", F, float(settings.sampling_distance))
    if source is not None:
        _field_file(field, source, folder)
        return
    _npy_field(field, v, data_file)


def _beyond(prim, scene: Scene) -> None:
    """The Volume's attributes of the effects beyond the paper (rendering model §13), where present."""
    tf = scene.transfer
    if tf.has_gradient_opacity:
        _attr(prim, "vrwarp:transfer:gradientOpacityPositions", Sdf.ValueTypeNames.FloatArray,
              tf.gradient_opacity_positions.tolist())
        _attr(prim, "vrwarp:transfer:gradientOpacities", Sdf.ValueTypeNames.FloatArray, tf.gradient_opacities.tolist())
    if scene.crop_box is not None:
        _attr(prim, "vrwarp:cropBox", Sdf.ValueTypeNames.Float3Array, [Gf.Vec3f(*c) for c in scene.crop_box])


def _color_field(stage, scene: Scene, data_file: str) -> None:
    """The colour field (SPEC 11.7): a second field prim on the same grid, named by vrwarp:transfer:colorField."""
    vol = UsdVol.Volume(stage.GetPrimAtPath("/World/Volume"))
    field = stage.DefinePrim("/World/Volume/color", "VrwarpArrayFieldAsset")
    vol.CreateFieldRelationship("color", field.GetPath())
    _attr(vol.GetPrim(), "vrwarp:transfer:colorField", Sdf.ValueTypeNames.Token, "color", uniform=True)
    _npy_field(field, scene.color_volume, data_file)


def _npy_field(field, v, data_file: str) -> None:
    """A field prim reading ``data_file`` (an .npy beside the stage) on the grid of Volume ``v``."""
    field.CreateAttribute("filePath", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath(data_file))
    _attr(field, "vrwarp:fileFormat", Sdf.ValueTypeNames.Token, "npy", uniform=True)
    _attr(field, "vrwarp:dimensions", Sdf.ValueTypeNames.Int3, Gf.Vec3i(*v.shape))
    g = v.grid
    if g.kind.value == "uniform":
        _attr(field, "vrwarp:grid:type", Sdf.ValueTypeNames.Token, "uniform", uniform=True)
        _attr(field, "vrwarp:grid:origin", Sdf.ValueTypeNames.Double3, Gf.Vec3d(*g.origin))
        _attr(field, "vrwarp:grid:spacing", Sdf.ValueTypeNames.Double3, Gf.Vec3d(*g.spacing))
    else:
        _attr(field, "vrwarp:grid:type", Sdf.ValueTypeNames.Token, "rectilinear", uniform=True)
        for axis in "xyz":
            _attr(field, f"vrwarp:grid:{axis}Coords", Sdf.ValueTypeNames.DoubleArray, getattr(g, axis).tolist())


def _field_file(field, source: FieldFile, folder: Path) -> None:
    """The field asset of a file read in place: path, format, variable, time step; no grid attributes
    (the file defines the grid, and the reader would warn that they are ignored)."""
    target = Path(source.path).resolve()
    try:
        asset = Path(os.path.relpath(target, Path(folder).resolve())).as_posix()
    except ValueError:  # another drive (Windows): keep it absolute
        asset = target.as_posix()
    field.CreateAttribute("filePath", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath(asset))
    _attr(field, "vrwarp:fileFormat", Sdf.ValueTypeNames.Token, source.format, uniform=True)
    if source.variable:
        _attr(field, "fieldName", Sdf.ValueTypeNames.Token, source.variable)
    if source.time_index >= 0:
        _attr(field, "vrwarp:timeIndex", I, int(source.time_index))


def _settings(stage, settings: RenderSettings) -> None:
    UsdGeom.Scope.Define(stage, "/Render")
    rs = UsdRender.Settings.Define(stage, "/Render/Settings")
    prim = rs.GetPrim()
    prim.AddAppliedSchema("VrwarpRenderSettingsAPI")
    rs.CreateCameraRel().SetTargets(["/World/Camera"])
    rs.CreateResolutionAttr(Gf.Vec2i(settings.width, settings.height))
    stage.SetMetadata("renderSettingsPrimPath", "/Render/Settings")
    _attr(prim, "vrwarp:render:samplesPerRay", I, int(settings.samples_per_ray or 0))
    _attr(prim, "vrwarp:render:compositing", Sdf.ValueTypeNames.Token, settings.compositing, uniform=True)
    _attr(prim, "vrwarp:render:earlyTermination", F, float(settings.early_termination))
    _attr(prim, "vrwarp:render:precision", Sdf.ValueTypeNames.Token, settings.precision, uniform=True)
    _attr(prim, "vrwarp:render:background", Sdf.ValueTypeNames.Color3f, Gf.Vec3f(*settings.background))
    if settings.jitter:
        _attr(prim, "vrwarp:render:jitter", Sdf.ValueTypeNames.Bool, True, uniform=True)
    if settings.blend != "composite":
        _attr(prim, "vrwarp:render:blend", Sdf.ValueTypeNames.Token, settings.blend, uniform=True)
    if settings.preintegration != "ends":
        _attr(prim, "vrwarp:render:preintegration", Sdf.ValueTypeNames.Token, settings.preintegration, uniform=True)
    if settings.shading != "exact":
        _attr(prim, "vrwarp:render:shading", Sdf.ValueTypeNames.Token, settings.shading, uniform=True)
    if settings.transfer_table is not None:
        _attr(prim, "vrwarp:render:transferTable", I, int(settings.transfer_table), uniform=True)
    if settings.gradient_storage != "exact":
        _attr(prim, "vrwarp:render:gradientStorage", Sdf.ValueTypeNames.Token, settings.gradient_storage, uniform=True)
    product = UsdRender.Product.Define(stage, "/Render/Settings/Product")
    product.CreateProductNameAttr(f"{Path(stage.GetRootLayer().realPath).stem}.png")
    rs.CreateProductsRel().SetTargets([product.GetPath()])
