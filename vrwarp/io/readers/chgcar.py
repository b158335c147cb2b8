"""VASP volumetric files: ``CHGCAR``, ``CHG``, ``AECCAR0/1/2``, ``PARCHG``, ``LOCPOT``, ``ELFCAR``.

:func:`read_chgcar` reads the POSCAR header (:func:`_poscar`), the grid line, finds the data
blocks (total, magnetisation, ...; :func:`_block_starts`) and converts the one ``field`` picks.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._args import _check_choice, _index
from ._files import _read_bytes
from ._grid import _close_periodic, _lattice_grid, _volume
from ._text import _fields, _is_text, _Reader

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


@dataclass
class _Poscar:
    """The POSCAR header of a VASP volumetric file (lengths in Å, scale factors applied)."""

    comment: str
    lattice: np.ndarray  # rows a1, a2, a3
    cell_volume: float
    species: list | None
    counts: list
    positions: np.ndarray  # (natoms, 3), Cartesian

    @property
    def natoms(self) -> int:
        return sum(self.counts)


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
    head = _poscar(r)
    dims, dim_lineno = _grid_line(r)
    nx, ny, nz = dims
    n = nx * ny * nz
    desc = f"grid {nx} x {ny} x {nz} (line {dim_lineno})"
    starts = _block_starts(r, dims, head.natoms, desc)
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
        values = values / head.cell_volume
    grid, world = _lattice_grid(p, "lines 3-5 (lattice)", (0.0, 0.0, 0.0),
                                head.lattice / np.array(dims, dtype=np.float64)[:, None], skewed)
    if periodic:
        values = _close_periodic(values)
    vol = _volume(p, values, grid, world, nonfinite)
    if not with_info:
        return vol
    info = {
        "format": "chgcar", "comment": head.comment, "units": "angstrom", "lattice": head.lattice.tolist(),
        "cell_volume": head.cell_volume, "species": head.species, "counts": head.counts,
        "positions": head.positions.tolist(), "grid": list(dims), "blocks": names, "field": idx,
        "divided_by_volume": divide, "periodic": bool(periodic),
    }
    return vol, info


# ----------------------------------------------------------------------------- the POSCAR header


def _poscar(r: _Reader) -> _Poscar:
    """Comment, scale factor(s), lattice, element symbols (VASP 5+), counts, optional 'Selective
    dynamics', 'Direct'/'Cartesian' and the atom positions; the reader is left after the last one."""
    first = r.raw_line()
    if first is None:
        raise r.err("empty file (expected a VASP CHGCAR: comment line, scale factor, lattice, ...)")
    lattice, pos_scale, volume_cell = _scaled_lattice(r)
    species, counts = _species_and_counts(r)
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
    return _Poscar(comment=first[1], lattice=lattice, cell_volume=volume_cell, species=species,
                   counts=counts, positions=positions)


def _scaled_lattice(r: _Reader):
    """Lines 2-5: the scale factor (one number, negative = the cell volume, or three per-axis
    factors) and the lattice vectors -> (lattice in Å, the scale of Cartesian positions, cell volume)."""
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
    return lattice, pos_scale, volume_cell


def _species_and_counts(r: _Reader):
    """The element symbols line (absent in VASP 4 files: None) and the atom counts per element."""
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
    return species, counts


def _all_float(tokens) -> bool:
    try:
        [float(t) for t in tokens]
    except ValueError:
        return False
    return True


# ----------------------------------------------------------------------------- the data blocks


def _grid_line(r: _Reader):
    """The grid line 'NGX NGY NGZ' after the atom positions -> (dims, its line number)."""
    dim_line = r.next_line()
    if dim_line is None:
        raise r.err("truncated: expected the grid line 'NGX NGY NGZ' after the atom positions")
    dims, dim_lineno = _fields(r, "the grid line 'NGX NGY NGZ'", "iii", line=dim_line)
    if len(dim_line[1].split()) != 3 or any(d < 1 for d in dims):
        raise r.err(f"expected the grid line 'NGX NGY NGZ' (3 positive integers), got "
                    f"{dim_line[1].strip()!r}", line=dim_lineno)
    return dims, dim_lineno


def _block_starts(r: _Reader, dims, natoms: int, desc: str) -> list:
    """The reader states where the data blocks start (values counted, not converted).

    Each block after the first starts after a line 'NGX NGY NGZ' equal to the first one.
    """
    n = dims[0] * dims[1] * dims[2]
    starts = [r.state()]
    r.gather(n, f"the data of {desc}", dtype=None)
    _check_after_block(r, dims, natoms, desc)
    while True:
        found = _find_dims(r, dims)
        if found is None:
            return starts
        starts.append(r.state())
        r.gather(n, f"block {len(starts)} of {desc}", dtype=None)
        _check_after_block(r, dims, natoms, desc)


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
