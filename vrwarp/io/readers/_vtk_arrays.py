"""The attribute arrays of a VTK legacy file and how ``read_vtk(array=...)`` picks one."""

from __future__ import annotations

import re

import numpy as np

from ...errors import InputError
from ._text import _Reader


def _vtk_name(token: str) -> str:
    """VTK writers encode spaces and other special characters in names as %XX."""
    return re.sub(r"%([0-9A-Fa-f]{2})", lambda m: chr(int(m.group(1), 16)), token)


class _VtkArray:
    def __init__(self, section, name, ncomp, ntuples, dtype, kind, line, loader):
        self.section, self.name, self.ncomp, self.ntuples = section, name, ncomp, ntuples
        self.dtype, self.kind, self.line, self.loader = dtype, kind, line, loader
        self.data = None

    def values(self) -> np.ndarray:
        if self.data is None:
            self.data = self.loader()
        return self.data


def _vtk_target(array):
    """Parse array= into (section or None, name, component or None); None for 'pick the default'."""
    if array is None:
        return None
    if not isinstance(array, str) or not array:
        raise InputError(f"read_vtk array: expected an array name, got {array!r}")
    return array


def _vtk_split(spec: str):
    """Candidate (section, name, component) readings of an array= string, most literal first."""
    out = []
    for sec, rest in ((None, spec),) + tuple((s, spec[len(s) + 1:]) for s in ("point", "cell")
                                             if spec.startswith(s + ":")):
        out.append((sec, rest, None))
        m = re.fullmatch(r"(.*)\[(\d+|magnitude)\]", rest)
        if m:
            comp = m.group(2)
            out.append((sec, m.group(1), "magnitude" if comp == "magnitude" else int(comp)))
    return out


def _vtk_may_want(target, arr: _VtkArray, before: list) -> bool:
    """Whether an ASCII array must be converted now (it might be returned)."""
    if arr.section not in ("point", "cell"):
        return False
    if target is None:  # the first one-component SCALARS / FIELD array of each section
        return arr.kind in ("SCALARS", "FIELD") and arr.ncomp == 1 and not any(
            b.kind == arr.kind and b.ncomp == 1 and b.section == arr.section for b in before)
    return any(name == arr.name and sec in (None, arr.section) for sec, name, _ in _vtk_split(target))


def _vtk_pick(r: _Reader, arrays: list, target, spec):
    cand = [a for a in arrays if a.section in ("point", "cell") and a.kind != "TEXTURE_COORDINATES"
            and a.kind not in ("GLOBAL_IDS", "PEDIGREE_IDS") and a.dtype != "bit"]

    def listing():
        names = [f"{a.section}:{a.name} ({a.kind}{', %d components' % a.ncomp if a.ncomp > 1 else ''})"
                 for a in cand]
        return ", ".join(names) or "none"

    if target is None:
        for sec in ("point", "cell"):
            for a in cand:
                if a.section == sec and a.kind == "SCALARS" and a.ncomp == 1:
                    return a, None
        for sec in ("point", "cell"):
            for a in cand:
                if a.section == sec and a.kind == "FIELD" and a.ncomp == 1:
                    return a, None
        raise r.err(f"no one-component scalar array in the point or cell data; arrays: {listing()} "
                    f"(pass array='NAME[c]' or 'NAME[magnitude]' for a component of a vector)")
    for sec, name, comp in _vtk_split(spec):
        hits = [a for a in cand if a.name == name and sec in (None, a.section)]
        if not hits:
            continue
        if len(hits) > 1:
            raise r.err(f"array {name!r} is in both the point and the cell data; pass array='point:{name}' "
                        f"or 'cell:{name}'")
        a = hits[0]
        if comp is None and a.ncomp > 1:
            raise r.err(f"array {a.section}:{a.name} has {a.ncomp} components; vrwarp renders scalars - pass "
                        f"array='{spec}[c]' (c = 0..{a.ncomp - 1}) or '{spec}[magnitude]'", line=a.line)
        if isinstance(comp, int) and comp >= a.ncomp:
            raise r.err(f"array {a.section}:{a.name} has {a.ncomp} components; component {comp} does not "
                        f"exist", line=a.line)
        return a, comp
    raise r.err(f"no array {spec!r}; arrays: {listing()}")
