"""Readers for the volume formats simulation codes and scanners write (Gaussian cube, VASP CHGCAR, VTK
legacy, raw + JSON sidecar, NetCDF / Zarr through xarray, NIfTI through nibabel), each returning a :class:`vrwarp.Volume`; ``docs/formats.md`` is the user's page.

The public face of :mod:`vrwarp.io.readers` (one module per format there); this module only
re-exports its public names.
"""

from __future__ import annotations

from .io.readers import (
    BOHR_IN_ANGSTROM,
    READERS,
    format_for,
    nanovdb_volume,
    raw_dtype,
    read_array,
    read_chgcar,
    read_cube,
    read_nifti,
    read_nvdb,
    read_raw_json,
    read_volume,
    read_vtk,
    read_xarray,
)

__all__ = [
    "BOHR_IN_ANGSTROM", "READERS", "format_for", "raw_dtype", "read_array", "read_chgcar", "read_cube",
    "read_nifti", "read_raw_json", "read_vtk", "read_volume", "read_xarray", "read_nvdb", "nanovdb_volume",
]
