"""USD prims at a time code -> vrwarp's dataclasses: camera, render settings, lights, transfer function, material.

Each function reads through an :class:`~vrwarp.usd.attrs.Attrs` and lets the dataclass validate;
an :class:`~vrwarp.errors.InputError` it raises is said again of the prim and the attribute its
``field`` came from (:meth:`Attrs.input_error`).
"""

from __future__ import annotations

import math

import numpy as np
from pxr import UsdGeom, UsdLux, UsdRender

from ..errors import InputError
from ..scene import (
    AmbientLight,
    Camera,
    DirectionalLight,
    Material,
    PointLight,
    SpotLight,
    TransferFunction,
    Volume,
)
from ..settings import RenderSettings
from .attrs import DEFAULT_RESOLUTION, Attrs, gf_to_np


def _floats(values) -> tuple[float, ...]:
    return tuple(float(v) for v in values)


# ----------------------------------------------------------------------------- camera and settings


def camera(at: Attrs, prim, t) -> Camera:
    cam = UsdGeom.Camera(prim)
    world = gf_to_np(cam.ComputeLocalToWorldTransform(t))
    proj = str(cam.GetProjectionAttr().Get(t))
    near_far = cam.GetClippingRangeAttr().Get(t)
    if hasattr(cam, "ComputeLinearExposureScale"):
        exposure = float(cam.ComputeLinearExposureScale(t))
    else:  # usd-core < 25.5
        exposure = float(2.0 ** float(cam.GetExposureAttr().Get(t) or 0.0))
    if not math.isfinite(exposure):
        raise at.error(prim, "exposure", f"linear exposure scale is not finite ({exposure})")
    planes = cam.GetClippingPlanesAttr().Get(t)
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
            clipping_planes=[tuple(float(v) for v in plane) for plane in planes or ()],
        )
    except InputError as exc:
        raise at.input_error(exc, prim) from None


def render_settings(at: Attrs, prim, volume_prim, t) -> RenderSettings:
    """The settings prim's (None: 640x480 defaults); the sampling distance is the Volume's."""
    sd = at.number(volume_prim, "vrwarp:render:samplingDistance", t)
    if sd is not None and not sd > 0:
        raise at.error(volume_prim, "vrwarp:render:samplingDistance", f"must be > 0 (Volume-local units), got {sd}")
    if prim is None:
        width, height = DEFAULT_RESOLUTION
        return RenderSettings(width=width, height=height, sampling_distance=sd)
    res = UsdRender.Settings(prim).GetResolutionAttr().Get(t)
    width, height = int(res[0]), int(res[1])
    spr = at.integer(prim, "vrwarp:render:samplesPerRay", t)
    if spr < 0:
        raise at.error(prim, "vrwarp:render:samplesPerRay", f"must be >= 0 (0 = use the sampling distance), got {spr}")
    early_termination = at.number(prim, "vrwarp:render:earlyTermination", t)
    background = at.vec(prim, "vrwarp:render:background", t, 3)
    table = at.integer(prim, "vrwarp:render:transferTable", t)
    if table < 0:
        raise at.error(prim, "vrwarp:render:transferTable", f"must be >= 0 (0 = no table), got {table}")
    try:
        return RenderSettings(
            width=width,
            height=height,
            samples_per_ray=spr or None,
            sampling_distance=sd,
            early_termination=early_termination,
            compositing=str(at.get(prim, "vrwarp:render:compositing", t)),
            precision=str(at.get(prim, "vrwarp:render:precision", t)),
            background=background,
            jitter=bool(at.get(prim, "vrwarp:render:jitter", t)),
            blend=str(at.get(prim, "vrwarp:render:blend", t)),
            shading=str(at.get(prim, "vrwarp:render:shading", t)),
            preintegration=str(at.get(prim, "vrwarp:render:preintegration", t)),
            transfer_table=table or None,
            gradient_storage=str(at.get(prim, "vrwarp:render:gradientStorage", t)),
        )
    except InputError as exc:
        raise at.input_error(exc, prim) from None


# ----------------------------------------------------------------------------- transfer function and material


def transfer_function(at: Attrs, prim, t, volume: Volume) -> TransferFunction:
    """The Volume's knots; a missing pair defaults (white, a ramp over the data range) with a warning."""
    cp = at.array(prim, "vrwarp:transfer:colorPositions", t)
    cols = at.array(prim, "vrwarp:transfer:colors", t, width=3)
    op = at.array(prim, "vrwarp:transfer:opacityPositions", t)
    ops = at.array(prim, "vrwarp:transfer:opacities", t)
    gp = at.array(prim, "vrwarp:transfer:gradientOpacityPositions", t)
    gs = at.array(prim, "vrwarp:transfer:gradientOpacities", t)
    for (pos, val, pn, vn) in ((cp, cols, "colorPositions", "colors"), (op, ops, "opacityPositions", "opacities"),
                               (gp, gs, "gradientOpacityPositions", "gradientOpacities")):
        if (pos is None) != (val is None):
            missing, present = (pn, vn) if pos is None else (vn, pn)
            raise at.error(prim, f"vrwarp:transfer:{missing}", f"not authored, but vrwarp:transfer:{present} is "
                                                               f"(both are needed)")
    if cp is None or op is None:
        lo, hi = _data_range(volume)
        if cp is None:
            cp, cols = np.array([lo]), np.array([[1.0, 1.0, 1.0]])
            at.warn(f"{prim.GetPath()}: no vrwarp:transfer:colors authored; using white")
        if op is None:
            op, ops = (np.array([lo, hi]), np.array([0.0, 1.0])) if hi > lo else (np.array([lo]), np.array([0.5]))
            at.warn(f"{prim.GetPath()}: no vrwarp:transfer:opacities authored; using a linear ramp over the "
                    f"data range [{lo:g}, {hi:g}]")
    unit = at.number(prim, "vrwarp:transfer:opacityUnitDistance", t)
    try:
        return TransferFunction(
            color_positions=cp, colors=cols, opacity_positions=op, opacities=ops,
            interpolation=str(at.get(prim, "vrwarp:transfer:interpolation", t)),
            scale=str(at.get(prim, "vrwarp:transfer:scale", t)),
            unit_distance=unit,
            gradient_opacity_positions=gp, gradient_opacities=gs,
        )
    except InputError as exc:
        raise at.input_error(exc, prim) from None


def crop_box(at: Attrs, prim, t):
    """The Volume's vrwarp:cropBox, two points (min, max) in Volume-local units, or None."""
    box = at.array(prim, "vrwarp:cropBox", t, width=3)
    if box is None:
        return None
    if box.shape[0] != 2:
        raise at.error(prim, "vrwarp:cropBox", f"expected 2 points (min, max), got {box.shape[0]}")
    return tuple(map(tuple, box.tolist()))


def material(at: Attrs, prim, t) -> Material:
    phong = {k: at.number(prim, f"vrwarp:shading:{k}", t) for k in ("ka", "kd", "ks", "shininess")}
    try:
        return Material(**phong, shading=bool(at.get(prim, "vrwarp:shading:enable", t)))
    except InputError as exc:
        raise at.input_error(exc, prim) from None


# ----------------------------------------------------------------------------- lights


def _value(at: Attrs, prim, attr, name: str, t):
    v = attr.Get(t)
    if v is None:
        raise at.error(prim, name, "has no value")
    return v


def _emission(at: Attrs, prim, t) -> tuple[np.ndarray, float, bool]:
    """(colour with the blackbody tint, intensity * 2^exposure, normalize) of any UsdLux light."""
    api = UsdLux.LightAPI(prim)
    intensity = float(_value(at, prim, api.GetIntensityAttr(), "inputs:intensity", t))
    exposure = float(_value(at, prim, api.GetExposureAttr(), "inputs:exposure", t))
    color = np.array(_value(at, prim, api.GetColorAttr(), "inputs:color", t), dtype=np.float64)
    if bool(api.GetEnableColorTemperatureAttr().Get(t)):
        temp = float(_value(at, prim, api.GetColorTemperatureAttr(), "inputs:colorTemperature", t))
        if not (math.isfinite(temp) and temp > 0):  # USD's blackbody table crashes on NaN
            raise at.error(prim, "inputs:colorTemperature", f"must be a finite temperature > 0 K, got {temp}")
        color = color * np.array(UsdLux.BlackbodyTemperatureAsRgb(temp), dtype=np.float64)
    return color, intensity * 2.0 ** exposure, bool(api.GetNormalizeAttr().Get(t))


def shadowed(prim, t) -> bool:
    """UsdLux ShadowAPI applied with inputs:shadow:enable true (its fallback is true) at time t."""
    if not prim.HasAPI(UsdLux.ShadowAPI):
        return False
    return bool(UsdLux.ShadowAPI(prim).GetShadowEnableAttr().Get(t))


def light(at: Attrs, prim, kind: str, t):
    """The vrwarp light of a light prim classified as ``kind`` (ambient, directional, point, spot)."""
    try:
        return _light(at, prim, kind, t)
    except InputError as exc:
        raise at.input_error(exc, prim) from None


def _light(at: Attrs, prim, kind: str, t):
    color, strength, normalize = _emission(at, prim, t)
    color = _floats(color)
    world = gf_to_np(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(t))  # a malformed one fails on any kind
    if kind == "ambient":
        return AmbientLight(color=color, intensity=strength)
    api = UsdLux.LightAPI(prim)
    diffuse = float(_value(at, prim, api.GetDiffuseAttr(), "inputs:diffuse", t))
    specular = float(_value(at, prim, api.GetSpecularAttr(), "inputs:specular", t))
    minus_z = _floats(-world[:3, 2])
    shadows = shadowed(prim, t)
    if kind == "directional":
        angle = float(_value(at, prim, UsdLux.DistantLight(prim).GetAngleAttr(), "inputs:angle", t))
        if not normalize and angle != 0.0:
            strength *= 2.0 * math.pi * (1.0 - math.cos(math.radians(angle) / 2.0))
        if not np.all(np.isfinite(minus_z)):
            raise at.error(prim, "xformOp", "the light's transform is not finite (an overflowing scale?)")
        if not np.any(np.asarray(minus_z) != 0):
            raise at.error(prim, "xformOp", "the light's transform collapses its -Z axis")
        return DirectionalLight(direction=minus_z, color=color, intensity=strength, diffuse=diffuse,
                                specular=specular, shadows=shadows)
    sphere = UsdLux.SphereLight(prim)
    radius = float(_value(at, prim, sphere.GetRadiusAttr(), "inputs:radius", t))
    if radius < 0:
        raise at.error(prim, "inputs:radius", f"must be >= 0, got {radius}")
    if not (normalize or radius == 0.0 or bool(sphere.GetTreatAsPointAttr().Get(t))):
        strength *= math.pi * radius * radius
    position = _floats(world[:3, 3])
    if kind == "point":
        return PointLight(position=position, radius=radius, color=color, intensity=strength, diffuse=diffuse,
                          specular=specular, shadows=shadows)
    shaping = UsdLux.ShapingAPI(prim)
    tint = shaping.GetShapingFocusTintAttr().Get(t)
    return SpotLight(position=position, axis=minus_z, radius=radius, color=color, intensity=strength,
                     diffuse=diffuse, specular=specular, shadows=shadows,
                     cone_angle=float(_value(at, prim, shaping.GetShapingConeAngleAttr(),
                                             "inputs:shaping:cone:angle", t)),
                     softness=float(_value(at, prim, shaping.GetShapingConeSoftnessAttr(),
                                           "inputs:shaping:cone:softness", t)),
                     focus=float(_value(at, prim, shaping.GetShapingFocusAttr(), "inputs:shaping:focus", t)),
                     focus_tint=_floats(tint) if tint is not None else (0.0, 0.0, 0.0))


def _data_range(volume) -> tuple[float, float]:
    """(min, max) of the node values; a wp.Volume's from its value sample (its stored values and background)."""
    if volume.sparse:
        from ..scene import sparse_node_values

        stored, bg, rest = sparse_node_values(volume)
        v = np.append(stored, bg) if rest or not stored.size else stored
        return float(v.min()), float(v.max())
    return float(np.min(volume.values)), float(np.max(volume.values))
