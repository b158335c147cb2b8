"""The attributes the USD reader reads, in ONE table, and the typed getters it drives.

:data:`ATTRIBUTES` lists every attribute with its type, its fallback (vrwarp's codeless schema
in ``schema/schema.usda`` declares the same ones: a test holds the two equal, attribute by
attribute) and the vrwarp argument it becomes (``fields``). From it come the fallbacks of the
getters (:data:`FIELD_DEFAULTS`, ...) and :data:`FIELD_ATTRS`, which turns the ``field`` of an
:class:`~vrwarp.errors.InputError` raised by a dataclass back into the attribute it came from.

:class:`Attrs` reads one stage: authored values only (else the table's fallback), typed, with
errors that name the file, the prim and the attribute, and warnings issued once per stage.
"""

from __future__ import annotations

import difflib
import math
import warnings
from dataclasses import dataclass

import numpy as np
from pxr import Tf, Usd

from ..errors import InputError, SceneFileError
from ..settings import BLEND_MODES, COMPOSITING_MODES, GRADIENT_STORAGES, PRECISIONS, PREINTEGRATIONS, SHADING_MODES

FIELD_TYPE = "VrwarpArrayFieldAsset"
VOLUME_API = "VrwarpVolumeRenderAPI"
SETTINGS_API = "VrwarpRenderSettingsAPI"

#: field formats read whole by vrwarp.readers (grid included); npy/npz/raw are bare arrays
FILE_FORMATS = ("cube", "chgcar", "vtk", "json", "netcdf", "zarr", "nifti", "nvdb")
#: UsdVol's own field asset of a NanoVDB (.nvdb) file, read in place like vrwarp's (docs/formats.md, "NanoVDB")
OPENVDB_TYPE = "OpenVDBAsset"
#: the file formats with named variables (fieldName) and a time axis of their own (vrwarp:timeIndex)
VARIABLE_FORMATS = ("netcdf", "zarr")
TIME_FORMATS = ("netcdf", "zarr", "nifti")
DEFAULT_RESOLUTION = (640, 480)  # when the stage has no RenderSettings prim (rendering model §9)


class UsdSceneWarning(UserWarning):
    """Something authored in the scene that vrwarp reads differently or ignores."""


@dataclass(frozen=True)
class Attr:
    """One attribute: where it is declared, its USD type, fallback and tokens, what it becomes."""

    name: str
    schema: str                  # vrwarp's schema that declares it, or the standard one (UsdGeomCamera, ...)
    type: str = ""               # Sdf type name ("token", "int3", "float[]"); "" for standard attributes
    fallback: object = None      # the schema's fallback; None: no fallback (unauthored = not given)
    tokens: tuple[str, ...] = ()  # allowedTokens
    uniform: bool = False
    fields: tuple[str, ...] = ()  # the vrwarp arguments it becomes ("Camera.focal_length", "read_array.dims")


_LIGHTS = ("AmbientLight", "DirectionalLight", "PointLight", "SpotLight")


def _on(*kinds: str, arg: str) -> tuple[str, ...]:
    return tuple(f"{k}.{arg}" for k in kinds)


ATTRIBUTES: tuple[Attr, ...] = (
    # ---- the field prim (VrwarpArrayFieldAsset; filePath, fieldName, fieldDataType from UsdVolFieldAsset)
    Attr("filePath", FIELD_TYPE, "asset", fields=("read_array.path",)),
    Attr("fieldName", FIELD_TYPE, "token", fields=("read_array.key", "read_xarray.var")),
    Attr("fieldDataType", FIELD_TYPE, "token",
         tokens=("uint8", "int8", "uint16", "int16", "uint32", "int32", "half", "float", "double"),
         fields=("read_array.dtype",)),
    Attr("vrwarp:fileFormat", FIELD_TYPE, "token", "auto", ("auto", "npy", "npz", "raw") + FILE_FORMATS, True),
    Attr("vrwarp:dimensions", FIELD_TYPE, "int3", (0, 0, 0), fields=("read_array.dims",)),
    Attr("vrwarp:axisOrder", FIELD_TYPE, "token", "xyz", ("xyz", "zyx"), True),
    Attr("vrwarp:byteOffset", FIELD_TYPE, "int", 0, uniform=True, fields=("read_array.byte_offset",)),
    Attr("vrwarp:byteOrder", FIELD_TYPE, "token", "little", ("little", "big"), True),
    Attr("vrwarp:timeIndex", FIELD_TYPE, "int", -1,
         fields=("read_array.time_index", "read_xarray.time", "read_nifti.time")),
    Attr("vrwarp:field:skewed", FIELD_TYPE, "token", "error", ("error", "affine"), True,
         ("read_cube.skewed", "read_chgcar.skewed")),
    Attr("vrwarp:field:periodic", FIELD_TYPE, "bool", False, uniform=True,
         fields=("read_cube.periodic", "read_chgcar.periodic")),
    Attr("vrwarp:grid:type", FIELD_TYPE, "token", "uniform", ("uniform", "rectilinear"), True),
    Attr("vrwarp:grid:origin", FIELD_TYPE, "double3", (0.0, 0.0, 0.0), fields=("UniformGrid.origin",)),
    Attr("vrwarp:grid:spacing", FIELD_TYPE, "double3", (1.0, 1.0, 1.0), fields=("UniformGrid.spacing",)),
    Attr("vrwarp:grid:xCoords", FIELD_TYPE, "double[]", fields=("RectilinearGrid.x",)),
    Attr("vrwarp:grid:yCoords", FIELD_TYPE, "double[]", fields=("RectilinearGrid.y",)),
    Attr("vrwarp:grid:zCoords", FIELD_TYPE, "double[]", fields=("RectilinearGrid.z",)),
    # ---- the Volume (VrwarpVolumeRenderAPI)
    Attr("vrwarp:scalarField", VOLUME_API, "token", "density", uniform=True),
    Attr("vrwarp:transfer:colorPositions", VOLUME_API, "float[]", fields=("TransferFunction.color_positions",)),
    Attr("vrwarp:transfer:colors", VOLUME_API, "color3f[]", fields=("TransferFunction.colors",)),
    Attr("vrwarp:transfer:opacityPositions", VOLUME_API, "float[]", fields=("TransferFunction.opacity_positions",)),
    Attr("vrwarp:transfer:opacities", VOLUME_API, "float[]", fields=("TransferFunction.opacities",)),
    Attr("vrwarp:transfer:interpolation", VOLUME_API, "token", "linear", ("linear", "constant"), True,
         ("TransferFunction.interpolation",)),
    Attr("vrwarp:transfer:scale", VOLUME_API, "token", "linear", ("linear", "log10"), True,
         ("TransferFunction.scale",)),
    Attr("vrwarp:transfer:opacityUnitDistance", VOLUME_API, "float", fields=("TransferFunction.unit_distance",)),
    Attr("vrwarp:transfer:gradientOpacityPositions", VOLUME_API, "float[]",
         fields=("TransferFunction.gradient_opacity_positions",)),
    Attr("vrwarp:transfer:gradientOpacities", VOLUME_API, "float[]", fields=("TransferFunction.gradient_opacities",)),
    Attr("vrwarp:transfer:colorField", VOLUME_API, "token", uniform=True, fields=("Scene.color_volume",)),
    Attr("vrwarp:cropBox", VOLUME_API, "float3[]", fields=("Scene.crop_box",)),
    Attr("vrwarp:shading:enable", VOLUME_API, "bool", True, fields=("Material.shading",)),
    Attr("vrwarp:shading:ka", VOLUME_API, "float", 0.1, fields=("Material.ka",)),
    Attr("vrwarp:shading:kd", VOLUME_API, "float", 0.7, fields=("Material.kd",)),
    Attr("vrwarp:shading:ks", VOLUME_API, "float", 0.2, fields=("Material.ks",)),
    Attr("vrwarp:shading:shininess", VOLUME_API, "float", 32.0, fields=("Material.shininess",)),
    # on the Volume, checked there: RenderSettings.sampling_distance errors would name the settings prim
    Attr("vrwarp:render:samplingDistance", VOLUME_API, "float"),
    # ---- the RenderSettings prim (VrwarpRenderSettingsAPI)
    Attr("vrwarp:render:compositing", SETTINGS_API, "token", "physical", COMPOSITING_MODES, True,
         ("RenderSettings.compositing",)),
    Attr("vrwarp:render:earlyTermination", SETTINGS_API, "float", 1e-4, fields=("RenderSettings.early_termination",)),
    Attr("vrwarp:render:precision", SETTINGS_API, "token", "float32", PRECISIONS, True, ("RenderSettings.precision",)),
    Attr("vrwarp:render:samplesPerRay", SETTINGS_API, "int", 0, fields=("RenderSettings.samples_per_ray",)),
    Attr("vrwarp:render:background", SETTINGS_API, "color3f", (0.0, 0.0, 0.0), fields=("RenderSettings.background",)),
    Attr("vrwarp:render:jitter", SETTINGS_API, "bool", False, uniform=True, fields=("RenderSettings.jitter",)),
    Attr("vrwarp:render:blend", SETTINGS_API, "token", "composite", BLEND_MODES, True, ("RenderSettings.blend",)),
    Attr("vrwarp:render:shading", SETTINGS_API, "token", "exact", SHADING_MODES, True, ("RenderSettings.shading",)),
    Attr("vrwarp:render:preintegration", SETTINGS_API, "token", "ends", PREINTEGRATIONS, True,
         ("RenderSettings.preintegration",)),
    Attr("vrwarp:render:transferTable", SETTINGS_API, "int", 0, uniform=True, fields=("RenderSettings.transfer_table",)),
    Attr("vrwarp:render:gradientStorage", SETTINGS_API, "token", "exact", GRADIENT_STORAGES, True,
         ("RenderSettings.gradient_storage",)),
    # ---- standard USD, read through its schema API (fallbacks are USD's)
    Attr("resolution", "UsdRenderSettings", fields=("RenderSettings.width", "RenderSettings.height")),
    Attr("projection", "UsdGeomCamera", fields=("Camera.projection",)),
    Attr("focalLength", "UsdGeomCamera", fields=("Camera.focal_length",)),
    Attr("horizontalAperture", "UsdGeomCamera", fields=("Camera.horizontal_aperture",)),
    Attr("verticalAperture", "UsdGeomCamera", fields=("Camera.vertical_aperture",)),
    Attr("horizontalApertureOffset", "UsdGeomCamera", fields=("Camera.horizontal_aperture_offset",)),
    Attr("verticalApertureOffset", "UsdGeomCamera", fields=("Camera.vertical_aperture_offset",)),
    Attr("clippingRange", "UsdGeomCamera", fields=("Camera.clipping_range",)),
    Attr("exposure", "UsdGeomCamera", fields=("Camera.exposure_scale",)),
    Attr("clippingPlanes", "UsdGeomCamera", fields=("Camera.clipping_planes",)),
    Attr("inputs:color", "UsdLuxLightAPI", fields=_on(*_LIGHTS, arg="color")),
    Attr("inputs:intensity", "UsdLuxLightAPI", fields=_on(*_LIGHTS, arg="intensity")),
    Attr("inputs:diffuse", "UsdLuxLightAPI", fields=_on(*_LIGHTS[1:], arg="diffuse")),
    Attr("inputs:specular", "UsdLuxLightAPI", fields=_on(*_LIGHTS[1:], arg="specular")),
    Attr("inputs:radius", "UsdLuxSphereLight", fields=_on("PointLight", "SpotLight", arg="radius")),
    Attr("inputs:shaping:cone:angle", "UsdLuxShapingAPI", fields=("SpotLight.cone_angle",)),
    Attr("inputs:shaping:cone:softness", "UsdLuxShapingAPI", fields=("SpotLight.softness",)),
    Attr("inputs:shaping:focus", "UsdLuxShapingAPI", fields=("SpotLight.focus",)),
    Attr("inputs:shaping:focusTint", "UsdLuxShapingAPI", fields=("SpotLight.focus_tint",)),
    Attr("inputs:shadow:enable", "UsdLuxShadowAPI", fields=_on(*_LIGHTS[1:], arg="shadows")),
)

BY_NAME = {a.name: a for a in ATTRIBUTES}
assert len(BY_NAME) == len(ATTRIBUTES), "an attribute is listed twice"


def _fallbacks(schema: str) -> dict:
    return {a.name: a.fallback for a in ATTRIBUTES if a.schema == schema and a.fallback is not None}


#: the schemas' fallbacks, per schema (what an unauthored attribute reads as)
FIELD_DEFAULTS = _fallbacks(FIELD_TYPE)
VOLUME_DEFAULTS = _fallbacks(VOLUME_API)
SETTINGS_DEFAULTS = _fallbacks(SETTINGS_API)

#: the prims vrwarp's own attributes belong on, per schema (for warnings about names)
WHERE = {FIELD_TYPE: f"the field asset ({FIELD_TYPE})", VOLUME_API: f"the Volume ({VOLUME_API})",
         SETTINGS_API: f"the RenderSettings prim ({SETTINGS_API})"}


def name_problem(name: str, schema: str | None, prim_type: str = "") -> str | None:
    """Why an authored ``vrwarp:`` attribute ``name`` is not read on a prim of ``schema`` (None: a prim,
    of type ``prim_type``, that vrwarp reads nothing from), with the nearest valid name; None when it is
    read there. The text follows ``<prim>.<name> ``."""
    here = WHERE[schema] if schema else f"a {prim_type or 'typeless'} prim (vrwarp reads no attributes there)"
    a = BY_NAME.get(name)
    if a is not None and a.schema in WHERE:
        return None if a.schema == schema else f"is ignored: it belongs on {WHERE[a.schema]}, not on {here}"
    ours = [n for n, x in BY_NAME.items() if n.startswith("vrwarp:") and x.schema == schema]
    others = [n for n, x in BY_NAME.items() if n.startswith("vrwarp:") and x.schema in WHERE and x.schema != schema]
    close = difflib.get_close_matches(name, ours, n=1) or difflib.get_close_matches(name, others, n=1)
    text = "is not a vrwarp attribute and is ignored" + ("" if schema else f" (on {here})")
    if close:
        on = "" if BY_NAME[close[0]].schema == schema else f", on {WHERE[BY_NAME[close[0]].schema]}"
        text += f"; did you mean {close[0]}{on}?"
    return text


#: vrwarp argument -> the USD attribute (or the transform) it is read from
FIELD_ATTRS = {f: a.name for a in ATTRIBUTES for f in a.fields}
FIELD_ATTRS.update({
    "Camera.world_from_camera": "xformOp (local-to-world transform)",
    **{f: "xformOp (light position)" for f in _on("PointLight", "SpotLight", arg="position")},
    "DirectionalLight.direction": "xformOp (light direction)",
    "SpotLight.axis": "xformOp (spot axis)",
})


# ----------------------------------------------------------------------------- small helpers

# what USD or a numeric conversion raises for a value of the wrong type or range (inf, NaN, huge)
MALFORMED = (Tf.ErrorException, OverflowError, ValueError, TypeError, ArithmeticError, IndexError)


def detail(exc: BaseException) -> str:
    """An exception as one short line."""
    return (" ".join(str(exc).split()) or type(exc).__name__)[:300]


def first_line(exc) -> str:
    """The first non-empty line of an exception's text (Tf messages run over several)."""
    try:
        text = str(exc)
    except UnicodeError:  # a Tf error quoting bytes that are not UTF-8
        return f"{type(exc).__name__} (its message is not UTF-8 text)"
    for line in text.strip().splitlines():
        if line.strip():
            return line.strip()
    return type(exc).__name__


def gf_to_np(m) -> np.ndarray:
    """Gf.Matrix4d (row-vector convention) -> 4x4 float64 column-vector matrix."""
    return np.array(m, dtype=np.float64).reshape(4, 4).T.copy()


# ----------------------------------------------------------------------------- reading one stage


class Attrs:
    """Typed reads of one stage's attributes; errors and warnings that name the stage (``name``)."""

    def __init__(self, name: str):
        self.name = name
        self._warned: set[str] = set()

    def warn(self, message: str) -> None:
        """Issue a UsdSceneWarning once per stage."""
        if message not in self._warned:
            self._warned.add(message)
            warnings.warn(f"{self.name}: {message}", UsdSceneWarning, stacklevel=3)

    def error(self, prim, attr: str | None, message: str) -> SceneFileError:
        where = str(prim.GetPath()) if hasattr(prim, "GetPath") else str(prim)
        if attr:
            where += f".{attr}"
        return SceneFileError(f"{self.name}: {where}: {message}", field=attr)

    def input_error(self, exc: InputError, prim) -> SceneFileError:
        """A vrwarp dataclass's InputError said of the prim and the attribute its ``field`` came from.

        A SceneFileError (already said of a prim and attribute) passes unchanged.
        """
        if isinstance(exc, SceneFileError):
            return exc
        msg, field = str(exc), exc.field
        attr = FIELD_ATTRS.get(field)
        if attr is None or not msg.startswith(field):
            return self.error(prim, attr, msg)
        rest = msg[len(field):].replace(field, attr)  # "TransferFunction.opacities[1] = 1.5: ..." names it twice
        if not rest.startswith("["):
            rest = ": " + rest.removeprefix(":").lstrip()
        return SceneFileError(f"{self.name}: {prim.GetPath()}.{attr}{rest}", field=attr)

    # ..... getters: the authored value at time t (default time when None), else the table's fallback

    def get(self, prim, name: str, t=None, default=None):
        attr = prim.GetAttribute(name)
        if attr and attr.HasAuthoredValue():
            v = attr.Get(t if t is not None else Usd.TimeCode.Default())
            if v is not None:
                return v
        fallback = BY_NAME[name].fallback
        return fallback if fallback is not None else default

    def authored(self, prim, name: str) -> bool:
        attr = prim.GetAttribute(name)
        return bool(attr) and attr.HasAuthoredValue()

    def number(self, prim, name: str, t) -> float | None:
        v = self.get(prim, name, t)
        if v is None:
            return None
        try:
            f = float(v)
        except (TypeError, ValueError):
            raise self.error(prim, name, f"expected a number, got {v!r}") from None
        if not math.isfinite(f):
            raise self.error(prim, name, f"must be finite, got {f}")
        return f

    def integer(self, prim, name: str, t) -> int:
        v = self.get(prim, name, t)
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            raise self.error(prim, name, f"expected an int, got {v!r}")
        return int(v)

    def token(self, prim, name: str, t) -> str:
        """A token attribute, one of the table's allowed tokens."""
        v = self.get(prim, name, t)
        options = BY_NAME[name].tokens
        if str(v) not in options:
            raise self.error(prim, name, f"expected one of {', '.join(options)}; got {v!r}")
        return str(v)

    def string(self, prim, name: str, t) -> str:
        """A token or string attribute as str; '' when unauthored."""
        return str(self.get(prim, name, t, default="") or "")

    def vec(self, prim, name: str, t, n: int) -> tuple | None:
        v = self.get(prim, name, t)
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

    def array(self, prim, name: str, t, width: int | None = None) -> np.ndarray | None:
        """A float array attribute as float64 (float32 values are widened exactly, never re-rounded)."""
        v = self.get(prim, name, t)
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
