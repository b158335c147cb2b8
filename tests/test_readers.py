"""Readers for real volume formats (vrwarp.readers): cube, CHGCAR, raw + JSON, VTK legacy.

Small synthetic files of each format are written here (tmp_path) with non-cubic shapes
(3 x 4 x 5) and values that encode their index, so a transpose or an axis mix-up shows;
the real shipped arrays (../shared) are written back into their original formats and
read round trip (skipped when ../shared is absent).
"""

from __future__ import annotations

import gzip
import json
import math
from pathlib import Path

import numpy as np
import pytest

from vrwarp import RectilinearGrid, SceneFileError, UniformGrid, Volume
from vrwarp.errors import InputError
from vrwarp.readers import (
    BOHR_IN_ANGSTROM,
    READERS,
    format_for,
    read_chgcar,
    read_cube,
    read_raw_json,
    read_volume,
    read_vtk,
)

SHARED = Path(__file__).resolve().parents[2] / "shared"
SHAPE = (3, 4, 5)


def indexed(shape=SHAPE, dtype=np.float64):
    """values[i, j, k] = 100 i + 10 j + k (+ 0.5 so nothing is an integer by accident)."""
    i, j, k = np.indices(shape)
    return (100.0 * i + 10.0 * j + k + 0.5).astype(dtype)


def node_world(vol: Volume, ijk) -> np.ndarray:
    """World position of node (i, j, k) through the grid and world_from_grid."""
    ax = vol.axes()
    p = np.array([ax[a][ijk[a]] for a in range(3)] + [1.0])
    return (vol.world_from_grid @ p)[:3]


# ============================================================================ writers


def cube_text(values, origin=(0.0, 0.0, 0.0), axes=np.diag([0.2, 0.3, 0.4]), *, angstrom=False,
              atoms=((8, 8.0, (0.1, 0.2, 0.3)), (1, 1.0, (1.0, 1.1, 1.2))), mo_ids=None,
              comments=("Cube written by the vrwarp tests", " density")):
    """A Gaussian cube; values (nx, ny, nz) or (nx, ny, nz, nmo) with mo_ids."""
    values = np.asarray(values, dtype=np.float64)
    nx, ny, nz = values.shape[:3]
    sign = -1 if angstrom else 1
    natoms = -len(atoms) if mo_ids else len(atoms)
    lines = list(comments)
    lines.append(f"{natoms:5d}" + "".join(f"{v:12.6f}" for v in origin))
    for n, v in zip((nx, ny, nz), np.asarray(axes, dtype=np.float64)):
        lines.append(f"{sign * n:5d}" + "".join(f"{c:12.6f}" for c in v))
    for z, q, xyz in atoms:
        lines.append(f"{z:5d}{q:12.6f}" + "".join(f"{c:12.6f}" for c in xyz))
    if mo_ids:
        lines.append(f"{len(mo_ids):5d}" + "".join(f"{m:5d}" for m in mo_ids))
    for row in values.reshape(nx * ny, -1):  # one z-run (times the MOs) per (i, j), 6 a line
        for s in range(0, row.size, 6):
            lines.append("".join(f" {v:12.5E}" for v in row[s:s + 6]))
    return "\n".join(lines) + "\n"


def chgcar_text(blocks, lattice, *, species=("Si", "O"), counts=(1, 2), positions=None, vasp4=False,
                cartesian=False, scale="1.0", augmentation=True, moments=True):
    """A VASP CHGCAR: blocks are densities (nx, ny, nz); the file stores rho * V, x fastest."""
    lattice = np.asarray(lattice, dtype=np.float64)
    vol = abs(np.linalg.det(lattice))
    natoms = sum(counts)
    if positions is None:
        positions = np.linspace(0.05, 0.8, natoms * 3).reshape(natoms, 3)
    lines = ["unknown system", f"   {scale}"]
    lines += ["".join(f"{c:22.16f}" for c in row) for row in lattice]
    if not vasp4:
        lines.append("".join(f"{s:>5}" for s in species))
    lines.append("".join(f"{c:6d}" for c in counts))
    lines.append("Cartesian" if cartesian else "Direct")
    lines += ["".join(f"{c:12.8f}" for c in p) for p in positions]
    for b, rho in enumerate(blocks):
        nx, ny, nz = rho.shape
        if b == 0:
            lines.append("")
        elif moments:
            lines.append("".join(f"{0.0:16.8E}" for _ in range(natoms)))
        lines.append(f"{nx:5d}{ny:5d}{nz:5d}")
        flat = (rho * vol).ravel(order="F")  # x fastest
        for s in range(0, flat.size, 5):
            lines.append("".join(f" {v:17.11E}" for v in flat[s:s + 5]))
        if augmentation:
            for a in range(natoms):
                lines.append(f"augmentation occupancies{a + 1:4d}   4")
                lines.append("  0.1234567E+00  -0.2345678E-01   0.3456789E-02  0.0000000E+00")
    return "\n".join(lines) + "\n"


def _vtk_array(values, vtype, binary):
    a = np.asarray(values)
    if binary:
        dt = {"float": ">f4", "double": ">f8", "short": ">i2", "unsigned_char": "u1", "int": ">i4",
              "unsigned_short": ">u2"}[vtype]
        return a.astype(dt).tobytes() + b"\n"
    flat = a.ravel()
    fmt = repr if a.dtype.kind == "f" else str
    return ("\n".join(" ".join(fmt(v.item()) for v in flat[s:s + 9]) for s in range(0, flat.size, 9))
            + "\n").encode()


def vtk_file(dataset, dims, *, binary=False, origin=(0, 0, 0), spacing=(1, 1, 1), coords=None,
             points=None, point_arrays=(), cell_arrays=(), field_first=False, version="3.0"):
    """A VTK legacy file. *_arrays: (keyword, name, vtype, values (n, ...) in file order, extra).

    keyword "SCALARS" (extra = ncomp or None), "VECTORS", "FIELD" (values (n, ncomp)),
    "RAW" (name = literal text inserted).
    """
    out = [f"# vtk DataFile Version {version}\nvrwarp test\n{'BINARY' if binary else 'ASCII'}\n"
           f"DATASET {dataset}\nDIMENSIONS {dims[0]} {dims[1]} {dims[2]}\n".encode()]
    if field_first:
        out.append(b"FIELD FieldData 1\nTIME 1 1 double\n" + _vtk_array([2.5], "double", binary))
    if dataset == "STRUCTURED_POINTS":
        out.append(f"ORIGIN {origin[0]} {origin[1]} {origin[2]}\nSPACING {spacing[0]} {spacing[1]} {spacing[2]}\n"
                   .encode())
    elif dataset == "RECTILINEAR_GRID":
        for axis, c in zip("XYZ", coords):
            out.append(f"{axis}_COORDINATES {len(c)} double\n".encode() + _vtk_array(c, "double", binary))
    elif dataset == "STRUCTURED_GRID":
        out.append(f"POINTS {len(points)} float\n".encode() + _vtk_array(points, "float", binary))
    for section, arrays, n in (("CELL_DATA", cell_arrays, int(np.prod([d - 1 for d in dims]))),
                               ("POINT_DATA", point_arrays, int(np.prod(dims)))):
        if not arrays:
            continue
        out.append(f"{section} {n}\n".encode())
        for kw, name, vtype, vals, extra in arrays:
            if kw == "SCALARS":
                nc = f" {extra}" if extra else ""
                out.append(f"SCALARS {name} {vtype}{nc}\nLOOKUP_TABLE default\n".encode()
                           + _vtk_array(vals, vtype, binary))
            elif kw == "VECTORS":
                out.append(f"VECTORS {name} {vtype}\n".encode() + _vtk_array(vals, vtype, binary))
            elif kw == "FIELD":
                v = np.asarray(vals).reshape(n, -1)
                out.append(f"FIELD FieldData 1\n{name} {v.shape[1]} {n} {vtype}\n".encode()
                           + _vtk_array(v, vtype, binary))
            elif kw == "RAW":
                out.append(name.encode() if isinstance(name, str) else name)
    return b"".join(out)


def file_order(values):
    """(nx, ny, nz) -> the flat x-fastest order VTK and VASP store."""
    return np.asarray(values).ravel(order="F")


# ============================================================================ Gaussian cube


def test_cube_values_grid_and_axis_order(tmp_path):
    v = indexed()
    f = tmp_path / "rho.cube"
    f.write_text(cube_text(v, origin=(-1.0, 2.0, 0.5)))
    vol = read_cube(f)
    assert vol.shape == SHAPE and vol.values.dtype == np.float64
    np.testing.assert_allclose(vol.values, v, rtol=1e-6)
    assert vol.values[2, 3, 4] == pytest.approx(234.5, rel=1e-6)
    assert isinstance(vol.grid, UniformGrid)
    assert vol.grid.origin == pytest.approx((-1.0, 2.0, 0.5))
    assert vol.grid.spacing == pytest.approx((0.2, 0.3, 0.4))
    np.testing.assert_array_equal(vol.world_from_grid, np.eye(4))
    x, y, z = vol.axes()
    assert z[-1] == pytest.approx(0.5 + 4 * 0.4)
    assert read_volume(f).shape == SHAPE


def test_cube_info_atoms_comments_and_gzip(tmp_path):
    f = tmp_path / "rho.cube.gz"
    f.write_bytes(gzip.compress(cube_text(indexed()).encode()))
    assert format_for(f) == "cube"
    vol, info = read_volume(f, with_info=True)
    assert vol.shape == SHAPE
    assert info["comments"][0] == "Cube written by the vrwarp tests"
    assert info["file_units"] == info["units"] == "bohr"
    assert info["atoms"][0][0] == 8 and info["atoms"][1][2] == pytest.approx((1.0, 1.1, 1.2))


def test_cube_angstrom_units_and_conversion(tmp_path):
    f = tmp_path / "a.cube"
    f.write_text(cube_text(indexed(), origin=(1.0, 0.0, 0.0), angstrom=True))
    vol, info = read_cube(f, with_info=True)
    assert info["file_units"] == "angstrom"
    assert vol.grid.spacing == pytest.approx((0.2, 0.3, 0.4))  # kept in the file's unit
    bohr = read_cube(f, units="bohr")
    assert bohr.grid.spacing == pytest.approx(tuple(s / BOHR_IN_ANGSTROM for s in (0.2, 0.3, 0.4)))
    assert bohr.grid.origin[0] == pytest.approx(1.0 / BOHR_IN_ANGSTROM)
    np.testing.assert_array_equal(bohr.values, vol.values)  # values are never rescaled
    g = tmp_path / "b.cube"
    g.write_text(cube_text(indexed()))
    assert read_cube(g, units="angstrom").grid.spacing == pytest.approx(
        tuple(s * BOHR_IN_ANGSTROM for s in (0.2, 0.3, 0.4)))
    with pytest.raises(InputError, match="units"):
        read_cube(g, units="nm")


def test_cube_rotated_orthogonal_axes_go_into_world_from_grid(tmp_path):
    axes = np.array([[0.0, 0.3, 0.0], [-0.2, 0.0, 0.0], [0.0, 0.0, 0.4]])  # x along +y, y along -x
    origin = np.array([1.0, -2.0, 0.5])
    f = tmp_path / "rot.cube"
    f.write_text(cube_text(indexed(), origin=origin, axes=axes))
    vol = read_cube(f)
    assert vol.grid.spacing == pytest.approx((0.3, 0.2, 0.4))
    for ijk in [(0, 0, 0), (2, 3, 4), (1, 0, 2)]:
        np.testing.assert_allclose(node_world(vol, ijk), origin + np.array(ijk) @ axes, atol=1e-9)


def test_cube_skewed_axes_error_or_affine(tmp_path):
    axes = np.array([[0.2, 0.0, 0.0], [0.1, 0.2 * math.sqrt(3) / 2, 0.0], [0.0, 0.0, 0.4]])  # 60 degrees
    f = tmp_path / "hex.cube"
    f.write_text(cube_text(indexed(), axes=axes))
    with pytest.raises(SceneFileError, match=r"hex\.cube.*lines 4-6.*not orthogonal.*60"):
        read_cube(f)
    vol = read_cube(f, skewed="affine")
    for ijk in [(2, 3, 4), (1, 2, 0)]:
        np.testing.assert_allclose(node_world(vol, ijk), np.array(ijk) @ axes, atol=1e-6)


def test_cube_periodic_closes_the_cell(tmp_path):
    v = indexed()
    f = tmp_path / "p.cube"
    f.write_text(cube_text(v))
    vol = read_cube(f, periodic=True)
    assert vol.shape == (4, 5, 6)
    np.testing.assert_array_equal(vol.values[3], vol.values[0])
    np.testing.assert_array_equal(vol.values[:, 4], vol.values[:, 0])
    np.testing.assert_array_equal(vol.values[:, :, 5], vol.values[:, :, 0])
    np.testing.assert_allclose(vol.values[:3, :4, :5], v, rtol=1e-6)
    assert vol.bounds()[1] == pytest.approx((3 * 0.2, 4 * 0.3, 5 * 0.4))  # node n at the cell edge


def test_cube_orbitals_need_a_field(tmp_path):
    v = np.stack([indexed(), -indexed()], axis=-1)
    f = tmp_path / "mo.cube"
    f.write_text(cube_text(v, mo_ids=[5, 6]))
    with pytest.raises(SceneFileError, match=r"2 values per voxel.*\[5, 6\].*field=0\.\.1"):
        read_cube(f)
    vol, info = read_cube(f, field=1, with_info=True)
    np.testing.assert_allclose(vol.values, -indexed(), rtol=1e-6)
    assert info["dataset_ids"] == [5, 6]
    with pytest.raises(InputError, match="field=2"):
        read_cube(f, field=2)


def test_cube_nval_and_wrapped_orbital_ids(tmp_path):
    v = np.stack([indexed(), 2 * indexed(), 3 * indexed()], axis=-1)
    text = cube_text(v, mo_ids=[1, 2, 3]).splitlines()
    i = next(n for n, ln in enumerate(text) if ln.startswith("    3    1    2    3"))
    text[i:i + 1] = ["    3    1", "    2    3"]  # the id list wraps
    f = tmp_path / "wrap.cube"
    f.write_text("\n".join(text) + "\n")
    vol, info = read_cube(f, field="2", with_info=True)
    assert info["dataset_ids"] == [1, 2, 3]
    np.testing.assert_allclose(vol.values, 3 * indexed(), rtol=1e-6)
    # NVAL on line 3 (values per voxel without orbital ids)
    lines = cube_text(v[..., :2]).splitlines()
    lines[2] += "    2"
    g = tmp_path / "nval.cube"
    g.write_text("\n".join(lines) + "\n")
    np.testing.assert_allclose(read_cube(g, field=1).values, 2 * indexed(), rtol=1e-6)
    with pytest.raises(SceneFileError, match=r"NVAL = 2"):
        read_cube(g)


def _cube_lines(tmp_path, edit, name="bad.cube"):
    lines = cube_text(indexed()).splitlines()
    lines = edit(lines)
    f = tmp_path / name
    f.write_text("\n".join(lines) + "\n")
    return f


def test_cube_errors_name_file_and_line(tmp_path):
    f = _cube_lines(tmp_path, lambda ls: ls[:-1])  # truncated: last data line gone
    with pytest.raises(SceneFileError, match=r"bad\.cube.*truncated.*needs 60 values.*ends after 55"):
        read_cube(f)
    f = _cube_lines(tmp_path, lambda ls: ls + ["  1.0 2.0"])  # more data than the header says
    with pytest.raises(SceneFileError, match=r"bad\.cube, line 21: data continues after the 60 values"):
        read_cube(f)
    f = _cube_lines(tmp_path, lambda ls: ls[:3] + ["    3  x y z"] + ls[4:])
    with pytest.raises(SceneFileError, match=r"bad\.cube, line 4: expected axis 1 .*'x' is not a number"):
        read_cube(f)
    f = _cube_lines(tmp_path, lambda ls: ls[:12] + [ls[12].replace("E", "Q", 1)] + ls[13:])
    with pytest.raises(SceneFileError, match=r"bad\.cube, line 13: the data .*is not a number"):
        read_cube(f)
    f = _cube_lines(tmp_path, lambda ls: ls[:4] + ["   -4" + ls[4][5:]] + ls[5:])
    with pytest.raises(SceneFileError, match="mixed signs"):
        read_cube(f)
    f = _cube_lines(tmp_path, lambda ls: ls[:4] + ["    0" + ls[4][5:]] + ls[5:])
    with pytest.raises(SceneFileError, match=r"line 5: axis 2: the voxel count must be non-zero"):
        read_cube(f)
    f = _cube_lines(tmp_path, lambda ls: ls[:2])
    with pytest.raises(SceneFileError, match=r"truncated.*NATOMS X0 Y0 Z0"):
        read_cube(f)
    with pytest.raises(SceneFileError, match=r"missing\.cube: cannot read"):
        read_cube(tmp_path / "missing.cube")


def test_cube_fortran_exponents_and_nonfinite(tmp_path):
    f = _cube_lines(tmp_path, lambda ls: ls[:10] + [ls[10].replace("E", "D")] + ls[11:], name="d.cube")
    np.testing.assert_allclose(read_cube(f).values, indexed(), rtol=1e-6)
    f = _cube_lines(tmp_path, lambda ls: ls[:10] + ["  nan" + ls[10][13:]] + ls[11:], name="n.cube")
    with pytest.raises(SceneFileError, match=r"n\.cube: Volume\.values: 1 non-finite"):
        read_cube(f)
    assert read_cube(f, nonfinite=0.0).values[0, 2, 0] == 0.0


# ============================================================================ VASP CHGCAR

LATTICE = np.diag([3.0, 4.0, 5.0])


def test_chgcar_x_fastest_divided_by_volume(tmp_path):
    rho = indexed()
    f = tmp_path / "CHGCAR"
    f.write_text(chgcar_text([rho], LATTICE))
    assert format_for(f) == "chgcar"
    vol = read_volume(f)
    assert vol.shape == SHAPE
    np.testing.assert_allclose(vol.values, rho, rtol=1e-10)  # rho*V in the file, rho back
    assert vol.grid.origin == (0.0, 0.0, 0.0)
    assert vol.grid.spacing == pytest.approx((1.0, 1.0, 1.0))  # 3/3, 4/4, 5/5 Å
    np.testing.assert_array_equal(vol.world_from_grid, np.eye(4))
    raw = read_chgcar(f, divide_by_volume=False)
    np.testing.assert_allclose(raw.values, rho * 60.0, rtol=1e-10)
    # electrons = sum(rho) dV over the (open) cell
    assert vol.values.sum() * 60.0 / 60 == pytest.approx(rho.sum())


def test_chgcar_periodic_and_spacing(tmp_path):
    f = tmp_path / "CHGCAR"
    lat = np.diag([6.0, 2.0, 7.5])
    f.write_text(chgcar_text([indexed()], lat))
    vol = read_chgcar(f, periodic=True)
    assert vol.shape == (4, 5, 6)
    assert vol.grid.spacing == pytest.approx((2.0, 0.5, 1.5))
    assert vol.bounds()[1] == pytest.approx((6.0, 2.0, 7.5))  # node NGX on the cell face
    np.testing.assert_array_equal(vol.values[-1], vol.values[0])


def test_chgcar_spin_blocks_augmentation_and_moments(tmp_path):
    f = tmp_path / "CHGCAR_spin"
    f.write_text(chgcar_text([indexed(), -0.5 * indexed()], LATTICE))
    assert format_for(f) == "chgcar"
    vol, info = read_chgcar(f, with_info=True)
    np.testing.assert_allclose(vol.values, indexed(), rtol=1e-10)
    assert info["blocks"] == ["total", "magnetization"] and info["species"] == ["Si", "O"]
    np.testing.assert_allclose(read_chgcar(f, field="magnetization").values, -0.5 * indexed(), rtol=1e-10)
    np.testing.assert_allclose(read_chgcar(f, field=1).values, -0.5 * indexed(), rtol=1e-10)
    with pytest.raises(InputError, match=r"field=2.*total, magnetization"):
        read_chgcar(f, field=2)


def test_chgcar_spin_without_augmentation_and_noncollinear(tmp_path):
    f = tmp_path / "CHG"
    f.write_text(chgcar_text([indexed(), -indexed()], LATTICE, augmentation=False))  # moments line between
    np.testing.assert_allclose(read_chgcar(f, field=1).values, -indexed(), rtol=1e-10)
    g = tmp_path / "CHGCAR.ncl"
    g.write_text(chgcar_text([indexed(), 2 * indexed(), 3 * indexed(), 4 * indexed()], LATTICE))
    vol, info = read_chgcar(g, field="my", with_info=True)
    assert info["blocks"] == ["total", "mx", "my", "mz"] and info["field"] == 2
    np.testing.assert_allclose(vol.values, 3 * indexed(), rtol=1e-10)


def test_chgcar_vasp4_cartesian_negative_scale(tmp_path):
    f = tmp_path / "CHG"
    # scale -120 = a cell volume of 120 Å^3 for a 60 Å^3 lattice: factor 2^(1/3)
    pos = np.array([[0.5, 0.5, 0.5], [1.0, 1.0, 1.0], [0.0, 0.0, 0.0]])
    f.write_text(chgcar_text([indexed()], LATTICE, vasp4=True, cartesian=True, positions=pos, scale="-120.0",
                             augmentation=False))
    vol, info = read_chgcar(f, with_info=True)
    s = 2 ** (1 / 3)
    assert info["cell_volume"] == pytest.approx(120.0)
    assert vol.grid.spacing == pytest.approx((s, s, s))
    assert info["species"] is None and info["counts"] == [1, 2]
    np.testing.assert_allclose(info["positions"][0], [0.5 * s] * 3)
    # the file holds rho*60 (the writer's V); divided by 120 here
    np.testing.assert_allclose(vol.values, indexed() * 0.5, rtol=1e-10)


def test_chgcar_locpot_is_not_divided(tmp_path):
    f = tmp_path / "LOCPOT"
    f.write_text(chgcar_text([indexed()], LATTICE, augmentation=False))
    assert format_for(f) == "chgcar"
    np.testing.assert_allclose(read_chgcar(f).values, indexed() * 60.0, rtol=1e-10)
    np.testing.assert_allclose(read_chgcar(f, divide_by_volume=True).values, indexed(), rtol=1e-10)


def test_chgcar_non_orthogonal_cell(tmp_path):
    fcc = np.array([[0.0, 2.7, 2.7], [2.7, 0.0, 2.7], [2.7, 2.7, 0.0]])
    f = tmp_path / "CHGCAR"
    f.write_text(chgcar_text([indexed()], fcc))
    with pytest.raises(SceneFileError, match=r"CHGCAR: lines 3-5 \(lattice\): the grid axes are not orthogonal"):
        read_chgcar(f)
    vol = read_chgcar(f, skewed="affine")
    np.testing.assert_allclose(node_world(vol, (2, 3, 4)), np.array([2 / 3, 3 / 4, 4 / 5]) @ fcc, atol=1e-9)


def _chgcar_lines(tmp_path, edit, augmentation=True):
    lines = chgcar_text([indexed()], LATTICE, augmentation=augmentation).splitlines()
    f = tmp_path / "CHGCAR"
    f.write_text("\n".join(edit(lines)) + "\n")
    return f


def test_chgcar_errors(tmp_path):
    # header: 8 POSCAR lines + 3 positions, blank (12), grid line 13, data 14..25 (60 values, 5 a line)
    f = _chgcar_lines(tmp_path, lambda ls: ls[:24] + ls[25:])  # a data line missing
    with pytest.raises(SceneFileError, match=r"CHGCAR, line 25: truncated: the data of grid 3 x 4 x 5 "
                                             r"\(line 13\) needs 60 values, found 55 before 'augmentation'"):
        read_chgcar(f)
    f = _chgcar_lines(tmp_path, lambda ls: ls[:12] + ["    3    5    3"] + ls[13:], augmentation=False)
    with pytest.raises(SceneFileError, match=r"line 23: numbers continue after the 45 values.*wrong grid counts"):
        read_chgcar(f)
    f = _chgcar_lines(tmp_path, lambda ls: ls[:12] + ["    3    4    4"] + ls[13:], augmentation=False)
    with pytest.raises(SceneFileError, match=r"line 23: 2 value\(s\) more than the 48 of the data of grid 3 x 4 x 4"):
        read_chgcar(f)
    f = _chgcar_lines(tmp_path, lambda ls: ls[:12] + ["    3    4    7"] + ls[13:], augmentation=False)
    with pytest.raises(SceneFileError, match=r"truncated.*needs 84 values, the file ends after 60"):
        read_chgcar(f)
    f = _chgcar_lines(tmp_path, lambda ls: ls[:3] + ["  4.0  abc  0.0"] + ls[4:])
    with pytest.raises(SceneFileError, match=r"CHGCAR, line 4: expected lattice vector a2"):
        read_chgcar(f)
    f = _chgcar_lines(tmp_path, lambda ls: ls[:7] + ["Fractional"] + ls[8:])
    with pytest.raises(SceneFileError, match=r"line 8: expected 'Direct' or 'Cartesian'"):
        read_chgcar(f)
    f = _chgcar_lines(tmp_path, lambda ls: ls[:12] + ["    3    4"] + ls[13:])
    with pytest.raises(SceneFileError, match=r"line 13: expected the grid line 'NGX NGY NGZ'"):
        read_chgcar(f)


# ============================================================================ raw + JSON sidecar


def _sidecar(tmp_path, meta, data: bytes, name="vol"):
    (tmp_path / f"{name}.raw").write_bytes(data)
    j = tmp_path / f"{name}.json"
    j.write_text(json.dumps(meta))
    return j


@pytest.mark.parametrize("axis_order", ["xyz", "zyx"])
@pytest.mark.parametrize("byte_order", ["little", "big"])
def test_raw_json_orders_and_offset(tmp_path, axis_order, byte_order):
    v = indexed(dtype=np.float32)
    arr = v if axis_order == "xyz" else v.transpose(2, 1, 0)
    data = b"HEADER" + np.ascontiguousarray(arr).astype(("<" if byte_order == "little" else ">") + "f4").tobytes()
    j = _sidecar(tmp_path, {"dims": [3, 4, 5], "dtype": "float32", "byte_order": byte_order,
                            "axis_order": axis_order, "byte_offset": 6, "origin": [1, 2, 3],
                            "spacing": [0.5, 0.25, 2.0], "units": "mm"}, data)
    vol, info = read_volume(j, with_info=True)
    assert vol.values.dtype == np.float32 and vol.values.dtype.isnative
    np.testing.assert_array_equal(vol.values, v)
    assert vol.grid.origin == (1.0, 2.0, 3.0) and vol.grid.spacing == (0.5, 0.25, 2.0)
    assert info["units"] == "mm"
    # the .raw itself finds its sidecar
    np.testing.assert_array_equal(read_raw_json(tmp_path / "vol.raw").values, v)
    assert format_for(tmp_path / "vol.raw") == "json"


def test_raw_json_rectilinear_int16_and_periodic(tmp_path):
    v = indexed(dtype=np.int16)
    x, y, z = [0, 1, 3], [0, 0.5, 1, 2], [-1, 0, 1, 5, 6]
    j = _sidecar(tmp_path, {"file": "vol.raw", "dims": [3, 4, 5], "dtype": "int16", "x": x, "y": y, "z": z},
                 v.astype("<i2").tobytes())
    vol = read_raw_json(j)
    assert vol.values.dtype == np.int16
    np.testing.assert_array_equal(vol.values, v)
    assert isinstance(vol.grid, RectilinearGrid)
    np.testing.assert_array_equal(vol.grid.z, z)
    with pytest.raises(InputError, match="periodic=True needs a uniform grid"):
        read_raw_json(j, periodic=True)
    k = _sidecar(tmp_path, {"dims": [3, 4, 5], "dtype": "int16"}, v.astype("<i2").tobytes(), name="u")
    assert read_raw_json(k, periodic=True).shape == (4, 5, 6)


def test_raw_json_errors(tmp_path):
    data = indexed(dtype=np.float32).tobytes()
    j = _sidecar(tmp_path, {"dims": [3, 4, 6], "dtype": "float32"}, data)
    with pytest.raises(SceneFileError, match=r"vol\.raw: holds 240 bytes; vol\.json describes 3 x 4 x 6 float32 "
                                             r"= 288 bytes"):
        read_raw_json(j)
    j = _sidecar(tmp_path, {"dims": [3, 4, 5], "dtype": "float32", "spacng": [1, 1, 1]}, data)
    with pytest.raises(SceneFileError, match=r"vol\.json: unknown field\(s\) 'spacng'"):
        read_raw_json(j)
    j = _sidecar(tmp_path, {"dims": [3, 4], "dtype": "float32"}, data)
    with pytest.raises(SceneFileError, match=r"field 'dims': expected 3 positive integers"):
        read_raw_json(j)
    j = _sidecar(tmp_path, {"dims": [3, 4, 5], "dtype": "complex64"}, data)
    with pytest.raises(SceneFileError, match=r"field 'dtype': expected one of"):
        read_raw_json(j)
    j = _sidecar(tmp_path, {"dims": [3, 4, 5], "dtype": "float32", "spacing": [1, 0, 1]}, data)
    with pytest.raises(SceneFileError, match=r"field 'spacing'.*> 0"):
        read_raw_json(j)
    j = _sidecar(tmp_path, {"dims": [3, 4, 5], "dtype": "float32", "x": [0, 1, 2], "y": [0, 1, 2, 3],
                            "z": [0, 1, 2, 2, 3]}, data)
    with pytest.raises(SceneFileError, match=r"fields 'x'/'y'/'z'.*strictly increasing"):
        read_raw_json(j)
    (tmp_path / "bad.json").write_text('{"dims": [3, 4, 5],\n "dtype": float32}')
    with pytest.raises(SceneFileError, match=r"bad\.json, line 2: column \d+: invalid JSON"):
        read_raw_json(tmp_path / "bad.json")
    (tmp_path / "lonely.raw").write_bytes(data)
    with pytest.raises(SceneFileError, match=r"lonely\.raw: no JSON sidecar .*lonely\.raw\.json and lonely\.json"):
        read_raw_json(tmp_path / "lonely.raw")
    assert format_for(tmp_path / "lonely.raw") is None


# ============================================================================ VTK legacy


@pytest.mark.parametrize("binary", [False, True])
@pytest.mark.parametrize("vtype,dtype", [("float", np.float32), ("double", np.float64), ("short", np.int16)])
def test_vtk_structured_points(tmp_path, binary, vtype, dtype):
    v = indexed(dtype=dtype)
    f = tmp_path / "sp.vtk"
    f.write_bytes(vtk_file("STRUCTURED_POINTS", SHAPE, binary=binary, origin=(1, -2, 0.5), spacing=(0.5, 2, 0.25),
                           point_arrays=[("SCALARS", "rho", vtype, file_order(v), None)]))
    vol = read_volume(f)
    assert vol.values.dtype == dtype
    np.testing.assert_array_equal(vol.values, v)
    assert vol.grid.origin == (1.0, -2.0, 0.5) and vol.grid.spacing == (0.5, 2.0, 0.25)


@pytest.mark.parametrize("binary", [False, True])
def test_vtk_rectilinear_point_and_cell_data(tmp_path, binary):
    x, y, z = [0.0, 1.0, 3.0], [0.0, 0.5, 1.0, 2.0], [-1.0, 0.0, 1.0, 5.0, 6.0]
    pv = indexed(dtype=np.float32)
    cv = indexed((2, 3, 4), dtype=np.float32) * -1
    f = tmp_path / "rg.vtk"
    f.write_bytes(vtk_file("RECTILINEAR_GRID", SHAPE, binary=binary, coords=(x, y, z),
                           point_arrays=[("SCALARS", "p", "float", file_order(pv), None)],
                           cell_arrays=[("SCALARS", "c", "float", file_order(cv), None)]))
    vol, info = read_vtk(f, with_info=True)  # default: the point scalars, although cell data comes first
    assert info["array"] == "p" and info["placement"] == "point" and info["encoding"] == ("binary" if binary
                                                                                          else "ascii")
    np.testing.assert_array_equal(vol.values, pv)
    np.testing.assert_array_equal(vol.grid.y, y)
    cell = read_vtk(f, array="c")
    assert cell.shape == (2, 3, 4)
    np.testing.assert_array_equal(cell.values, cv)
    np.testing.assert_allclose(cell.grid.x, [0.5, 2.0])  # cell centres
    np.testing.assert_allclose(cell.grid.z, [-0.5, 0.5, 3.0, 5.5])


def test_vtk_scalars_without_lookup_table_and_crlf(tmp_path):
    v = indexed(dtype=np.float32)
    text = vtk_file("STRUCTURED_POINTS", SHAPE, point_arrays=[("SCALARS", "rho", "float", file_order(v), None)])
    text = text.replace(b"LOOKUP_TABLE default\n", b"").replace(b"\n", b"\r\n")
    f = tmp_path / "nolut.vtk"
    f.write_bytes(text)
    np.testing.assert_array_equal(read_vtk(f).values, v)


def test_vtk_structured_points_cell_data_at_centres(tmp_path):
    cv = indexed((2, 3, 4), dtype=np.float32)
    f = tmp_path / "c.vtk"
    f.write_bytes(vtk_file("STRUCTURED_POINTS", SHAPE, origin=(0, 0, 0), spacing=(2, 1, 0.5),
                           cell_arrays=[("SCALARS", "c", "float", file_order(cv), None)]))
    vol = read_vtk(f)
    np.testing.assert_array_equal(vol.values, cv)
    assert vol.grid.origin == (1.0, 0.5, 0.25) and vol.grid.spacing == (2.0, 1.0, 0.5)


@pytest.mark.parametrize("binary", [False, True])
def test_vtk_array_selection(tmp_path, binary):
    v = indexed(dtype=np.float32)
    vec = np.stack([file_order(v), 2 * file_order(v), np.zeros(60, np.float32)], axis=1)
    f = tmp_path / "multi.vtk"
    meta = "METADATA\nINFORMATION 0\n\n"
    f.write_bytes(vtk_file("STRUCTURED_POINTS", SHAPE, binary=binary, field_first=True, point_arrays=[
        ("SCALARS", "rgb", "float", np.repeat(file_order(v), 3), 3),
        ("RAW", meta, None, None, None),
        ("SCALARS", "dens%20ity", "float", file_order(v), None),
        ("VECTORS", "vel", "float", vec, None),
        ("FIELD", "temp", "double", file_order(v) + 1000, None),
        ("RAW", b"LOOKUP_TABLE lut 2\n" + (bytes(range(8)) + b"\n" if binary else b"0 0 0 1\n1 1 1 1\n"),
         None, None, None),
        ("SCALARS", "c", "float", file_order(v), None)], cell_arrays=[
        ("SCALARS", "c", "float", file_order(indexed((2, 3, 4), dtype=np.float32)), None)]))
    vol, info = read_vtk(f, with_info=True)
    assert info["array"] == "dens ity"  # first one-component SCALARS; %20 decoded
    np.testing.assert_array_equal(vol.values, v)
    np.testing.assert_array_equal(read_vtk(f, array="vel[1]").values, 2 * v)
    np.testing.assert_allclose(read_vtk(f, array="vel[magnitude]").values, math.sqrt(5) * v, rtol=1e-6)
    np.testing.assert_array_equal(read_vtk(f, array="temp").values, v.astype(np.float64) + 1000)
    np.testing.assert_array_equal(read_vtk(f, array="rgb[2]").values, v)
    assert read_vtk(f, array="cell:c").shape == (2, 3, 4)
    np.testing.assert_array_equal(read_vtk(f, array="point:c").values, v)
    with pytest.raises(SceneFileError, match=r"'c' is in both the point and the cell data"):
        read_vtk(f, array="c")
    with pytest.raises(SceneFileError, match=r"point:vel has 3 components.*vel\[magnitude\]"):
        read_vtk(f, array="vel")
    with pytest.raises(SceneFileError, match=r"no array 'nope'; arrays: cell:c \(SCALARS\), point:rgb \(SCALARS, 3 components\)"):
        read_vtk(f, array="nope")
    assert "TIME" not in [a[1] for a in info["arrays"] if a[0] in ("point", "cell")]


def test_vtk_structured_grid_tensor_product_and_curvilinear(tmp_path):
    x, y, z = np.array([0.0, 1.0, 3.0]), np.array([0.0, 0.5, 1.0, 2.0]), np.array([-1.0, 0.0, 1.0, 5.0, 6.0])
    pts = np.stack(np.meshgrid(x, y, z, indexing="ij"), axis=-1).transpose(2, 1, 0, 3).reshape(-1, 3)
    v = indexed(dtype=np.float32)
    f = tmp_path / "sg.vtk"
    f.write_bytes(vtk_file("STRUCTURED_GRID", SHAPE, binary=True, points=pts,
                           point_arrays=[("SCALARS", "s", "float", file_order(v), None)]))
    vol = read_vtk(f)
    assert isinstance(vol.grid, RectilinearGrid)
    np.testing.assert_array_equal(vol.values, v)
    np.testing.assert_array_equal(vol.grid.z, z)
    bent = pts.copy()
    bent[7, 0] += 0.3
    f.write_bytes(vtk_file("STRUCTURED_GRID", SHAPE, points=bent,
                           point_arrays=[("SCALARS", "s", "float", file_order(v), None)]))
    with pytest.raises(SceneFileError, match=r"sg\.vtk, line 6: STRUCTURED_GRID points are curvilinear"):
        read_vtk(f)


def test_vtk_errors(tmp_path):
    v = indexed(dtype=np.float32)
    good = vtk_file("STRUCTURED_POINTS", SHAPE, binary=True,
                    point_arrays=[("SCALARS", "rho", "float", file_order(v), None)])
    f = tmp_path / "e.vtk"
    f.write_bytes(good[:-50])
    with pytest.raises(SceneFileError, match=r"e\.vtk: truncated: SCALARS 'rho' .*\(line 9\) needs 240 bytes of "
                                             r"binary data at byte offset \d+, only 191 remain"):
        read_vtk(f)
    asc = vtk_file("STRUCTURED_POINTS", SHAPE, point_arrays=[("SCALARS", "rho", "float", file_order(v), None)])
    f.write_bytes(asc.rsplit(b"\n", 2)[0] + b"\n")
    with pytest.raises(SceneFileError, match=r"truncated: SCALARS 'rho' \(60 x 1 values\) needs 60 values, the "
                                             r"file ends after 54 \(lines 11-16\)"):
        read_vtk(f)
    f.write_bytes(asc.replace(b"POINT_DATA 60", b"POINT_DATA 59"))
    with pytest.raises(SceneFileError, match=r"e\.vtk, line 8: POINT_DATA 59, but DIMENSIONS 3 4 5 \(line 5\) "
                                             r"has 60 points"):
        read_vtk(f)
    f.write_bytes(asc.replace(b"DIMENSIONS 3 4 5", b"DIMENSIONS 3 4 4").replace(b"POINT_DATA 60", b"POINT_DATA 48"))
    with pytest.raises(SceneFileError, match=r"line 16: 6 value\(s\) more than the 48"):
        read_vtk(f)
    f.write_bytes(b"# vtk DataFile Version 3.0\nt\nUTF8\n")
    with pytest.raises(SceneFileError, match=r"e\.vtk, line 3: expected 'ASCII' or 'BINARY'"):
        read_vtk(f)
    f.write_bytes(b"<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\">\n")
    with pytest.raises(SceneFileError, match=r"line 1: is a VTK XML file"):
        read_vtk(f)
    f.write_bytes(b"hello\n")
    with pytest.raises(SceneFileError, match=r"line 1: not a VTK legacy file"):
        read_vtk(f)
    f.write_bytes(b"# vtk DataFile Version 3.0\nt\nASCII\nDATASET POLYDATA\nPOINTS 0 float\n")
    with pytest.raises(SceneFileError, match=r"line 4: DATASET POLYDATA is not supported"):
        read_vtk(f)
    f.write_bytes(vtk_file("RECTILINEAR_GRID", SHAPE, coords=([0, 1, 1], [0, 1, 2, 3], [0, 1, 2, 3, 4]),
                           point_arrays=[("SCALARS", "rho", "float", file_order(v), None)]))
    with pytest.raises(SceneFileError, match=r"line 6: X_COORDINATES must be strictly increasing"):
        read_vtk(f)
    flat = np.zeros(12, np.float32)
    f.write_bytes(vtk_file("STRUCTURED_POINTS", (3, 4, 1), point_arrays=[("SCALARS", "rho", "float", flat, None)]))
    with pytest.raises(SceneFileError, match=r"DIMENSIONS 3 4 1 \(line 5\): a volume needs at least 2 nodes.*2-D"):
        read_vtk(f)
    f.write_bytes(asc.replace(b"SCALARS rho float", b"SCALARS rho complex"))
    with pytest.raises(SceneFileError, match=r"line 9: unknown data type 'complex'"):
        read_vtk(f)
    f.write_bytes(asc.replace(b"LOOKUP_TABLE default\n0.5 100.5 ", b"LOOKUP_TABLE default\n0.5 oops "))
    with pytest.raises(SceneFileError, match=r"line 11: SCALARS 'rho'.*'oops' is not a number"):
        read_vtk(f)
    f.write_bytes(asc.replace(b"LOOKUP_TABLE default\n0.5 ", b"LOOKUP_TABLE default\nnonsense "))
    with pytest.raises(SceneFileError, match=r"line 11: truncated: SCALARS 'rho' .*found 0 before 'nonsense'"):
        read_vtk(f)


# ============================================================================ dispatch


def test_registry_and_format_for(tmp_path):
    assert set(READERS) == {"cube", "chgcar", "vtk", "json", "netcdf", "zarr", "nifti", "nvdb"}
    assert format_for("a/b/rho.cube") == "cube" and format_for("x.CUB") == "cube"
    assert format_for("run/CHGCAR") == "chgcar" and format_for("Si.CHGCAR.gz") == "chgcar"
    assert format_for("AECCAR2") == "chgcar" and format_for("x.chgcar") == "chgcar"
    assert format_for("field.vtk") == "vtk" and format_for("meta.json") == "json"
    assert format_for("a.npy") is None and format_for("README") is None and format_for("CHGCARX") is None
    f = tmp_path / "noext"
    f.write_text(cube_text(indexed()))
    with pytest.raises(SceneFileError, match=r"noext: unknown volume file type"):
        read_volume(f)
    assert read_volume(f, format="cube").shape == SHAPE
    with pytest.raises(InputError, match=r"the 'cube' reader takes no argument\(s\) array"):
        read_volume(f, format="cube", array="x")
    with pytest.raises(InputError, match=r"read_volume format: expected 'auto' or one of"):
        read_volume(f, format="hdf5")


# ============================================================================ real data, round trip


def _shared(rel: str) -> Path:
    p = SHARED / rel
    if not p.exists():
        pytest.skip(f"{p} not present")
    return p


def _load(rel: str):
    arr = np.load(_shared(rel), allow_pickle=False)
    meta = json.loads(_shared(rel[:-4] + ".json").read_text())
    return arr, meta


def test_real_h2o_cube_round_trip(tmp_path):
    arr, meta = _load("data/h2o_qe_tddfpt_drho_cube64.npy")
    atoms = [(z, q, xyz) for z, q, xyz in meta["atoms_Z_charge_xyz_bohr"]]
    f = tmp_path / "drho.cube"
    f.write_text(cube_text(arr, origin=meta["origin_bohr"], axes=meta["voxel_vectors_bohr"], atoms=atoms,
                           comments=meta["cube_titles"]))
    vol, info = read_cube(f, with_info=True)
    assert vol.shape == tuple(meta["shape"])
    np.testing.assert_allclose(vol.values, arr, rtol=2e-6, atol=1e-30)  # 6 significant digits written
    assert vol.grid.spacing == pytest.approx(tuple(meta["spacing_bohr"]))
    assert vol.grid.origin == (0.0, 0.0, 0.0)
    assert info["atoms"][2][0] == 8 and info["atoms"][2][2] == pytest.approx(tuple(atoms[2][2]))
    assert info["comments"] == meta["cube_titles"]


def test_real_silicon_chgcar_round_trip(tmp_path):
    arr, meta = _load("data/si_qe_density_cubic48.npy")  # e/bohr^3 on a 48^3 periodic grid
    a = meta["cube_edge_angstrom"]
    rho_A = arr.astype(np.float64) / BOHR_IN_ANGSTROM ** 3  # e/Å^3
    frac = np.array([xyz for _, xyz in meta["atoms_cartesian_bohr"]]) / meta["cube_edge_bohr"]
    f = tmp_path / "CHGCAR"
    f.write_text(chgcar_text([rho_A], np.eye(3) * a, species=("Si",), counts=(8,), positions=frac))
    vol = read_chgcar(f)
    np.testing.assert_allclose(vol.values, rho_A, rtol=1e-10)
    electrons = vol.values.sum() * a ** 3 / vol.values.size
    assert electrons == pytest.approx(meta["integrated_electrons_per_cell"]
                                      if isinstance(meta["integrated_electrons_per_cell"], (int, float)) else 32.0,
                                      rel=1e-6)
    closed = read_chgcar(f, periodic=True)
    assert closed.shape == (49, 49, 49)
    assert closed.grid.spacing == pytest.approx((meta["spacing_angstrom"],) * 3)
    assert closed.bounds()[1] == pytest.approx((a, a, a))


def test_real_office_rectilinear_vtk_round_trip(tmp_path):
    arr, meta = _load("real-data/office_scalar_21x20x20_rectilinear.npy")
    coords = [meta[f"{c}_coordinates"] for c in "xyz"]
    f = tmp_path / "office.vtk"
    f.write_bytes(vtk_file("RECTILINEAR_GRID", arr.shape, binary=True, coords=coords,
                           point_arrays=[("SCALARS", "scalars", "float", file_order(arr), None)]))
    vol = read_vtk(f)
    np.testing.assert_array_equal(vol.values, arr)
    for a, c in enumerate(vol.grid.axes()):
        np.testing.assert_array_equal(c, coords[a])


def test_real_cth_cell_data_vtk_round_trip(tmp_path):
    arr, meta = _load("real-data/cth_pressure_128x64x64_rectilinear.npy")
    edges = [meta[f"{c}_cell_edges"] for c in "xyz"]
    f = tmp_path / "cth.vtk"
    f.write_bytes(vtk_file("RECTILINEAR_GRID", [len(e) for e in edges], binary=True, coords=edges,
                           cell_arrays=[("SCALARS", "Pressure", "float", file_order(arr), None)]))
    vol = read_vtk(f, array="Pressure")
    np.testing.assert_array_equal(vol.values, arr)
    for a, c in enumerate("xyz"):
        np.testing.assert_allclose(vol.grid.axes()[a], meta[f"{c}_cell_centres"], rtol=0, atol=1e-6)


def test_real_headsq_vtk_and_raw_round_trip(tmp_path):
    arr, meta = _load("real-data/headsq_ct_64x64x93_int16.npy")
    f = tmp_path / "headsq.vtk"
    f.write_bytes(vtk_file("STRUCTURED_POINTS", arr.shape, binary=True, spacing=meta["spacing"],
                           point_arrays=[("SCALARS", "ct", "short", file_order(arr), None)]))
    vol = read_vtk(f)
    assert vol.values.dtype == np.int16
    np.testing.assert_array_equal(vol.values, arr)
    assert vol.grid.spacing == pytest.approx(tuple(meta["spacing"]))
    # the usual raw layout: x fastest, here big-endian
    (tmp_path / "quarter.raw").write_bytes(file_order(arr).astype(">i2").tobytes())
    (tmp_path / "quarter.json").write_text(json.dumps({
        "dims": list(arr.shape), "dtype": "int16", "byte_order": "big", "axis_order": "zyx",
        "spacing": meta["spacing"], "units": "mm"}))
    np.testing.assert_array_equal(read_volume(tmp_path / "quarter.raw").values, arr)
