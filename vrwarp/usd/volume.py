"""The Volume prim's field asset at a time code -> a :class:`vrwarp.Volume`, read through vrwarp.readers.

A bare array (.npy, .npz, .raw) is read by :func:`vrwarp.readers.read_array` from the field
prim's layout attributes and placed on the grid of its ``vrwarp:grid:*`` attributes; a file in a
scientific format (cube, CHGCAR, VTK, raw + JSON sidecar, NetCDF, Zarr, NIfTI) is read whole by its
reader, grid and placement included (NetCDF / Zarr: ``fieldName`` is the variable; NetCDF / Zarr /
NIfTI: ``vrwarp:timeIndex`` >= 0 the time step). Arrays and Volumes are cached by everything that
decides them (the resolved file, its modification time and size, the layout, the grid, the
transform), so an animation of a static volume reads its file once and renders the same Volume
object every frame.
"""

from __future__ import annotations

import os
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pxr import UsdGeom

from ..io import readers
from ..errors import InputError
from ..scene import NONFINITE_HINT, RectilinearGrid, UniformGrid, Volume
from .attrs import BY_NAME, FIELD_ATTRS, FILE_FORMATS, TIME_FORMATS, VARIABLE_FORMATS, Attrs, gf_to_np

_GRID_ATTRS = ("vrwarp:grid:type", "vrwarp:grid:origin", "vrwarp:grid:spacing", "vrwarp:grid:xCoords",
               "vrwarp:grid:yCoords", "vrwarp:grid:zCoords")

_CELL_FORMATS = ("cube", "chgcar")  # the formats that take skewed= and periodic=
_CELL_ATTRS = ("vrwarp:field:skewed", "vrwarp:field:periodic")


@dataclass(frozen=True)
class FieldSource:
    """Where one frame's data comes from: everything that decides the array read."""

    file: str            # resolved absolute path
    authored: str        # the asset path as authored
    fmt: str             # npy | npz | raw | one of FILE_FORMATS
    key: str             # npz member, or the field/array of a file format ('' = the only one)
    dtype: str           # raw element type token
    dims: tuple          # (nx, ny, nz) or (0, 0, 0)
    axis_order: str      # xyz | zyx
    byte_offset: int
    byte_order: str
    time_index: int      # < 0: no time axis
    skewed: str          # cube / CHGCAR: "error" | "affine" (vrwarp:field:skewed)
    periodic: bool       # cube / CHGCAR: close the periodic cell (vrwarp:field:periodic)
    stamp: tuple         # (mtime_ns, size): a file changed on disk is read again


class FieldReader:
    """Reads the field prim of one Volume prim, frame after frame, with small LRU caches."""

    CACHE_SIZE = 3

    def __init__(self, at: Attrs, volume_prim, field_prim):
        self.at = at
        self.volume_prim = volume_prim
        self.field_prim = field_prim
        self.stats = {"data_reads": 0}
        self._arrays: OrderedDict = OrderedDict()        # FieldSource -> read-only array (npy, npz, raw)
        self._file_volumes: OrderedDict = OrderedDict()  # FieldSource -> Volume (file formats)
        self._volumes: OrderedDict = OrderedDict()       # (source, grid, transform) -> Volume

    def _cached(self, cache: OrderedDict, key, make, *, counts: bool = True):
        hit = cache.get(key)
        if hit is not None:
            cache.move_to_end(key)
            return hit
        value = cache[key] = make()
        if counts:
            self.stats["data_reads"] += 1
        while len(cache) > self.CACHE_SIZE:
            cache.popitem(last=False)
        return value

    # ..... what to read

    def source(self, t) -> FieldSource:
        f, at = self.field_prim, self.at
        attr = f.GetAttribute("filePath")
        if not attr or not attr.HasAuthoredValue() or attr.Get(t) is None or not attr.Get(t).path:
            raise at.error(f, "filePath", "no data file authored (expected a .npy, .npz or .raw asset path)")
        asset = attr.Get(t)
        resolved = asset.resolvedPath or _fetched(asset.path)  # a public data set: also in the data cache
        if not resolved:
            raise at.error(f, "filePath", f"data file {asset.path!r} not found"
                                               f"{_fetch_hint(asset.path, Path(at.name).parent)}")
        fmt = at.token(f, "vrwarp:fileFormat", t)
        if fmt == "auto":
            ext = Path(asset.path).suffix.lower().lstrip(".")
            fmt = ext if ext in ("npy", "npz", "raw") else readers.format_for(resolved)
            if fmt is None:
                raise at.error(f, "filePath", f"cannot tell the format of {asset.path!r} from its name "
                                              f"(expected .npy, .npz, .raw, .cube, CHGCAR, .vtk, a .json "
                                              f"sidecar, .nc, .zarr, .nii or .nvdb, or author vrwarp:fileFormat)")
        dims = at.get(f, "vrwarp:dimensions", t)
        try:
            dims = tuple(int(d) for d in dims)
            assert len(dims) == 3
        except (TypeError, ValueError, AssertionError):
            raise at.error(f, "vrwarp:dimensions", f"expected int3 (nx, ny, nz), got {dims!r}") from None
        if any(d < 0 for d in dims) or (any(dims) and not all(d >= 2 for d in dims)):
            raise at.error(f, "vrwarp:dimensions", f"expected (nx, ny, nz) with every count >= 2 "
                                                   f"(or (0, 0, 0) = not given), got {dims}")
        try:
            st = os.stat(resolved)
        except OSError as exc:
            raise at.error(f, "filePath", f"cannot read data file {asset.path!r}: {exc.strerror}") from None
        return FieldSource(
            file=resolved, authored=asset.path, fmt=fmt, key=at.string(f, "fieldName", t),
            dtype=at.string(f, "fieldDataType", t), dims=dims,
            axis_order=at.token(f, "vrwarp:axisOrder", t),
            byte_offset=at.integer(f, "vrwarp:byteOffset", t),
            byte_order=at.token(f, "vrwarp:byteOrder", t),
            time_index=at.integer(f, "vrwarp:timeIndex", t),
            skewed=at.token(f, "vrwarp:field:skewed", t),
            periodic=bool(at.get(f, "vrwarp:field:periodic", t)),
            stamp=(st.st_mtime_ns, st.st_size),
        )

    # ..... the Volume

    def volume(self, t) -> tuple[Volume, FieldSource]:
        src = self.source(t)
        world = gf_to_np(UsdGeom.Xformable(self.volume_prim).ComputeLocalToWorldTransform(t))
        if src.fmt not in _CELL_FORMATS:
            for n in _CELL_ATTRS:
                if self.at.authored(self.field_prim, n):
                    self.at.warn(f"{self.field_prim.GetPath()}.{n} is ignored: it applies to cube and CHGCAR "
                                 f"files, not {src.fmt}")
        if src.fmt in FILE_FORMATS:
            # the file carries its own grid (and placement, for rotated cells): it wins over vrwarp:grid:*
            file_volume = self._cached(self._file_volumes, src, lambda: self._read_file(src))
            for n in _GRID_ATTRS:
                if self.at.authored(self.field_prim, n):
                    self.at.warn(f"{self.field_prim.GetPath()}.{n} is ignored: the {src.fmt} file defines the grid")
            if file_volume.sparse:  # a .nvdb grid, read in place: the prim's transform after the grid's own map
                key = (src, ("file", src.fmt), world.tobytes())
                return self._cached(self._volumes, key, lambda: self._place_sparse(src, file_volume, world),
                                    counts=False), src
            values, grid, attrs = file_volume.values, file_volume.grid, file_volume.attrs
            world = world @ file_volume.world_from_grid
            grid_key = ("file", src.fmt)
        else:
            values, attrs = self._cached(self._arrays, src, lambda: self._read_array(src)), ()
            grid, grid_key = self._grid(t, values.shape)
        key = (src, grid_key, world.tobytes())
        return self._cached(self._volumes, key, lambda: self._place(src, values, grid, world, attrs),
                            counts=False), src

    def _place(self, src: FieldSource, values, grid, world, attrs=()) -> Volume:
        at, f = self.at, self.field_prim
        try:
            return Volume(values, grid, world_from_grid=world, attrs=attrs)
        except InputError as exc:
            msg, field = str(exc), exc.field
            if field == "Volume.values":
                detail = msg.removeprefix("Volume.values: ").replace(NONFINITE_HINT, "")
                raise at.error(f, "filePath", f"data file {src.authored!r}: {detail}") from None
            if field == "Volume.world_from_grid":
                detail = msg.removeprefix("Volume.world_from_grid:").strip()
                raise at.error(self.volume_prim, "xformOp", f"local-to-world transform: {detail}") from None
            raise at.input_error(exc, f) from None

    def _place_sparse(self, src: FieldSource, file_volume: Volume, world) -> Volume:
        try:
            return Volume(file_volume.values, world_from_grid=world, index_bbox=file_volume.index_bbox,
                          attrs=file_volume.attrs, value_sample=file_volume.value_sample)
        except InputError as exc:
            raise self.at.input_error(exc, self.field_prim) from None

    def _read_file(self, src: FieldSource) -> Volume:
        """A whole Volume (values, grid, placement) from a scientific file format."""
        kw = {}
        if src.key:
            kw = ({"array": src.key} if src.fmt == "vtk" else {"grid": src.key} if src.fmt == "nvdb" else {"field": src.key} if src.fmt in _CELL_FORMATS
                  else {"var": src.key} if src.fmt in VARIABLE_FORMATS else {})
        if src.fmt in _CELL_FORMATS:
            kw.update(skewed=src.skewed, periodic=src.periodic)
        if src.fmt in TIME_FORMATS and src.time_index >= 0:
            kw["time"] = src.time_index
        try:
            return readers.READERS[src.fmt](src.file, **kw)
        except InputError as exc:
            # the readers' advice names their keyword; from USD it is the field prim's attribute
            where = self.field_prim.GetPath()
            msg = (str(exc).replace("Pass skewed='affine'", f'Author vrwarp:field:skewed = "affine" on {where}')
                   .replace("var= (vrwarp render --var NAME)", f"fieldName on {where}")
                   .replace("time=0 (vrwarp render --time 0)", f"vrwarp:timeIndex = 0 on {where}"))
            raise self.at.error(self.field_prim, "filePath", f"data file {src.authored!r}: {msg}") from None

    def _read_array(self, src: FieldSource) -> np.ndarray:
        """The (nx, ny, nz) array of a bare .npy, .npz or .raw field source (read-only)."""
        f, at = self.field_prim, self.at
        types = BY_NAME["fieldDataType"].tokens
        if src.fmt == "raw":
            if src.dtype not in types:
                raise at.error(f, "fieldDataType", f"a .raw file needs fieldDataType, one of "
                                                   f"{', '.join(types)}; got {src.dtype or 'nothing'!r}")
            if not all(src.dims):
                raise at.error(f, "vrwarp:dimensions", "a .raw file needs vrwarp:dimensions (nx, ny, nz)")
            if src.byte_offset < 0:
                raise at.error(f, "vrwarp:byteOffset", f"must be >= 0, got {src.byte_offset}")
        try:
            arr = readers.read_array(
                src.file, src.fmt, dims=src.dims, dtype=src.dtype, axis_order=src.axis_order,
                byte_order=src.byte_order, byte_offset=src.byte_offset, time_index=src.time_index, key=src.key,
                label=f"data file {src.authored!r}", names={"key": "fieldName", "time_index": "vrwarp:timeIndex"})
        except InputError as exc:
            raise at.error(f, FIELD_ATTRS.get(exc.field, "filePath"), str(exc)) from None
        if src.fmt != "raw" and src.dtype in types and readers.raw_dtype(src.dtype) != arr.dtype:
            at.warn(f"{f.GetPath()}.fieldDataType = {src.dtype!r} but {src.authored!r} holds {arr.dtype}; "
                    f"the file header wins")
        shape = tuple(int(s) for s in arr.shape)
        if any(src.dims) and shape != src.dims:
            order = "" if src.axis_order == "xyz" else f" (axisOrder zyx: file shape {shape[::-1]})"
            raise at.error(f, "vrwarp:dimensions", f"is {src.dims} (nx, ny, nz) but {src.authored!r} holds "
                                                   f"(nx, ny, nz) = {shape}{order}")
        arr.setflags(write=False)
        return arr

    # ..... the grid of a bare array

    def _grid(self, t, shape):
        f, at = self.field_prim, self.at
        kind = at.token(f, "vrwarp:grid:type", t)
        if kind == "uniform":
            for n in ("vrwarp:grid:xCoords", "vrwarp:grid:yCoords", "vrwarp:grid:zCoords"):
                if at.authored(f, n):
                    at.warn(f"{f.GetPath()}.{n} is ignored: vrwarp:grid:type is 'uniform'")
            origin = at.vec(f, "vrwarp:grid:origin", t, 3)
            spacing = at.vec(f, "vrwarp:grid:spacing", t, 3)
            if any(not s > 0 for s in spacing):
                raise at.error(f, "vrwarp:grid:spacing", f"must be > 0 on every axis, got {spacing}")
            try:
                grid = UniformGrid(origin=origin, spacing=spacing)
            except InputError as exc:
                raise at.input_error(exc, f) from None
            return grid, ("uniform", origin, spacing)
        for n in ("vrwarp:grid:origin", "vrwarp:grid:spacing"):
            if at.authored(f, n):
                at.warn(f"{f.GetPath()}.{n} is ignored: vrwarp:grid:type is 'rectilinear'")
        coords = []
        for a, axis in enumerate("xyz"):
            name = f"vrwarp:grid:{axis}Coords"
            c = at.array(f, name, t)
            if c is None:
                raise at.error(f, name, f"not authored: a rectilinear grid needs {shape[a]} strictly increasing "
                                        f"{axis} coordinates")
            if c.size != shape[a]:
                raise at.error(f, name, f"has {c.size} coordinates but the data has {shape[a]} nodes along "
                                        f"{axis} (data shape (nx, ny, nz) = {tuple(shape)})")
            coords.append(c)
        try:
            grid = RectilinearGrid(*coords)  # finite, strictly increasing: its errors name vrwarp:grid:<a>Coords
        except InputError as exc:
            raise at.input_error(exc, f) from None
        return grid, ("rectilinear",) + tuple(c.tobytes() for c in coords)


def _fetched(file: str) -> str:
    """Where ``vrwarp datasets fetch`` put a registered data set of this file name, else ''."""
    from .. import datasets

    stem = Path(file).name.split(".")[0]
    if stem not in datasets.names() or Path(file).suffix.lower() != ".npy":
        return ""
    found = datasets.path(stem)
    return str(found) if found is not None else ""


def _fetch_hint(file: str, scene_folder: Path) -> str:
    """For a public data set of vrwarp's registry: the command that fetches it where the scene reads it."""
    from ..datasets import names

    stem = Path(file).name.split(".")[0]
    if stem not in names():
        return ""
    folder = (scene_folder / Path(file).parent) if not Path(file).is_absolute() else Path(file).parent
    return (f"; it is the public data set {stem!r}: fetch it into the data cache with VRWARP_DATA_URL=<mirror> "
            f"vrwarp datasets fetch {stem}, or put it in {folder} (docs/gallery.md)")
