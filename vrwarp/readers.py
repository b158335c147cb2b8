"""Readers for the volume formats simulation codes write, each returning a :class:`vrwarp.Volume`.

NumPy only (no Warp, pxr or OpenImageIO). ``docs/formats.md`` is the user-facing page;
in short:

=============  ==============================  ===========================================
format token   files                           reader
=============  ==============================  ===========================================
``cube``       Gaussian cube ``.cube``/``.cub``  :func:`read_cube` (lengths in bohr, or Å
                                               when the voxel counts are negative)
``chgcar``     VASP ``CHGCAR``, ``CHG``,        :func:`read_chgcar` (Å; values divided by
               ``AECCAR*``, ``PARCHG*``,        the cell volume)
               ``LOCPOT``, ``ELFCAR``
``vtk``        VTK legacy ``.vtk`` (ASCII or    :func:`read_vtk` (STRUCTURED_POINTS,
               big-endian BINARY)               RECTILINEAR_GRID, axis-aligned
                                               STRUCTURED_GRID; point or cell data)
``json``       raw binary + JSON sidecar        :func:`read_raw_json`
=============  ==============================  ===========================================

Every reader returns ``values[i, j, k]`` = the value at ``(x[i], y[j], z[k])`` (SPEC 1),
keeps the file's length units (grid origin, spacing and coordinates are in them; nothing
is rescaled unless a ``units=`` argument asks for it) and the stored element type
(binary formats) or float64 (text formats). Files may be gzip-compressed (detected from
the content). ``with_info=True`` returns ``(volume, info)`` with what the file says
besides the field (atoms, comments, units, array names, ...).

Problems with a file raise :class:`vrwarp.errors.SceneFileError` naming the file and,
where there is one, the line (text formats), byte offset (binary data) or JSON field.
"""

from __future__ import annotations

import gzip
import inspect
import json
import math
import os
import re
import zlib
from pathlib import Path

import numpy as np

from .errors import InputError, SceneFileError
from .scene import RectilinearGrid, UniformGrid, Volume

__all__ = [
    "BOHR_IN_ANGSTROM", "READERS", "format_for", "raw_dtype", "read_array", "read_chgcar", "read_cube",
    "read_raw_json", "read_vtk", "read_volume",
]

#: CODATA 2018 Bohr radius in ångström (1 bohr = 0.529177210903 Å).
BOHR_IN_ANGSTROM = 0.529177210903

# Lattice axes whose unit directions have |cos(angle)| below this are orthogonal, and
# directions within it of the x, y, z unit vectors are axis-aligned. Text files print
# 6 decimals, so a rotated orthogonal cell shows ~1e-6; the mildest real skews
# (monoclinic cells a few degrees off 90) are ~1e-2 and above.
AXIS_TOLERANCE = 1e-4


# ----------------------------------------------------------------------------- shared helpers


def _err(path, msg: str, line: int | None = None) -> SceneFileError:
    where = f"{path}, line {line}" if line else f"{path}"
    return SceneFileError(f"{where}: {msg}")


def _read_bytes(path) -> bytes:
    p = Path(path)
    try:
        data = p.read_bytes()
    except IsADirectoryError:
        raise _err(p, "cannot read: is a directory") from None
    except OSError as exc:
        raise _err(p, f"cannot read: {exc.strerror or exc}") from None
    if data[:2] == b"\x1f\x8b":
        try:
            data = gzip.decompress(data)
        except (OSError, EOFError, zlib.error) as exc:
            raise _err(p, f"gzip-compressed data is corrupt or truncated ({exc})") from None
    return data


def _is_text(token: str) -> bool:
    """A token that starts a keyword/text line (not a number, not nan/inf)."""
    return token[:1].isalpha() and token.lower() not in ("nan", "inf", "infinity")


class _Reader:
    """Line-by-line reading of a byte buffer, with 1-based line numbers for messages.

    Text lines and raw binary blocks can be mixed (VTK legacy BINARY files); line
    numbers count newline bytes the way an editor would.
    """

    def __init__(self, path, buf: bytes):
        self.path, self.buf, self.pos, self.line = path, buf, 0, 1

    def err(self, msg: str, line: int | None = None) -> SceneFileError:
        return _err(self.path, msg, line)

    def state(self):
        return (self.pos, self.line)

    def restore(self, state) -> None:
        self.pos, self.line = state

    def raw_line(self):
        """The next line as (lineno, text), blank or not; None at the end of the file."""
        if self.pos >= len(self.buf):
            return None
        end = self.buf.find(b"\n", self.pos)
        if end < 0:
            end = len(self.buf)
        text = self.buf[self.pos:end].decode("latin-1").rstrip("\r")
        lineno = self.line
        self.pos, self.line = end + 1, self.line + 1
        return lineno, text

    def next_line(self):
        """The next non-blank line as (lineno, text); None at the end of the file."""
        while True:
            r = self.raw_line()
            if r is None or r[1].strip():
                return r

    def peek_line(self):
        s = self.state()
        r = self.next_line()
        self.restore(s)
        return r

    def skip_bytes(self, n: int) -> None:
        self.line += self.buf.count(b"\n", self.pos, self.pos + n)
        self.pos += n

    def gather(self, n: int, what: str, dtype=np.float64):
        """Read n whitespace-separated numbers from the following lines.

        The numbers must end at a line end; a line starting with text (a keyword) or the
        end of the file before n numbers is "truncated". dtype None: count only.
        """
        tokens: list[str] = []
        spans: list[tuple[int, int]] = []  # (line number, index of its first token)
        while len(tokens) < n:
            before = self.state()
            r = self.next_line()
            if r is None:
                lines = f" (lines {spans[0][0]}-{spans[-1][0]})" if spans else ""
                raise self.err(f"truncated: {what} needs {n} values, the file ends after "
                               f"{len(tokens)}{lines}")
            lineno, text = r
            parts = text.split()
            if _is_text(parts[0]):
                self.restore(before)
                raise self.err(f"truncated: {what} needs {n} values, found {len(tokens)} before "
                               f"{parts[0]!r}", line=lineno)
            spans.append((lineno, len(tokens)))
            tokens.extend(parts)
        if len(tokens) > n:
            raise self.err(f"{len(tokens) - n} value(s) more than the {n} of {what} "
                           f"(wrong counts in the header?)", line=spans[-1][0])
        if dtype is None:
            return None

        def line_of(idx: int) -> int:
            line = spans[0][0]
            for ln, first in spans:
                if first > idx:
                    break
                line = ln
            return line

        return _to_array(tokens, np.dtype(dtype), lambda idx, tok: self.err(
            f"{what}: {tok!r} is not a number", line=line_of(idx)))


def _raise_first_unparsable(parsed: list[str], tokens: list[str], parse, bad) -> None:
    """Raise bad(index, token) for the first of ``parsed`` that ``parse`` rejects (none: return)."""
    for idx, t in enumerate(parsed):
        try:
            parse(t)
        except ValueError:
            raise bad(idx, tokens[idx]) from None


def _to_array(tokens: list[str], dtype: np.dtype, bad) -> np.ndarray:
    """Tokens -> array of dtype; bad(index, token) makes the error for the first bad token."""
    if dtype.kind == "f":
        try:
            return np.array(tokens, dtype=np.float64).astype(dtype, copy=False)
        except (ValueError, OverflowError):
            pass
        fixed = [t.replace("D", "E").replace("d", "e") for t in tokens]  # Fortran 1.0D-03
        try:
            return np.array(fixed, dtype=np.float64).astype(dtype, copy=False)
        except (ValueError, OverflowError):
            _raise_first_unparsable(fixed, tokens, float, bad)
            raise
    try:
        arr = np.array(tokens, dtype=np.int64)
    except (ValueError, OverflowError):
        _raise_first_unparsable(tokens, tokens, int, bad)
        raise
    info = np.iinfo(dtype)
    out = np.nonzero((arr < info.min) | (arr > info.max))[0]
    if out.size:
        raise bad(int(out[0]), f"{tokens[int(out[0])]} (out of range for {dtype.name})")
    return arr.astype(dtype)


def _fields(reader: _Reader, desc: str, kinds: str, optional: str = "", line=None):
    """Parse one header line as numbers: kinds 'i' (int) / 'f' (float) per field.

    desc names the fields for the message, e.g. "'NATOMS X0 Y0 Z0'". Returns the list
    and the line number.
    """
    r = line if line is not None else reader.raw_line()
    if r is None:
        raise reader.err(f"truncated: the file ends where {desc} was expected")
    lineno, text = r
    parts = text.split()
    if len(parts) < len(kinds):
        raise reader.err(f"expected {desc}, got {text.strip()!r}", line=lineno)
    out = []
    for k, tok in zip(kinds + optional, parts):
        try:
            out.append(int(tok) if k == "i" else float(tok.replace("D", "E").replace("d", "e")))
        except ValueError:
            raise reader.err(f"expected {desc}, got {text.strip()!r} ({tok!r} is not "
                             f"{'an integer' if k == 'i' else 'a number'})", line=lineno) from None
    return out, lineno


def _lattice_grid(path, where: str, origin, steps, skewed: str):
    """UniformGrid + world_from_grid for nodes at ``origin + i*steps[0] + j*steps[1] + k*steps[2]``.

    Axis-aligned steps (the common case): UniformGrid(origin, |steps|), identity transform.
    Orthogonal but rotated/reflected: grid at the origin with spacing |steps| and a
    rotation in world_from_grid. Non-orthogonal: an error, unless skewed="affine" (the
    shear goes into world_from_grid; geometry is exact, opacity correction uses SPEC 4's
    s = |det|^(1/3), exact only for rotations).
    """
    steps = np.asarray(steps, dtype=np.float64)
    lengths = np.linalg.norm(steps, axis=1)
    for a in range(3):
        if not lengths[a] > 0 or not math.isfinite(lengths[a]):
            raise _err(path, f"{where}: axis {a + 1} step vector {steps[a].tolist()} has zero length")
    dirs = steps / lengths[:, None]
    cos = dirs @ dirs.T
    off = [(a, b) for a, b in ((0, 1), (0, 2), (1, 2)) if abs(cos[a, b]) > AXIS_TOLERANCE]
    if off and skewed != "affine":
        angles = ", ".join(f"axes {a + 1}-{b + 1} at {math.degrees(math.acos(np.clip(cos[a, b], -1, 1))):.4g} deg"
                           for a, b in off)
        raise _err(path, f"{where}: the grid axes are not orthogonal ({angles}); vrwarp grids are "
                         f"rectilinear. Pass skewed='affine' to place the volume with a sheared "
                         f"world_from_grid, or resample the data onto an orthogonal grid")
    origin = tuple(float(v) for v in origin)
    if np.allclose(dirs, np.eye(3), rtol=0.0, atol=AXIS_TOLERANCE):
        return UniformGrid(origin=origin, spacing=tuple(lengths.tolist())), np.eye(4)
    m = np.eye(4)
    m[:3, :3] = dirs.T  # column a = direction of array axis a
    m[:3, 3] = origin
    if abs(np.linalg.det(m[:3, :3])) < 1e-6:
        raise _err(path, f"{where}: the grid axes are (nearly) coplanar")
    return UniformGrid(origin=(0.0, 0.0, 0.0), spacing=tuple(lengths.tolist())), m


def _close_periodic(values: np.ndarray) -> np.ndarray:
    """Append the index-0 plane on every axis: shape (n+1, ...), node n at the cell edge."""
    return np.pad(values, ((0, 1), (0, 1), (0, 1)), mode="wrap")


def _volume(path, values, grid, world=None, nonfinite=None) -> Volume:
    try:
        return Volume(np.ascontiguousarray(values), grid,
                      world_from_grid=np.eye(4) if world is None else world, nonfinite=nonfinite)
    except SceneFileError:
        raise
    except InputError as exc:
        raise _err(path, str(exc)) from None


def _check_choice(value, name: str, options):
    if value not in options:
        raise InputError(f"{name}: expected one of {', '.join(map(repr, options))}; got {value!r}")
    return value


# ----------------------------------------------------------------------------- Gaussian cube


def read_cube(path, *, periodic: bool = False, field=None, units: str | None = None,
              skewed: str = "error", with_info: bool = False, nonfinite=None):
    """Read a Gaussian cube file (``.cube``; also as written by Quantum ESPRESSO, CP2K, ORCA, ...).

    Layout: two comment lines; ``NATOMS X0 Y0 Z0 [NVAL]``; three lines ``N_a  v_ax v_ay v_az``
    (points along axis a and the step between them); NATOMS atom lines ``Z charge x y z``;
    when NATOMS < 0 a line ``NMO id1 id2 ...`` (orbital cubes); then the values with the
    third axis fastest (x outer, z inner), i.e. C order over ``[i, j, k]`` - no transpose.

    Units: lengths are bohr when the first voxel count is positive and ångström when it
    is negative (Gaussian's rule; the other two counts may be negative too, but a negative
    count after a positive first one is refused as ambiguous). The grid (origin, spacing)
    is returned in the file's unit unless ``units`` is ``"bohr"`` or ``"angstrom"``, which
    converts the lengths (1 bohr = :data:`BOHR_IN_ANGSTROM` Å). Values are never rescaled
    (a density stays in e/bohr^3 whatever ``units`` says).

    Grid: node (i, j, k) at ``origin + i*v1 + j*v2 + k*v3``. Axis-aligned steps give a
    :class:`UniformGrid`; orthogonal but rotated steps give a grid at the origin and a
    rotation in ``world_from_grid``; non-orthogonal steps are an error unless
    ``skewed="affine"`` (the shear goes into ``world_from_grid``).

    ``field``: for cubes with several values per voxel (orbital cubes, NVAL > 1), the
    0-based index of the value to read (required then; the MO ids are in the error and
    the info). ``periodic=True`` appends the index-0 planes (a crystal cube written
    without its end points, as pp.x does) so node N sits at ``origin + N*v`` on each axis.

    Values: float64. ``with_info=True`` returns ``(volume, info)``: comments, the file's
    and the returned length unit, origin/axes/atoms (returned unit), dataset ids.
    """
    p = Path(path)
    _check_choice(units, "read_cube units", (None, "bohr", "angstrom"))
    _check_choice(skewed, "read_cube skewed", ("error", "affine"))
    r = _Reader(p, _read_bytes(p))
    comments = []
    for _ in range(2):
        line = r.raw_line()
        if line is None:
            raise r.err("truncated: a cube file starts with 2 comment lines, then 'NATOMS X0 Y0 Z0'")
        comments.append(line[1])
    (natoms, x0, y0, z0, *rest), _ = _fields(r, "'NATOMS X0 Y0 Z0 [NVAL]'", "ifff", "i")
    nval = rest[0] if rest else 1
    if nval < 1:
        raise r.err(f"NVAL (values per voxel) must be >= 1, got {nval}", line=3)
    counts, steps = [], []
    for a in range(3):
        (n, vx, vy, vz), lineno = _fields(r, f"axis {a + 1} as 'N{a + 1} V{a + 1}X V{a + 1}Y V{a + 1}Z'", "ifff")
        if n == 0:
            raise r.err(f"axis {a + 1}: the voxel count must be non-zero", line=lineno)
        counts.append(n)
        steps.append((vx, vy, vz))
    if counts[0] > 0 and (counts[1] < 0 or counts[2] < 0):
        raise r.err(f"voxel counts {counts[0]}, {counts[1]}, {counts[2]} on lines 4-6 have mixed signs: "
                    f"the unit is ambiguous (positive first count: bohr, negative: angstrom)")
    file_units = "bohr" if counts[0] > 0 else "angstrom"
    shape = tuple(abs(n) for n in counts)
    atoms = []
    for a in range(abs(natoms)):
        (z, charge, ax, ay, az), lineno = _fields(r, f"atom {a + 1} of {abs(natoms)} as 'Z CHARGE X Y Z'", "fffff")
        atoms.append((int(round(z)), charge, (ax, ay, az)))
    dataset_ids = None
    if natoms < 0:
        line = r.raw_line()
        toks = line[1].split() if line else []
        if not toks or not toks[0].lstrip("-").isdigit() or int(toks[0]) < 1:
            got = "the end of the file" if line is None else repr(line[1].strip())
            raise r.err(f"expected the orbital line 'NMO ID1 ID2 ...' (NATOMS < 0), got {got}",
                        line=line[0] if line else None)
        nmo, ids, lineno = int(toks[0]), toks[1:], line[0]
        while len(ids) < nmo:  # the ids may wrap over several lines
            line = r.raw_line()
            if line is None:
                raise r.err(f"truncated: the orbital line announces {nmo} ids, found {len(ids)}", line=lineno)
            ids.extend(line[1].split())
        if len(ids) > nmo:
            raise r.err(f"the orbital line announces {nmo} ids but lists {len(ids)}", line=lineno)
        try:
            dataset_ids = [int(t) for t in ids]
        except ValueError:
            raise r.err(f"orbital ids must be integers, got {' '.join(ids)!r}", line=lineno) from None
        nval *= nmo
    data_start = r.line
    n = shape[0] * shape[1] * shape[2] * nval
    desc = " x ".join(str(s) for s in shape) + (f" x {nval} values per voxel" if nval > 1 else "")
    flat = r.gather(n, f"the data ({desc}, from lines 4-6)")
    tail = r.next_line()
    if tail is not None:
        raise r.err(f"data continues after the {n} values the header announces ({desc}, from lines 4-6)",
                    line=tail[0])
    values = flat.reshape(shape + (nval,))
    if nval > 1:
        what = f"MO ids {dataset_ids}" if dataset_ids else f"NVAL = {nval}"
        if field is None:
            raise r.err(f"holds {nval} values per voxel ({what}); pass field=0..{nval - 1} to pick one")
        idx = _index(field, nval, f"{p}: field", what)
    else:
        if field not in (None, 0, "0"):
            raise InputError(f"{p}: field={field!r}, but the cube holds one value per voxel (field=0 or None)")
        idx = 0
    values = values[..., idx]

    scale = 1.0
    out_units = units or file_units
    if out_units != file_units:
        scale = BOHR_IN_ANGSTROM if out_units == "angstrom" else 1.0 / BOHR_IN_ANGSTROM
    origin = np.array([x0, y0, z0]) * scale
    steps_out = np.array(steps) * scale
    grid, world = _lattice_grid(p, "lines 4-6", origin, steps_out, skewed)
    if periodic:
        values = _close_periodic(values)
    vol = _volume(p, values, grid, world, nonfinite)
    if not with_info:
        return vol
    info = {
        "format": "cube", "comments": comments, "file_units": file_units, "units": out_units,
        "origin": origin.tolist(), "axes": steps_out.tolist(), "counts": list(shape),
        "atoms": [(z, c, tuple(float(v) * scale for v in xyz)) for z, c, xyz in atoms],
        "dataset_ids": dataset_ids, "values_per_voxel": nval, "field": idx, "periodic": bool(periodic),
        "data_first_line": data_start,
    }
    return vol, info


def _index(field, n: int, name: str, what: str) -> int:
    if isinstance(field, str) and field.strip().lstrip("-").isdigit():
        field = int(field)
    if isinstance(field, bool) or not isinstance(field, (int, np.integer)) or not 0 <= field < n:
        raise InputError(f"{name}={field!r}: expected an index 0..{n - 1} ({what})")
    return int(field)


# ----------------------------------------------------------------------------- VASP CHGCAR

_VASP_NAME = re.compile(r"(?:^|.*[._-])(CHGCAR|CHG|AECCAR[0-9]|PARCHG|LOCPOT|ELFCAR)(?:$|[._-].*)", re.IGNORECASE)
_VASP_NOT_SCALED = ("LOCPOT", "ELFCAR")


def _vasp_kind(path) -> str | None:
    name = Path(path).name
    if name.lower().endswith(".gz"):
        name = name[:-3]
    if name.lower().endswith(".chgcar"):
        return "CHGCAR"
    m = _VASP_NAME.fullmatch(name)
    return m.group(1).upper() if m else None


def read_chgcar(path, *, periodic: bool = False, field=None, divide_by_volume: bool | None = None,
                skewed: str = "error", with_info: bool = False, nonfinite=None):
    """Read a VASP volumetric file: ``CHGCAR``, ``CHG``, ``AECCAR0/1/2``, ``PARCHG``, ``LOCPOT``, ``ELFCAR``.

    Layout (VASP 5/6, and VASP 4 without the element line): a POSCAR header (comment,
    scale factor - one number, negative = cell volume, or three per-axis factors -,
    three lattice vectors in Å, element symbols, counts, optional 'Selective dynamics',
    'Direct'/'Cartesian', atom positions), a blank line, ``NGX NGY NGZ``, then the values
    with **x fastest** (Fortran order) - transposed here to ``[i, j, k]``. Augmentation
    occupancies after a block are skipped. Spin-polarised files hold a second block
    (magnetisation), non-collinear ones four (total, mx, my, mz): ``field`` picks one by
    index or name (``"total"``, ``"magnetization"``, ``"mx"``, ``"my"``, ``"mz"``;
    None: the total).

    Values: VASP stores ``rho * V_cell``; they are divided by the cell volume (Å^3) so a
    charge density comes out in e/Å^3 (``sum(values) * V / (NGX*NGY*NGZ)`` = electrons).
    ``divide_by_volume=None`` does that except for files named LOCPOT/ELFCAR (potentials
    and ELF are stored unscaled); pass True/False to decide. float64.

    Grid: node (i, j, k) at ``i/NGX*a1 + j/NGY*a2 + k/NGZ*a3`` (Å), origin 0: the cell's end
    planes are not stored; ``periodic=True`` appends the index-0 planes so node NGX sits on
    the cell face. Orthogonal cells only (rotated-orthogonal cells get a rotation in
    ``world_from_grid``); others raise unless ``skewed="affine"``.
    """
    p = Path(path)
    _check_choice(skewed, "read_chgcar skewed", ("error", "affine"))
    r = _Reader(p, _read_bytes(p))
    first = r.raw_line()
    if first is None:
        raise r.err("empty file (expected a VASP CHGCAR: comment line, scale factor, lattice, ...)")
    comment = first[1]
    line = r.raw_line()
    if line is None:
        raise r.err("truncated: expected the scale factor on line 2")
    parts = line[1].split()
    try:
        scale = [float(t) for t in parts[:3]] if len(parts) >= 3 and _all_float(parts[:3]) else [float(parts[0])]
    except (ValueError, IndexError):
        raise r.err(f"expected the scale factor (a number), got {line[1].strip()!r}", line=2) from None
    lattice = np.array([_fields(r, f"lattice vector a{a + 1} as 3 numbers", "fff")[0] for a in range(3)])
    if len(scale) == 3:
        if any(s <= 0 for s in scale):
            raise r.err(f"the three scale factors must be > 0, got {scale}", line=2)
        lattice = lattice * np.array(scale)[None, :]
        pos_scale = np.array(scale)
    else:
        s = scale[0]
        if s == 0:
            raise r.err("the scale factor must be non-zero", line=2)
        if s < 0:  # the cell volume in Å^3
            det = abs(np.linalg.det(lattice))
            if not det > 0:
                raise r.err("the lattice vectors are coplanar (zero cell volume)", line=3)
            s = (-s / det) ** (1.0 / 3.0)
        lattice = lattice * s
        pos_scale = np.full(3, s)
    volume_cell = abs(float(np.linalg.det(lattice)))
    if not volume_cell > 0:
        raise r.err("the lattice vectors are coplanar (zero cell volume)", line=3)

    line = r.raw_line()
    if line is None:
        raise r.err("truncated: expected the element symbols or atom counts on line 6")
    toks = line[1].split()
    species = None
    if toks and not all(t.isdigit() for t in toks):
        species = toks
        line = r.raw_line()
        if line is None:
            raise r.err("truncated: expected the atom counts per element")
        toks = line[1].split()
    try:
        counts = [int(t) for t in toks]
    except ValueError:
        raise r.err(f"expected the atom counts per element (integers), got {line[1].strip()!r}",
                    line=line[0]) from None
    if not counts or any(c < 0 for c in counts):
        raise r.err(f"expected the atom counts per element, got {line[1].strip()!r}", line=line[0])
    if species is not None and len(species) != len(counts):
        raise r.err(f"{len(counts)} atom counts for {len(species)} element symbols", line=line[0])
    line = r.raw_line()
    if line is not None and line[1].strip()[:1] in ("S", "s"):
        line = r.raw_line()
    if line is None or line[1].strip()[:1] not in ("D", "d", "C", "c", "K", "k"):
        got = "the end of the file" if line is None else repr(line[1].strip())
        raise r.err(f"expected 'Direct' or 'Cartesian' before the atom positions, got {got}",
                    line=None if line is None else line[0])
    cartesian = line[1].strip()[:1] in "CcKk"
    natoms = sum(counts)
    positions = []
    for a in range(natoms):
        xyz, _ = _fields(r, f"position of atom {a + 1} of {natoms} (3 numbers)", "fff")
        positions.append(xyz)
    positions = np.array(positions, dtype=np.float64).reshape(-1, 3)
    positions = positions * pos_scale if cartesian else positions @ lattice

    dim_line = r.next_line()
    if dim_line is None:
        raise r.err("truncated: expected the grid line 'NGX NGY NGZ' after the atom positions")
    dims, dim_lineno = _fields(r, "the grid line 'NGX NGY NGZ'", "iii", line=dim_line)
    if len(dim_line[1].split()) != 3 or any(d < 1 for d in dims):
        raise r.err(f"expected the grid line 'NGX NGY NGZ' (3 positive integers), got "
                    f"{dim_line[1].strip()!r}", line=dim_lineno)
    nx, ny, nz = dims
    n = nx * ny * nz
    desc = f"grid {nx} x {ny} x {nz} (line {dim_lineno})"

    # Blocks: each starts after a line 'NGX NGY NGZ' equal to the first one.
    starts = [r.state()]
    r.gather(n, f"the data of {desc}", dtype=None)
    _check_after_block(r, dims, natoms, desc)
    while True:
        found = _find_dims(r, dims)
        if found is None:
            break
        starts.append(r.state())
        r.gather(n, f"block {len(starts)} of {desc}", dtype=None)
        _check_after_block(r, dims, natoms, desc)
    names = {1: ["total"], 2: ["total", "magnetization"], 4: ["total", "mx", "my", "mz"]}.get(
        len(starts), [f"block{b}" for b in range(len(starts))])
    if field is None:
        idx = 0
    elif isinstance(field, str) and field.lower() in names:
        idx = names.index(field.lower())
    else:
        idx = _index(field, len(starts), f"{p}: field", f"the file holds {len(starts)} block(s): {', '.join(names)}")
    r.restore(starts[idx])
    flat = r.gather(n, f"block {idx} ({names[idx]}) of {desc}")
    values = flat.reshape(nz, ny, nx).transpose(2, 1, 0)

    kind = _vasp_kind(p)
    divide = (kind not in _VASP_NOT_SCALED) if divide_by_volume is None else bool(divide_by_volume)
    if divide:
        values = values / volume_cell
    grid, world = _lattice_grid(p, "lines 3-5 (lattice)", (0.0, 0.0, 0.0),
                                lattice / np.array(dims, dtype=np.float64)[:, None], skewed)
    if periodic:
        values = _close_periodic(values)
    vol = _volume(p, values, grid, world, nonfinite)
    if not with_info:
        return vol
    info = {
        "format": "chgcar", "comment": comment, "units": "angstrom", "lattice": lattice.tolist(),
        "cell_volume": volume_cell, "species": species, "counts": counts, "positions": positions.tolist(),
        "grid": list(dims), "blocks": names, "field": idx, "divided_by_volume": divide,
        "periodic": bool(periodic),
    }
    return vol, info


def _all_float(tokens) -> bool:
    try:
        [float(t) for t in tokens]
    except ValueError:
        return False
    return True


def _dims_match(text: str, dims) -> bool:
    parts = text.split()
    if len(parts) != 3:
        return False
    try:
        return [int(t) for t in parts] == list(dims)
    except ValueError:
        return False


def _find_dims(r: _Reader, dims):
    """Advance past the next grid line equal to dims; None (position unchanged) if there is none."""
    s = r.state()
    while True:
        line = r.next_line()
        if line is None:
            r.restore(s)
            return None
        if _dims_match(line[1], dims):
            return line


def _check_after_block(r: _Reader, dims, natoms: int, desc: str) -> None:
    """What follows a data block must be: the end, text (augmentation occupancies), the next
    grid line, or (before a further block) the per-atom magnetic moments (natoms numbers,
    3*natoms for non-collinear runs). Other numbers mean the grid line undercounts the data."""
    s = r.state()
    line = r.next_line()
    if line is not None and not _is_text(line[1].split()[0]) and not _dims_match(line[1], dims):
        count, nxt = len(line[1].split()), r.next_line()
        while nxt is not None and not _is_text(nxt[1].split()[0]) and not _dims_match(nxt[1], dims) \
                and count < 3 * natoms:
            count += len(nxt[1].split())
            nxt = r.next_line()
        moments = count in (natoms, 3 * natoms) and nxt is not None and _dims_match(nxt[1], dims)
        if not moments:
            raise r.err(f"numbers continue after the {dims[0] * dims[1] * dims[2]} values of {desc} "
                        f"(wrong grid counts?)", line=line[0])
    r.restore(s)


# ----------------------------------------------------------------------------- raw + JSON sidecar

_RAW_DTYPES = {
    "uint8": "u1", "int8": "i1", "uint16": "u2", "int16": "i2", "uint32": "u4", "int32": "i4",
    "uint64": "u8", "int64": "i8", "float16": "f2", "float32": "f4", "float64": "f8",
    # the USD fieldDataType tokens
    "half": "f2", "float": "f4", "double": "f8",
}
_RAW_KEYS = ("file", "dims", "dtype", "byte_order", "byte_offset", "axis_order", "origin", "spacing",
             "x", "y", "z")
_RAW_INFO_KEYS = ("units", "value_units", "name", "description", "comment", "source")


def read_raw_json(path, *, periodic: bool = False, with_info: bool = False, nonfinite=None):
    """Read a headerless binary array described by a small JSON sidecar.

    ``path`` is the ``.json`` sidecar, or the data file (``name.raw``: the sidecar is
    ``name.raw.json`` or ``name.json``). Sidecar fields::

        {"file": "head.raw",          # data file, relative to the JSON (default: same stem + .raw)
         "dims": [nx, ny, nz],        # required, always (nx, ny, nz) whatever the axis order
         "dtype": "int16",            # required: (u)int8/16/32/64, float16/32/64 (or half/float/double)
         "byte_order": "little",      # or "big" (default little)
         "byte_offset": 0,            # header bytes to skip (default 0)
         "axis_order": "zyx",         # "zyx": x fastest, C-order (nz, ny, nx) - the usual .raw layout;
                                      # "xyz" (default, as vrwarp:axisOrder): C-order (nx, ny, nz), z fastest
         "origin": [0, 0, 0], "spacing": [1, 1, 1],   # uniform grid (defaults 0 / 1), or
         "x": [...], "y": [...], "z": [...],          # rectilinear node coordinates instead
         "units": "mm"}               # informational: units, value_units, name, description, comment, source

    The file must hold exactly ``byte_offset + nx*ny*nz*itemsize`` bytes. Unknown keys
    are an error (a typo must not silently fall back to a default). Values keep the stored
    type, in native byte order. ``periodic=True`` (uniform grids) appends the index-0 planes.
    """
    p = Path(path)
    if p.suffix.lower() == ".json":
        jpath = p
    else:
        cands = [p.with_name(p.name + ".json"), p.with_suffix(".json")]
        jpath = next((c for c in cands if c.is_file()), None)
        if jpath is None:
            raise _err(p, f"no JSON sidecar describing it (looked for {cands[0].name} and {cands[1].name})")
    text = _read_bytes(jpath).decode("utf-8", errors="replace")
    try:
        meta = json.loads(text)
    except json.JSONDecodeError as exc:
        raise _err(jpath, f"column {exc.colno}: invalid JSON: {exc.msg}", line=exc.lineno) from None
    if not isinstance(meta, dict):
        raise _err(jpath, f"expected a JSON object with 'dims' and 'dtype', got {type(meta).__name__}")
    if "dimensions" in meta and "dims" not in meta:
        meta["dims"] = meta.pop("dimensions")
    unknown = sorted(k for k in meta if k not in _RAW_KEYS and k not in _RAW_INFO_KEYS)
    if unknown:
        raise _err(jpath, f"unknown field(s) {', '.join(map(repr, unknown))}; expected "
                          f"{', '.join(_RAW_KEYS + _RAW_INFO_KEYS)}")

    def bad(key, msg):
        return _err(jpath, f"field {key!r}: {msg}")

    if "dims" not in meta:
        raise bad("dims", "required: [nx, ny, nz]")
    dims = meta["dims"]
    if (not isinstance(dims, list) or len(dims) != 3
            or not all(isinstance(d, int) and not isinstance(d, bool) and d >= 1 for d in dims)):
        raise bad("dims", f"expected 3 positive integers [nx, ny, nz], got {dims!r}")
    dt_name = meta.get("dtype")
    if dt_name not in _RAW_DTYPES:
        raise bad("dtype", f"expected one of {', '.join(_RAW_DTYPES)}; got {dt_name!r}")
    order = meta.get("byte_order", "little")
    if order not in ("little", "big"):
        raise bad("byte_order", f"expected 'little' or 'big', got {order!r}")
    axis_order = meta.get("axis_order", "xyz")
    if axis_order not in ("xyz", "zyx"):
        raise bad("axis_order", f"expected 'xyz' (z fastest) or 'zyx' (x fastest), got {axis_order!r}")
    offset = meta.get("byte_offset", 0)
    if not isinstance(offset, int) or isinstance(offset, bool) or offset < 0:
        raise bad("byte_offset", f"expected an integer >= 0, got {offset!r}")
    fname = meta.get("file")
    if fname is None:
        rpath = p if jpath is not p else jpath.with_suffix(".raw")
    elif not isinstance(fname, str) or not fname:
        raise bad("file", f"expected a file name, got {fname!r}")
    else:
        rpath = (jpath.parent / fname) if not os.path.isabs(fname) else Path(fname)
        if jpath is not p and rpath.resolve() != p.resolve():
            raise bad("file", f"names {fname!r}, but the sidecar was found for {p.name}")

    rect = [k for k in ("x", "y", "z") if k in meta]
    if rect:
        if len(rect) != 3:
            raise bad(rect[0], "a rectilinear grid needs all of 'x', 'y' and 'z'")
        for k in ("origin", "spacing"):
            if k in meta:
                raise bad(k, "give either 'origin'/'spacing' (uniform) or 'x'/'y'/'z' (rectilinear), not both")
        if periodic:
            raise InputError(f"{jpath}: periodic=True needs a uniform grid (the period of a "
                             f"rectilinear grid is not known)")
        for a, k in enumerate("xyz"):
            c = meta[k]
            if not isinstance(c, list) or len(c) != dims[a]:
                got = f"{len(c)} values" if isinstance(c, list) else repr(c)
                raise bad(k, f"expected {dims[a]} node coordinates (dims[{a}]), got {got}")
        try:
            grid = RectilinearGrid(meta["x"], meta["y"], meta["z"])
        except InputError as exc:
            raise _err(jpath, f"fields 'x'/'y'/'z': {exc}") from None
    else:
        try:
            grid = UniformGrid(origin=meta.get("origin", (0.0, 0.0, 0.0)),
                               spacing=meta.get("spacing", (1.0, 1.0, 1.0)))
        except InputError as exc:
            key = "spacing" if "spacing" in str(exc) else "origin"
            raise bad(key, str(exc)) from None

    dt = np.dtype(_RAW_DTYPES[dt_name]).newbyteorder("<" if order == "little" else ">")
    nx, ny, nz = dims
    need = nx * ny * nz * dt.itemsize
    try:
        size = rpath.stat().st_size
    except OSError as exc:
        raise _err(rpath, f"cannot read the data file named by {jpath.name}: {exc.strerror or exc}") from None
    if size - offset != need:
        raise _err(rpath, f"holds {size} bytes; {jpath.name} describes {nx} x {ny} x {nz} {dt_name} "
                          f"= {need} bytes after a {offset}-byte offset ({offset + need} in all)")
    try:
        flat = np.fromfile(rpath, dtype=dt, count=nx * ny * nz, offset=offset)
    except (OSError, ValueError) as exc:
        raise _err(rpath, f"cannot read: {exc}") from None
    arr = flat.astype(dt.newbyteorder("="), copy=False)
    values = arr.reshape(nx, ny, nz) if axis_order == "xyz" else arr.reshape(nz, ny, nx).transpose(2, 1, 0)
    if periodic:
        values = _close_periodic(values)
    vol = _volume(rpath, values, grid, None, nonfinite)
    if not with_info:
        return vol
    info = {"format": "json", "file": str(rpath), "sidecar": str(jpath), "dtype": dt_name,
            "byte_order": order, "axis_order": axis_order, "byte_offset": offset,
            "periodic": bool(periodic), **{k: meta[k] for k in _RAW_INFO_KEYS if k in meta}}
    return vol, info


# ----------------------------------------------------------------------------- bare arrays (.npy, .npz, .raw)


def raw_dtype(name: str) -> np.dtype | None:
    """The NumPy dtype (native byte order) of a raw element-type name (``"int16"``, ``"float"``), or None."""
    code = _RAW_DTYPES.get(name) if isinstance(name, str) else None
    return np.dtype(code) if code else None


def read_array(path, format: str, *, dims=(0, 0, 0), dtype: str = "", axis_order: str = "xyz",
               byte_order: str = "little", byte_offset: int = 0, time_index: int = -1, key: str = "",
               label: str | None = None, names: dict | None = None) -> np.ndarray:
    """A bare (nx, ny, nz) array, C-contiguous in native byte order, described by arguments, not a sidecar.

    ``format`` is "npy", "npz" (``key``: the member; '' = the only one) or "raw" (headerless:
    ``dims`` (nx, ny, nz), ``dtype`` a raw element-type name, ``byte_order``, ``byte_offset``
    required to be valid; checked by the caller). ``axis_order`` "zyx": the file holds (nz, ny, nx),
    x fastest. ``time_index >= 0``: the file has a leading time axis (raw: whole frames after the
    offset) and this one is read. The stored element type is kept (npy/npz: the header's).

    Errors are SceneFileErrors whose message starts with ``label`` (default: the path) and whose
    ``field`` names the argument at fault: "read_array.path", ".dims", ".time_index" or ".key".
    ``names`` says what the caller calls ``key`` and ``time_index`` in messages (the USD reader:
    fieldName, vrwarp:timeIndex).
    """
    label = str(path) if label is None else label
    said = {"key": "key", "time_index": "time_index", **(names or {})}

    def fail(arg, msg):
        return SceneFileError(f"{label}: {msg}", field=f"read_array.{arg}")

    def out_of_range(count):
        return fail("time_index", f"index {time_index} out of range; the file holds {count} time steps")

    if format == "raw":
        dt = raw_dtype(dtype)
        if dt is None:
            raise InputError(f"read_array dtype: expected one of {', '.join(_RAW_DTYPES)}; got {dtype!r}",
                             field="read_array.dtype")
        dt = dt.newbyteorder("<" if byte_order == "little" else ">")
        nx, ny, nz = (int(d) for d in dims)
        frame_bytes = nx * ny * nz * dt.itemsize
        try:
            size = os.stat(path).st_size - byte_offset
        except OSError as exc:
            raise fail("path", f"cannot read: {exc}") from None
        offset = byte_offset
        if time_index >= 0:
            if size < frame_bytes or size % frame_bytes:
                raise fail("dims", f"{size} bytes after the offset is not a whole number of {nx}x{ny}x{nz} "
                                   f"{dtype} frames ({frame_bytes} bytes each)")
            if time_index >= size // frame_bytes:
                raise out_of_range(size // frame_bytes)
            offset += time_index * frame_bytes
        elif size != frame_bytes:
            raise fail("dims", f"has {size} bytes after the offset; {nx}x{ny}x{nz} {dtype} needs {frame_bytes}")
        try:
            flat = np.fromfile(path, dtype=dt, count=nx * ny * nz, offset=offset)
        except (OSError, ValueError) as exc:
            raise fail("path", f"cannot read: {exc}") from None
        arr = flat.reshape((nx, ny, nz) if axis_order == "xyz" else (nz, ny, nx)).astype(dt.newbyteorder("="))
    else:
        raw = _load_npy(path, format, key, said["key"], fail)
        if time_index >= 0:
            if raw.ndim != 4:
                raise fail("time_index", f"expected a 4-D array (time first) with {said['time_index']} = "
                                         f"{time_index}, got shape {raw.shape}")
            if time_index >= raw.shape[0]:
                raise out_of_range(raw.shape[0])
            raw = raw[time_index]
        elif raw.ndim == 4:
            raise fail("time_index", f"a 4-D array {raw.shape} (leading time axis) needs "
                                     f"{said['time_index']} >= 0")
        if raw.ndim != 3:
            raise fail("path", f"expected a 3-D array, got shape {raw.shape}")
        if raw.dtype.kind not in "biuf":
            raise fail("path", f"expected numeric data, got dtype {raw.dtype}")
        try:
            arr = np.array(raw)  # reads a memory map / copies the time slice
        except (OSError, ValueError) as exc:
            raise fail("path", f"cannot read: {_first_line(exc)}") from None
        if not arr.dtype.isnative:
            arr = arr.astype(arr.dtype.newbyteorder("="))
    if axis_order == "zyx":
        arr = arr.transpose(2, 1, 0)
    return np.ascontiguousarray(arr)


def _load_npy(path, format: str, key: str, key_name: str, fail) -> np.ndarray:
    """The array of a .npy (memory-mapped) or one member of a .npz, unsliced."""
    try:
        if format == "npy":
            raw = np.load(path, mmap_mode="r", allow_pickle=False)
        else:
            with np.load(path, allow_pickle=False) as z:
                keys = list(z.keys())
                if key:
                    if key not in keys:
                        raise fail("key", f"has no array {key!r} (it has: {', '.join(keys) or 'none'})")
                    raw = z[key]
                elif len(keys) == 1:
                    raw = z[keys[0]]
                else:
                    raise fail("key", f"holds {len(keys)} arrays ({', '.join(keys)}); author {key_name} to pick one")
    except SceneFileError:
        raise
    except (OSError, ValueError, EOFError) as exc:
        raise fail("path", f"cannot read as .{format}: {_first_line(exc)}") from None
    if not isinstance(raw, np.ndarray):
        raise fail("path", "does not hold an array")
    return raw


def _first_line(exc) -> str:
    for line in str(exc).strip().splitlines():
        if line.strip():
            return line.strip()
    return type(exc).__name__


# ----------------------------------------------------------------------------- VTK legacy

_VTK_TYPES = {
    "unsigned_char": "u1", "char": "i1", "signed_char": "i1", "unsigned_short": "u2", "short": "i2",
    "unsigned_int": "u4", "int": "i4", "unsigned_long": "u8", "long": "i8", "float": "f4",
    "double": "f8", "vtkidtype": "i4",  # legacy files store vtkIdType as 32-bit int
    "vtktypeint8": "i1", "vtktypeuint8": "u1", "vtktypeint16": "i2", "vtktypeuint16": "u2",
    "vtktypeint32": "i4", "vtktypeuint32": "u4", "vtktypeint64": "i8", "vtktypeuint64": "u8",
    "vtktypefloat32": "f4", "vtktypefloat64": "f8",
}
_VTK_DATASETS = ("STRUCTURED_POINTS", "RECTILINEAR_GRID", "STRUCTURED_GRID")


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
    buf = _read_bytes(p)
    r = _Reader(p, buf)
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

    dims = None
    dims_line = None
    origin, spacing = [0.0, 0.0, 0.0], [1.0, 1.0, 1.0]
    spacing_line = None
    coords: dict[int, tuple[np.ndarray, int]] = {}
    points = None
    arrays: list[_VtkArray] = []
    section, nsec = None, None
    target = _vtk_target(array)

    def vtk_dtype(tok, lineno):
        t = tok.lower()
        if t == "bit":
            return "bit"
        if t not in _VTK_TYPES:
            raise r.err(f"unknown data type {tok!r} (expected one of {', '.join(_VTK_TYPES)} or bit)", line=lineno)
        return np.dtype(">" + _VTK_TYPES[t])

    def bin_span(nbytes, what, lineno):
        left = len(buf) - r.pos
        if nbytes > left:
            raise r.err(f"truncated: {what} (line {lineno}) needs {nbytes} bytes of binary data at "
                        f"byte offset {r.pos}, only {left} remain")
        start = r.pos
        r.skip_bytes(nbytes)
        return start

    def read_now(n, dtype, what, lineno):
        """Read n values of dtype (np.dtype, big-endian for BINARY; or "bit": skipped -> None)."""
        if binary:
            if dtype == "bit":
                bin_span((n + 7) // 8, what, lineno)
                return None
            start = bin_span(n * dtype.itemsize, what, lineno)
            return np.frombuffer(buf, dtype=dtype, count=n, offset=start).astype(dtype.newbyteorder("="))
        if dtype == "bit":
            r.gather(n, what, dtype=None)
            return None
        return r.gather(n, what, dtype=dtype.newbyteorder("="))

    def need_section(kw, lineno):
        if section is None:
            raise r.err(f"{kw} before POINT_DATA or CELL_DATA", line=lineno)

    def add_array(kind, name, ncomp, ntuples, dtype, lineno, what, sec, *, selectable=True):
        """Register an attribute array; convert it only if it may be the one returned.

        BINARY: remember the byte offset and skip (loading later is a slice). ASCII:
        convert now if it may be wanted, else only count the values.
        """
        n = ncomp * ntuples
        arr = _VtkArray(sec if selectable else "other", name, ncomp, ntuples, dtype, kind, lineno, None)
        if binary:
            if dtype == "bit":
                bin_span((n + 7) // 8, what, lineno)
            else:
                start = bin_span(n * dtype.itemsize, what, lineno)
                arr.loader = lambda: np.frombuffer(buf, dtype=dtype, count=n, offset=start).astype(
                    dtype.newbyteorder("="))
        elif dtype != "bit" and _vtk_may_want(target, arr, arrays):
            data = read_now(n, dtype, what, lineno)
            arr.loader = lambda: data
        else:
            r.gather(n, what, dtype=None)
        arrays.append(arr)

    while True:
        line = r.next_line()
        if line is None:
            break
        lineno, text = line
        toks = text.split()
        kw = toks[0].upper()

        def args(spec, names, _toks=toks, _lineno=lineno, _text=text, _kw=kw):
            vals = []
            if len(_toks) - 1 < len(spec):
                raise r.err(f"expected '{_kw} {names}', got {_text.strip()!r}", line=_lineno)
            for k, t in zip(spec, _toks[1:]):
                try:
                    vals.append(int(t) if k == "i" else float(t) if k == "f" else t)
                except ValueError:
                    raise r.err(f"expected '{_kw} {names}', got {_text.strip()!r} ({t!r} is not "
                                f"{'an integer' if k == 'i' else 'a number'})", line=_lineno) from None
            return vals

        if kw == "DIMENSIONS":
            dims = args("iii", "NX NY NZ")
            dims_line = lineno
            if any(d < 1 for d in dims):
                raise r.err(f"DIMENSIONS must be >= 1, got {dims}", line=lineno)
        elif kw in ("ORIGIN", "SPACING", "ASPECT_RATIO"):
            if dataset != "STRUCTURED_POINTS":
                raise r.err(f"{kw} in a {dataset} dataset", line=lineno)
            v = args("fff", "X Y Z")
            if kw == "ORIGIN":
                origin = v
            else:
                spacing, spacing_line = v, lineno
        elif kw in ("X_COORDINATES", "Y_COORDINATES", "Z_COORDINATES"):
            if dataset != "RECTILINEAR_GRID":
                raise r.err(f"{kw} in a {dataset} dataset", line=lineno)
            n, tname = args("is", "N TYPE")
            dt = vtk_dtype(tname, lineno)
            if dt == "bit":
                raise r.err(f"{kw}: bit coordinates are not supported", line=lineno)
            vals = read_now(n, dt, f"{kw} ({n} values)", lineno)
            coords["XYZ".index(kw[0])] = (vals.astype(np.float64), lineno)
        elif kw == "POINTS":
            if dataset != "STRUCTURED_GRID":
                raise r.err(f"POINTS in a {dataset} dataset", line=lineno)
            n, tname = args("is", "N TYPE")
            dt = vtk_dtype(tname, lineno)
            if dt == "bit":
                raise r.err("POINTS: bit coordinates are not supported", line=lineno)
            points = (read_now(3 * n, dt, f"POINTS ({n} points)", lineno).astype(np.float64), n, lineno)
        elif kw in ("POINT_DATA", "CELL_DATA"):
            (n,) = args("i", "N")
            if dims is None:
                raise r.err(f"{kw} before DIMENSIONS", line=lineno)
            expect = (int(np.prod(dims)) if kw == "POINT_DATA"
                      else int(np.prod([max(d - 1, 1) for d in dims])))
            if n != expect:
                what = "points" if kw == "POINT_DATA" else "cells"
                raise r.err(f"{kw} {n}, but DIMENSIONS {dims[0]} {dims[1]} {dims[2]} (line {dims_line}) "
                            f"has {expect} {what}", line=lineno)
            section, nsec = ("point" if kw == "POINT_DATA" else "cell"), n
        elif kw == "SCALARS":
            need_section(kw, lineno)
            name, tname = args("ss", "NAME TYPE [NCOMP]")
            ncomp = 1
            if len(toks) > 3:
                (ncomp,) = args("ssi", "NAME TYPE NCOMP")[2:]
                if not 1 <= ncomp <= 4:
                    raise r.err(f"SCALARS {name}: the component count must be 1..4, got {ncomp}", line=lineno)
            dt = vtk_dtype(tname, lineno)
            nxt = r.peek_line()
            if nxt is not None and nxt[1].split()[0].upper() == "LOOKUP_TABLE":
                r.next_line()
            add_array("SCALARS", _vtk_name(name), ncomp, nsec, dt, lineno,
                      f"SCALARS {_vtk_name(name)!r} ({nsec} x {ncomp} values)", section)
        elif kw == "LOOKUP_TABLE":
            need_section(kw, lineno)
            _, size = args("si", "NAME SIZE")
            read_now(4 * size, np.dtype("u1" if binary else "f8"), f"LOOKUP_TABLE ({size} RGBA)", lineno)
        elif kw == "COLOR_SCALARS":
            need_section(kw, lineno)
            name, m = args("si", "NAME NVALUES")
            add_array("COLOR_SCALARS", _vtk_name(name), m, nsec, np.dtype("u1") if binary else np.dtype("f4"),
                      lineno, f"COLOR_SCALARS {_vtk_name(name)!r}", section)
        elif kw in ("VECTORS", "NORMALS", "TENSORS", "TENSORS6"):
            need_section(kw, lineno)
            name, tname = args("ss", "NAME TYPE")
            ncomp = {"VECTORS": 3, "NORMALS": 3, "TENSORS": 9, "TENSORS6": 6}[kw]
            add_array(kw, _vtk_name(name), ncomp, nsec, vtk_dtype(tname, lineno), lineno,
                      f"{kw} {_vtk_name(name)!r}", section)
        elif kw == "TEXTURE_COORDINATES":
            need_section(kw, lineno)
            name, m, tname = args("sis", "NAME DIM TYPE")
            add_array(kw, _vtk_name(name), m, nsec, vtk_dtype(tname, lineno), lineno,
                      f"{kw} {_vtk_name(name)!r}", section, selectable=False)
        elif kw in ("GLOBAL_IDS", "PEDIGREE_IDS"):
            need_section(kw, lineno)
            name, tname = args("ss", "NAME TYPE")
            add_array(kw, _vtk_name(name), 1, nsec, vtk_dtype(tname, lineno), lineno, f"{kw} {name!r}",
                      section, selectable=False)
        elif kw == "FIELD":
            _, narr = args("si", "NAME NARRAYS")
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
                dt = vtk_dtype(at[3], aline[0])
                # arrays of the dataset's own field data (e.g. TIME) are not volumes
                on_grid = section is not None and ntup == nsec
                add_array("FIELD", _vtk_name(at[0]), ncomp, ntup, dt, aline[0],
                          f"FIELD array {_vtk_name(at[0])!r} ({ntup} x {ncomp} values)", section,
                          selectable=on_grid)
                _skip_metadata(r)
        elif kw == "METADATA":  # a block of lines ending at a blank line
            while True:
                mline = r.raw_line()
                if mline is None or not mline[1].strip():
                    break
        else:
            raise r.err(f"unexpected {toks[0]!r} (expected a VTK keyword such as DIMENSIONS, POINT_DATA, "
                        f"CELL_DATA, SCALARS, FIELD)", line=lineno)

    # ..... geometry
    if dims is None:
        raise r.err(f"DATASET {dataset} without DIMENSIONS")
    if dataset == "STRUCTURED_POINTS":
        axes = None
        for a in range(3):
            if dims[a] > 1 and not spacing[a] > 0:
                raise r.err(f"SPACING must be > 0 on every axis, got {spacing}", line=spacing_line)
    elif dataset == "RECTILINEAR_GRID":
        axes = []
        for a, kw in enumerate(("X_COORDINATES", "Y_COORDINATES", "Z_COORDINATES")):
            if a not in coords:
                raise r.err(f"RECTILINEAR_GRID without {kw}")
            c, cl = coords[a]
            if c.size != dims[a]:
                raise r.err(f"{kw} has {c.size} values but DIMENSIONS (line {dims_line}) says {dims[a]}", line=cl)
            bad = np.nonzero(np.diff(c) <= 0)[0]
            if bad.size:
                i = int(bad[0])
                raise r.err(f"{kw} must be strictly increasing: value {i} = {c[i]!r}, value {i + 1} = "
                            f"{c[i + 1]!r}", line=cl)
            axes.append(c)
    else:
        if points is None:
            raise r.err("STRUCTURED_GRID without POINTS")
        pts, npts, pl = points
        if npts != int(np.prod(dims)):
            raise r.err(f"POINTS {npts}, but DIMENSIONS {dims} (line {dims_line}) has {int(np.prod(dims))} points",
                        line=pl)
        axes = _tensor_axes(r, pts.reshape(dims[2], dims[1], dims[0], 3), pl)

    # ..... pick the array
    chosen = _vtk_pick(r, arrays, target, array)
    sec = chosen[0].section
    if sec == "point":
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
    arr, comp = chosen
    flat = arr.values()
    if arr.ncomp > 1:
        flat = flat.reshape(-1, arr.ncomp)
        flat = (np.sqrt(np.sum(flat.astype(np.float64) ** 2, axis=1)) if comp == "magnitude"
                else flat[:, comp])
    values = flat.reshape(shape[2], shape[1], shape[0]).transpose(2, 1, 0)

    if dataset == "STRUCTURED_POINTS":
        o = np.array(origin, dtype=np.float64)
        sp = np.array([s if s > 0 else 1.0 for s in spacing], dtype=np.float64)
        if sec == "cell":
            o = o + sp / 2
        grid = _wrap_grid(r, lambda: UniformGrid(origin=tuple(o), spacing=tuple(sp)))
    else:
        if sec == "cell":
            axes = [(c[:-1] + c[1:]) / 2 for c in axes]
        grid = _wrap_grid(r, lambda: RectilinearGrid(*axes))
    vol = _volume(p, values, grid, None, nonfinite)
    if not with_info:
        return vol
    info = {
        "format": "vtk", "version": version, "title": title[1], "encoding": "binary" if binary else "ascii",
        "dataset": dataset, "dimensions": list(dims),
        "arrays": [(a.section, a.name, a.kind, a.ncomp, str(a.dtype if a.dtype == "bit" else
                                                             np.dtype(a.dtype).newbyteorder("=").name))
                   for a in arrays],
        "array": arr.name, "component": comp, "placement": sec,
    }
    return vol, info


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


# ----------------------------------------------------------------------------- registry and dispatch

#: Format token (the USD field asset's ``vrwarp:fileFormat``) -> reader.
READERS = {
    "cube": read_cube,
    "chgcar": read_chgcar,
    "vtk": read_vtk,
    "json": read_raw_json,
}

_EXTENSIONS = {".cube": "cube", ".cub": "cube", ".vtk": "vtk", ".json": "json", ".chgcar": "chgcar"}


def format_for(path) -> str | None:
    """The reader token for a file name, or None when no reader here knows it.

    ``.cube``/``.cub`` -> "cube"; ``.vtk`` -> "vtk"; ``.json`` -> "json"; VASP names
    (``CHGCAR``, ``CHG``, ``AECCAR0..2``, ``PARCHG``, ``LOCPOT``, ``ELFCAR``, also with a
    prefix/suffix such as ``Si.CHGCAR`` or ``CHGCAR_sum``, and ``*.chgcar``) -> "chgcar";
    a trailing ``.gz`` is ignored. A ``.raw`` file maps to "json" only when its sidecar
    (``name.raw.json`` or ``name.json``) exists; without one it is None, so a caller with
    its own description of the raw layout (the USD field asset) keeps reading it.
    ``.npy``/``.npz`` are None (read directly with NumPy).
    """
    p = Path(path)
    name = p.name
    if name.lower().endswith(".gz"):
        name = name[:-3]
    ext = os.path.splitext(name)[1].lower()
    if ext in _EXTENSIONS:
        return _EXTENSIONS[ext]
    if ext == ".raw":
        q = p.with_name(name)
        if q.with_name(q.name + ".json").is_file() or q.with_suffix(".json").is_file():
            return "json"
        return None
    if _vasp_kind(p) is not None:
        return "chgcar"
    return None


def read_volume(path, format: str = "auto", **kw):
    """Read any supported file: ``format`` is a :data:`READERS` token (``"raw"`` = ``"json"``) or
    ``"auto"`` (from the file name, :func:`format_for`). Keyword arguments go to the reader."""
    if not isinstance(format, str):
        raise InputError(f"read_volume format: expected a string, got {format!r}")
    fmt = format.lower()
    if fmt == "raw":
        fmt = "json"
    if fmt == "auto":
        fmt = format_for(path)
        if fmt is None:
            raise _err(path, f"unknown volume file type (known: .cube/.cub, .vtk, .json (+ .raw), VASP CHGCAR-"
                             f"style names); pass format= one of {', '.join(READERS)}")
    if fmt not in READERS:
        raise InputError(f"read_volume format: expected 'auto' or one of {', '.join(READERS)}; got {format!r}")
    reader = READERS[fmt]
    params = inspect.signature(reader).parameters
    unknown = [k for k in kw if k not in params or k == "path"]
    if unknown:
        allowed = [k for k in params if k != "path"]
        raise InputError(f"read_volume: the {fmt!r} reader takes no argument(s) {', '.join(unknown)} "
                         f"(it takes {', '.join(allowed)})")
    return reader(path, **kw)
