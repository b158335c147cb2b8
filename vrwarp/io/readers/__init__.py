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
``netcdf``     NetCDF-4/HDF5 ``.nc``, ``.nc4``, :func:`read_xarray` (xarray, lazy: one variable,
               ``.h5``, ``.hdf5``               one time step; ``vrwarp[xarray]``)
``zarr``       Zarr store (a ``.zarr`` folder)  :func:`read_xarray`
``nifti``      NIfTI ``.nii``, ``.nii.gz``      :func:`read_nifti` (nibabel, placed by the
                                               affine; ``vrwarp[medical]``)
=============  ==============================  ===========================================

Every reader returns ``values[i, j, k]`` = the value at ``(x[i], y[j], z[k])`` (rendering model §1),
keeps the file's length units (grid origin, spacing and coordinates are in them; nothing
is rescaled unless a ``units=`` argument asks for it) and the stored element type
(binary formats) or float64 (text formats). Files may be gzip-compressed (detected from
the content). ``with_info=True`` returns ``(volume, info)`` with what the file says
besides the field (atoms, comments, units, array names, ...).

Problems with a file raise :class:`vrwarp.errors.SceneFileError` naming the file and,
where there is one, the line (text formats), byte offset (binary data) or JSON field.

One module per format: :mod:`.cube`, :mod:`.chgcar`, :mod:`.vtk` (+ :mod:`._vtk_arrays`),
:mod:`.raw` (raw + JSON sidecar and :func:`read_array`, with the one element-type table of
:func:`raw_dtype`), :mod:`.npy`, :mod:`.labelled` (NetCDF and Zarr through xarray, imported only
when such a file is read) and :mod:`.nifti` (nibabel, likewise); shared: :mod:`._files` (reading a
file, gzip), :mod:`._text` (token scanning and its messages), :mod:`._grid` (lattice placement, the
Volume), :mod:`._args`.
``vrwarp.readers`` re-exports the public names.
"""

from __future__ import annotations

import inspect
import os
from pathlib import Path

from ...errors import InputError
from ...scene import UniformGrid, Volume
from ._files import _err
from .chgcar import _vasp_kind, read_chgcar
from .cube import BOHR_IN_ANGSTROM, read_cube
from .labelled import read_xarray
from .nifti import read_nifti
from .nvdb import VDB_HINT, nanovdb_volume, read_nvdb
from .raw import raw_dtype, read_array, read_raw_json
from .vtk import read_vtk

__all__ = [
    "BOHR_IN_ANGSTROM", "READERS", "format_for", "raw_dtype", "read_array", "read_chgcar", "read_cube",
    "read_nifti", "read_raw_json", "read_vtk", "read_volume", "read_xarray", "read_nvdb", "nanovdb_volume",
]


#: Format token (the USD field asset's ``vrwarp:fileFormat``) -> reader.
READERS = {
    "cube": read_cube,
    "chgcar": read_chgcar,
    "vtk": read_vtk,
    "json": read_raw_json,
    "netcdf": read_xarray,
    "zarr": read_xarray,
    "nifti": read_nifti,
    "nvdb": read_nvdb,
}

_EXTENSIONS = {".cube": "cube", ".cub": "cube", ".vtk": "vtk", ".json": "json", ".chgcar": "chgcar",
               ".nc": "netcdf", ".nc4": "netcdf", ".h5": "netcdf", ".hdf5": "netcdf", ".zarr": "zarr",
               ".nii": "nifti", ".nvdb": "nvdb", ".vdb": "nvdb"}  # .vdb: refused, naming the conversion


def format_for(path) -> str | None:
    """The reader token for a file name, or None when no reader here knows it.

    ``.cube``/``.cub`` -> "cube"; ``.vtk`` -> "vtk"; ``.json`` -> "json"; ``.nc``/``.nc4``/``.h5``/
    ``.hdf5`` -> "netcdf"; ``.zarr`` (a folder) -> "zarr"; ``.nii`` -> "nifti"; ``.nvdb`` (and ``.vdb``, which
    the reader refuses, naming the conversion) -> "nvdb"; VASP names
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


def read_numpy_volume(path, key: str = "", nonfinite=None):
    """A ``.npy`` (or one array of an ``.npz``) of shape (nx, ny, nz) as a Volume on the unit grid
    (node (i, j, k) at (i, j, k)): NumPy files carry no grid of their own."""
    p = Path(path)
    values = read_array(p, p.suffix.lower().lstrip("."), key=key)
    try:
        return Volume(values, UniformGrid(origin=(0.0, 0.0, 0.0), spacing=(1.0, 1.0, 1.0)), nonfinite=nonfinite)
    except InputError as exc:
        raise _err(p, str(exc)) from None


def read_volume(path, format: str = "auto", **kw):
    """Read any supported file: ``format`` is a :data:`READERS` token (``"raw"`` = ``"json"``) or
    ``"auto"`` (from the file name, :func:`format_for`). Keyword arguments go to the reader."""
    if not isinstance(format, str):
        raise InputError(f"read_volume format: expected a string, got {format!r}")
    fmt = format.lower()
    if fmt == "raw":
        fmt = "json"
    if fmt == "auto" and Path(path).suffix.lower() in (".npy", ".npz") and not kw.keys() - {"key", "nonfinite"}:
        return read_numpy_volume(path, **kw)
    if fmt == "auto":
        fmt = format_for(path)
        if fmt is None:
            raise _err(path, f"unknown volume file type (known: .cube/.cub, .vtk, .json (+ .raw), VASP CHGCAR-"
                             f"style names, .nc/.nc4/.h5/.hdf5, .zarr, .nii/.nii.gz, .nvdb); pass format= one of "
                             f"{', '.join(READERS)}")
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
