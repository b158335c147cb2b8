"""Opening a stage, finding its prims, the static checks, frames: the :class:`UsdScene` facade and :func:`load_usd`.

What is static over the frames (which RenderSettings, camera, Volume, field and light prims; the
warnings for what is authored but not rendered) is found once, when the stage is opened; each
:meth:`UsdScene.frame` then converts the prims at that time code (:mod:`.convert`, :mod:`.volume`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pxr import Tf, Usd, UsdGeom, UsdLux, UsdRender, UsdVol

from ..errors import InputError, SceneFileError, VrwarpError
from ..scene import Camera, Scene
from ..settings import RenderSettings
from . import convert
from .attrs import FIELD_TYPE, MALFORMED, OPENVDB_TYPE, SETTINGS_API, VOLUME_API, Attrs, detail, first_line, name_problem
from .layers import check_layers, usd_stderr_dropped
from .volume import FieldReader


@dataclass(frozen=True)
class LightInfo:
    """A light prim as the reader classified it (static over the frames)."""

    path: str
    kind: str            # ambient | directional | point | spot | skipped
    usd_type: str
    linked: bool         # collection:lightLink includes the volume


def _is_integral(frame) -> bool:
    try:
        return float(frame) == math.floor(float(frame)) and math.isfinite(float(frame))
    except (TypeError, ValueError):
        return False


DEFAULT_CAMERA = "(no camera: a view framing the volume)"


class UsdScene:
    """A USD stage opened once; ``frame(f)`` gives that frame's ``(Scene, RenderSettings)``.

    Attributes useful to callers: ``path``, ``frames`` (a ``range`` of the integer time
    codes from the stage's start to end), ``fps`` (timeCodesPerSecond),
    ``camera_path``, ``settings_path`` (or None), ``volume_path``,
    ``field_path``, ``lights`` (:class:`LightInfo` per light prim) and
    ``stats`` (``data_reads``: how many times a data file was actually read).
    """

    def __init__(self, path):
        self.path = Path(path)
        self.name = str(path)
        if not self.path.exists():
            raise SceneFileError(f"{self.name}: scene file not found")
        self._layer_warnings, layers = check_layers(self.path)  # before USD can block on a FIFO
        try:
            with usd_stderr_dropped(bool(self._layer_warnings)):
                self.stage = Usd.Stage.Open(layers[0])  # the layers checked, not parsed again
        except Tf.ErrorException as exc:
            raise SceneFileError(f"{self.name}: cannot open the USD stage: {first_line(exc)}") from None
        if self.stage is None:
            raise SceneFileError(f"{self.name}: cannot open the USD stage")
        try:
            self._setup()
        except VrwarpError:
            raise
        except MALFORMED as exc:
            raise SceneFileError(f"{self.name}: malformed value in the scene: {detail(exc)}") from None

    @classmethod
    def from_stage(cls, stage, name: str | None = None) -> "UsdScene":
        """Wrap an already open stage (e.g. ``Usd.Stage.CreateInMemory()`` in tests)."""
        self = cls.__new__(cls)
        self.stage = stage
        layer = stage.GetRootLayer()
        self.name = name or (layer.realPath or layer.identifier)
        self.path = Path(layer.realPath) if layer.realPath else None
        self._setup()
        return self

    def _setup(self) -> None:
        """Everything static over the frames: time range, prims, warnings."""
        self.attrs = at = Attrs(self.name)
        stage = self.stage
        for text in getattr(self, "_layer_warnings", ()):
            at.warn(text)
        self.frames = _frame_range(self.name, stage)
        self.fps = float(stage.GetTimeCodesPerSecond())
        if not (math.isfinite(self.fps) and self.fps > 0):
            raise SceneFileError(f"{self.name}: timeCodesPerSecond = {self.fps!r}; expected a finite number > 0",
                                 field="timeCodesPerSecond")
        self.has_time_range = bool(stage.HasAuthoredTimeCodeRange())
        prims = list(stage.Traverse())
        self.settings_prim = find_settings(at, stage, prims)
        self.settings_path = str(self.settings_prim.GetPath()) if self.settings_prim else None
        self.camera_prim = find_camera(at, stage, prims, self.settings_prim)
        self.camera_path = str(self.camera_prim.GetPath()) if self.camera_prim else DEFAULT_CAMERA
        if self.camera_prim:
            check_camera(at, self.camera_prim)
        self.product_prim = check_settings(at, stage, self.settings_prim) if self.settings_prim else None
        self.volume_prim, self.field_prim, self.has_render_api = find_volume(at, stage, prims)
        self.volume_path, self.field_path = str(self.volume_prim.GetPath()), str(self.field_prim.GetPath())
        self.lights = find_lights(at, prims, self.volume_prim.GetPath())
        check_names(at, prims)  # after the checks that can refuse the stage: a refusal is one line
        self.field = FieldReader(at, self.volume_prim, self.field_prim)
        self.stats = self.field.stats
        self.color_field_prim = find_color_field(at, stage, self.volume_prim, self.field_prim)
        self.color_field_path = str(self.color_field_prim.GetPath()) if self.color_field_prim else None
        self.color_field = None
        if self.color_field_prim is not None:  # its reads count in the same stats
            self.color_field = FieldReader(at, self.volume_prim, self.color_field_prim)
            self.color_field.stats = self.stats

    def warn(self, message: str) -> None:
        """Issue a UsdSceneWarning once per stage."""
        self.attrs.warn(message)

    def error(self, prim, attr: str | None, message: str) -> SceneFileError:
        return self.attrs.error(prim, attr, message)

    # ------------------------------------------------------------------ per frame

    def time(self, frame) -> "Usd.TimeCode":
        if not _is_integral(frame):
            raise InputError(f"frame: expected an integer time code, got {frame!r}", field="frame")
        return Usd.TimeCode(float(frame))

    def frame(self, frame=None) -> tuple[Scene, RenderSettings]:
        """The scene and render settings at integer frame ``frame`` (default: the stage's start).

        Anything malformed raises SceneFileError: USD's own errors (a value of the wrong type
        for an xformOp, say) and numeric conversions of values such as inf are wrapped too.
        """
        try:
            return self._frame(frame)
        except VrwarpError:
            raise
        except MALFORMED as exc:
            raise SceneFileError(f"{self.name}: frame {frame}: malformed value in the scene: {detail(exc)}") from None

    def _frame(self, frame=None) -> tuple[Scene, RenderSettings]:
        t = self.time(self.frames[0] if frame is None else frame)
        if self.has_time_range and int(t.GetValue()) not in self.frames:
            raise InputError(f"frame: {frame!r} is outside the scene's frame range {self.frames[0]}-{self.frames[-1]} "
                             f"({self.name})", field="frame")
        at = self.attrs
        volume, _ = self.field.volume(t)
        transfer = convert.transfer_function(at, self.volume_prim, t, volume)
        material = convert.material(at, self.volume_prim, t)
        report = self._light_report(t)
        lights = tuple(light for _, status, light in report if status == "on")
        if not getattr(self, "_balance_checked", False):  # once per stage, at the first frame read
            self._balance_checked = True
            check_balance(at, report, volume.corners_world().mean(axis=0))
        settings = convert.render_settings(at, self.settings_prim, self.volume_prim, t)
        if self.camera_prim:
            camera = convert.camera(at, self.camera_prim, t)
        else:  # no camera in the stage: a view that frames the volume, at the image's aspect
            camera = Camera.frame(volume, aspect=settings.width / settings.height)
        crop = convert.crop_box(at, self.volume_prim, t)
        color_volume = self._color_volume(t, volume)
        try:
            scene = Scene(volume=volume, transfer=transfer, camera=camera, material=material, lights=lights,
                          crop_box=crop, color_volume=color_volume)
        except InputError as exc:
            if exc.field in ("Scene.crop_box", "Scene.color_volume"):  # said of the Volume's attribute
                raise at.input_error(exc, self.volume_prim) from None
            raise SceneFileError(f"{self.name}: {exc}", field=exc.field) from None
        return scene, settings

    def _color_volume(self, t, volume):
        """The colour field's Volume at t (SPEC 11.7): None without one, the volume itself when it is the
        scalar field's."""
        if self.color_field is not None:
            return self.color_field.volume(t)[0]
        authored = self.attrs.string(self.volume_prim, "vrwarp:transfer:colorField", None)
        return volume if authored else None

    def light_report(self, frame=None) -> list:
        """Per light prim at the frame: (LightInfo, status, light or None); status is 'on',
        'skipped' (unsupported type), 'unlinked' (light linking excludes the volume) or 'invisible'."""
        return self._light_report(self.time(frame if frame is not None else self.frames[0]))

    def _light_report(self, t) -> list:
        out = []
        for info in self.lights:
            if info.kind == "skipped":
                out.append((info, "skipped", None))
            elif not info.linked:
                out.append((info, "unlinked", None))
            else:
                prim = self.stage.GetPrimAtPath(info.path)
                if UsdGeom.Imageable(prim).ComputeVisibility(t) == UsdGeom.Tokens.invisible:
                    out.append((info, "invisible", None))
                else:
                    out.append((info, "on", convert.light(self.attrs, prim, info.kind, t)))
        return out

    def product_name(self, frame=None) -> str:
        """The RenderProduct's productName at the frame (default: '<scene stem>.exr')."""
        if self.product_prim is not None:
            t = self.time(frame if frame is not None else self.frames[0])
            name = UsdRender.Product(self.product_prim).GetProductNameAttr().Get(t)
            if name:
                return str(name)
        stem = Path(self.name).stem if self.name else "frame"
        return f"{stem or 'frame'}.exr"

    def data_file(self, frame=None) -> str:
        """The resolved data file path at the frame (for reports)."""
        return self.field.source(self.time(frame if frame is not None else self.frames[0])).file

    def animated_attributes(self) -> list[str]:
        """'prim.attribute' for every attribute with more than one time sample (what animates)."""
        out = []
        for prim in self.stage.Traverse():
            for attr in prim.GetAttributes():
                if attr.GetNumTimeSamples() > 1:
                    out.append(f"{prim.GetPath()}.{attr.GetName()}")
        return out


def _frame_range(name: str, stage) -> range:
    """The stage's integer frames, start..end (a range: a huge one costs nothing until used)."""
    start, end = stage.GetStartTimeCode(), stage.GetEndTimeCode()
    if not (math.isfinite(start) and math.isfinite(end)):
        raise SceneFileError(f"{name}: startTimeCode {start!r} .. endTimeCode {end!r}: expected finite time codes",
                             field="startTimeCode")
    first, last = math.ceil(start), math.floor(end)
    return range(first, last + 1) if last >= first else range(math.floor(start), math.floor(start) + 1)


def load_usd(path, frame=None) -> tuple[Scene, RenderSettings]:
    """Read a USD scene at an integer frame (default: the stage's start time code) -> (Scene, RenderSettings)."""
    return UsdScene(path).frame(frame)


# ----------------------------------------------------------------------------- discovery and static checks


def _schema_of(prim) -> str | None:
    """Which of vrwarp's schemas a prim's vrwarp: attributes belong to (None: vrwarp reads none there)."""
    if prim.IsA(UsdRender.Settings):
        return SETTINGS_API
    if prim.IsA(UsdVol.Volume):
        return VOLUME_API
    if prim.GetTypeName() in (FIELD_TYPE, OPENVDB_TYPE):
        return FIELD_TYPE
    return None


def check_names(at: Attrs, prims) -> None:
    """A warning for every authored vrwarp: attribute the schema does not define on its prim's kind
    (a typo: with the nearest valid name; a name of another prim kind: where it belongs)."""
    for prim in prims:
        names = [a.GetName() for a in prim.GetAuthoredAttributes() if a.GetName().startswith("vrwarp:")]
        if not names:
            continue
        schema = _schema_of(prim)
        for name in names:
            problem = name_problem(name, schema, prim.GetTypeName())
            if problem is not None:
                at.warn(f"{prim.GetPath()}.{name} {problem}")


def find_settings(at: Attrs, stage, prims):
    """The RenderSettings prim: stage metadata renderSettingsPrimPath, else the first one, else None."""
    path = stage.GetMetadata("renderSettingsPrimPath") if stage.HasMetadata("renderSettingsPrimPath") else ""
    if path:
        prim = stage.GetPrimAtPath(path)
        if not prim or not prim.IsA(UsdRender.Settings):
            raise SceneFileError(f"{at.name}: stage metadata renderSettingsPrimPath = {path!r}: "
                                 f"expected the path of a RenderSettings prim")
        return prim
    found = [p for p in prims if p.IsA(UsdRender.Settings)]
    if len(found) > 1:
        at.warn(f"several RenderSettings prims and no renderSettingsPrimPath; using {found[0].GetPath()}")
    return found[0] if found else None


def find_camera(at: Attrs, stage, prims, settings):
    """The settings' camera target, else the first Camera prim."""
    cameras = [p for p in prims if p.IsA(UsdGeom.Camera)]
    camera = None
    if settings is not None:
        targets = UsdRender.Settings(settings).GetCameraRel().GetForwardedTargets()
        if targets:
            camera = stage.GetPrimAtPath(targets[0])
            if not camera or not camera.IsA(UsdGeom.Camera):
                raise at.error(settings, "camera", f"target {targets[0]} is not a Camera prim")
            if len(targets) > 1:
                at.warn(f"{settings.GetPath()}.camera has {len(targets)} targets; using {targets[0]}")
        elif cameras:
            camera = cameras[0]
            at.warn(f"{settings.GetPath()}.camera has no target; using the first camera, {camera.GetPath()}")
    elif cameras:
        camera = cameras[0]
    if camera is None:
        where = f"{settings.GetPath()}.camera has no target and " if settings else ""
        at.warn(f"no camera: {where}the stage has no UsdGeom.Camera prim; using a default view that frames the "
                f"volume (vrwarp.Camera.frame)")
    return camera


def check_camera(at: Attrs, prim) -> None:
    cam = UsdGeom.Camera(prim)
    fs = cam.GetFStopAttr()
    if fs.HasAuthoredValue() and (fs.Get() or 0) > 0:
        at.warn(f"{prim.GetPath()}.fStop > 0: depth of field is not rendered (pinhole camera)")


def check_settings(at: Attrs, stage, settings):
    """Warnings for what the RenderSettings prim says that is not rendered; returns the RenderProduct or None."""
    rs = UsdRender.Settings(settings)
    pol = rs.GetAspectRatioConformPolicyAttr()
    if pol.HasAuthoredValue() and pol.Get() != "expandAperture":
        at.warn(f"{settings.GetPath()}.aspectRatioConformPolicy = {pol.Get()!r} is not supported; "
                f"using expandAperture")
    par = rs.GetPixelAspectRatioAttr()
    if par.HasAuthoredValue() and par.Get() != 1.0:
        at.warn(f"{settings.GetPath()}.pixelAspectRatio = {par.Get()}: only square pixels are rendered")
    dw = rs.GetDataWindowNDCAttr()
    if dw.HasAuthoredValue() and tuple(dw.Get()) != (0.0, 0.0, 1.0, 1.0):
        at.warn(f"{settings.GetPath()}.dataWindowNDC is ignored (the whole image is rendered)")
    products = rs.GetProductsRel().GetForwardedTargets()
    if not products:
        return None
    prod = stage.GetPrimAtPath(products[0])
    if not prod or not prod.IsA(UsdRender.Product):
        raise at.error(settings, "products", f"target {products[0]} is not a RenderProduct prim")
    if len(products) > 1:
        at.warn(f"{settings.GetPath()}.products has {len(products)} targets; only {products[0]} is written")
    ignored = [n for n in ("resolution", "pixelAspectRatio", "aspectRatioConformPolicy", "dataWindowNDC",
                           "disableMotionBlur", "disableDepthOfField", "instantaneousShutter")
               if prod.GetAttribute(n) and prod.GetAttribute(n).HasAuthoredValue()]
    if UsdRender.Product(prod).GetCameraRel().GetTargets():
        ignored.append("camera")
    if UsdRender.Product(prod).GetOrderedVarsRel().GetTargets():
        ignored.append("orderedVars")
    if ignored:
        at.warn(f"{prod.GetPath()}: product overrides are ignored ({', '.join(ignored)}); "
                f"the RenderSettings values are used")
    return prod


def find_volume(at: Attrs, stage, prims):
    """(the one UsdVol.Volume prim, its field prim named by vrwarp:scalarField, whether the Volume has the
    VrwarpVolumeRenderAPI), with their warnings."""
    vols = [p for p in prims if p.IsA(UsdVol.Volume)]
    if not vols:
        raise SceneFileError(f"{at.name}: no volume: the stage has no UsdVol.Volume prim")
    if len(vols) > 1:
        raise SceneFileError(f"{at.name}: {len(vols)} UsdVol.Volume prims "
                             f"({', '.join(str(p.GetPath()) for p in vols)}); vrwarp renders exactly one")
    vol = vols[0]
    vis = UsdGeom.Imageable(vol).GetVisibilityAttr()
    if vis.HasAuthoredValue() and (vis.GetNumTimeSamples() > 0 or vis.Get() == UsdGeom.Tokens.invisible):
        at.warn(f"{vol.GetPath()}.visibility is ignored: the volume is always rendered")
    has_api = VOLUME_API in vol.GetPrimTypeInfo().GetAppliedAPISchemas()
    if not has_api and not any(a.GetName().startswith("vrwarp:") for a in vol.GetAttributes()
                               if a.HasAuthoredValue()):
        at.warn(f"{vol.GetPath()} has no {VOLUME_API}: using the default transfer function and material")
    name = at.get(vol, "vrwarp:scalarField")
    fprim = field_prim(at, stage, vol, name, "vrwarp:scalarField")
    return vol, fprim, has_api


def find_color_field(at: Attrs, stage, vol, scalar_prim):
    """The field prim that vrwarp:transfer:colorField names (SPEC 11.7), or None when not authored."""
    name = at.string(vol, "vrwarp:transfer:colorField", None)
    if not name:
        return None
    fprim = field_prim(at, stage, vol, name, "vrwarp:transfer:colorField")
    return None if fprim.GetPath() == scalar_prim.GetPath() else fprim


def field_prim(at: Attrs, stage, vol, name: str, by: str):
    """The field prim of the Volume's ``field:<name>`` relationship, named by the token attribute ``by``."""
    fields = UsdVol.Volume(vol).GetFieldPaths()
    rel = f"field:{name}"
    if name not in fields:
        have = ", ".join(f"field:{k}" for k in sorted(fields)) or "none"
        where = rel if by == "vrwarp:scalarField" else by  # the scalar field's error names the relationship
        raise at.error(vol, where, f"no such field relationship {rel} ({by} = {name!r}; the Volume has: {have})")
    fprim = stage.GetPrimAtPath(fields[name])
    if not fprim:
        raise at.error(vol, rel, f"target {fields[name]} does not exist")
    if fprim.GetTypeName() not in (FIELD_TYPE, OPENVDB_TYPE):
        raise at.error(fprim, None, f"field prim of type {fprim.GetTypeName() or '(none)'!r} is not supported; "
                                    f"expected a {FIELD_TYPE} (or an {OPENVDB_TYPE} of a .nvdb file)")
    if UsdGeom.Xformable(fprim).GetOrderedXformOps():
        at.warn(f"{fprim.GetPath()}: field prims carry no transform in vrwarp; its xformOps are ignored "
                f"(place the grid with the Volume prim's transform)")
    for n in ("fieldIndex", "vectorDataRoleHint"):
        a = fprim.GetAttribute(n)
        if a and a.HasAuthoredValue():
            at.warn(f"{fprim.GetPath()}.{n} is ignored")
    return fprim


def _light_kind(at: Attrs, p) -> str:
    if p.IsA(UsdLux.DomeLight) or p.IsA(UsdLux.DomeLight_1):
        return "ambient"
    if p.IsA(UsdLux.DistantLight):
        return "directional"
    if p.IsA(UsdLux.SphereLight):
        return "spot" if p.HasAPI(UsdLux.ShapingAPI) else "point"
    at.warn(f"{p.GetPath()}: {p.GetTypeName() or '(typeless)'} lights are not supported and are skipped "
            f"(vrwarp renders DomeLight, DistantLight and SphereLight)")
    return "skipped"


def find_lights(at: Attrs, prims, volume_path) -> list[LightInfo]:
    """Every light prim, classified, with its light linking to the Volume (static: collections do not animate)."""
    lights = []
    for p in prims:
        if not p.HasAPI(UsdLux.LightAPI):
            continue
        kind = _light_kind(at, p)
        try:
            query = UsdLux.LightAPI(p).GetLightLinkCollectionAPI().ComputeMembershipQuery()
            linked = bool(query.IsPathIncluded(volume_path))
        except Tf.ErrorException as exc:
            raise at.error(p, "collection:lightLink", first_line(exc)) from None
        lights.append(LightInfo(str(p.GetPath()), kind, p.GetTypeName() or "(typeless)", linked))
        if kind != "skipped":
            check_light(at, p, kind)
    return lights


BALANCE = 100.0  # a light whose E is more than this times (or less than 1/this of) the others' median warns


def _strength(light, centre) -> float:
    """A light's E at the volume's centre: its brightest colour channel times its (folded) intensity,
    over the squared distance for a point or spot light."""
    e = float(max(light.color)) * float(light.intensity)
    position = getattr(light, "position", None)
    if position is None:
        return e
    d2 = float(np.sum((np.asarray(position, dtype=np.float64) - centre) ** 2))
    return e / d2 if d2 > 0 else math.nan


def check_balance(at: Attrs, report, centre) -> None:
    """A warning for each rendered light whose E at the volume (``centre``, world) is far outside the
    median E of the scene's other lights."""
    on = [(info.path, _strength(light, centre)) for info, status, light in report if status == "on"]
    on = [(path, e) for path, e in on if math.isfinite(e) and e > 0]
    for i, (path, e) in enumerate(on):
        others = sorted(x for j, (_, x) in enumerate(on) if j != i)
        if not others:
            continue
        n = len(others)
        median = others[n // 2] if n % 2 else 0.5 * (others[n // 2 - 1] + others[n // 2])
        if not BALANCE ** -1 <= e / median <= BALANCE:
            at.warn(f"{path}: its E = color x intensity = {e:.4g} at the volume's centre (after exposure, the "
                    f"size factors and a point light's 1/d^2) is "
                    f"{e / median:.3g} times the median E of the scene's other lights ({median:.4g}); check its "
                    f"inputs:intensity, inputs:exposure and inputs:normalize")


def check_light(at: Attrs, p, kind: str) -> None:
    """Warnings for what a supported light prim says that is not rendered, or that it leaves to UsdLux."""
    path = p.GetPath()
    if kind == "directional" and not UsdLux.LightAPI(p).GetIntensityAttr().HasAuthoredValue():
        fallback = float(UsdLux.LightAPI(p).GetIntensityAttr().Get())
        angle = float(UsdLux.DistantLight(p).GetAngleAttr().Get() or 0.0)
        if bool(UsdLux.LightAPI(p).GetNormalizeAttr().Get()) or angle == 0.0:
            effect = "with normalize (or angle 0) that is its E: the frame is likely blown out"
        else:
            e = fallback * 2.0 * math.pi * (1.0 - math.cos(math.radians(angle) / 2.0))
            effect = f"times the angle factor 2π(1 − cos(angle/2)) for angle {angle:g}: E = {e:.4g}"
        at.warn(f"{path}.inputs:intensity is not authored: UsdLux's fallback for a DistantLight, {fallback:g}, "
                f"is used ({effect}); author inputs:intensity (e.g. 1 with inputs:normalize = true)")
    if UsdLux.LightAPI(p).GetFiltersRel().GetTargets():
        at.warn(f"{path}.light:filters: light filters are ignored")
    if p.HasAPI(UsdLux.ShadowAPI):
        check_shadow(at, p, kind)
    if p.HasAPI(UsdLux.ShapingAPI):
        if kind != "spot":
            at.warn(f"{path}: ShapingAPI on a {p.GetTypeName()} is ignored")
        else:
            ies = UsdLux.ShapingAPI(p).GetShapingIesFileAttr()
            if ies.HasAuthoredValue() and (ies.Get() is not None and ies.Get().path):
                at.warn(f"{path}.inputs:shaping:ies:file: IES profiles are ignored")
    if kind == "ambient":
        tex = p.GetAttribute("inputs:texture:file")
        if tex and tex.HasAuthoredValue() and tex.Get() is not None and tex.Get().path:
            at.warn(f"{path}.inputs:texture:file: dome textures are ignored (uniform ambient light)")
        for n in ("inputs:diffuse", "inputs:specular"):
            a = p.GetAttribute(n)
            if a and a.HasAuthoredValue():
                at.warn(f"{path}.{n}: ambient lights have no diffuse/specular multiplier; ignored")
        if UsdLux.DomeLight(p).GetPortalsRel().GetTargets() if p.IsA(UsdLux.DomeLight) else False:
            at.warn(f"{path}.portals are ignored")


SHADOW_IGNORED = ("inputs:shadow:color", "inputs:shadow:distance", "inputs:shadow:falloff",
                  "inputs:shadow:falloffGamma")


def check_shadow(at: Attrs, p, kind: str) -> None:
    """Warnings for the ShadowAPI a light carries: what of it is not rendered (rendering model §13)."""
    path = p.GetPath()
    if kind == "ambient":
        at.warn(f"{path}: ShadowAPI on a {p.GetTypeName()} is ignored (ambient light is never shadowed)")
        return
    for n in SHADOW_IGNORED:
        a = p.GetAttribute(n)
        if a and a.HasAuthoredValue():
            at.warn(f"{path}.{n} is ignored (shadows are the volume's own transmittance)")
