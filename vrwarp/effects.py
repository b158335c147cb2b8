"""Which effects a scene calls for (rendering model §7): the key of the specialized kernels.

An effect is called for when it is present and not zero. The renderer compiles
and runs only those code paths: an unshaded or ambient-only scene computes no
gradient, a scene without spot lights contains no spot code. The key holds
kinds, never values, so moving a light or editing a transfer function reuses
the compiled variant.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .kernels.keys import (GRID_RECTILINEAR_SEARCH, GRID_RECTILINEAR_TABLE, GRID_UNIFORM,  # noqa: F401 (re-exported)
                           EffectSet, GridKey)
from .errors import InputError
from .scene import AmbientLight, DirectionalLight, Material, PointLight, Scene, SpotLight
from .settings import RenderSettings


def _nonzero(v) -> bool:
    return bool(np.any(np.asarray(v, dtype=np.float64) != 0))


def active_lights(scene: Scene) -> dict[str, list]:
    """The lights that contribute, by kind; lights with zero strength are dropped."""
    out = {"ambient": [], "directional": [], "point": [], "spot": []}
    mat = scene.material
    if not mat.shading:
        return out
    for light in scene.lights:
        if not _nonzero(light.strength):
            continue
        if isinstance(light, AmbientLight):
            if mat.ka > 0:
                out["ambient"].append(light)
            continue
        if not ((mat.kd > 0 and light.diffuse > 0) or (mat.ks > 0 and light.specular > 0)):
            continue
        if isinstance(light, SpotLight):
            out["spot"].append(light)
        elif isinstance(light, PointLight):
            out["point"].append(light)
        elif isinstance(light, DirectionalLight):
            out["directional"].append(light)
    return out


def effect_set(scene: Scene, settings: RenderSettings) -> EffectSet:
    """The effect set of ``scene`` rendered with ``settings`` (an InputError for a combination the
    model does not define, :func:`check_effects`)."""
    check_effects(scene, settings)
    if settings.blend != "composite":
        return _blend_effect_set(scene, settings)
    mat = scene.material
    lights = active_lights(scene)
    surface = lights["directional"] + lights["point"] + lights["spot"]
    diffuse = mat.shading and mat.kd > 0 and any(l.diffuse > 0 for l in surface)
    specular = mat.shading and mat.ks > 0 and any(l.specular > 0 for l in surface)
    lit = diffuse or specular
    gradient_opacity = scene.transfer.has_gradient_opacity
    directional = bool(lights["directional"]) and lit
    gradient = settings.gradient if (lit or gradient_opacity) else "paper"
    return _with_storage(EffectSet(
        precision=settings.precision,
        grid=_grid_key(scene, settings),
        interpolation=settings.interpolation,
        compositing=settings.compositing,
        projection=scene.camera.projection,
        gradient=gradient,
        shading=mat.shading,
        ambient=bool(lights["ambient"]),
        diffuse=diffuse,
        specular=specular,
        directional=directional,
        point=bool(lights["point"]) and lit,
        spot=bool(lights["spot"]) and lit,
        shadows=lit and any(l.shadows for l in surface),
        gradient_opacity=gradient_opacity,
        clipping=_clipping(scene),
        color_field=scene.color_volume is not None,
        # an approximation is keyed only where it changes something (else the exact variant is reused)
        shading_table=settings.shading == "table" and directional,
        transfer_table=settings.transfer_table is not None,
        face_split=settings.compositing == "preintegrated" and settings.preintegration == "faces",
        value_type=scene.volume.stored_type,
    ), settings)


def _with_storage(effects: EffectSet, settings: RenderSettings) -> EffectSet:
    """``effects`` with RenderSettings.gradient_storage keyed where the variant reads node gradients (else the
    exact variant is reused)."""
    if settings.gradient_storage == "exact" or not effects.node_gradients:
        return effects
    return dataclasses.replace(effects, gradient_storage=settings.gradient_storage)


def _grid_key(scene: Scene, settings: RenderSettings) -> str:
    if scene.volume.grid.kind.value == "uniform":
        return GRID_UNIFORM
    return GRID_RECTILINEAR_TABLE if settings.cell_lookup == "table" else GRID_RECTILINEAR_SEARCH


def _clipping(scene: Scene) -> bool:
    return bool(scene.camera.clipping_planes) or scene.crop_box is not None


def _blend_effect_set(scene: Scene, settings: RenderSettings) -> EffectSet:
    """A blend mode (SPEC 11.3): one value per ray, raw TF opacity, no shading, no lights; compositing
    does not apply (keyed as physical, so the compositing mode compiles no extra blend variant).
    Gradients only for gradient opacity."""
    gradient_opacity = scene.transfer.has_gradient_opacity
    return _with_storage(EffectSet(
        precision=settings.precision,
        grid=_grid_key(scene, settings),
        interpolation=settings.interpolation,
        compositing="physical",
        projection=scene.camera.projection,
        gradient=settings.gradient if gradient_opacity else "paper",
        shading=False,
        blend=settings.blend,
        gradient_opacity=gradient_opacity,
        clipping=_clipping(scene),
        color_field=scene.color_volume is not None,
        value_type=scene.volume.stored_type,
    ), settings)


def check_effects(scene: Scene, settings: RenderSettings) -> None:
    """Refuse what the rendering model leaves undefined (§13): pre-integrated segments are integrated over
    the transfer function of one field's value, so neither a colour field nor gradient opacity (which
    varies along a segment with |grad v|) fits them."""
    if scene.volume.sparse:
        check_sparse(scene, settings)
    if settings.preintegration == "faces" and (settings.compositing != "preintegrated" or settings.blend != "composite"):
        raise InputError("RenderSettings.preintegration: 'faces' splits pre-integrated segments; it needs "
                         "compositing='preintegrated' (and blend='composite')", field="RenderSettings.preintegration")
    if settings.preintegration == "faces" and settings.interpolation != "trilinear":
        raise InputError("RenderSettings.preintegration: 'faces' follows the trilinear field through the cells; "
                         "it needs interpolation='trilinear'", field="RenderSettings.preintegration")
    if settings.transfer_table is not None and settings.compositing == "preintegrated":
        raise InputError("RenderSettings.transfer_table: pre-integrated compositing integrates the knots exactly "
                         "and has its own tables; use 'physical' or 'paper' compositing with a transfer table, "
                         "or drop it", field="RenderSettings.transfer_table")
    if settings.compositing != "preintegrated" or settings.blend != "composite":
        return
    if scene.transfer.has_gradient_opacity:
        raise InputError("RenderSettings.compositing: 'preintegrated' does not support gradient opacity "
                         "(TransferFunction.gradient_opacities); use 'physical'", field="RenderSettings.compositing")
    if scene.color_volume is not None:
        raise InputError("RenderSettings.compositing: 'preintegrated' does not support a colour field "
                         "(Scene.color_volume); use 'physical'", field="RenderSettings.compositing")


def check_sparse(scene: Scene, settings: RenderSettings) -> None:
    """Refuse what a wp.Volume (NanoVDB) volume read in place does not support (docs/formats.md, "NanoVDB"):
    each of these needs a dense per-node or per-cell array."""
    lit = scene.material.shading and any(getattr(l, "shadows", False) for l in scene.lights)
    refused = [("Scene.lights", "shadows (a transmittance per node)", lit),
               ("Scene.color_volume", "a colour field", scene.color_volume is not None),
               ("RenderSettings.blend", f"blend={settings.blend!r} (per-cell value bounds)",
                settings.blend in ("mip", "minip")),
               ("RenderSettings.gradient_storage", "gradient_storage='float16' (no node gradients are stored: "
                "they are found from lookups)", settings.gradient_storage == "float16")]
    for field, what, bad in refused:
        if bad:
            raise InputError(f"{field}: {what} is not supported for a wp.Volume (NanoVDB) volume; drop it or "
                             f"render a dense Volume", field=field)


def blend_warnings(scene: Scene, settings: RenderSettings) -> list[str]:
    """The texts of the :class:`~vrwarp.errors.BlendLightsWarning` a blend mode gives (to be warned once
    per frame prepared): blend modes are unshaded, so a scene's lights are not used."""
    if settings.blend == "composite" or not scene.lights:
        return []
    n = len(scene.lights)
    return [f"RenderSettings.blend = {settings.blend!r} is unshaded: the scene's {n} light{'s' if n > 1 else ''} "
            f"(and the material's shading and any shadows) are not used"]


def general_form(scene: Scene, settings: RenderSettings) -> tuple[Scene, EffectSet, dict]:
    """The scene as the general kernel sees it: every term compiled in, absent ones fed zeros.

    Unshaded scenes become ambient-only with ka = 1 and E = 1 (so I = c exactly); every light
    kind gets at least one light of zero strength. The effects beyond the paper (rendering model §13)
    are kept as they are; a blend mode, unshaded by definition, is its own general form (no lights).
    Used by the benchmark and the tests to show that specialization changes only the time, not the image.
    """
    effects = effect_set(scene, settings)
    lights = active_lights(scene)
    material = scene.material
    if not material.shading:
        material = Material(ka=1.0, kd=0.0, ks=0.0, shininess=material.shininess, shading=True)
        lights = {"ambient": [AmbientLight(color=(1, 1, 1), intensity=1.0)], "directional": [], "point": [],
                  "spot": []}
    zero = {"ambient": AmbientLight(intensity=0.0), "directional": DirectionalLight(intensity=0.0),
            "point": PointLight(intensity=0.0), "spot": SpotLight(intensity=0.0)}
    lights = {kind: ls if ls else [zero[kind]] for kind, ls in lights.items()}
    if effects.blend != "composite":  # unshaded by definition: nothing more to compile in
        return scene, effects, {kind: [] for kind in zero}
    general = EffectSet(precision=effects.precision, grid=effects.grid, interpolation=effects.interpolation,
                        compositing=effects.compositing, projection=effects.projection, gradient=effects.gradient,
                        shading=True, ambient=True, diffuse=True, specular=True, directional=True, point=True,
                        spot=True, blend=effects.blend, shadows=effects.shadows,
                        gradient_opacity=effects.gradient_opacity, clipping=effects.clipping,
                        color_field=effects.color_field, shading_table=effects.shading_table,
                        transfer_table=effects.transfer_table, gradient_storage=effects.gradient_storage,
                        value_type=effects.value_type, face_split=effects.face_split)
    return scene.replace(material=material), general, lights
