"""Gaussian cube files (``.cube``/``.cub``; also as Quantum ESPRESSO, CP2K, ORCA write them)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...errors import InputError
from ._args import _check_choice, _index
from ._files import _read_bytes
from ._grid import _close_periodic, _lattice_grid, _volume
from ._text import _fields, _Reader

#: CODATA 2018 Bohr radius in ångström (1 bohr = 0.529177210903 Å).
BOHR_IN_ANGSTROM = 0.529177210903


@dataclass
class _CubeHeader:
    """What the lines before the values say (lengths in the file's unit)."""

    comments: list
    origin: tuple
    steps: list
    shape: tuple
    file_units: str
    atoms: list
    dataset_ids: list | None
    nval: int  # values per voxel (NVAL times the orbital count of an orbital cube)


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
    head = _cube_header(r)
    shape, nval, dataset_ids = head.shape, head.nval, head.dataset_ids
    data_start = r.line
    n = shape[0] * shape[1] * shape[2] * nval
    desc = " x ".join(str(s) for s in shape) + (f" x {nval} values per voxel" if nval > 1 else "")
    flat = r.gather(n, f"the data ({desc}, from lines 4-6)")
    tail = r.next_line()
    if tail is not None:
        raise r.err(f"data continues after the {n} values the header announces ({desc}, from lines 4-6)",
                    line=tail[0])
    values = flat.reshape(shape + (nval,))
    idx = _cube_field(p, r, field, nval, dataset_ids)
    values = values[..., idx]

    scale = 1.0
    out_units = units or head.file_units
    if out_units != head.file_units:
        scale = BOHR_IN_ANGSTROM if out_units == "angstrom" else 1.0 / BOHR_IN_ANGSTROM
    origin = np.array(head.origin) * scale
    steps_out = np.array(head.steps) * scale
    grid, world = _lattice_grid(p, "lines 4-6", origin, steps_out, skewed)
    if periodic:
        values = _close_periodic(values)
    vol = _volume(p, values, grid, world, nonfinite)
    if not with_info:
        return vol
    info = {
        "format": "cube", "comments": head.comments, "file_units": head.file_units, "units": out_units,
        "origin": origin.tolist(), "axes": steps_out.tolist(), "counts": list(shape),
        "atoms": [(z, c, tuple(float(v) * scale for v in xyz)) for z, c, xyz in head.atoms],
        "dataset_ids": dataset_ids, "values_per_voxel": nval, "field": idx, "periodic": bool(periodic),
        "data_first_line": data_start,
    }
    return vol, info


def _cube_header(r: _Reader) -> _CubeHeader:
    """Parse the comment lines, ``NATOMS X0 Y0 Z0 [NVAL]``, the three axis lines, the atoms and
    (NATOMS < 0) the orbital line; the reader is left at the first value."""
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
    atoms = []
    for a in range(abs(natoms)):
        (z, charge, ax, ay, az), lineno = _fields(r, f"atom {a + 1} of {abs(natoms)} as 'Z CHARGE X Y Z'", "fffff")
        atoms.append((int(round(z)), charge, (ax, ay, az)))
    dataset_ids = None
    if natoms < 0:
        dataset_ids = _orbital_ids(r)
        nval *= len(dataset_ids)
    return _CubeHeader(comments=comments, origin=(x0, y0, z0), steps=steps, shape=tuple(abs(n) for n in counts),
                       file_units="bohr" if counts[0] > 0 else "angstrom", atoms=atoms,
                       dataset_ids=dataset_ids, nval=nval)


def _orbital_ids(r: _Reader) -> list[int]:
    """The orbital line ``NMO ID1 ID2 ...`` of an orbital cube (the ids may wrap over several lines)."""
    line = r.raw_line()
    toks = line[1].split() if line else []
    if not toks or not toks[0].lstrip("-").isdigit() or int(toks[0]) < 1:
        got = "the end of the file" if line is None else repr(line[1].strip())
        raise r.err(f"expected the orbital line 'NMO ID1 ID2 ...' (NATOMS < 0), got {got}",
                    line=line[0] if line else None)
    nmo, ids, lineno = int(toks[0]), toks[1:], line[0]
    while len(ids) < nmo:
        line = r.raw_line()
        if line is None:
            raise r.err(f"truncated: the orbital line announces {nmo} ids, found {len(ids)}", line=lineno)
        ids.extend(line[1].split())
    if len(ids) > nmo:
        raise r.err(f"the orbital line announces {nmo} ids but lists {len(ids)}", line=lineno)
    try:
        return [int(t) for t in ids]
    except ValueError:
        raise r.err(f"orbital ids must be integers, got {' '.join(ids)!r}", line=lineno) from None


def _cube_field(p: Path, r: _Reader, field, nval: int, dataset_ids) -> int:
    """The index of the value per voxel that ``field`` picks."""
    if nval > 1:
        what = f"MO ids {dataset_ids}" if dataset_ids else f"NVAL = {nval}"
        if field is None:
            raise r.err(f"holds {nval} values per voxel ({what}); pass field=0..{nval - 1} to pick one")
        return _index(field, nval, f"{p}: field", what)
    if field not in (None, 0, "0"):
        raise InputError(f"{p}: field={field!r}, but the cube holds one value per voxel (field=0 or None)")
    return 0
