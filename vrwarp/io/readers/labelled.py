"""Labelled, chunked files through xarray: NetCDF-4 / HDF5 (``.nc``, ``.nc4``, ``.h5``, ``.hdf5``) and
Zarr (a ``.zarr`` folder). One variable, one time step, as a :class:`vrwarp.Volume`.

The file is opened lazily (``chunks={}``: Dask arrays over the file's own chunks), the variable and
the time step are selected, and :meth:`vrwarp.Volume.from_xarray` loads only what is left; the
coordinate rules (uniform or rectilinear, decreasing axes reversed) are its own. xarray, Dask and
the engines are imported inside the functions: ``pip install "vrwarp[xarray]"``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from ...errors import InputError, SceneFileError
from ...scene import Volume
from ._args import _index
from ._files import _err, memory_budget, regular_file

TIME_DIMS = ("time", "t", "Time")  # the dimension names time= indexes
EXTRA_HINT = 'pip install "vrwarp[xarray]"'
HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"  # NetCDF-4 files are HDF5 files
NETCDF3_MAGIC = (b"CDF\x01", b"CDF\x02", b"CDF\x05")  # classic, 64-bit offset, 64-bit data


@dataclass(frozen=True)
class Variable:
    """One data variable of a file, as ``vrwarp info`` lists it."""

    name: str
    dims: tuple[tuple[str, int], ...]  # (dim, size) in the file's order
    dtype: str
    units: str


def read_xarray(path, var: str | None = None, time: int | None = None, dims=None, *, nonfinite=None) -> Volume:
    """The Volume of one variable (and one time step) of a NetCDF-4/HDF5 file or a Zarr store.

    ``var``: the variable's name; None takes the only data variable of 3 or more dimensions.
    ``time``: an index along the variable's time dimension (named time, t or Time); needed when it
    has more than one step. ``dims``: the three dimension names that become x, y, z; None takes
    ``("x", "y", "z")`` when the variable has them, else its last three dims that are neither time
    nor of size 1, reversed (the CF order (time, z, y, x): x varies fastest). ``nonfinite``
    replaces NaN/Inf (a NetCDF ``_FillValue`` reads as NaN), as for any Volume.
    """
    p = Path(path)
    ds = _open(p)
    try:
        da = _select_time(p, _variable(p, ds, var), time)
        grid_dims = _grid_dims(da) if dims is None else dims
        _check_budget(p, da, grid_dims)
        try:
            return Volume.from_xarray(da, grid_dims, nonfinite=nonfinite)
        except SceneFileError:
            raise
        except InputError as exc:
            raise _err(p, str(exc)) from None
    finally:
        ds.close()


def variables(path) -> list[Variable]:
    """The data variables of a NetCDF/HDF5 file or Zarr store (for ``vrwarp info``)."""
    p = Path(path)
    ds = _open(p)
    try:
        return [Variable(str(n), tuple((str(d), int(s)) for d, s in zip(v.dims, v.shape)), str(v.dtype),
                         str(v.attrs.get("units", ""))) for n, v in ds.data_vars.items()]
    finally:
        ds.close()


def time_dim(dims) -> str | None:
    """The time dimension among ``dims`` (a name of :data:`TIME_DIMS`), or None."""
    return next((d for d in dims if d in TIME_DIMS), None)


# ----------------------------------------------------------------------------- opening


def _require(module: str, path, what: str):
    try:
        return __import__(module)
    except ImportError:
        raise InputError(f"{path}: reading {what} needs the {module} package: {EXTRA_HINT}") from None


def _open(p: Path):
    """The file as a lazy xarray Dataset (Dask arrays over the file's own chunks)."""
    if p.is_dir():
        engine, what = "zarr", "a Zarr store"
    else:
        regular_file(p)
        with open(p, "rb") as f:
            head = f.read(8)
        if head.startswith(NETCDF3_MAGIC):
            engine, what = "scipy", "a NetCDF-3 (classic) file"
            try:
                import scipy.io  # noqa: F401 - xarray's NetCDF-3 engine
            except ImportError:
                raise InputError(f"{p}: a NetCDF-3 (classic) file needs scipy (pip install scipy), or convert it "
                                 f"to NetCDF-4 with nccopy -k nc4") from None
        elif head == HDF5_MAGIC:
            engine, what = "h5netcdf", "a NetCDF-4/HDF5 file"
        else:
            raise _err(p, "neither NetCDF-4/HDF5 nor NetCDF-3 (no HDF5 or CDF signature at the start); "
                          "a Zarr store is a folder")
    xr = _require("xarray", p, what)
    _require("dask", p, what)
    if engine != "scipy":
        _require(engine, p, what)
    try:
        kw = {"phony_dims": "access"} if engine == "h5netcdf" else {}  # plain HDF5 datasets: dims phony_dim_N
        return xr.open_dataset(p, engine=engine, chunks={}, **kw)
    except ImportError as exc:
        raise InputError(f"{p}: reading {what} needs {exc.name or 'a missing package'}: {EXTRA_HINT}") from None
    except (OSError, ValueError, KeyError, TypeError, RuntimeError) as exc:
        raise _err(p, f"cannot read as {what}: {_first_line(exc)}") from None


def _first_line(exc) -> str:
    lines = [s.strip() for s in str(exc).splitlines() if s.strip()]
    return lines[0][:300] if lines else type(exc).__name__


# ----------------------------------------------------------------------------- selecting


def _listing(ds) -> str:
    return ", ".join(f"{n}({', '.join(map(str, v.dims))})" for n, v in ds.data_vars.items()) or "none"


def _variable(p: Path, ds, var):
    if var is not None:
        if var not in ds.data_vars:
            raise _err(p, f"has no variable {var!r} (variables: {_listing(ds)})")
        return ds[var]
    volumes = [n for n, v in ds.data_vars.items() if v.ndim >= 3]
    if len(volumes) == 1:
        return ds[volumes[0]]
    if not volumes:
        raise _err(p, f"has no variable of 3 or more dimensions (variables: {_listing(ds)})")
    raise _err(p, f"has {len(volumes)} variables of 3 or more dimensions ({', '.join(map(str, volumes))}); pick "
                  f"one with var= (vrwarp render --var NAME)")


def _select_time(p: Path, da, time):
    if time is None:
        return da
    d = time_dim(da.dims)
    if d is None:
        raise _err(p, f"variable {da.name!r} has no time dimension (named {', '.join(TIME_DIMS)}; its dims: "
                      f"{', '.join(map(str, da.dims))}); leave time= (--time) out")
    n = int(da.sizes[d])
    try:
        i = _index(time, n, "time", f"variable {da.name!r} has {n} steps along {d!r}")
    except InputError as exc:
        raise _err(p, str(exc)) from None
    return da.isel({d: i})


def _grid_dims(da) -> tuple[str, str, str]:
    """The default x, y, z dims of a variable (see :func:`read_xarray`)."""
    if {"x", "y", "z"} <= set(da.dims):
        return ("x", "y", "z")
    space = [d for d in da.dims if d not in TIME_DIMS]
    wide = [d for d in space if da.sizes[d] > 1]
    pick = wide if len(wide) >= 3 else space
    return tuple(pick[-3:][::-1]) if len(pick) >= 3 else ("x", "y", "z")  # fewer: from_xarray says it is 2-D


def _check_budget(p: Path, da, dims) -> None:
    """The selected values fit in memory before anything is loaded (docs/formats.md, bounded reads)."""
    shape = [int(da.sizes[d]) for d in dims if d in da.sizes]
    need = math.prod(shape) * da.dtype.itemsize
    budget = memory_budget()
    if need > budget:
        raise _err(p, f"variable {da.name!r}: the selected {' x '.join(map(str, shape))} {da.dtype} values are "
                      f"{need / 2**30:.2f} GiB, more than the {budget / 2**30:.2f} GiB this process can use")
