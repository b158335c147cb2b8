"""Headerless binary arrays: raw + JSON sidecar (:func:`read_raw_json`) and bare arrays described by
arguments (:func:`read_array`, the USD field asset's .npy/.npz/.raw), with ONE element-type table
(:func:`raw_dtype`)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ...errors import InputError, SceneFileError
from ...scene import RectilinearGrid, UniformGrid
from ._files import _err, _read_bytes
from ._grid import _close_periodic, _volume
from .npy import _first_line, _load_npy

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
    jpath = _sidecar_path(p)
    meta = _load_sidecar(jpath)
    dims, dt_name, order, axis_order, offset = _raw_layout(jpath, meta)
    rpath = _data_path(p, jpath, meta)
    grid = _raw_grid(jpath, meta, dims, periodic)
    dt = np.dtype(_RAW_DTYPES[dt_name]).newbyteorder("<" if order == "little" else ">")
    values = _read_raw_values(rpath, jpath, dims, dt, dt_name, axis_order, offset)
    if periodic:
        values = _close_periodic(values)
    vol = _volume(rpath, values, grid, None, nonfinite)
    if not with_info:
        return vol
    info = {"format": "json", "file": str(rpath), "sidecar": str(jpath), "dtype": dt_name,
            "byte_order": order, "axis_order": axis_order, "byte_offset": offset,
            "periodic": bool(periodic), **{k: meta[k] for k in _RAW_INFO_KEYS if k in meta}}
    return vol, info


def _bad(jpath: Path, key: str, msg: str) -> SceneFileError:
    return _err(jpath, f"field {key!r}: {msg}")


def _sidecar_path(p: Path) -> Path:
    """The JSON sidecar: ``p`` itself (the same object) when it is one, else next to the data file."""
    if p.suffix.lower() == ".json":
        return p
    cands = [p.with_name(p.name + ".json"), p.with_suffix(".json")]
    jpath = next((c for c in cands if c.is_file()), None)
    if jpath is None:
        raise _err(p, f"no JSON sidecar describing it (looked for {cands[0].name} and {cands[1].name})")
    return jpath


def _load_sidecar(jpath: Path) -> dict:
    """The sidecar's JSON object, ``dimensions`` renamed ``dims``, unknown keys refused."""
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
    return meta


def _raw_layout(jpath: Path, meta: dict):
    """The sidecar's dims, dtype, byte_order, axis_order and byte_offset, checked in that order."""
    if "dims" not in meta:
        raise _bad(jpath, "dims", "required: [nx, ny, nz]")
    dims = meta["dims"]
    if (not isinstance(dims, list) or len(dims) != 3
            or not all(isinstance(d, int) and not isinstance(d, bool) and d >= 1 for d in dims)):
        raise _bad(jpath, "dims", f"expected 3 positive integers [nx, ny, nz], got {dims!r}")
    dt_name = meta.get("dtype")
    if dt_name not in _RAW_DTYPES:
        raise _bad(jpath, "dtype", f"expected one of {', '.join(_RAW_DTYPES)}; got {dt_name!r}")
    order = meta.get("byte_order", "little")
    if order not in ("little", "big"):
        raise _bad(jpath, "byte_order", f"expected 'little' or 'big', got {order!r}")
    axis_order = meta.get("axis_order", "xyz")
    if axis_order not in ("xyz", "zyx"):
        raise _bad(jpath, "axis_order", f"expected 'xyz' (z fastest) or 'zyx' (x fastest), got {axis_order!r}")
    offset = meta.get("byte_offset", 0)
    if not isinstance(offset, int) or isinstance(offset, bool) or offset < 0:
        raise _bad(jpath, "byte_offset", f"expected an integer >= 0, got {offset!r}")
    return dims, dt_name, order, axis_order, offset


def _data_path(p: Path, jpath: Path, meta: dict) -> Path:
    """The data file: the sidecar's ``file`` (relative to it), else the path given or the sidecar's stem + .raw."""
    fname = meta.get("file")
    if fname is None:
        return p if jpath is not p else jpath.with_suffix(".raw")
    if not isinstance(fname, str) or not fname:
        raise _bad(jpath, "file", f"expected a file name, got {fname!r}")
    rpath = (jpath.parent / fname) if not os.path.isabs(fname) else Path(fname)
    if jpath is not p and rpath.resolve() != p.resolve():
        raise _bad(jpath, "file", f"names {fname!r}, but the sidecar was found for {p.name}")
    return rpath


def _raw_grid(jpath: Path, meta: dict, dims, periodic: bool):
    """The sidecar's grid: 'x'/'y'/'z' node coordinates (rectilinear) or 'origin'/'spacing' (uniform)."""
    rect = [k for k in ("x", "y", "z") if k in meta]
    if not rect:
        try:
            return UniformGrid(origin=meta.get("origin", (0.0, 0.0, 0.0)),
                               spacing=meta.get("spacing", (1.0, 1.0, 1.0)))
        except InputError as exc:
            key = "spacing" if "spacing" in str(exc) else "origin"
            raise _bad(jpath, key, str(exc)) from None
    if len(rect) != 3:
        raise _bad(jpath, rect[0], "a rectilinear grid needs all of 'x', 'y' and 'z'")
    for k in ("origin", "spacing"):
        if k in meta:
            raise _bad(jpath, k, "give either 'origin'/'spacing' (uniform) or 'x'/'y'/'z' (rectilinear), not both")
    if periodic:
        raise InputError(f"{jpath}: periodic=True needs a uniform grid (the period of a "
                         f"rectilinear grid is not known)")
    for a, k in enumerate("xyz"):
        c = meta[k]
        if not isinstance(c, list) or len(c) != dims[a]:
            got = f"{len(c)} values" if isinstance(c, list) else repr(c)
            raise _bad(jpath, k, f"expected {dims[a]} node coordinates (dims[{a}]), got {got}")
    try:
        return RectilinearGrid(meta["x"], meta["y"], meta["z"])
    except InputError as exc:
        raise _err(jpath, f"fields 'x'/'y'/'z': {exc}") from None


def _read_raw_values(rpath: Path, jpath: Path, dims, dt: np.dtype, dt_name: str, axis_order: str,
                     offset: int) -> np.ndarray:
    """The data file's values as [i, j, k], native byte order; its size must match the sidecar exactly."""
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
    return arr.reshape(nx, ny, nz) if axis_order == "xyz" else arr.reshape(nz, ny, nx).transpose(2, 1, 0)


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
