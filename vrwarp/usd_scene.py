"""USD scene reader (SPEC section 9): the only module of vrwarp that imports ``pxr``.

``UsdScene(path)`` opens a stage once and turns any integer frame into the plain
dataclasses of :mod:`vrwarp.scene` (``frame(f) -> (Scene, RenderSettings)``);
``load_usd(path, frame)`` is the one-shot form. Every value is read at the
frame's time code, so anything time-sampled in the file animates.

Rules the reader follows (documented for users in ``scenes/README.md``):

- Only *authored* values are read; anything unauthored takes the defaults in the
  tables below, which equal the codeless schema's fallbacks (a test checks it).
  So a scene reads the same with and without the schema plugin registered.
- Everything the file says that vrwarp does not render (light filters, IES
  profiles, textured domes, unsupported light types, ...) is reported once per
  stage as a :class:`UsdSceneWarning`; nothing is dropped silently.
- Bad scenes raise :class:`vrwarp.errors.SceneFileError` naming the file, the
  prim, the attribute and what was expected.
- Data files are cached across frames: an animation of a static volume reads
  its file once and reuses the same :class:`vrwarp.Volume` object (the renderer
  caches device copies and gradients per object).
"""

from __future__ import annotations

import math
import os
import re
import warnings
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pxr import Plug

from .errors import InputError, SceneFileError, VrwarpError

SCHEMA_DIR = Path(__file__).resolve().with_name("usd_schema")
_schema_registered = False


def register_schema() -> None:
    """Register vrwarp's codeless USD schema plugin (idempotent).

    It must happen before the first stage or schema-registry use in the process
    to take effect (later, USD ignores it silently and scenes still load with
    vrwarp's own defaults). Importing this module calls it.
    """
    global _schema_registered
    if not _schema_registered:
        Plug.Registry().RegisterPlugins(str(SCHEMA_DIR))
        _schema_registered = True


register_schema()

from pxr import Tf, Usd, UsdGeom, UsdLux, UsdRender, UsdVol  # noqa: E402  (after the plugin)

from .scene import (  # noqa: E402
    AmbientLight,
    Camera,
    DirectionalLight,
    Material,
    PointLight,
    RectilinearGrid,
    RenderSettings,
    Scene,
    SpotLight,
    TransferFunction,
    UniformGrid,
    Volume,
)


class UsdSceneWarning(UserWarning):
    """Something authored in the scene that vrwarp reads differently or ignores."""


# ----------------------------------------------------------------------------- defaults (= schema fallbacks)

FILE_FORMATS = ("cube", "chgcar", "vtk", "json")  # read whole by vrwarp.readers (grid included)

FIELD_DEFAULTS = {
    "vrwarp:fileFormat": "auto",
    "vrwarp:dimensions": (0, 0, 0),
    "vrwarp:axisOrder": "xyz",
    "vrwarp:byteOffset": 0,
    "vrwarp:byteOrder": "little",
    "vrwarp:timeIndex": -1,
    "vrwarp:grid:type": "uniform",
    "vrwarp:grid:origin": (0.0, 0.0, 0.0),
    "vrwarp:grid:spacing": (1.0, 1.0, 1.0),
}
VOLUME_DEFAULTS = {
    "vrwarp:scalarField": "density",
    "vrwarp:transfer:interpolation": "linear",
    "vrwarp:transfer:scale": "linear",
    "vrwarp:shading:enable": True,
    "vrwarp:shading:ka": 0.1,
    "vrwarp:shading:kd": 0.7,
    "vrwarp:shading:ks": 0.2,
    "vrwarp:shading:shininess": 32.0,
}
SETTINGS_DEFAULTS = {
    "vrwarp:render:compositing": "physical",
    "vrwarp:render:earlyTermination": 1e-4,
    "vrwarp:render:precision": "float32",
    "vrwarp:render:samplesPerRay": 0,
    "vrwarp:render:background": (0.0, 0.0, 0.0),
}
DEFAULT_RESOLUTION = (640, 480)  # when the stage has no RenderSettings prim (SPEC 9)

RAW_DTYPES = {
    "uint8": "u1", "int8": "i1", "uint16": "u2", "int16": "i2", "uint32": "u4", "int32": "i4",
    "half": "f2", "float": "f4", "double": "f8",
}
FIELD_TYPE = "VrwarpArrayFieldAsset"
VOLUME_API = "VrwarpVolumeRenderAPI"
SETTINGS_API = "VrwarpRenderSettingsAPI"

# Which USD attribute each dataclass argument comes from, to re-word InputErrors.
_TF_ATTRS = {
    "TransferFunction.color_positions": "vrwarp:transfer:colorPositions",
    "TransferFunction.colors": "vrwarp:transfer:colors",
    "TransferFunction.opacity_positions": "vrwarp:transfer:opacityPositions",
    "TransferFunction.opacities": "vrwarp:transfer:opacities",
    "TransferFunction.interpolation": "vrwarp:transfer:interpolation",
    "TransferFunction.scale": "vrwarp:transfer:scale",
    "TransferFunction.unit_distance": "vrwarp:transfer:opacityUnitDistance",
}
_MATERIAL_ATTRS = {f"Material.{k}": f"vrwarp:shading:{k}" for k in ("ka", "kd", "ks", "shininess")}
_CAMERA_ATTRS = {
    "Camera.world_from_camera": "xformOp (local-to-world transform)",
    "Camera.projection": "projection",
    "Camera.focal_length": "focalLength",
    "Camera.horizontal_aperture": "horizontalAperture",
    "Camera.vertical_aperture": "verticalAperture",
    "Camera.horizontal_aperture_offset": "horizontalApertureOffset",
    "Camera.vertical_aperture_offset": "verticalApertureOffset",
    "Camera.clipping_range": "clippingRange",
    "Camera.exposure_scale": "exposure",
}
_SETTINGS_ATTRS = {
    "RenderSettings.width": "resolution",
    "RenderSettings.height": "resolution",
    "RenderSettings.samples_per_ray": "vrwarp:render:samplesPerRay",
    "RenderSettings.early_termination": "vrwarp:render:earlyTermination",
    "RenderSettings.compositing": "vrwarp:render:compositing",
    "RenderSettings.precision": "vrwarp:render:precision",
    "RenderSettings.background": "vrwarp:render:background",
}


def _light_attrs(kind: str) -> dict:
    m = {f"{kind}.color": "inputs:color", f"{kind}.intensity": "inputs:intensity",
         f"{kind}.diffuse": "inputs:diffuse", f"{kind}.specular": "inputs:specular",
         f"{kind}.radius": "inputs:radius", f"{kind}.position": "xformOp (light position)",
         f"{kind}.direction": "xformOp (light direction)"}
    if kind == "SpotLight":
        m.update({"SpotLight.axis": "xformOp (spot axis)",
                  "SpotLight.cone_angle": "inputs:shaping:cone:angle",
                  "SpotLight.softness": "inputs:shaping:cone:softness",
                  "SpotLight.focus": "inputs:shaping:focus",
                  "SpotLight.focus_tint": "inputs:shaping:focusTint"})
    return m


# ----------------------------------------------------------------------------- small helpers


def _gf_to_np(m) -> np.ndarray:
    """Gf.Matrix4d (row-vector convention) -> 4x4 float64 column-vector matrix."""
    return np.array(m, dtype=np.float64).reshape(4, 4).T.copy()


def _is_integral(frame) -> bool:
    try:
        return float(frame) == math.floor(float(frame)) and math.isfinite(float(frame))
    except (TypeError, ValueError):
        return False


@dataclass(frozen=True)
class FieldSource:
    """Where one frame's data comes from: everything that decides the array read."""

    file: str            # resolved absolute path
    authored: str        # the asset path as authored
    fmt: str             # npy | npz | raw
    key: str             # npz member ('' = the only one)
    dtype: str           # raw element type token
    dims: tuple          # (nx, ny, nz) or (0, 0, 0)
    axis_order: str      # xyz | zyx
    byte_offset: int
    byte_order: str
    time_index: int      # < 0: no time axis
    stamp: tuple         # (mtime_ns, size): a file changed on disk is read again


@dataclass(frozen=True)
class LightInfo:
    """A light prim as the reader classified it (static over the frames)."""

    path: str
    kind: str            # ambient | directional | point | spot | skipped
    usd_type: str
    linked: bool         # collection:lightLink includes the volume


# ----------------------------------------------------------------------------- the reader


# what USD or a numeric conversion raises for a value of the wrong type or range (inf, NaN, huge)
_MALFORMED = (Tf.ErrorException, OverflowError, ValueError, TypeError, ArithmeticError, IndexError)


def _detail(exc: BaseException) -> str:
    return (" ".join(str(exc).split()) or type(exc).__name__)[:300]


class UsdScene:
    """A USD stage opened once; ``frame(f)`` gives that frame's ``(Scene, RenderSettings)``.

    Attributes useful to callers: ``path``, ``frames`` (list of integer time
    codes from the stage's start to end), ``fps`` (timeCodesPerSecond),
    ``camera_path``, ``settings_path`` (or None), ``volume_path``,
    ``field_path``, ``lights`` (:class:`LightInfo` per light prim) and
    ``stats`` (``data_reads``: how many times a data file was actually read).
    """

    _CACHE_SIZE = 3

    def __init__(self, path):
        self.path = Path(path)
        self.name = str(path)
        if not self.path.is_file():
            raise SceneFileError(f"{self.name}: scene file not found")
        try:
            self.stage = Usd.Stage.Open(str(self.path))
        except Tf.ErrorException as exc:
            raise SceneFileError(f"{self.name}: cannot open the USD stage: {_first_line(exc)}") from None
        if self.stage is None:
            raise SceneFileError(f"{self.name}: cannot open the USD stage")
        try:
            self._init_common()
        except VrwarpError:
            raise
        except _MALFORMED as exc:
            raise SceneFileError(f"{self.name}: malformed value in the scene: {_detail(exc)}") from None

    @classmethod
    def from_stage(cls, stage, name: str | None = None) -> "UsdScene":
        """Wrap an already open stage (e.g. ``Usd.Stage.CreateInMemory()`` in tests)."""
        self = cls.__new__(cls)
        self.stage = stage
        layer = stage.GetRootLayer()
        self.name = name or (layer.realPath or layer.identifier)
        self.path = Path(layer.realPath) if layer.realPath else None
        self._init_common()
        return self

    # ------------------------------------------------------------------ setup (static over frames)

    def _init_common(self) -> None:
        self._warned: set[str] = set()
        self.stats = {"data_reads": 0}
        self._data_cache: OrderedDict = OrderedDict()
        self._volume_cache: OrderedDict = OrderedDict()
        stage = self.stage
        start, end = stage.GetStartTimeCode(), stage.GetEndTimeCode()
        frames = list(range(math.ceil(start), math.floor(end) + 1))
        self.frames = frames or [int(math.floor(start))]
        self.fps = float(stage.GetTimeCodesPerSecond())
        self.has_time_range = bool(stage.HasAuthoredTimeCodeRange())
        prims = [p for p in stage.Traverse()]
        self._find_settings(prims)
        self._find_volume(prims)
        self._find_lights(prims)

    def warn(self, message: str) -> None:
        """Issue a UsdSceneWarning once per stage."""
        if message not in self._warned:
            self._warned.add(message)
            warnings.warn(f"{self.name}: {message}", UsdSceneWarning, stacklevel=3)

    def error(self, prim, attr: str | None, message: str) -> SceneFileError:
        where = str(prim.GetPath()) if hasattr(prim, "GetPath") else str(prim)
        if attr:
            where += f".{attr}"
        return SceneFileError(f"{self.name}: {where}: {message}")

    def _remap(self, exc: InputError, prim, mapping: dict, fallback_attr: str | None = None) -> SceneFileError:
        """Re-word a dataclass InputError with the prim and USD attribute it came from."""
        msg = re.sub(r"np\.(?:float|int|uint)\d+\(([^()]*)\)", r"\1", str(exc))  # numpy 2 scalar reprs
        m = re.match(r"([A-Za-z]+\.[a-z_]+)", msg)
        if m and m.group(1) in mapping:
            key = m.group(1)
            attr = mapping[key]
            rest = msg[len(key):].replace(key, attr)
            rest = rest[1:].lstrip() if rest.startswith(":") else rest
            return SceneFileError(f"{self.name}: {prim.GetPath()}.{attr}{'' if rest.startswith('[') else ': '}{rest}")
        return self.error(prim, fallback_attr, msg)

    def _find_settings(self, prims) -> None:
        stage = self.stage
        settings = None
        path = stage.GetMetadata("renderSettingsPrimPath") if stage.HasMetadata("renderSettingsPrimPath") else ""
        if path:
            prim = stage.GetPrimAtPath(path)
            if not prim or not prim.IsA(UsdRender.Settings):
                raise SceneFileError(f"{self.name}: stage metadata renderSettingsPrimPath = {path!r}: "
                                     f"expected the path of a RenderSettings prim")
            settings = prim
        else:
            found = [p for p in prims if p.IsA(UsdRender.Settings)]
            if found:
                settings = found[0]
                if len(found) > 1:
                    self.warn(f"several RenderSettings prims and no renderSettingsPrimPath; using {found[0].GetPath()}")
        self.settings_prim = settings
        self.settings_path = str(settings.GetPath()) if settings else None
        cameras = [p for p in prims if p.IsA(UsdGeom.Camera)]
        camera = None
        if settings is not None:
            targets = UsdRender.Settings(settings).GetCameraRel().GetForwardedTargets()
            if targets:
                camera = stage.GetPrimAtPath(targets[0])
                if not camera or not camera.IsA(UsdGeom.Camera):
                    raise self.error(settings, "camera", f"target {targets[0]} is not a Camera prim")
                if len(targets) > 1:
                    self.warn(f"{settings.GetPath()}.camera has {len(targets)} targets; using {targets[0]}")
            elif cameras:
                camera = cameras[0]
                self.warn(f"{settings.GetPath()}.camera has no target; using the first camera, {camera.GetPath()}")
        elif cameras:
            camera = cameras[0]
        if camera is None:
            where = f"{settings.GetPath()}.camera has no target and " if settings else ""
            raise SceneFileError(f"{self.name}: no camera: {where}the stage has no UsdGeom.Camera prim")
        self.camera_prim = camera
        self.camera_path = str(camera.GetPath())
        self._check_camera_static(camera)
        self.product_prim = None
        if settings is not None:
            self._check_settings_static(settings)

    def _check_settings_static(self, settings) -> None:
        rs = UsdRender.Settings(settings)
        pol = rs.GetAspectRatioConformPolicyAttr()
        if pol.HasAuthoredValue() and pol.Get() != "expandAperture":
            self.warn(f"{settings.GetPath()}.aspectRatioConformPolicy = {pol.Get()!r} is not supported; "
                      f"using expandAperture")
        par = rs.GetPixelAspectRatioAttr()
        if par.HasAuthoredValue() and par.Get() != 1.0:
            self.warn(f"{settings.GetPath()}.pixelAspectRatio = {par.Get()}: only square pixels are rendered")
        dw = rs.GetDataWindowNDCAttr()
        if dw.HasAuthoredValue() and tuple(dw.Get()) != (0.0, 0.0, 1.0, 1.0):
            self.warn(f"{settings.GetPath()}.dataWindowNDC is ignored (the whole image is rendered)")
        products = rs.GetProductsRel().GetForwardedTargets()
        if products:
            prod = self.stage.GetPrimAtPath(products[0])
            if not prod or not prod.IsA(UsdRender.Product):
                raise self.error(settings, "products", f"target {products[0]} is not a RenderProduct prim")
            self.product_prim = prod
            if len(products) > 1:
                self.warn(f"{settings.GetPath()}.products has {len(products)} targets; only {products[0]} is written")
            ignored = [n for n in ("resolution", "pixelAspectRatio", "aspectRatioConformPolicy", "dataWindowNDC",
                                   "disableMotionBlur", "disableDepthOfField", "instantaneousShutter")
                       if prod.GetAttribute(n) and prod.GetAttribute(n).HasAuthoredValue()]
            if UsdRender.Product(prod).GetCameraRel().GetTargets():
                ignored.append("camera")
            if UsdRender.Product(prod).GetOrderedVarsRel().GetTargets():
                ignored.append("orderedVars")
            if ignored:
                self.warn(f"{prod.GetPath()}: product overrides are ignored ({', '.join(ignored)}); "
                          f"the RenderSettings values are used")

    def _check_camera_static(self, prim) -> None:
        cam = UsdGeom.Camera(prim)
        cp = cam.GetClippingPlanesAttr()
        if cp.HasAuthoredValue() and len(cp.Get() or []) > 0:
            self.warn(f"{prim.GetPath()}.clippingPlanes are ignored")
        fs = cam.GetFStopAttr()
        if fs.HasAuthoredValue() and (fs.Get() or 0) > 0:
            self.warn(f"{prim.GetPath()}.fStop > 0: depth of field is not rendered (pinhole camera)")

    def _find_volume(self, prims) -> None:
        vols = [p for p in prims if p.IsA(UsdVol.Volume)]
        if not vols:
            raise SceneFileError(f"{self.name}: no volume: the stage has no UsdVol.Volume prim")
        if len(vols) > 1:
            raise SceneFileError(f"{self.name}: {len(vols)} UsdVol.Volume prims "
                                 f"({', '.join(str(p.GetPath()) for p in vols)}); vrwarp renders exactly one")
        vol = vols[0]
        self.volume_prim = vol
        self.volume_path = str(vol.GetPath())
        self.has_render_api = VOLUME_API in vol.GetPrimTypeInfo().GetAppliedAPISchemas()
        vis = UsdGeom.Imageable(vol).GetVisibilityAttr()
        if vis.HasAuthoredValue() and (vis.GetNumTimeSamples() > 0 or vis.Get() == UsdGeom.Tokens.invisible):
            self.warn(f"{vol.GetPath()}.visibility is ignored: the volume is always rendered")
        if not self.has_render_api and not any(a.GetName().startswith("vrwarp:") for a in vol.GetAttributes()
                                               if a.HasAuthoredValue()):
            self.warn(f"{vol.GetPath()} has no {VOLUME_API}: using the default transfer function and material")
        name = self._get(vol, "vrwarp:scalarField", VOLUME_DEFAULTS)
        fields = UsdVol.Volume(vol).GetFieldPaths()
        rel = f"field:{name}"
        if name not in fields:
            have = ", ".join(f"field:{k}" for k in sorted(fields)) or "none"
            raise self.error(vol, rel, f"no such field relationship (vrwarp:scalarField = {name!r}; "
                                       f"the Volume has: {have})")
        fprim = self.stage.GetPrimAtPath(fields[name])
        if not fprim:
            raise self.error(vol, rel, f"target {fields[name]} does not exist")
        if fprim.GetTypeName() != FIELD_TYPE:
            raise self.error(fprim, None, f"field prim of type {fprim.GetTypeName() or '(none)'!r} is not supported; "
                                          f"expected a {FIELD_TYPE}")
        self.field_prim = fprim
        self.field_path = str(fprim.GetPath())
        if UsdGeom.Xformable(fprim).GetOrderedXformOps():
            self.warn(f"{fprim.GetPath()}: field prims carry no transform in vrwarp; its xformOps are ignored "
                      f"(place the grid with the Volume prim's transform)")
        for n in ("fieldIndex", "vectorDataRoleHint"):
            a = fprim.GetAttribute(n)
            if a and a.HasAuthoredValue():
                self.warn(f"{fprim.GetPath()}.{n} is ignored")

    def _find_lights(self, prims) -> None:
        vol_path = self.volume_prim.GetPath()
        lights = []
        for p in prims:
            if not p.HasAPI(UsdLux.LightAPI):
                continue
            ptype = p.GetTypeName() or "(typeless)"
            if p.IsA(UsdLux.DomeLight) or p.IsA(UsdLux.DomeLight_1):
                kind = "ambient"
            elif p.IsA(UsdLux.DistantLight):
                kind = "directional"
            elif p.IsA(UsdLux.SphereLight):
                kind = "spot" if p.HasAPI(UsdLux.ShapingAPI) else "point"
            else:
                kind = "skipped"
                self.warn(f"{p.GetPath()}: {ptype} lights are not supported and are skipped "
                          f"(vrwarp renders DomeLight, DistantLight and SphereLight)")
            try:
                query = UsdLux.LightAPI(p).GetLightLinkCollectionAPI().ComputeMembershipQuery()
                linked = bool(query.IsPathIncluded(vol_path))
            except Tf.ErrorException as exc:
                raise self.error(p, "collection:lightLink", _first_line(exc)) from None
            lights.append(LightInfo(str(p.GetPath()), kind, ptype, linked))
            if kind != "skipped":
                self._check_light_static(p, kind)
        self.lights = lights

    def _check_light_static(self, p, kind: str) -> None:
        path = p.GetPath()
        if UsdLux.LightAPI(p).GetFiltersRel().GetTargets():
            self.warn(f"{path}.light:filters: light filters are ignored")
        if p.HasAPI(UsdLux.ShadowAPI):
            a = UsdLux.ShadowAPI(p).GetShadowEnableAttr()
            if a.HasAuthoredValue() and any(bool(a.Get(t)) for t in ([Usd.TimeCode.Default()] + a.GetTimeSamples())):
                self.warn(f"{path}.inputs:shadow:enable: shadows are not rendered")
        if p.HasAPI(UsdLux.ShapingAPI):
            if kind != "spot":
                self.warn(f"{path}: ShapingAPI on a {p.GetTypeName()} is ignored")
            else:
                ies = UsdLux.ShapingAPI(p).GetShapingIesFileAttr()
                if ies.HasAuthoredValue() and (ies.Get() is not None and ies.Get().path):
                    self.warn(f"{path}.inputs:shaping:ies:file: IES profiles are ignored")
        if kind == "ambient":
            tex = p.GetAttribute("inputs:texture:file")
            if tex and tex.HasAuthoredValue() and tex.Get() is not None and tex.Get().path:
                self.warn(f"{path}.inputs:texture:file: dome textures are ignored (uniform ambient light)")
            for n in ("inputs:diffuse", "inputs:specular"):
                a = p.GetAttribute(n)
                if a and a.HasAuthoredValue():
                    self.warn(f"{path}.{n}: ambient lights have no diffuse/specular multiplier; ignored")
            if UsdLux.DomeLight(p).GetPortalsRel().GetTargets() if p.IsA(UsdLux.DomeLight) else False:
                self.warn(f"{path}.portals are ignored")

    # ------------------------------------------------------------------ attribute access

    def _get(self, prim, name: str, defaults: dict | None = None, t=None, default=None):
        """The authored value at time t (default time when None), else the default."""
        attr = prim.GetAttribute(name)
        if attr and attr.HasAuthoredValue():
            v = attr.Get(t if t is not None else Usd.TimeCode.Default())
            if v is not None:
                return v
        if defaults is not None and name in defaults:
            return defaults[name]
        return default

    def _authored(self, prim, name: str) -> bool:
        attr = prim.GetAttribute(name)
        return bool(attr) and attr.HasAuthoredValue()

    def _float(self, prim, name, t, defaults=None, default=None) -> float | None:
        v = self._get(prim, name, defaults, t, default)
        if v is None:
            return None
        try:
            f = float(v)
        except (TypeError, ValueError):
            raise self.error(prim, name, f"expected a number, got {v!r}") from None
        if not math.isfinite(f):
            raise self.error(prim, name, f"must be finite, got {f}")
        return f

    def _int(self, prim, name, t, defaults=None, default=None) -> int:
        v = self._get(prim, name, defaults, t, default)
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            raise self.error(prim, name, f"expected an int, got {v!r}")
        return int(v)

    def _token(self, prim, name, t, defaults, options: tuple[str, ...]) -> str:
        v = self._get(prim, name, defaults, t)
        if str(v) not in options:
            raise self.error(prim, name, f"expected one of {', '.join(options)}; got {v!r}")
        return str(v)

    def _vec(self, prim, name, t, n: int, defaults=None, default=None) -> tuple | None:
        v = self._get(prim, name, defaults, t, default)
        if v is None:
            return None
        try:
            a = np.array(v, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise self.error(prim, name, f"expected {n} numbers, got {v!r}") from None
        if a.size != n:
            raise self.error(prim, name, f"expected {n} numbers, got {a.size}")
        if not np.all(np.isfinite(a)):
            raise self.error(prim, name, "values must be finite")
        return tuple(float(x) for x in a)

    def _array(self, prim, name, t, width: int | None = None) -> np.ndarray | None:
        """A float array attribute as float64 (float32 values are widened exactly, never re-rounded)."""
        v = self._get(prim, name, None, t)
        if v is None:
            return None
        try:
            a = np.array(v)
            a = a.astype(np.float64)
        except (TypeError, ValueError):
            raise self.error(prim, name, "expected an array of numbers") from None
        if width is None:
            return a.reshape(-1)
        if a.size == 0:
            return a.reshape(0, width)
        if a.ndim != 2 or a.shape[1] != width:
            raise self.error(prim, name, f"expected an array of {width}-tuples, got shape {a.shape}")
        return a

    # ------------------------------------------------------------------ per frame

    def time(self, frame) -> "Usd.TimeCode":
        if not _is_integral(frame):
            raise InputError(f"frame: expected an integer time code, got {frame!r}")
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
        except _MALFORMED as exc:
            raise SceneFileError(f"{self.name}: frame {frame}: malformed value in the scene: {_detail(exc)}") from None

    def _frame(self, frame=None) -> tuple[Scene, RenderSettings]:
        if frame is None:
            frame = self.frames[0]
        t = self.time(frame)
        camera = self._camera(t)
        volume, source = self._volume(t)
        transfer = self._transfer(t, volume)
        material = self._material(t)
        lights = self._lights(t)
        settings = self._settings(t)
        try:
            scene = Scene(volume=volume, transfer=transfer, camera=camera, material=material, lights=lights)
        except InputError as exc:
            raise SceneFileError(f"{self.name}: {exc}") from None
        return scene, settings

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
        t = self.time(frame if frame is not None else self.frames[0])
        return self._field_source(t).file

    # ..... camera

    def _camera(self, t) -> Camera:
        prim = self.camera_prim
        cam = UsdGeom.Camera(prim)
        world = _gf_to_np(cam.ComputeLocalToWorldTransform(t))
        proj = str(cam.GetProjectionAttr().Get(t))
        near_far = cam.GetClippingRangeAttr().Get(t)
        if hasattr(cam, "ComputeLinearExposureScale"):
            exposure = float(cam.ComputeLinearExposureScale(t))
        else:  # usd-core < 25.5
            exposure = float(2.0 ** float(cam.GetExposureAttr().Get(t) or 0.0))
        if not math.isfinite(exposure):
            raise self.error(prim, "exposure", f"linear exposure scale is not finite ({exposure})")
        try:
            return Camera(
                world_from_camera=world,
                projection=proj,
                focal_length=float(cam.GetFocalLengthAttr().Get(t)),
                horizontal_aperture=float(cam.GetHorizontalApertureAttr().Get(t)),
                vertical_aperture=float(cam.GetVerticalApertureAttr().Get(t)),
                horizontal_aperture_offset=float(cam.GetHorizontalApertureOffsetAttr().Get(t)),
                vertical_aperture_offset=float(cam.GetVerticalApertureOffsetAttr().Get(t)),
                clipping_range=(float(near_far[0]), float(near_far[1])),
                exposure_scale=exposure,
            )
        except InputError as exc:
            raise self._remap(exc, prim, _CAMERA_ATTRS) from None

    # ..... settings

    def _settings(self, t) -> RenderSettings:
        prim = self.settings_prim
        vol = self.volume_prim
        sd = self._float(vol, "vrwarp:render:samplingDistance", t)
        if sd is not None and not sd > 0:
            raise self.error(vol, "vrwarp:render:samplingDistance", f"must be > 0 (Volume-local units), got {sd}")
        if prim is None:
            width, height = DEFAULT_RESOLUTION
            return RenderSettings(width=width, height=height, sampling_distance=sd)
        res = UsdRender.Settings(prim).GetResolutionAttr().Get(t)
        width, height = int(res[0]), int(res[1])
        spr = self._int(prim, "vrwarp:render:samplesPerRay", t, SETTINGS_DEFAULTS)
        if spr < 0:
            raise self.error(prim, "vrwarp:render:samplesPerRay", f"must be >= 0 (0 = use the sampling distance), got {spr}")
        try:
            return RenderSettings(
                width=width,
                height=height,
                samples_per_ray=spr or None,
                sampling_distance=sd,
                early_termination=self._float(prim, "vrwarp:render:earlyTermination", t, SETTINGS_DEFAULTS),
                compositing=str(self._get(prim, "vrwarp:render:compositing", SETTINGS_DEFAULTS, t)),
                precision=str(self._get(prim, "vrwarp:render:precision", SETTINGS_DEFAULTS, t)),
                background=self._vec(prim, "vrwarp:render:background", t, 3, SETTINGS_DEFAULTS),
            )
        except InputError as exc:
            raise self._remap(exc, prim, _SETTINGS_ATTRS) from None

    # ..... volume and data

    def _field_source(self, t) -> FieldSource:
        f = self.field_prim
        attr = f.GetAttribute("filePath")
        if not attr or not attr.HasAuthoredValue() or attr.Get(t) is None or not attr.Get(t).path:
            raise self.error(f, "filePath", "no data file authored (expected a .npy, .npz or .raw asset path)")
        asset = attr.Get(t)
        resolved = asset.resolvedPath
        if not resolved:
            raise self.error(f, "filePath", f"data file {asset.path!r} not found")
        fmt = self._token(f, "vrwarp:fileFormat", t, FIELD_DEFAULTS, ("auto", "npy", "npz", "raw") + FILE_FORMATS)
        if fmt == "auto":
            ext = Path(asset.path).suffix.lower().lstrip(".")
            if ext in ("npy", "npz", "raw"):
                fmt = ext
            else:
                from .readers import format_for

                fmt = format_for(resolved)
                if fmt is None:
                    raise self.error(f, "filePath", f"cannot tell the format of {asset.path!r} from its name "
                                                    f"(expected .npy, .npz, .raw, .cube, CHGCAR, .vtk or a .json "
                                                    f"sidecar, or author vrwarp:fileFormat)")
        dims = self._get(f, "vrwarp:dimensions", FIELD_DEFAULTS, t)
        try:
            dims = tuple(int(d) for d in dims)
            assert len(dims) == 3
        except (TypeError, ValueError, AssertionError):
            raise self.error(f, "vrwarp:dimensions", f"expected int3 (nx, ny, nz), got {dims!r}") from None
        if any(d < 0 for d in dims) or (any(dims) and not all(d >= 2 for d in dims)):
            raise self.error(f, "vrwarp:dimensions", f"expected (nx, ny, nz) with every count >= 2 "
                                                     f"(or (0, 0, 0) = not given), got {dims}")
        dtype = str(self._get(f, "fieldDataType", None, t, default="") or "")
        try:
            st = os.stat(resolved)
        except OSError as exc:
            raise self.error(f, "filePath", f"cannot read data file {asset.path!r}: {exc.strerror}") from None
        return FieldSource(
            file=resolved, authored=asset.path, fmt=fmt,
            key=str(self._get(f, "fieldName", None, t, default="") or ""),
            dtype=dtype, dims=dims,
            axis_order=self._token(f, "vrwarp:axisOrder", t, FIELD_DEFAULTS, ("xyz", "zyx")),
            byte_offset=self._int(f, "vrwarp:byteOffset", t, FIELD_DEFAULTS),
            byte_order=self._token(f, "vrwarp:byteOrder", t, FIELD_DEFAULTS, ("little", "big")),
            time_index=self._int(f, "vrwarp:timeIndex", t, FIELD_DEFAULTS),
            stamp=(st.st_mtime_ns, st.st_size),
        )

    def _file_volume(self, src: FieldSource) -> Volume:
        """A whole Volume (values, grid, placement) from a scientific file format, read once."""
        cached = self._data_cache.get(src)
        if cached is not None:
            self._data_cache.move_to_end(src)
            return cached
        from . import readers

        kw = {}
        if src.key:
            kw = {"array": src.key} if src.fmt == "vtk" else {"field": src.key} if src.fmt in ("cube", "chgcar") else {}
        try:
            vol = readers.READERS[src.fmt](src.file, **kw)
        except InputError as exc:
            raise self.error(self.field_prim, "filePath", f"data file {src.authored!r}: {exc}") from None
        self.stats["data_reads"] += 1
        self._data_cache[src] = vol
        while len(self._data_cache) > self._CACHE_SIZE:
            self._data_cache.popitem(last=False)
        return vol

    def _volume(self, t) -> tuple[Volume, FieldSource]:
        src = self._field_source(t)
        vol_prim = self.volume_prim
        world = _gf_to_np(UsdGeom.Xformable(vol_prim).ComputeLocalToWorldTransform(t))
        if src.fmt in FILE_FORMATS:
            # the file carries its own grid (and placement, for rotated cells): it wins over vrwarp:grid:*
            file_volume = self._file_volume(src)
            for n in ("vrwarp:grid:type", "vrwarp:grid:origin", "vrwarp:grid:spacing", "vrwarp:grid:xCoords",
                      "vrwarp:grid:yCoords", "vrwarp:grid:zCoords"):
                if self._authored(self.field_prim, n):
                    self.warn(f"{self.field_prim.GetPath()}.{n} is ignored: the {src.fmt} file defines the grid")
            values, grid = file_volume.values, file_volume.grid
            world = world @ file_volume.world_from_grid
            grid_key = ("file", src.fmt)
        else:
            values = self._data(src)
            grid, grid_key = self._grid(t, values.shape)
        key = (src, grid_key, world.tobytes())
        cached = self._volume_cache.get(key)
        if cached is not None:
            self._volume_cache.move_to_end(key)
            return cached, src
        try:
            volume = Volume(values, grid, world_from_grid=world)
        except InputError as exc:
            msg = str(exc)
            if msg.startswith("Volume.values"):
                msg = msg.replace("; pass nonfinite=<value> to replace them", "")
                raise self.error(self.field_prim, "filePath",
                                 f"data file {src.authored!r}: {msg[len('Volume.values: '):]}") from None
            if msg.startswith("Volume.world_from_grid"):
                raise self.error(vol_prim, "xformOp", f"local-to-world transform: {msg.split(':', 1)[1].strip()}") from None
            if msg.startswith("RectilinearGrid"):
                raise self._remap(exc, self.field_prim, {f"RectilinearGrid.{a}": f"vrwarp:grid:{a}Coords"
                                                         for a in "xyz"}) from None
            raise self.error(self.field_prim, None, msg) from None
        self._volume_cache[key] = volume
        while len(self._volume_cache) > self._CACHE_SIZE:
            self._volume_cache.popitem(last=False)
        return volume, src

    def _grid(self, t, shape):
        f = self.field_prim
        kind = self._token(f, "vrwarp:grid:type", t, FIELD_DEFAULTS, ("uniform", "rectilinear"))
        if kind == "uniform":
            for n in ("vrwarp:grid:xCoords", "vrwarp:grid:yCoords", "vrwarp:grid:zCoords"):
                if self._authored(f, n):
                    self.warn(f"{f.GetPath()}.{n} is ignored: vrwarp:grid:type is 'uniform'")
            origin = self._vec(f, "vrwarp:grid:origin", t, 3, FIELD_DEFAULTS)
            spacing = self._vec(f, "vrwarp:grid:spacing", t, 3, FIELD_DEFAULTS)
            if any(not s > 0 for s in spacing):
                raise self.error(f, "vrwarp:grid:spacing", f"must be > 0 on every axis, got {spacing}")
            try:
                grid = UniformGrid(origin=origin, spacing=spacing)
            except InputError as exc:
                raise self.error(f, "vrwarp:grid:spacing", str(exc)) from None
            return grid, ("uniform", origin, spacing)
        for n in ("vrwarp:grid:origin", "vrwarp:grid:spacing"):
            if self._authored(f, n):
                self.warn(f"{f.GetPath()}.{n} is ignored: vrwarp:grid:type is 'rectilinear'")
        coords = []
        for a, axis in enumerate("xyz"):
            name = f"vrwarp:grid:{axis}Coords"
            c = self._array(f, name, t)
            if c is None:
                raise self.error(f, name, f"not authored: a rectilinear grid needs {shape[a]} strictly increasing "
                                          f"{axis} coordinates")
            if c.size != shape[a]:
                raise self.error(f, name, f"has {c.size} coordinates but the data has {shape[a]} nodes along "
                                          f"{axis} (data shape (nx, ny, nz) = {tuple(shape)})")
            if not np.all(np.isfinite(c)):
                raise self.error(f, name, "coordinates must be finite")
            bad = np.nonzero(np.diff(c) <= 0)[0]
            if bad.size:
                i = int(bad[0])
                raise self.error(f, name, f"coordinates must be strictly increasing; [{i}] = {c[i]!r} >= "
                                          f"[{i + 1}] = {c[i + 1]!r}")
            coords.append(c)
        grid = RectilinearGrid(*coords)
        return grid, ("rectilinear",) + tuple(c.tobytes() for c in coords)

    def _data(self, src: FieldSource) -> np.ndarray:
        """The (nx, ny, nz) array of a field source, read once and cached."""
        cached = self._data_cache.get(src)
        if cached is not None:
            self._data_cache.move_to_end(src)
            return cached
        arr = self._read_array(src)
        arr.setflags(write=False)
        self.stats["data_reads"] += 1
        self._data_cache[src] = arr
        while len(self._data_cache) > self._CACHE_SIZE:
            self._data_cache.popitem(last=False)
        return arr

    def _read_array(self, src: FieldSource) -> np.ndarray:
        f = self.field_prim
        where = f"data file {src.authored!r}"

        def fail(attr, msg):
            return self.error(f, attr, f"{where}: {msg}")

        if src.fmt == "raw":
            if src.dtype not in RAW_DTYPES:
                raise self.error(f, "fieldDataType", f"a .raw file needs fieldDataType, one of "
                                                     f"{', '.join(RAW_DTYPES)}; got {src.dtype or 'nothing'!r}")
            if not all(src.dims):
                raise self.error(f, "vrwarp:dimensions", "a .raw file needs vrwarp:dimensions (nx, ny, nz)")
            dt = np.dtype(RAW_DTYPES[src.dtype]).newbyteorder("<" if src.byte_order == "little" else ">")
            if src.byte_offset < 0:
                raise self.error(f, "vrwarp:byteOffset", f"must be >= 0, got {src.byte_offset}")
            nx, ny, nz = src.dims
            shape3 = (nx, ny, nz) if src.axis_order == "xyz" else (nz, ny, nx)
            n = nx * ny * nz
            frame_bytes = n * dt.itemsize
            size = src.stamp[1] - src.byte_offset
            if src.time_index >= 0:
                if size < frame_bytes or size % frame_bytes:
                    raise fail("vrwarp:dimensions", f"{size} bytes after the offset is not a whole number of "
                                                    f"{nx}x{ny}x{nz} {src.dtype} frames ({frame_bytes} bytes each)")
                count = size // frame_bytes
                if src.time_index >= count:
                    raise self.error(f, "vrwarp:timeIndex", f"{where}: index {src.time_index} out of range; "
                                                            f"the file holds {count} time steps")
                offset = src.byte_offset + src.time_index * frame_bytes
            else:
                if size != frame_bytes:
                    raise fail("vrwarp:dimensions", f"has {size} bytes after the offset; {nx}x{ny}x{nz} "
                                                    f"{src.dtype} needs {frame_bytes}")
                offset = src.byte_offset
            try:
                flat = np.fromfile(src.file, dtype=dt, count=n, offset=offset)
            except (OSError, ValueError) as exc:
                raise fail("filePath", f"cannot read: {exc}") from None
            arr = flat.reshape(shape3).astype(dt.newbyteorder("="))  # native byte order
        else:
            try:
                if src.fmt == "npy":
                    raw = np.load(src.file, mmap_mode="r", allow_pickle=False)
                else:
                    with np.load(src.file, allow_pickle=False) as z:
                        keys = list(z.keys())
                        if src.key:
                            if src.key not in keys:
                                raise fail("fieldName", f"has no array {src.key!r} (it has: {', '.join(keys) or 'none'})")
                            raw = z[src.key]
                        elif len(keys) == 1:
                            raw = z[keys[0]]
                        else:
                            raise fail("fieldName", f"holds {len(keys)} arrays ({', '.join(keys)}); "
                                                    f"author fieldName to pick one")
            except SceneFileError:
                raise
            except (OSError, ValueError, EOFError) as exc:
                raise fail("filePath", f"cannot read as .{src.fmt}: {_first_line(exc)}") from None
            if not isinstance(raw, np.ndarray):
                raise fail("filePath", "does not hold an array")
            if src.dtype and src.dtype in RAW_DTYPES and np.dtype(RAW_DTYPES[src.dtype]) != raw.dtype.newbyteorder("="):
                self.warn(f"{f.GetPath()}.fieldDataType = {src.dtype!r} but {src.authored!r} holds {raw.dtype}; "
                          f"the file header wins")
            if src.time_index >= 0:
                if raw.ndim != 4:
                    raise self.error(f, "vrwarp:timeIndex", f"{where}: expected a 4-D array (time first) with "
                                                            f"vrwarp:timeIndex = {src.time_index}, got shape {raw.shape}")
                if src.time_index >= raw.shape[0]:
                    raise self.error(f, "vrwarp:timeIndex", f"{where}: index {src.time_index} out of range; "
                                                            f"the file holds {raw.shape[0]} time steps")
                raw = raw[src.time_index]
            elif raw.ndim == 4:
                raise self.error(f, "vrwarp:timeIndex", f"{where}: a 4-D array {raw.shape} (leading time axis) "
                                                        f"needs vrwarp:timeIndex >= 0")
            if raw.ndim != 3:
                raise fail("filePath", f"expected a 3-D array, got shape {raw.shape}")
            if raw.dtype.kind not in "biuf":
                raise fail("filePath", f"expected numeric data, got dtype {raw.dtype}")
            try:
                arr = np.array(raw)  # reads a memory map / copies the time slice
            except (OSError, ValueError) as exc:
                raise fail("filePath", f"cannot read: {_first_line(exc)}") from None
            if not arr.dtype.isnative:
                arr = arr.astype(arr.dtype.newbyteorder("="))
        if src.axis_order == "zyx":
            arr = arr.transpose(2, 1, 0)
        shape = tuple(int(s) for s in arr.shape)
        if any(src.dims) and shape != src.dims:
            order = "" if src.axis_order == "xyz" else f" (axisOrder zyx: file shape {shape[::-1]})"
            raise self.error(f, "vrwarp:dimensions", f"is {src.dims} (nx, ny, nz) but {src.authored!r} holds "
                                                     f"(nx, ny, nz) = {shape}{order}")
        return np.ascontiguousarray(arr)

    # ..... transfer function and material

    def _transfer(self, t, volume: Volume) -> TransferFunction:
        v = self.volume_prim
        cp = self._array(v, "vrwarp:transfer:colorPositions", t)
        cols = self._array(v, "vrwarp:transfer:colors", t, width=3)
        op = self._array(v, "vrwarp:transfer:opacityPositions", t)
        ops = self._array(v, "vrwarp:transfer:opacities", t)
        for (pos, val, pn, vn) in ((cp, cols, "colorPositions", "colors"), (op, ops, "opacityPositions", "opacities")):
            if (pos is None) != (val is None):
                missing, present = (pn, vn) if pos is None else (vn, pn)
                raise self.error(v, f"vrwarp:transfer:{missing}", f"not authored, but vrwarp:transfer:{present} is "
                                                                  f"(both are needed)")
        if cp is None or op is None:
            lo = float(np.min(volume.values))
            hi = float(np.max(volume.values))
            if cp is None:
                cp, cols = np.array([lo]), np.array([[1.0, 1.0, 1.0]])
                self.warn(f"{v.GetPath()}: no vrwarp:transfer:colors authored; using white")
            if op is None:
                op, ops = (np.array([lo, hi]), np.array([0.0, 1.0])) if hi > lo else (np.array([lo]), np.array([0.5]))
                self.warn(f"{v.GetPath()}: no vrwarp:transfer:opacities authored; using a linear ramp over the "
                          f"data range [{lo:g}, {hi:g}]")
        unit = self._float(v, "vrwarp:transfer:opacityUnitDistance", t)
        try:
            return TransferFunction(
                color_positions=cp, colors=cols, opacity_positions=op, opacities=ops,
                interpolation=str(self._get(v, "vrwarp:transfer:interpolation", VOLUME_DEFAULTS, t)),
                scale=str(self._get(v, "vrwarp:transfer:scale", VOLUME_DEFAULTS, t)),
                unit_distance=unit,
            )
        except InputError as exc:
            raise self._remap(exc, v, _TF_ATTRS) from None

    def _material(self, t) -> Material:
        v = self.volume_prim
        try:
            return Material(
                ka=self._float(v, "vrwarp:shading:ka", t, VOLUME_DEFAULTS),
                kd=self._float(v, "vrwarp:shading:kd", t, VOLUME_DEFAULTS),
                ks=self._float(v, "vrwarp:shading:ks", t, VOLUME_DEFAULTS),
                shininess=self._float(v, "vrwarp:shading:shininess", t, VOLUME_DEFAULTS),
                shading=bool(self._get(v, "vrwarp:shading:enable", VOLUME_DEFAULTS, t)),
            )
        except InputError as exc:
            raise self._remap(exc, v, _MATERIAL_ATTRS) from None

    # ..... lights

    def light_report(self, frame=None) -> list:
        """Per light prim at the frame: (LightInfo, status, light or None); status is 'on',
        'skipped' (unsupported type), 'unlinked' (light linking excludes the volume) or 'invisible'."""
        t = self.time(frame if frame is not None else self.frames[0])
        return self._light_report(t)

    def _light_report(self, t) -> list:
        out = []
        for info in self.lights:
            if info.kind == "skipped":
                out.append((info, "skipped", None))
                continue
            if not info.linked:
                out.append((info, "unlinked", None))
                continue
            prim = self.stage.GetPrimAtPath(info.path)
            if UsdGeom.Imageable(prim).ComputeVisibility(t) == UsdGeom.Tokens.invisible:
                out.append((info, "invisible", None))
                continue
            out.append((info, "on", self._light(prim, info.kind, t)))
        return out

    def _lights(self, t) -> tuple:
        return tuple(light for _, status, light in self._light_report(t) if status == "on")

    def animated_attributes(self) -> list[str]:
        """'prim.attribute' for every attribute with more than one time sample (what animates)."""
        out = []
        for prim in self.stage.Traverse():
            for attr in prim.GetAttributes():
                if attr.GetNumTimeSamples() > 1:
                    out.append(f"{prim.GetPath()}.{attr.GetName()}")
        return out

    def _light(self, prim, kind: str, t):
        api = UsdLux.LightAPI(prim)

        def get(attr, name):
            v = attr.Get(t)
            if v is None:
                raise self.error(prim, name, "has no value")
            return v

        intensity = float(get(api.GetIntensityAttr(), "inputs:intensity"))
        exposure = float(get(api.GetExposureAttr(), "inputs:exposure"))
        color = np.array(get(api.GetColorAttr(), "inputs:color"), dtype=np.float64)
        if bool(api.GetEnableColorTemperatureAttr().Get(t)):
            temp = float(get(api.GetColorTemperatureAttr(), "inputs:colorTemperature"))
            if not (math.isfinite(temp) and temp > 0):  # USD's blackbody table crashes on NaN
                raise self.error(prim, "inputs:colorTemperature", f"must be a finite temperature > 0 K, got {temp}")
            color = color * np.array(UsdLux.BlackbodyTemperatureAsRgb(temp), dtype=np.float64)
        normalize = bool(api.GetNormalizeAttr().Get(t))
        strength = intensity * 2.0 ** exposure
        world = _gf_to_np(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(t))
        minus_z = -world[:3, 2]
        names = {"AmbientLight": "AmbientLight", "directional": "DirectionalLight",
                 "point": "PointLight", "spot": "SpotLight"}
        try:
            if kind == "ambient":
                return AmbientLight(color=tuple(color), intensity=strength)
            diffuse = float(get(api.GetDiffuseAttr(), "inputs:diffuse"))
            specular = float(get(api.GetSpecularAttr(), "inputs:specular"))
            if kind == "directional":
                angle = float(get(UsdLux.DistantLight(prim).GetAngleAttr(), "inputs:angle"))
                if not normalize and angle != 0.0:
                    strength *= 2.0 * math.pi * (1.0 - math.cos(math.radians(angle) / 2.0))
                if not np.linalg.norm(minus_z) > 0:
                    raise self.error(prim, "xformOp", "the light's transform collapses its -Z axis")
                return DirectionalLight(direction=tuple(minus_z), color=tuple(color), intensity=strength,
                                        diffuse=diffuse, specular=specular)
            sphere = UsdLux.SphereLight(prim)
            radius = float(get(sphere.GetRadiusAttr(), "inputs:radius"))
            if radius < 0:
                raise self.error(prim, "inputs:radius", f"must be >= 0, got {radius}")
            treat_as_point = bool(sphere.GetTreatAsPointAttr().Get(t))
            if not (normalize or radius == 0.0 or treat_as_point):
                strength *= math.pi * radius * radius
            position = tuple(world[:3, 3])
            if kind == "point":
                return PointLight(position=position, radius=radius, color=tuple(color), intensity=strength,
                                  diffuse=diffuse, specular=specular)
            shaping = UsdLux.ShapingAPI(prim)
            tint = shaping.GetShapingFocusTintAttr().Get(t)
            return SpotLight(position=position, axis=tuple(minus_z), radius=radius, color=tuple(color),
                             intensity=strength, diffuse=diffuse, specular=specular,
                             cone_angle=float(get(shaping.GetShapingConeAngleAttr(), "inputs:shaping:cone:angle")),
                             softness=float(get(shaping.GetShapingConeSoftnessAttr(), "inputs:shaping:cone:softness")),
                             focus=float(get(shaping.GetShapingFocusAttr(), "inputs:shaping:focus")),
                             focus_tint=tuple(tint) if tint is not None else (0.0, 0.0, 0.0))
        except InputError as exc:
            if isinstance(exc, SceneFileError):
                raise
            cls = {"ambient": "AmbientLight"}.get(kind, names.get(kind, kind))
            raise self._remap(exc, prim, _light_attrs(cls)) from None


def _first_line(exc) -> str:
    text = str(exc).strip()
    for line in text.splitlines():
        line = line.strip()
        if line:
            # Tf messages look like "Error in '...' at line N in file ...: actual message"
            return line
    return type(exc).__name__


def load_usd(path, frame=None) -> tuple[Scene, RenderSettings]:
    """Read a USD scene at an integer frame (default: the stage's start time code) -> (Scene, RenderSettings)."""
    return UsdScene(path).frame(frame)


__all__ = ["FIELD_DEFAULTS", "SETTINGS_DEFAULTS", "VOLUME_DEFAULTS", "LightInfo", "UsdScene", "UsdSceneWarning",
           "load_usd", "register_schema"]
