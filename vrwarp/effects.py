"""Which effects a scene calls for (rendering model §7): the key of the specialized kernels.

An effect is called for when it is present and not zero. The renderer compiles
and runs only those code paths: an unshaded or ambient-only scene computes no
gradient, a scene without spot lights contains no spot code. The key holds
kinds, never values, so moving a light or editing a transfer function reuses
the compiled variant.
"""

from __future__ import annotations

import numpy as np

from .kernels.keys import (GRID_RECTILINEAR_SEARCH, GRID_RECTILINEAR_TABLE, GRID_UNIFORM,  # noqa: F401 (re-exported)
                           EffectSet, GridKey)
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
    """The effect set of ``scene`` rendered with ``settings``."""
    mat = scene.material
    lights = active_lights(scene)
    surface = lights["directional"] + lights["point"] + lights["spot"]
    diffuse = mat.shading and mat.kd > 0 and any(l.diffuse > 0 for l in surface)
    specular = mat.shading and mat.ks > 0 and any(l.specular > 0 for l in surface)
    if scene.volume.grid.kind.value == "uniform":
        grid = GRID_UNIFORM
    else:
        grid = GRID_RECTILINEAR_TABLE if settings.cell_lookup == "table" else GRID_RECTILINEAR_SEARCH
    return EffectSet(
        precision=settings.precision,
        grid=grid,
        interpolation=settings.interpolation,
        compositing=settings.compositing,
        projection=scene.camera.projection,
        gradient=settings.gradient if (diffuse or specular) else "paper",
        shading=mat.shading,
        ambient=bool(lights["ambient"]),
        diffuse=diffuse,
        specular=specular,
        directional=bool(lights["directional"]) and (diffuse or specular),
        point=bool(lights["point"]) and (diffuse or specular),
        spot=bool(lights["spot"]) and (diffuse or specular),
    )


def general_form(scene: Scene, settings: RenderSettings) -> tuple[Scene, EffectSet, dict]:
    """The scene as the general kernel sees it: every term compiled in, absent ones fed zeros.

    Unshaded scenes become ambient-only with ka = 1 and E = 1 (so I = c exactly); every light
    kind gets at least one light of zero strength. Used by the benchmark and the tests to
    show that specialization changes only the time, not the image.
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
    general = EffectSet(precision=effects.precision, grid=effects.grid, interpolation=effects.interpolation,
                        compositing=effects.compositing, projection=effects.projection, gradient=effects.gradient,
                        shading=True, ambient=True, diffuse=True, specular=True, directional=True, point=True,
                        spot=True)
    return scene.replace(material=material), general, lights
