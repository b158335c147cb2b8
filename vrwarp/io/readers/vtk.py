"""VTK legacy files (``.vtk``, ASCII or BINARY; versions 2.0 to 5.1) of rectilinear datasets.

:func:`read_vtk` reads the header (:func:`_vtk_header`), then the keyword lines with a
:class:`_VtkParser` (one handler per keyword: the dataset's geometry, the POINT_DATA/CELL_DATA
sections and their attribute arrays, which BINARY files only locate and ASCII files convert only
when they may be returned), then builds the axes of the dataset kind (:data:`_GEOMETRY`), picks the
array (:mod:`._vtk_arrays`) and places it at the nodes or the cell centres.
"""

from __future__ import annotations

import math

from pathlib import Path
from typing import NamedTuple

import numpy as np

from ...errors import InputError
from ...scene import RectilinearGrid, UniformGrid
from ._files import _read_bytes
from ._grid import _volume
from ._text import _Reader
from ._vtk_arrays import _vtk_may_want, _vtk_name, _vtk_pick, _vtk_target, _VtkArray

_VTK_TYPES = {
    "unsigned_char": "u1", "char": "i1", "signed_char": "i1", "unsigned_short": "u2", "short": "i2",
    "unsigned_int": "u4", "int": "i4", "unsigned_long": "u8", "long": "i8", "float": "f4",
    "double": "f8", "vtkidtype": "i4",  # legacy files store vtkIdType as 32-bit int
    "vtktypeint8": "i1", "vtktypeuint8": "u1", "vtktypeint16": "i2", "vtktypeuint16": "u2",
    "vtktypeint32": "i4", "vtktypeuint32": "u4", "vtktypeint64": "i8", "vtktypeuint64": "u8",
    "vtktypefloat32": "f4", "vtktypefloat64": "f8",
}
_VTK_DATASETS = ("STRUCTURED_POINTS", "RECTILINEAR_GRID", "STRUCTURED_GRID")


def read_vtk(path, *, array: str | None = None, with_info: bool = False, nonfinite=None):
    """Read a VTK legacy file (``.vtk``, ASCII or BINARY; versions 2.0 to 5.1).

    Datasets: ``STRUCTURED_POINTS`` (DIMENSIONS, ORIGIN, SPACING or ASPECT_RATIO ->
    :class:`UniformGrid`), ``RECTILINEAR_GRID`` (X/Y/Z_COORDINATES -> :class:`RectilinearGrid`)
    and ``STRUCTURED_GRID`` whose POINTS form an axis-aligned tensor product (-> rectilinear;
    curvilinear grids are refused). Point and cell attributes: ``SCALARS`` (any VTK type,
    LOOKUP_TABLE optional), ``FIELD`` arrays; VECTORS, NORMALS, TENSORS, COLOR_SCALARS,
    TEXTURE_COORDINATES, LOOKUP_TABLE and METADATA blocks are read past.

    Order: VTK stores x fastest; values are transposed to ``[i, j, k]``. BINARY data is
    big-endian (the legacy spec). Point data sits at the nodes. **Cell data** is placed at
    the cell centres: a grid of (nx-1, ny-1, nz-1) nodes at the midpoints of the cell edges
    (the volume then ends half a cell inside the dataset's outer faces).

    ``array``: which array to read - a name (as in the file, %XX decoded), optionally
    prefixed ``"point:"``/``"cell:"`` when both sections hold one of that name, with
    ``"[c]"`` for component c or ``"[magnitude]"`` of a multi-component array (SCALARS with
    several components, VECTORS, FIELD arrays). None: the first one-component SCALARS of
    the point data, else of the cell data, else the first one-component FIELD array
    (point, then cell).

    Values keep the declared type (``float`` -> float32, ``short`` -> int16, ...);
    a magnitude is float64. Lengths are whatever the file's coordinates are in.
    """
    p = Path(path)
    p = Path(path)
    buf = _read_bytes(p)
    r = _Reader(p, buf)
    version, title, binary, dataset = _vtk_header(r, buf)
    vf = _VtkParser(r, buf, binary, dataset, _vtk_target(array))
    vf.parse()
    if vf.dims is None:
        raise r.err(f"DATASET {dataset} without DIMENSIONS")
    axes = _GEOMETRY[dataset](vf)
    chosen = _vtk_pick(r, vf.arrays, vf.target, array)
    arr, comp = chosen
    sec = arr.section
    values = vf.placed_values(arr, comp)
    vol = _volume(p, values, vf.grid(axes, sec), None, nonfinite)
    if not with_info:
        return vol
    dims = vf.dims
    info = {
        "format": "vtk", "version": version, "title": title, "encoding": "binary" if binary else "ascii",
        "dataset": dataset, "dimensions": list(dims),
        "arrays": [(a.section, a.name, a.kind, a.ncomp, str(a.dtype if a.dtype == "bit" else
                                                             np.dtype(a.dtype).newbyteorder("=").name))
                   for a in vf.arrays],
        "array": arr.name, "component": comp, "placement": sec,
    }
    return vol, info


def _vtk_header(r: _Reader, buf: bytes):
    """Lines 1-3 and the DATASET line -> (version, title, binary, dataset kind)."""
    head = r.raw_line()
    if head is None:
        raise r.err("empty file (expected '# vtk DataFile Version x.x' on line 1)")
    if not head[1].strip().lower().startswith("# vtk datafile version"):
        if buf.lstrip()[:5] in (b"<?xml", b"<VTKF"):
            raise r.err("is a VTK XML file (.vti/.vtr/...); only legacy .vtk files are supported", line=1)
        raise r.err(f"not a VTK legacy file: expected '# vtk DataFile Version x.x', got {head[1][:60]!r}", line=1)
    version = head[1].strip()[len("# vtk DataFile Version"):].strip()
    title = r.raw_line()
    if title is None:
        raise r.err("truncated: expected the title on line 2")
    fmt = r.raw_line()
    if fmt is None or fmt[1].strip().upper() not in ("ASCII", "BINARY"):
        got = "the end of the file" if fmt is None else repr(fmt[1].strip())
        raise r.err(f"expected 'ASCII' or 'BINARY', got {got}", line=3)
    binary = fmt[1].strip().upper() == "BINARY"
    line = r.next_line()
    toks = line[1].split() if line else []
    if len(toks) < 2 or toks[0].upper() != "DATASET":
        got = "the end of the file" if line is None else repr(line[1].strip())
        raise r.err(f"expected 'DATASET <type>', got {got}", line=line[0] if line else None)
    dataset = toks[1].upper()
    if dataset not in _VTK_DATASETS:
        raise r.err(f"DATASET {toks[1]} is not supported (vrwarp reads {', '.join(_VTK_DATASETS)} "
                    f"- rectilinear volumes)", line=line[0])
    return version, title[1], binary, dataset


class _Keyword(NamedTuple):
    """One keyword line: its number, text, tokens and the upper-cased first token."""

    lineno: int
    text: str
    toks: list
    kw: str


def _args(r: _Reader, line: _Keyword, spec: str, names: str) -> list:
    """The keyword's arguments by spec ('i' int, 'f' float, 's' string); names are for the message."""
    vals = []
    if len(line.toks) - 1 < len(spec):
        raise r.err(f"expected '{line.kw} {names}', got {line.text.strip()!r}", line=line.lineno)
    for k, t in zip(spec, line.toks[1:]):
        try:
            vals.append(int(t) if k == "i" else float(t) if k == "f" else t)
        except ValueError:
            raise r.err(f"expected '{line.kw} {names}', got {line.text.strip()!r} ({t!r} is not "
                        f"{'an integer' if k == 'i' else 'a number'})", line=line.lineno) from None
    return vals


class _VtkParser:
    """What the keyword lines of one file say: geometry, sections and attribute arrays."""

    def __init__(self, r: _Reader, buf: bytes, binary: bool, dataset: str, target):
        self.r, self.buf, self.binary, self.dataset, self.target = r, buf, binary, dataset, target
        self.dims = None
        self.dims_line = None
        self.origin, self.spacing = [0.0, 0.0, 0.0], [1.0, 1.0, 1.0]
        self.spacing_line = None
        self.coords: dict[int, tuple[np.ndarray, int]] = {}
        self.points = None
        self.arrays: list[_VtkArray] = []
        self.section, self.nsec = None, None

    def parse(self) -> None:
        """Every keyword line to the end of the file, each to its handler in :data:`_KEYWORDS`."""
        while True:
            line = self.r.next_line()
            if line is None:
                return
            lineno, text = line
            toks = text.split()
            kl = _Keyword(lineno, text, toks, toks[0].upper())
            handler = _KEYWORDS.get(kl.kw)
            if handler is None:
                raise self.r.err(f"unexpected {toks[0]!r} (expected a VTK keyword such as DIMENSIONS, POINT_DATA, "
                                 f"CELL_DATA, SCALARS, FIELD)", line=lineno)
            handler(self, kl)

    # ..... data-array readers

    def vtk_dtype(self, tok: str, lineno: int):
        t = tok.lower()
        if t == "bit":
            return "bit"
        if t not in _VTK_TYPES:
            raise self.r.err(f"unknown data type {tok!r} (expected one of {', '.join(_VTK_TYPES)} or bit)",
                             line=lineno)
        return np.dtype(">" + _VTK_TYPES[t])

    def bin_span(self, nbytes: int, what: str, lineno: int) -> int:
        """Skip nbytes of binary data; their start offset."""
        r = self.r
        left = len(self.buf) - r.pos
        if nbytes > left:
            raise r.err(f"truncated: {what} (line {lineno}) needs {nbytes} bytes of binary data at "
                        f"byte offset {r.pos}, only {left} remain")
        start = r.pos
        r.skip_bytes(nbytes)
        return start

    def read_now(self, n: int, dtype, what: str, lineno: int):
        """Read n values of dtype (np.dtype, big-endian for BINARY; or "bit": skipped -> None)."""
        if self.binary:
            if dtype == "bit":
                self.bin_span((n + 7) // 8, what, lineno)
                return None
            start = self.bin_span(n * dtype.itemsize, what, lineno)
            return np.frombuffer(self.buf, dtype=dtype, count=n, offset=start).astype(dtype.newbyteorder("="))
        if dtype == "bit":
            self.r.gather(n, what, dtype=None)
            return None
        return self.r.gather(n, what, dtype=dtype.newbyteorder("="))

    def need_section(self, kw: str, lineno: int) -> None:
        if self.section is None:
            raise self.r.err(f"{kw} before POINT_DATA or CELL_DATA", line=lineno)

    def add_array(self, kind, name, ncomp, ntuples, dtype, lineno, what, sec, *, selectable=True) -> None:
        """Register an attribute array; convert it only if it may be the one returned.

        BINARY: remember the byte offset and skip (loading later is a slice). ASCII:
        convert now if it may be wanted, else only count the values.
        """
        n = ncomp * ntuples
        arr = _VtkArray(sec if selectable else "other", name, ncomp, ntuples, dtype, kind, lineno, None)
        if self.binary:
            if dtype == "bit":
                self.bin_span((n + 7) // 8, what, lineno)
            else:
                start = self.bin_span(n * dtype.itemsize, what, lineno)
                buf = self.buf
                arr.loader = lambda: np.frombuffer(buf, dtype=dtype, count=n, offset=start).astype(
                    dtype.newbyteorder("="))
        elif dtype != "bit" and _vtk_may_want(self.target, arr, self.arrays):
            data = self.read_now(n, dtype, what, lineno)
            arr.loader = lambda: data
        else:
            self.r.gather(n, what, dtype=None)
        self.arrays.append(arr)

    # ..... geometry keywords

    def dimensions(self, kl: _Keyword) -> None:
        self.dims = _args(self.r, kl, "iii", "NX NY NZ")
        self.dims_line = kl.lineno
        if any(d < 1 for d in self.dims):
            raise self.r.err(f"DIMENSIONS must be >= 1, got {self.dims}", line=kl.lineno)

    def origin_or_spacing(self, kl: _Keyword) -> None:
        if self.dataset != "STRUCTURED_POINTS":
            raise self.r.err(f"{kl.kw} in a {self.dataset} dataset", line=kl.lineno)
        v = _args(self.r, kl, "fff", "X Y Z")
        if kl.kw == "ORIGIN":
            self.origin = v
        else:
            self.spacing, self.spacing_line = v, kl.lineno

    def coordinates(self, kl: _Keyword) -> None:
        kw, lineno = kl.kw, kl.lineno
        if self.dataset != "RECTILINEAR_GRID":
            raise self.r.err(f"{kw} in a {self.dataset} dataset", line=lineno)
        n, tname = _args(self.r, kl, "is", "N TYPE")
        dt = self.vtk_dtype(tname, lineno)
        if dt == "bit":
            raise self.r.err(f"{kw}: bit coordinates are not supported", line=lineno)
        vals = self.read_now(n, dt, f"{kw} ({n} values)", lineno)
        self.coords["XYZ".index(kw[0])] = (vals.astype(np.float64), lineno)

    def structured_points(self, kl: _Keyword) -> None:
        lineno = kl.lineno
        if self.dataset != "STRUCTURED_GRID":
            raise self.r.err(f"POINTS in a {self.dataset} dataset", line=lineno)
        n, tname = _args(self.r, kl, "is", "N TYPE")
        dt = self.vtk_dtype(tname, lineno)
        if dt == "bit":
            raise self.r.err("POINTS: bit coordinates are not supported", line=lineno)
        self.points = (self.read_now(3 * n, dt, f"POINTS ({n} points)", lineno).astype(np.float64), n, lineno)

    # ..... sections and their attribute arrays

    def data_section(self, kl: _Keyword) -> None:
        kw, lineno, dims = kl.kw, kl.lineno, self.dims
        (n,) = _args(self.r, kl, "i", "N")
        if dims is None:
            raise self.r.err(f"{kw} before DIMENSIONS", line=lineno)
        expect = (math.prod(dims) if kw == "POINT_DATA"
                  else math.prod(max(d - 1, 1) for d in dims))
        if n != expect:
            what = "points" if kw == "POINT_DATA" else "cells"
            raise self.r.err(f"{kw} {n}, but DIMENSIONS {dims[0]} {dims[1]} {dims[2]} (line {self.dims_line}) "
                             f"has {expect} {what}", line=lineno)
        self.section, self.nsec = ("point" if kw == "POINT_DATA" else "cell"), n

    def scalars(self, kl: _Keyword) -> None:
        r, kw, lineno, nsec = self.r, kl.kw, kl.lineno, self.nsec
        self.need_section(kw, lineno)
        name, tname = _args(r, kl, "ss", "NAME TYPE [NCOMP]")
        ncomp = 1
        if len(kl.toks) > 3:
            (ncomp,) = _args(r, kl, "ssi", "NAME TYPE NCOMP")[2:]
            if not 1 <= ncomp <= 4:
                raise r.err(f"SCALARS {name}: the component count must be 1..4, got {ncomp}", line=lineno)
        dt = self.vtk_dtype(tname, lineno)
        nxt = r.peek_line()
        if nxt is not None and nxt[1].split()[0].upper() == "LOOKUP_TABLE":
            r.next_line()
        self.add_array("SCALARS", _vtk_name(name), ncomp, nsec, dt, lineno,
                       f"SCALARS {_vtk_name(name)!r} ({nsec} x {ncomp} values)", self.section)

    def lookup_table(self, kl: _Keyword) -> None:
        self.need_section(kl.kw, kl.lineno)
        _, size = _args(self.r, kl, "si", "NAME SIZE")
        self.read_now(4 * size, np.dtype("u1" if self.binary else "f8"), f"LOOKUP_TABLE ({size} RGBA)", kl.lineno)

    def color_scalars(self, kl: _Keyword) -> None:
        self.need_section(kl.kw, kl.lineno)
        name, m = _args(self.r, kl, "si", "NAME NVALUES")
        self.add_array("COLOR_SCALARS", _vtk_name(name), m, self.nsec,
                       np.dtype("u1") if self.binary else np.dtype("f4"), kl.lineno,
                       f"COLOR_SCALARS {_vtk_name(name)!r}", self.section)

    def vectors(self, kl: _Keyword) -> None:
        """VECTORS, NORMALS, TENSORS and TENSORS6."""
        kw, lineno = kl.kw, kl.lineno
        self.need_section(kw, lineno)
        name, tname = _args(self.r, kl, "ss", "NAME TYPE")
        ncomp = {"VECTORS": 3, "NORMALS": 3, "TENSORS": 9, "TENSORS6": 6}[kw]
        self.add_array(kw, _vtk_name(name), ncomp, self.nsec, self.vtk_dtype(tname, lineno), lineno,
                       f"{kw} {_vtk_name(name)!r}", self.section)

    def texture_coordinates(self, kl: _Keyword) -> None:
        kw, lineno = kl.kw, kl.lineno
        self.need_section(kw, lineno)
        name, m, tname = _args(self.r, kl, "sis", "NAME DIM TYPE")
        self.add_array(kw, _vtk_name(name), m, self.nsec, self.vtk_dtype(tname, lineno), lineno,
                       f"{kw} {_vtk_name(name)!r}", self.section, selectable=False)

    def ids(self, kl: _Keyword) -> None:
        """GLOBAL_IDS and PEDIGREE_IDS."""
        kw, lineno = kl.kw, kl.lineno
        self.need_section(kw, lineno)
        name, tname = _args(self.r, kl, "ss", "NAME TYPE")
        self.add_array(kw, _vtk_name(name), 1, self.nsec, self.vtk_dtype(tname, lineno), lineno, f"{kw} {name!r}",
                       self.section, selectable=False)

    def field(self, kl: _Keyword) -> None:
        r, lineno = self.r, kl.lineno
        _, narr = _args(r, kl, "si", "NAME NARRAYS")
        for _k in range(narr):
            aline = r.next_line()
            if aline is None:
                raise r.err(f"truncated: FIELD (line {lineno}) announces {narr} arrays, found {_k}")
            at = aline[1].split()
            if at and at[0].upper() == "NULL_ARRAY":
                continue
            if len(at) < 4:
                raise r.err(f"expected a FIELD array line 'NAME NCOMP NTUPLES TYPE', got {aline[1].strip()!r}",
                            line=aline[0])
            try:
                ncomp, ntup = int(at[1]), int(at[2])
            except ValueError:
                raise r.err(f"expected a FIELD array line 'NAME NCOMP NTUPLES TYPE', got "
                            f"{aline[1].strip()!r}", line=aline[0]) from None
            if at[3].lower() == "string":
                raise r.err(f"FIELD array {at[0]!r}: string arrays are not supported", line=aline[0])
            dt = self.vtk_dtype(at[3], aline[0])
            # arrays of the dataset's own field data (e.g. TIME) are not volumes
            on_grid = self.section is not None and ntup == self.nsec
            self.add_array("FIELD", _vtk_name(at[0]), ncomp, ntup, dt, aline[0],
                           f"FIELD array {_vtk_name(at[0])!r} ({ntup} x {ncomp} values)", self.section,
                           selectable=on_grid)
            _skip_metadata(r)

    def metadata(self, kl: _Keyword) -> None:
        """A METADATA block: lines ending at a blank line."""
        while True:
            mline = self.r.raw_line()
            if mline is None or not mline[1].strip():
                return

    # ..... the volume

    def placed_values(self, arr: _VtkArray, comp) -> np.ndarray:
        """The chosen array (component or magnitude) as [i, j, k] on the nodes or the cell centres."""
        r, dims, dims_line = self.r, self.dims, self.dims_line
        if arr.section == "point":
            shape = tuple(dims)
        else:
            shape = tuple(d - 1 for d in dims)
            if min(shape) < 2:
                raise r.err(f"cell data on DIMENSIONS {dims[0]} {dims[1]} {dims[2]} (line {dims_line}) has "
                            f"{'x'.join(str(max(s, 1)) for s in shape)} cells; placed at the cell centres that "
                            f"is fewer than the 2 nodes per axis a volume needs")
        if min(shape) < 2:
            raise r.err(f"DIMENSIONS {dims[0]} {dims[1]} {dims[2]} (line {dims_line}): a volume needs at least 2 "
                        f"nodes along every axis (this dataset is {sum(d > 1 for d in dims)}-D)")
        flat = arr.values()
        if arr.ncomp > 1:
            flat = flat.reshape(-1, arr.ncomp)
            flat = (np.sqrt(np.sum(flat.astype(np.float64) ** 2, axis=1)) if comp == "magnitude"
                    else flat[:, comp])
        return flat.reshape(shape[2], shape[1], shape[0]).transpose(2, 1, 0)

    def grid(self, axes, sec: str):
        """The grid of the dataset's nodes (point data) or cell centres (cell data)."""
        if self.dataset == "STRUCTURED_POINTS":
            o = np.array(self.origin, dtype=np.float64)
            sp = np.array([s if s > 0 else 1.0 for s in self.spacing], dtype=np.float64)
            if sec == "cell":
                o = o + sp / 2
            return _wrap_grid(self.r, lambda: UniformGrid(origin=tuple(o), spacing=tuple(sp)))
        if sec == "cell":
            axes = [(c[:-1] + c[1:]) / 2 for c in axes]
        return _wrap_grid(self.r, lambda: RectilinearGrid(*axes))


#: VTK keyword -> its _VtkParser handler.
_KEYWORDS = {
    "DIMENSIONS": _VtkParser.dimensions,
    "ORIGIN": _VtkParser.origin_or_spacing, "SPACING": _VtkParser.origin_or_spacing,
    "ASPECT_RATIO": _VtkParser.origin_or_spacing,
    "X_COORDINATES": _VtkParser.coordinates, "Y_COORDINATES": _VtkParser.coordinates,
    "Z_COORDINATES": _VtkParser.coordinates,
    "POINTS": _VtkParser.structured_points,
    "POINT_DATA": _VtkParser.data_section, "CELL_DATA": _VtkParser.data_section,
    "SCALARS": _VtkParser.scalars,
    "LOOKUP_TABLE": _VtkParser.lookup_table,
    "COLOR_SCALARS": _VtkParser.color_scalars,
    "VECTORS": _VtkParser.vectors, "NORMALS": _VtkParser.vectors, "TENSORS": _VtkParser.vectors,
    "TENSORS6": _VtkParser.vectors,
    "TEXTURE_COORDINATES": _VtkParser.texture_coordinates,
    "GLOBAL_IDS": _VtkParser.ids, "PEDIGREE_IDS": _VtkParser.ids,
    "FIELD": _VtkParser.field,
    "METADATA": _VtkParser.metadata,
}


# ----------------------------------------------------------------------------- dataset kinds -> axes


def _structured_points_axes(vf: _VtkParser):
    """STRUCTURED_POINTS: no axes (the grid is uniform); SPACING must be > 0 on every axis with nodes."""
    for a in range(3):
        if vf.dims[a] > 1 and not vf.spacing[a] > 0:
            raise vf.r.err(f"SPACING must be > 0 on every axis, got {vf.spacing}", line=vf.spacing_line)
    return None


def _rectilinear_axes(vf: _VtkParser):
    """RECTILINEAR_GRID: the X/Y/Z_COORDINATES, one per DIMENSIONS entry, strictly increasing."""
    r, dims = vf.r, vf.dims
    axes = []
    for a, kw in enumerate(("X_COORDINATES", "Y_COORDINATES", "Z_COORDINATES")):
        if a not in vf.coords:
            raise r.err(f"RECTILINEAR_GRID without {kw}")
        c, cl = vf.coords[a]
        if c.size != dims[a]:
            raise r.err(f"{kw} has {c.size} values but DIMENSIONS (line {vf.dims_line}) says {dims[a]}", line=cl)
        bad = np.nonzero(np.diff(c) <= 0)[0]
        if bad.size:
            i = int(bad[0])
            raise r.err(f"{kw} must be strictly increasing: value {i} = {c[i]!r}, value {i + 1} = "
                        f"{c[i + 1]!r}", line=cl)
        axes.append(c)
    return axes


def _structured_grid_axes(vf: _VtkParser):
    """STRUCTURED_GRID: the axes of POINTS that form an axis-aligned tensor product."""
    r, dims = vf.r, vf.dims
    if vf.points is None:
        raise r.err("STRUCTURED_GRID without POINTS")
    pts, npts, pl = vf.points
    if npts != math.prod(dims):
        raise r.err(f"POINTS {npts}, but DIMENSIONS {dims} (line {vf.dims_line}) has {math.prod(dims)} points",
                    line=pl)
    return _tensor_axes(r, pts.reshape(dims[2], dims[1], dims[0], 3), pl)


#: DATASET kind -> the axes of its grid (None: uniform).
_GEOMETRY = {
    "STRUCTURED_POINTS": _structured_points_axes,
    "RECTILINEAR_GRID": _rectilinear_axes,
    "STRUCTURED_GRID": _structured_grid_axes,
}


def _wrap_grid(r: _Reader, make):
    try:
        return make()
    except InputError as exc:
        raise r.err(str(exc)) from None


def _skip_metadata(r: _Reader) -> None:
    """Skip a METADATA block (VTK >= 8 writes one after arrays); it ends at a blank line."""
    nxt = r.peek_line()
    if nxt is None or nxt[1].strip().upper() != "METADATA":
        return
    r.next_line()
    while True:
        line = r.raw_line()
        if line is None or not line[1].strip():
            return


def _tensor_axes(r: _Reader, pts: np.ndarray, lineno: int):
    """Axis coordinates of a STRUCTURED_GRID whose points are an axis-aligned tensor product."""
    x, y, z = pts[0, 0, :, 0], pts[0, :, 0, 1], pts[:, 0, 0, 2]
    ext = max(float(np.ptp(pts.reshape(-1, 3), axis=0).max()), 1e-30)
    tol = 1e-6 * ext
    ideal = np.stack(np.broadcast_arrays(x[None, None, :], y[None, :, None], z[:, None, None]), axis=-1)
    dev = float(np.max(np.abs(pts - ideal))) if pts.size else 0.0
    if dev > tol:
        raise r.err(f"STRUCTURED_GRID points are curvilinear (they deviate by {dev:.3g} from an axis-aligned "
                    f"tensor product of x, y, z coordinates); only rectilinear grids can be rendered", line=lineno)
    axes = []
    for a, c in enumerate((x, y, z)):
        bad = np.nonzero(np.diff(c) <= 0)[0]
        if bad.size and c.size > 1:
            i = int(bad[0])
            raise r.err(f"STRUCTURED_GRID {'xyz'[a]} coordinates must be strictly increasing along the grid "
                        f"(value {i} = {c[i]!r}, value {i + 1} = {c[i + 1]!r})", line=lineno)
        axes.append(np.array(c, dtype=np.float64))
    return axes
