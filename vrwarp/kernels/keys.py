"""The keys the kernel factories are specialized on (rendering model §7). No Warp here: host code imports it freely.

An :class:`EffectSet` holds kinds, never values, so moving a light or editing a
transfer function reuses the compiled variant. The grid kind is a closed set of
string-valued enum members: each compares and hashes equal to its string, so a
key built from strings and one built from members are the same cache entry.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, fields


class GridKey(enum.StrEnum):
    """How a sample finds its cell (rendering model §2)."""

    UNIFORM = "uniform"
    RECTILINEAR_SEARCH = "rectilinear-search"  # the paper's per-axis binary search
    RECTILINEAR_TABLE = "rectilinear-table"  # O(1) exact bucket table (device.BucketTable)


GRID_UNIFORM = GridKey.UNIFORM
GRID_RECTILINEAR_SEARCH = GridKey.RECTILINEAR_SEARCH
GRID_RECTILINEAR_TABLE = GridKey.RECTILINEAR_TABLE


@dataclass(frozen=True)
class CodePaths:
    """Kernel code paths kept side by side so that each can be measured (``Levers``; docs/performance.md's
    levers 2, 3 and 5). Part of the compile key as an EffectSet is, but a renderer's choice, never a scene's;
    True is the newer path, and every choice gives the same image bit for bit."""

    packed_nodes: bool = True  # CPU tile kernel: the vec4 node trilinear as packed SIMD (interp.trilinear_packed)
    unrolled_search: bool = True  # knot and cell search unrolled to a fixed depth, no short-circuit branch
    packed_list: bool = True  # the live list as one array of (pixel, cell, fraction) records (types.LiveEntry)
    batched_shading: bool = True  # CPU tile kernel: the plane's list work in batches of short stages (batched.py)
    batched_candidates: bool = True  # CPU tile kernel: process 2's candidates in batches, without a branch
    avx512: bool = True  # batches: explicit AVX-512 vectors where the CPU has them (knots in registers, candidates)


@dataclass(frozen=True)
class EffectSet:
    precision: str = "float32"
    grid: str = GRID_UNIFORM
    interpolation: str = "trilinear"
    compositing: str = "physical"
    projection: str = "perspective"  # orthographic: every ray has the same direction, step and segment ratio
    gradient: str = "paper"  # paper | analytic | central (rendering model §3; only when normals are needed)
    shading: bool = True  # False: emission-absorption only (I = c)
    ambient: bool = False
    diffuse: bool = False
    specular: bool = False
    directional: bool = False
    point: bool = False
    spot: bool = False
    # effects beyond the paper (rendering model §13)
    blend: str = "composite"  # composite | mip | minip | average; not composite: unshaded, no lights
    shadows: bool = False  # some contributing directional, point or spot light casts shadows
    gradient_opacity: bool = False  # the opacity is multiplied by g(|grad v|): gradients even when unshaded
    clipping: bool = False  # clipping planes or a crop box cut samples off
    color_field: bool = False  # the TF colour is looked up at a second field's value
    # opt-in approximations (RenderSettings.shading / transfer_table / gradient_storage; docs/accuracy.md)
    shading_table: bool = False  # unshadowed directional lights shaded from a per-frame table of normal directions
    transfer_table: bool = False  # colour and corrected opacity looked up in a baked table, not at the knots
    gradient_storage: str = "exact"  # exact | float16: how the node gradients are stored (node_gradients only)
    # the values' type on the device: "" (the precision's float) or the data's own integer type, widened
    # in the kernels (exact: every uint8/int8/uint16/int16 is a float32)
    value_type: str = ""
    face_split: bool = False  # pre-integrated segments split at the cell faces they cross (preintegration="faces")

    @property
    def normals(self) -> bool:
        """Normals are needed only by diffuse or specular terms."""
        return self.shading and (self.diffuse or self.specular)

    @property
    def gradients(self) -> bool:
        """A sample gradient is computed: for normals, or for gradient opacity (also unshaded)."""
        return self.normals or self.gradient_opacity

    @property
    def node_gradients(self) -> bool:
        """The precomputed node-gradient volume is read (paper gradients, or nearest interpolation)."""
        return self.gradients and (self.gradient == "paper" or self.interpolation == "nearest")

    @property
    def fused_blend(self) -> bool:
        """A blend mode whose samples process 2 takes at once (no list): every one but gradient opacity."""
        return self.blend != "composite" and not self.gradient_opacity

    def advance_blend_keys(self) -> dict:
        """What process 2 needs to know of the blend mode (sweep.advance_func's keywords)."""
        return dict(blend=self.blend, fused_blend=self.fused_blend, nearest=self.interpolation == "nearest",
                    color_field=self.color_field and self.fused_blend, value_type=self.value_type,
                    face_split=self.face_split)

    def describe(self) -> str:
        on = [f.name for f in fields(self) if isinstance(getattr(self, f.name), bool) and getattr(self, f.name)]
        if self.normals:
            on.append("normals")
        gradient = f" gradient={self.gradient}" if self.gradients else ""
        blend = f" blend={self.blend}" if self.blend != "composite" else ""
        if self.gradient_storage != "exact":
            gradient += f" gradient_storage={self.gradient_storage}"
        return (f"precision={self.precision} grid={self.grid} interpolation={self.interpolation} "
                f"compositing={self.compositing}{blend} projection={self.projection}{gradient} effects=[{', '.join(on) or 'emission-absorption only'}] "
                f"variant={self.variant_name()}")

    def variant_name(self) -> str:
        """A short stable name for the compiled variant."""
        bits = "".join(c for c, on in zip("sadpPDS", (self.shading, self.ambient, self.diffuse, self.specular,
                                                      self.point, self.directional, self.spot)) if on)
        grid = {GRID_UNIFORM: "u", GRID_RECTILINEAR_SEARCH: "rs", GRID_RECTILINEAR_TABLE: "rt"}[self.grid]
        gradient = f"-g{self.gradient[0]}" if self.gradients and self.gradient != "paper" else ""
        ortho = "-o" if self.projection == "orthographic" else ""
        return (f"{self.precision[-2:]}-{grid}-{self.interpolation[0]}-{self.compositing[:2]}-{bits or 'ea'}"
                f"{gradient}{ortho}{self._beyond_suffix()}")

    def _beyond_suffix(self) -> str:
        """The effects beyond the paper, '' when none (the paper's variants keep their names)."""
        blend = {"composite": "", "mip": "-mip", "minip": "-minip", "average": "-avg"}[self.blend]
        flags = (("-sh", self.shadows), ("-go", self.gradient_opacity), ("-cl", self.clipping),
                 ("-cf", self.color_field), ("-st", self.shading_table), ("-tt", self.transfer_table),
                 ("-g16", self.gradient_storage == "float16"), ("-pf", self.face_split))
        values = f"-v{self.value_type[0]}{self.value_type.lstrip('uint')}" if self.value_type else ""
        return blend + "".join(tag for tag, on in flags if on) + values
