"""Which effects a scene calls for (SPEC 7): the key of the specialized kernels.

An effect is called for when it is present and not zero. The renderer compiles
and runs only those code paths: an unshaded or ambient-only scene computes no
gradient, a scene without spot lights contains no spot code. The key holds
kinds, never values, so moving a light or editing a transfer function reuses
the compiled variant.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from .scene import AmbientLight, DirectionalLight, PointLight, RenderSettings, Scene, SpotLight

GRID_UNIFORM = "uniform"
GRID_RECTILINEAR_SEARCH = "rectilinear-search"  # the paper's per-axis binary search
GRID_RECTILINEAR_TABLE = "rectilinear-table"  # O(1) exact bucket table (device.BucketTable)


@dataclass(frozen=True)
class EffectSet:
    precision: str = "float32"
    grid: str = GRID_UNIFORM
    interpolation: str = "trilinear"
    compositing: str = "physical"
    projection: str = "perspective"  # orthographic: every ray has the same direction, step and segment ratio
    gradient: str = "paper"  # paper | analytic | central (SPEC 3; only when normals are needed)
    shading: bool = True  # False: emission-absorption only (I = c)
    ambient: bool = False
    diffuse: bool = False
    specular: bool = False
    directional: bool = False
    point: bool = False
    spot: bool = False

    @property
    def normals(self) -> bool:
        """Gradients and normals are needed only by diffuse or specular terms."""
        return self.shading and (self.diffuse or self.specular)

    @property
    def node_gradients(self) -> bool:
        """The precomputed node-gradient volume is read (paper gradients, or nearest interpolation)."""
        return self.normals and (self.gradient == "paper" or self.interpolation == "nearest")

    def describe(self) -> str:
        on = [f.name for f in fields(self) if isinstance(getattr(self, f.name), bool) and getattr(self, f.name)]
        if self.normals:
            on.append("normals")
        gradient = f" gradient={self.gradient}" if self.normals else ""
        return (f"precision={self.precision} grid={self.grid} interpolation={self.interpolation} "
                f"compositing={self.compositing} projection={self.projection}{gradient} effects=[{', '.join(on) or 'emission-absorption only'}] "
                f"variant={self.variant_name()}")

    def variant_name(self) -> str:
        """A short stable name for the compiled variant."""
        bits = "".join(c for c, on in zip("sadpPDS", (self.shading, self.ambient, self.diffuse, self.specular,
                                                      self.point, self.directional, self.spot)) if on)
        grid = {GRID_UNIFORM: "u", GRID_RECTILINEAR_SEARCH: "rs", GRID_RECTILINEAR_TABLE: "rt"}[self.grid]
        gradient = f"-g{self.gradient[0]}" if self.normals and self.gradient != "paper" else ""
        ortho = "-o" if self.projection == "orthographic" else ""
        return (f"{self.precision[-2:]}-{grid}-{self.interpolation[0]}-{self.compositing[:2]}-{bits or 'ea'}"
                f"{gradient}{ortho}")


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
