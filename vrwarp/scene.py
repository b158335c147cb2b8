"""Scene description: plain frozen dataclasses over NumPy, validated on construction.

This layer imports neither Warp, nor pxr, nor OpenImageIO. Everything the
renderer needs is here, in the units of docs/rendering-model.md: lengths in world units unless
a docstring says "local" (the volume's grid-local units), angles in degrees,
4x4 matrices in the column-vector convention ``p_world = M @ [p, 1]``. How to
render it (:class:`RenderSettings`) is :mod:`vrwarp.settings`.

Every :class:`~vrwarp.errors.InputError` raised here carries ``field``, the
argument path its message starts with (``"TransferFunction.opacities"``).
"""

from __future__ import annotations

import dataclasses
import enum
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from ._validate import affine as _affine
from ._validate import choice as _choice
from ._validate import flag as _flag
from ._validate import increasing as _increasing
from ._validate import scalar as _scalar
from ._validate import vec as _vec
from .errors import InputError
from .settings import PRECISIONS

# ----------------------------------------------------------------------------- grids


class GridKind(enum.Enum):
    UNIFORM = "uniform"
    RECTILINEAR = "rectilinear"


@dataclass(frozen=True)
class UniformGrid:
    """Node (i, j, k) at ``origin + (i, j, k) * spacing`` (local units)."""

    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    spacing: tuple[float, float, float] = (1.0, 1.0, 1.0)
    kind: ClassVar[GridKind] = GridKind.UNIFORM

    def __post_init__(self):
        object.__setattr__(self, "origin", _vec(self.origin, 3, "UniformGrid.origin"))
        sp = _vec(self.spacing, 3, "UniformGrid.spacing")
        if any(s <= 0 for s in sp):
            raise InputError(f"UniformGrid.spacing: must be > 0 on every axis, got {sp}", field="UniformGrid.spacing")
        object.__setattr__(self, "spacing", sp)

    def axes(self, shape: tuple[int, int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Node coordinates per axis (float64) for a data array of this shape."""
        return tuple(self.origin[a] + np.arange(shape[a], dtype=np.float64) * self.spacing[a]
                     for a in range(3))

    def check_shape(self, shape) -> None:
        pass


@dataclass(frozen=True, eq=False)
class RectilinearGrid:
    """Node (i, j, k) at ``(x[i], y[j], z[k])``; each axis strictly increasing (local units)."""

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    kind: ClassVar[GridKind] = GridKind.RECTILINEAR

    def __post_init__(self):
        for name in ("x", "y", "z"):
            object.__setattr__(self, name, _increasing(getattr(self, name), f"RectilinearGrid.{name}"))

    def axes(self, shape=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return (self.x, self.y, self.z)

    def check_shape(self, shape) -> None:
        for a, name in enumerate("xyz"):
            n = getattr(self, name).size
            if shape[a] != n:
                raise InputError(f"RectilinearGrid.{name} has {n} coordinates but the data has "
                                 f"{shape[a]} nodes along {name} (data shape {tuple(shape)})",
                                 field=f"RectilinearGrid.{name}")


# ----------------------------------------------------------------------------- volume


def is_device_array(values) -> bool:
    """A Warp array (CPU or CUDA): rendered in place, never copied through NumPy."""
    return type(values).__module__.split(".")[0] == "warp" and hasattr(values, "ptr")


def is_sparse_volume(values) -> bool:
    """A NanoVDB volume (``warp.Volume``), duck-typed: this layer imports no Warp."""
    return (type(values).__module__.split(".")[0] == "warp" and hasattr(values, "get_tiles")
            and hasattr(values, "get_grid_info") and hasattr(values, "id"))


SPARSE_VALUE_TYPE = "nanovdb"  # Volume.stored_type of a NanoVDB volume: the kernels look its values up in place


def _sparse_domain(values, index_bbox) -> tuple:
    """(index min, index max) of a NanoVDB volume's domain, inclusive: ``index_bbox``, else its allocated tiles' box."""
    info = values.get_grid_info()
    if info.type_str != "float":
        raise InputError(f"Volume.values: a wp.Volume of {info.type_str!r} values; vrwarp renders scalar float "
                         f"NanoVDB grids (a vector or integer grid: render one float component or convert it)",
                         field="Volume.values")
    if index_bbox is None:
        tiles = np.asarray(values.get_tiles().numpy()).reshape(-1, 3)
        if not tiles.size:
            raise InputError("Volume.values: the wp.Volume has no active voxels; pass index_bbox=((i0, j0, k0), "
                             "(i1, j1, k1)) for an empty domain", field="Volume.index_bbox")
        lo, hi = tiles.min(axis=0), tiles.max(axis=0) + 7  # a tile (NanoVDB leaf) is 8^3 voxels
    else:
        try:
            box = np.asarray(index_bbox, dtype=np.float64).reshape(2, 3)
        except (TypeError, ValueError) as exc:
            raise InputError(f"Volume.index_bbox: expected ((i0, j0, k0), (i1, j1, k1)), got {index_bbox!r}",
                             field="Volume.index_bbox") from exc
        if not np.all(np.isfinite(box)) or np.any(box != np.round(box)):
            raise InputError(f"Volume.index_bbox: expected integer index coordinates, got {index_bbox!r}",
                             field="Volume.index_bbox")
        lo, hi = box[0].astype(np.int64), box[1].astype(np.int64)
    if np.any(hi - lo < 1) or np.any(np.abs(np.concatenate([lo, hi])) >= 2**30):
        raise InputError(f"Volume.index_bbox: each axis needs at least 2 nodes inside +-2^30, got "
                         f"{tuple(int(x) for x in lo)} .. {tuple(int(x) for x in hi)}", field="Volume.index_bbox")
    return tuple(int(x) for x in lo), tuple(int(x) for x in hi)


def sparse_world_from_index(values) -> np.ndarray:
    """A NanoVDB volume's own index-to-world map as a 4x4 (column vectors)."""
    info = values.get_grid_info()
    m = np.eye(4)
    m[:3, :3] = np.asarray(list(info.transform_matrix), dtype=np.float64).reshape(3, 3)
    m[:3, 3] = np.asarray(list(info.translation), dtype=np.float64)
    return m


def _check_device_values(values):
    shape = tuple(int(n) for n in values.shape)
    if len(shape) != 3:
        raise InputError(f"Volume.values: expected a 3-D array (nx, ny, nz), got shape {shape}", field="Volume.values")
    if min(shape) < 2:
        raise InputError(f"Volume.values: each axis needs at least 2 nodes, got shape {shape}", field="Volume.values")
    name = getattr(values.dtype, "__name__", str(values.dtype))
    if name not in ("float32", "float64"):
        raise InputError(f"Volume.values: a Warp array must hold float32 or float64, got {name}", field="Volume.values")
    return values


# integer value types kept as they are on the device (Volume.stored_type): each value is a float32 exactly
INTEGER_STORAGE = ("uint8", "int8", "uint16", "int16")

# the end of the non-finite message that only the Python API can act on (readers of files drop it)
NONFINITE_HINT = "; pass nonfinite=<value> to replace them"


def _check_values(values, nonfinite) -> np.ndarray:
    if hasattr(values, "numpy") and not isinstance(values, np.ndarray):  # other array types with .numpy()
        values = values.numpy()
    try:
        arr = np.asarray(values)
    except Exception as exc:  # noqa: BLE001 - anything that is not array-like
        raise InputError(f"Volume.values: expected a 3-D numeric array, got {type(values).__name__}",
                         field="Volume.values") from exc
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == np.bool_):
        raise InputError(f"Volume.values: expected a numeric array, got dtype {arr.dtype}", field="Volume.values")
    if np.issubdtype(arr.dtype, np.complexfloating):
        raise InputError(f"Volume.values: complex data is not supported (dtype {arr.dtype})", field="Volume.values")
    if arr.ndim != 3:
        raise InputError(f"Volume.values: expected a 3-D array (nx, ny, nz), got shape {arr.shape}",
                         field="Volume.values")
    if min(arr.shape) < 2:
        raise InputError(f"Volume.values: each axis needs at least 2 nodes, got shape {arr.shape}",
                         field="Volume.values")
    if np.issubdtype(arr.dtype, np.floating):
        bad = ~np.isfinite(arr)
        count = int(np.count_nonzero(bad))
        if count:
            if nonfinite is None:
                first = tuple(int(i) for i in np.unravel_index(int(np.argmax(bad.reshape(-1))), arr.shape))
                raise InputError(f"Volume.values: {count} non-finite value(s) (NaN/Inf); first at index "
                                 f"[{first[0]}, {first[1]}, {first[2]}]{NONFINITE_HINT}",
                                 field="Volume.values")
            arr = np.where(bad, float(nonfinite), arr)
    return arr


@dataclass(frozen=True, eq=False)
class Volume:
    """A scalar field at the nodes of a grid, placed in the world by an affine transform.

    ``values[i, j, k]`` is the value at ``(x[i], y[j], z[k])`` (shape ``(nx, ny, nz)``):
    a NumPy array, or a Warp ``array3d`` of float32/float64 on any device, which the
    renderer reads in place (no copy through NumPy).

    ``values`` may also be a ``warp.Volume`` (a NanoVDB float grid), rendered in place: the grid is then
    its index grid over ``index_bbox`` (inclusive index corners; default: the box of its allocated 8^3
    tiles), spacing 1, origin the box's minimum, and ``world_from_grid`` is applied after the volume's
    own index-to-world map; inactive voxels take its background value (docs/formats.md, "NanoVDB").
    ``value_sample``: its stored values (vrwarp.readers.nanovdb_volume fills it) for the default
    transfer function's robust range. Non-finite values are refused unless
    ``nonfinite`` gives a replacement value (for Warp arrays: when first rendered).
    Identity-hashed: the renderer caches device copies, node gradients and value ranges
    per object and per :meth:`updated` call. After changing ``values`` in place, call
    ``volume.updated()`` so the next render recomputes them.
    """

    values: np.ndarray
    grid: UniformGrid | RectilinearGrid = field(default_factory=UniformGrid)
    world_from_grid: np.ndarray = field(default_factory=lambda: np.eye(4))
    nonfinite: float | None = None
    #: what the file says about the data, as (key, value) strings: ``("units", "kg m-3")``,
    #: ``("x.units", "m")``; informational only (printed by ``vrwarp info``, never rendered)
    attrs: tuple[tuple[str, str], ...] = ()
    index_bbox: tuple | None = None  # a wp.Volume's domain in index space, ((i0, j0, k0), (i1, j1, k1))
    value_sample: tuple | None = None  # a wp.Volume's (stored values in the domain, background): see above

    def __post_init__(self):
        if is_sparse_volume(self.values):
            self._init_sparse()
            return
        if self.index_bbox is not None:
            raise InputError("Volume.index_bbox: only for a wp.Volume (NanoVDB) volume", field="Volume.index_bbox")
        if not isinstance(self.grid, (UniformGrid, RectilinearGrid)):
            raise InputError(f"Volume.grid: expected UniformGrid or RectilinearGrid, got {type(self.grid).__name__}",
                             field="Volume.grid")
        if self.nonfinite is not None:
            object.__setattr__(self, "nonfinite", _scalar(self.nonfinite, "Volume.nonfinite"))
        object.__setattr__(self, "attrs", _attr_pairs(self.attrs))
        if is_device_array(self.values):
            arr = _check_device_values(self.values)
        else:
            arr = _check_values(self.values, self.nonfinite)
        self.grid.check_shape(tuple(arr.shape))
        object.__setattr__(self, "values", arr)
        object.__setattr__(self, "_version", 0)
        object.__setattr__(self, "world_from_grid", _affine(self.world_from_grid, "Volume.world_from_grid"))

    def _init_sparse(self) -> None:
        g = self.grid
        if not (isinstance(g, UniformGrid) and g.origin == (0.0, 0.0, 0.0) and g.spacing == (1.0, 1.0, 1.0)):
            raise InputError("Volume.grid: a wp.Volume's grid is its index grid; pass index_bbox= to choose the "
                             "domain and world_from_grid= to place it", field="Volume.grid")
        if self.nonfinite is not None:
            raise InputError("Volume.nonfinite: not supported for a wp.Volume", field="Volume.nonfinite")
        lo, hi = _sparse_domain(self.values, self.index_bbox)
        object.__setattr__(self, "index_bbox", (lo, hi))
        object.__setattr__(self, "grid", UniformGrid(origin=tuple(float(x) for x in lo)))
        object.__setattr__(self, "attrs", _attr_pairs(self.attrs))
        object.__setattr__(self, "_version", 0)
        m = _affine(self.world_from_grid, "Volume.world_from_grid") @ sparse_world_from_index(self.values)
        object.__setattr__(self, "world_from_grid", _affine(m, "Volume.world_from_grid (with the wp.Volume's map)"))

    @property
    def sparse(self) -> bool:
        """True for a wp.Volume (NanoVDB) volume, read in place by index lookups."""
        return self.index_bbox is not None

    @property
    def shape(self) -> tuple[int, int, int]:
        if self.index_bbox is not None:
            lo, hi = self.index_bbox
            return tuple(int(b - a + 1) for a, b in zip(lo, hi))
        return tuple(int(n) for n in self.values.shape)

    @property
    def stored_type(self) -> str:
        """The type the values keep on the render device: their own where it is an integer type that every
        float32 holds exactly (``INTEGER_STORAGE``), widened in the kernels; else "" (the render precision)."""
        if self.index_bbox is not None:
            return SPARSE_VALUE_TYPE
        if is_device_array(self.values):
            return ""  # float32 or float64 (checked): cast to the precision as needed
        name = self.values.dtype.name
        return name if name in INTEGER_STORAGE else ""

    @property
    def version(self) -> int:
        """How many times :meth:`updated` was called: part of the renderer's cache key."""
        return self._version

    def updated(self) -> "Volume":
        """Declare that ``values`` changed in place: cached gradients and ranges are recomputed."""
        object.__setattr__(self, "_version", self._version + 1)
        return self

    def host_values(self) -> np.ndarray:
        """The values as a NumPy array (a copy for CUDA arrays, zero-copy on the CPU); not for a wp.Volume."""
        if self.index_bbox is not None:
            raise InputError("Volume.values: a wp.Volume (NanoVDB) volume has no dense host array; this needs "
                             "one (convert with wp.Volume -> NumPy yourself, or use a dense Volume)",
                             field="Volume.values")
        return self.values.numpy() if is_device_array(self.values) else self.values

    def axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Node coordinates per axis, float64, local units."""
        return self.grid.axes(self.shape)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Domain box (lo, hi) in local units."""
        ax = self.axes()
        return (np.array([a[0] for a in ax]), np.array([a[-1] for a in ax]))

    def smallest_spacing(self) -> float:
        """Smallest node spacing over all axes and cells (local units): the default L_ref."""
        return float(min(np.min(np.diff(a)) for a in self.axes()))

    def world_scale(self) -> float:
        """``s = |det(linear part)|^(1/3)``: local lengths times s are world lengths (rendering model §4)."""
        return float(abs(np.linalg.det(self.world_from_grid[:3, :3])) ** (1.0 / 3.0))

    def corners_world(self) -> np.ndarray:
        """The 8 corners of the domain box in world space, shape (8, 3)."""
        lo, hi = self.bounds()
        c = np.array([[(hi if (n >> a) & 1 else lo)[a] for a in range(3)] for n in range(8)])
        return c @ self.world_from_grid[:3, :3].T + self.world_from_grid[:3, 3]

    @classmethod
    def from_xarray(cls, data_array, dims=("x", "y", "z"), *, world_from_grid=None, nonfinite=None) -> "Volume":
        """A Volume from a labelled array (an ``xarray.DataArray``, duck-typed: no xarray import here).

        ``dims`` names the array's dimensions that become grid axes x, y, z (the array is transposed
        to that order). A dimension's coordinate gives the node positions: evenly spaced (every node
        within :data:`UNIFORM_TOLERANCE` of a spacing of the even fit) -> :class:`UniformGrid`,
        else :class:`RectilinearGrid`; a decreasing coordinate is reversed together with the data;
        a dimension without a coordinate gets 0..n-1. Other dimensions of size 1 are dropped; a
        longer one (time) must be selected first (``data_array.isel(time=3)``). Only the values left
        after that are loaded (a Dask-backed array computes just that slice). The array's ``attrs``
        (``units``, ``long_name``, ...), its name, its coordinates' units and scalar coordinates
        (the selected time) are kept in :attr:`attrs`.
        """
        da, label = _xr_select(data_array, dims)
        grid, da = _xr_grid(da, dims, label)
        attrs = _xr_attrs(da, dims)
        values = np.asarray(da.values)  # the one load: after selection, squeeze and transposition
        try:
            return cls(values, grid, world_from_grid=np.eye(4) if world_from_grid is None else world_from_grid,
                       nonfinite=nonfinite, attrs=attrs)
        except InputError as exc:
            raise InputError(f"{label}: {exc}", field=exc.field) from None


# ----------------------------------------------------------------------------- labelled arrays (xarray)

# Coordinates are "evenly spaced" when every node lies within this fraction of a spacing of the
# even fit origin + i * spacing: a placement error of 1e-4 of a cell is invisible, and float32
# coordinates (what most NetCDF files store) of a linspace deviate by ~1e-6..1e-5 of a spacing.
# Anything more uneven is kept exactly, as a RectilinearGrid.
UNIFORM_TOLERANCE = 1e-4
ATTR_CHARS = 200  # an attribute value longer than this is cut (a history log is not a unit)


def _attr_pairs(attrs) -> tuple[tuple[str, str], ...]:
    """Volume.attrs as a tuple of (key, value) strings (frozen and hashable); a dict is accepted."""
    items = attrs.items() if hasattr(attrs, "items") else attrs
    try:
        pairs = tuple((str(k), str(v)) for k, v in items)
    except (TypeError, ValueError) as exc:
        raise InputError("Volume.attrs: expected (key, value) pairs or a dict", field="Volume.attrs") from exc
    if any(not k for k, _ in pairs):
        raise InputError("Volume.attrs: keys must be non-empty", field="Volume.attrs")
    return pairs


def _xr_select(da, dims):
    """The array with only the three grid dims left, in x, y, z order (lazy: nothing is loaded)."""
    if not (hasattr(da, "dims") and hasattr(da, "coords") and hasattr(da, "isel")):
        raise InputError(f"Volume.from_xarray: expected an xarray.DataArray, got {type(da).__name__}",
                         field="Volume.from_xarray")
    label = f"variable {da.name!r}" if getattr(da, "name", None) is not None else "DataArray"
    if isinstance(dims, str) or len(tuple(dims)) != 3 or len(set(dims)) != 3:
        raise InputError(f"Volume.from_xarray dims: expected 3 distinct dimension names (x, y, z), got {dims!r}",
                         field="Volume.from_xarray.dims")
    dims = tuple(dims)
    have = tuple(da.dims)
    sizes = dict(zip(have, da.shape))
    shown = ", ".join(f"{d}: {n}" for d, n in sizes.items())
    missing = [d for d in dims if d not in sizes]
    if len(have) < 3:
        raise InputError(f"{label} is {len(have)}-D ({shown}); a volume needs 3 dimensions",
                         field="Volume.from_xarray.dims")
    if missing:
        raise InputError(f"{label} has no dimension {missing[0]!r} (its dims: {shown}); pass dims= the three "
                         f"that map to x, y, z", field="Volume.from_xarray.dims")
    extra = {d: n for d, n in sizes.items() if d not in dims}
    for d, n in extra.items():
        if n != 1:
            raise InputError(f"{label} has a dimension {d!r} of {n} steps besides the grid dims {dims}; select "
                             f"one step first: .isel({d}=0) (0..{n - 1}), or for a time dimension time=0 "
                             f"(vrwarp render --time 0)", field="Volume.from_xarray.dims")
    if extra:
        da = da.isel({d: 0 for d in extra})
    if not (np.issubdtype(da.dtype, np.number) or da.dtype == np.bool_):
        raise InputError(f"{label}: expected numeric data, got dtype {da.dtype}", field="Volume.values")
    return da.transpose(*dims), label


def _xr_grid(da, dims, label):
    """The grid of the coordinates along ``dims`` (x, y, z), and the array with decreasing axes reversed."""
    coords = []
    for a, (axis, d) in enumerate(zip("xyz", dims)):
        if d not in da.coords:
            coords.append(np.arange(int(da.shape[a]), dtype=np.float64))
            continue
        c = np.asarray(da.coords[d].values)
        where = f"{label}, coordinate {d!r} (grid {axis})"
        if c.ndim != 1 or not np.issubdtype(c.dtype, np.number) or np.issubdtype(c.dtype, np.complexfloating):
            raise InputError(f"{where}: expected 1-D numbers, got dtype {c.dtype} shape {c.shape}",
                             field=f"RectilinearGrid.{axis}")
        c = c.astype(np.float64)
        bad = np.nonzero(~np.isfinite(c))[0]
        if bad.size:
            raise InputError(f"{where}: {bad.size} NaN/Inf coordinate(s), first at index {int(bad[0])}",
                             field=f"RectilinearGrid.{axis}")
        step = np.diff(c)
        if c.size > 1 and np.all(step < 0):  # north-to-south latitude, top-down depth: flip with the data
            da, c, step = da.isel({d: slice(None, None, -1)}), c[::-1].copy(), -step[::-1]
        if np.any(step <= 0):
            i = int(np.nonzero(step <= 0)[0][0])
            raise InputError(f"{where}: not monotonic ({d}[{i}] = {c[i]!r}, {d}[{i + 1}] = {c[i + 1]!r}); "
                             f"coordinates must strictly increase or strictly decrease",
                             field=f"RectilinearGrid.{axis}")
        coords.append(c)
    if all(_evenly_spaced(c) for c in coords):
        return UniformGrid(origin=tuple(float(c[0]) for c in coords),
                           spacing=tuple(float((c[-1] - c[0]) / (c.size - 1)) if c.size > 1 else 1.0
                                         for c in coords)), da
    try:
        return RectilinearGrid(*coords), da
    except InputError as exc:  # fewer than 2 nodes on an axis
        raise InputError(f"{label}: {exc}", field=exc.field) from None


def _evenly_spaced(c: np.ndarray) -> bool:
    if c.size < 3:
        return True
    h = (c[-1] - c[0]) / (c.size - 1)
    fit = c[0] + np.arange(c.size) * h
    return bool(np.max(np.abs(c - fit)) <= UNIFORM_TOLERANCE * h)


def _xr_attrs(da, dims) -> tuple[tuple[str, str], ...]:
    """The array's name and attributes, the grid coordinates' names and units, scalar coordinates."""
    def text(v) -> str:
        if isinstance(v, np.ndarray):  # a 0-d array as its scalar (a datetime64 stays a date, not an int)
            v = v[()] if v.ndim == 0 else v.tolist()
        s = str(v)
        return s if len(s) <= ATTR_CHARS else s[:ATTR_CHARS - 3] + "..."

    out = [("variable", str(da.name))] if getattr(da, "name", None) is not None else []
    out += [(str(k), text(v)) for k, v in dict(getattr(da, "attrs", {})).items() if not str(k).startswith("_")]
    for axis, d in zip("xyz", dims):
        if d != axis:
            out.append((f"{axis}.dim", str(d)))
        if d in da.coords:
            c_attrs = dict(getattr(da.coords[d], "attrs", {}))
            out += [(f"{axis}.{k}", text(c_attrs[k])) for k in ("units", "long_name", "standard_name") if k in c_attrs]
    for name in da.coords:
        c = da.coords[name]
        if name not in dims and getattr(c, "ndim", 1) == 0:  # the selected time step, a squeezed level
            units = dict(getattr(c, "attrs", {})).get("units")
            out.append((str(name), text(np.asarray(c.values)) + (f" {units}" if units else "")))
    return tuple(out)


# ----------------------------------------------------------------------------- transfer function, material


def _knots(positions, name: str) -> np.ndarray:
    try:
        p = np.array(positions, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: expected a list of numbers", field=name) from exc
    if p.size < 1:
        raise InputError(f"{name}: needs at least one knot", field=name)
    if not np.all(np.isfinite(p)):
        raise InputError(f"{name}: knot positions must be finite", field=name)
    bad = np.nonzero(np.diff(p) <= 0)[0]
    if bad.size:
        i = int(bad[0])
        what = "duplicate" if p[i] == p[i + 1] else "unsorted"
        raise InputError(f"{name}: knot positions must be strictly increasing ({what}: "
                         f"{name}[{i}] = {float(p[i])!r}, {name}[{i + 1}] = {float(p[i + 1])!r})", field=name)
    p.setflags(write=False)
    return p


@dataclass(frozen=True, eq=False)
class TransferFunction:
    """Colour and opacity knots over data values (rendering model §4).

    ``opacities`` hold for a ray segment of length ``unit_distance`` (local units;
    None: the volume's smallest node spacing). Between knots: "linear" or
    "constant" (the lower knot's value); outside: clamped to the end knots.
    ``scale="log10"`` looks the knots up at ``log10(value)`` instead of the value (knot
    positions are then in decades; values <= 0 take the first knot's colour and opacity):
    for fields spanning many decades. Reconstruction still interpolates the data itself.
    ``gradient_opacity_positions`` / ``gradient_opacities`` (both or neither; SPEC 11.5): the opacity is
    multiplied by g(|grad v|), piecewise linear over gradient norms in value units per grid-local length
    (always linear, clamped at the end knots), before the unit-distance correction.
    """

    color_positions: np.ndarray
    colors: np.ndarray
    opacity_positions: np.ndarray
    opacities: np.ndarray
    interpolation: str = "linear"
    unit_distance: float | None = None
    scale: str = "linear"
    gradient_opacity_positions: np.ndarray | None = None
    gradient_opacities: np.ndarray | None = None

    def __post_init__(self):
        cp = _knots(self.color_positions, "TransferFunction.color_positions")
        try:
            c = np.array(self.colors, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InputError("TransferFunction.colors: expected a list of RGB triples",
                             field="TransferFunction.colors") from exc
        if c.ndim != 2 or c.shape[1] != 3:
            raise InputError(f"TransferFunction.colors: expected shape (n, 3), got {c.shape}",
                             field="TransferFunction.colors")
        if c.shape[0] != cp.size:
            raise InputError(f"TransferFunction.colors: {c.shape[0]} colours for {cp.size} color_positions",
                             field="TransferFunction.colors")
        if not np.all(np.isfinite(c)) or np.any(c < 0):
            i = int(np.nonzero(~(np.isfinite(c) & (c >= 0)).all(axis=1))[0][0])
            raise InputError(f"TransferFunction.colors[{i}] = {c[i].tolist()}: colours must be finite and >= 0",
                             field="TransferFunction.colors")
        op = _knots(self.opacity_positions, "TransferFunction.opacity_positions")
        try:
            o = np.array(self.opacities, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise InputError("TransferFunction.opacities: expected a list of numbers",
                             field="TransferFunction.opacities") from exc
        if o.size != op.size:
            raise InputError(f"TransferFunction.opacities: {o.size} opacities for {op.size} opacity_positions",
                             field="TransferFunction.opacities")
        bad = np.nonzero(~(np.isfinite(o) & (o >= 0) & (o <= 1)))[0]
        if bad.size:
            i = int(bad[0])
            raise InputError(f"TransferFunction.opacities[{i}] = {float(o[i])!r}: opacities must be in [0, 1]",
                             field="TransferFunction.opacities")
        for a in (c, o):
            a.setflags(write=False)
        object.__setattr__(self, "color_positions", cp)
        object.__setattr__(self, "colors", c)
        object.__setattr__(self, "opacity_positions", op)
        object.__setattr__(self, "opacities", o)
        _choice(self.interpolation, "TransferFunction.interpolation", ("linear", "constant"))
        _choice(self.scale, "TransferFunction.scale", ("linear", "log10"))
        if self.unit_distance is not None:
            object.__setattr__(self, "unit_distance",
                               _scalar(self.unit_distance, "TransferFunction.unit_distance", positive=True))
        gp, g = _gradient_opacity(self.gradient_opacity_positions, self.gradient_opacities)
        object.__setattr__(self, "gradient_opacity_positions", gp)
        object.__setattr__(self, "gradient_opacities", g)

    @property
    def has_gradient_opacity(self) -> bool:
        return self.gradient_opacity_positions is not None

    def gradient_opacity_at(self, gradient_norms) -> np.ndarray:
        """g(|grad v|) (NumPy, float64): linear between the knots, clamped outside; 1 without gradient opacity."""
        x = np.asarray(gradient_norms, dtype=np.float64)
        if not self.has_gradient_opacity:
            return np.ones_like(x)
        return np.interp(x, self.gradient_opacity_positions, self.gradient_opacities)

    def lookup_position(self, values) -> np.ndarray:
        """Where the knots are looked up: the value, or log10 of it (values <= 0: -inf)."""
        v = np.asarray(values, dtype=np.float64)
        if self.scale == "linear":
            return v
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(v > 0, np.log10(np.where(v > 0, v, 1.0)), -np.inf)

    def color_at(self, values) -> np.ndarray:
        """Linear RGB at data values (NumPy, float64), shape values.shape + (3,)."""
        x = self.lookup_position(values)
        return np.stack([_piecewise(x, self.color_positions, self.colors[:, ch], self.interpolation)
                         for ch in range(3)], axis=-1)

    def opacity_at(self, values) -> np.ndarray:
        return _piecewise(self.lookup_position(values), self.opacity_positions, self.opacities, self.interpolation)

    def opacity_at_position(self, positions) -> np.ndarray:
        """Opacity at knot-space positions (the value, or its log10 for ``scale="log10"``)."""
        return _piecewise(positions, self.opacity_positions, self.opacities, self.interpolation)

    @classmethod
    def from_colormap(cls, cmap, value_range=None, opacity="ramp", volume=None,
                      scale: str = "linear") -> "TransferFunction":
        """A transfer function from a named colormap of the ``cmap`` package (SPEC 11.1).

        ``cmap``: any name ``cmap.Colormap`` knows ("viridis", "inferno", "gray", ...), sampled at
        32 knots and decoded from sRGB to linear RGB. ``value_range``: ``(lo, hi)`` in data units
        (for ``scale="log10"`` both > 0; the knots are placed at their log10); None takes the
        robust range of ``volume`` (:func:`robust_range`). ``opacity``: "ramp" (0 to 0.8 over the
        range), "sigmoid" (a smooth step from 0 to 0.8 centred in the range), "flat" (0.3, but 0 at
        the lowest knot), or a list of opacities in [0, 1] spread evenly over the range.
        """
        _choice(scale, "TransferFunction.from_colormap scale", ("linear", "log10"))
        lo, hi = _tf_range(value_range, volume, scale)
        colors = _colormap_linear_rgb(cmap, COLORMAP_KNOTS)
        op_pos, ops = _opacity_knots(opacity, lo, hi)
        return cls(np.linspace(lo, hi, COLORMAP_KNOTS), colors, op_pos, ops, scale=scale)


def _gradient_opacity(positions, values) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The gradient-opacity knots (SPEC 11.5), read-only float64, or (None, None) when neither is given."""
    pn, vn = "TransferFunction.gradient_opacity_positions", "TransferFunction.gradient_opacities"
    if positions is None and values is None:
        return None, None
    if positions is None or values is None:
        missing, given = (pn, vn) if positions is None else (vn, pn)
        raise InputError(f"{missing}: not given, but {given.split('.')[1]} is (both or neither)", field=missing)
    p = _knots(positions, pn)
    if p[0] < 0:
        raise InputError(f"{pn}[0] = {float(p[0])!r}: gradient norms are >= 0", field=pn)
    try:
        g = np.array(values, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{vn}: expected a list of numbers", field=vn) from exc
    if g.size != p.size:
        raise InputError(f"{vn}: {g.size} values for {p.size} gradient_opacity_positions", field=vn)
    bad = np.nonzero(~(np.isfinite(g) & (g >= 0) & (g <= 1)))[0]
    if bad.size:
        i = int(bad[0])
        raise InputError(f"{vn}[{i}] = {float(g[i])!r}: gradient opacities must be in [0, 1]", field=vn)
    g.setflags(write=False)
    return p, g


def _piecewise(v, xp, fp, interpolation):
    v = np.asarray(v, dtype=np.float64)
    if interpolation == "linear":
        return np.interp(v, xp, fp)
    i = np.clip(np.searchsorted(xp, v, side="right") - 1, 0, xp.size - 1)
    return fp[i]


# ----------------------------------------------------------------------------- colormaps and ranges (SPEC 11.1)

COLORMAP_KNOTS = 32  # colour knots sampled from a colormap
ROBUST_PERCENTILES = (0.5, 99.5)  # the robust range: these percentiles of the finite values
OPACITY_PRESETS = ("ramp", "sigmoid", "flat")


def robust_range(volume: "Volume", scale: str = "linear") -> tuple[float, float]:
    """The volume's robust value range: the 0.5th and 99.5th percentiles of its finite values.

    ``scale="log10"``: the same percentiles of log10 of its positive values (in decades, where a
    log10 transfer function's knots lie). A constant field gets a small symmetric range around
    its value. An InputError when nothing is left to take percentiles of.
    """
    if not isinstance(volume, Volume):
        raise InputError(f"TransferFunction.from_colormap volume: expected vrwarp.Volume (needed when "
                         f"value_range is None), got {type(volume).__name__}",
                         field="TransferFunction.from_colormap.volume")
    if volume.sparse:
        return _sparse_robust_range(volume, scale)
    v = np.asarray(volume.host_values(), dtype=np.float64).reshape(-1)
    v = v[np.isfinite(v)]
    if scale == "log10":
        v = v[v > 0]
        if not v.size:
            raise InputError("TransferFunction.from_colormap volume: scale='log10' needs positive values, "
                             "and the volume has none", field="TransferFunction.from_colormap.volume")
        v = np.log10(v)
    if not v.size:
        raise InputError("TransferFunction.from_colormap volume: no finite values",
                         field="TransferFunction.from_colormap.volume")
    lo, hi = (float(x) for x in np.percentile(v, ROBUST_PERCENTILES))
    return _nonempty_range(lo, hi, v)


def _nonempty_range(lo: float, hi: float, v: np.ndarray) -> tuple[float, float]:
    """(lo, hi) widened where the percentiles met: to the values' extremes, else a little around lo."""
    if not hi > lo:
        lo, hi = (float(v.min()), float(v.max())) if v.max() > v.min() else (lo, hi)
    if not hi > lo:
        half = max(abs(lo) * 1e-3, 1e-6)
        lo, hi = lo - half, hi + half
    return lo, hi


def sparse_node_values(volume: "Volume") -> tuple[np.ndarray, float, int]:
    """A wp.Volume's node values as (stored values in the domain, background, count of background nodes
    besides them): together the multiset of a dense copy's values. An InputError without ``value_sample``."""
    if volume.value_sample is None:
        raise InputError("TransferFunction.from_colormap volume: a wp.Volume's values are on its device; pass "
                         "value_range=(lo, hi), or build the Volume with vrwarp.readers.nanovdb_volume (which "
                         "samples them)", field="TransferFunction.from_colormap.volume")
    stored, background = volume.value_sample
    stored = np.asarray(stored, dtype=np.float64).reshape(-1)
    rest = int(np.prod(volume.shape)) - stored.size
    return stored, float(background), max(rest, 0)


def _sparse_robust_range(volume: "Volume", scale: str) -> tuple[float, float]:
    """robust_range of a wp.Volume: the same percentiles as of a dense copy, the background counted once a node."""
    stored, bg, rest = sparse_node_values(volume)
    v = np.sort(np.concatenate([stored, [bg]]))
    weight = np.where(v == bg, 0, 1)
    weight[np.searchsorted(v, bg)] = rest + int(np.count_nonzero(stored == bg))  # every background node
    keep = weight > 0
    v, weight = v[keep], weight[keep]
    if scale == "log10":
        pos = v > 0
        if not pos.any():
            raise InputError("TransferFunction.from_colormap volume: scale='log10' needs positive values, "
                             "and the volume has none", field="TransferFunction.from_colormap.volume")
        v, weight = np.log10(v[pos]), weight[pos]
    ends = np.cumsum(weight)  # the last 0-based rank of each distinct value, plus one

    def ranked(r: int) -> float:
        return float(v[np.searchsorted(ends, r, side="right")])

    out = []
    for q in ROBUST_PERCENTILES:  # numpy.percentile's linear interpolation between order statistics
        h = (ends[-1] - 1) * q / 100.0
        below = int(np.floor(h))
        out.append(ranked(below) + (h - below) * (ranked(min(below + 1, ends[-1] - 1)) - ranked(below)))
    lo, hi = out
    return _nonempty_range(lo, hi, v)


def _tf_range(value_range, volume, scale: str) -> tuple[float, float]:
    """(lo, hi) where the knots go: in data units, or in decades for log10."""
    if value_range is None:
        if volume is None:
            raise InputError("TransferFunction.from_colormap value_range: None takes the volume's robust "
                             "range, so pass volume=, or give value_range=(lo, hi)",
                             field="TransferFunction.from_colormap.value_range")
        return robust_range(volume, scale)
    name = "TransferFunction.from_colormap value_range"
    lo, hi = _vec(value_range, 2, name)
    if not hi > lo:
        raise InputError(f"{name}: expected lo < hi, got ({lo}, {hi})", field=name)
    if scale == "log10":
        if not lo > 0:
            raise InputError(f"{name}: scale='log10' needs a positive range (data units), got ({lo}, {hi})",
                             field=name)
        lo, hi = float(np.log10(lo)), float(np.log10(hi))
    return lo, hi


def srgb_to_linear(c) -> np.ndarray:
    """The sRGB decoding curve (IEC 61966-2-1), elementwise."""
    c = np.clip(np.asarray(c, dtype=np.float64), 0.0, 1.0)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _colormap_linear_rgb(name, n: int) -> np.ndarray:
    """n colours of the ``cmap`` package's colormap ``name``, evenly over it, as linear RGB."""
    import cmap as _cmap  # lazily: only colormap transfer functions need it

    field_name = "TransferFunction.from_colormap cmap"
    if not isinstance(name, str) or not name:
        raise InputError(f"{field_name}: expected a colormap name such as 'viridis', got {name!r}",
                         field=field_name)
    try:
        cm = _cmap.Colormap(name)
    except Exception as exc:  # noqa: BLE001 - cmap raises ValueError/KeyError for unknown names
        import difflib

        try:
            known = [k.split(":")[-1] for k in _cmap.Colormap.catalog().unique_keys()]
        except Exception:  # noqa: BLE001 - suggestions are a courtesy
            known = []
        close = difflib.get_close_matches(name.lower(), sorted(set(known)), n=3, cutoff=0.6)
        hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
        raise InputError(f"{field_name}: unknown colormap {name!r} (any name the cmap package knows, "
                         f"e.g. 'viridis', 'inferno', 'gray'){hint}", field=field_name) from exc
    rgba = np.asarray(cm(np.linspace(0.0, 1.0, n)), dtype=np.float64).reshape(n, -1)
    return srgb_to_linear(rgba[:, :3])


def _opacity_knots(opacity, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
    """Opacity knots over [lo, hi] for a preset name or a list of opacities."""
    name = "TransferFunction.from_colormap opacity"
    if isinstance(opacity, str):
        if opacity == "ramp":
            return np.array([lo, hi]), np.array([0.0, 0.8])
        if opacity == "sigmoid":
            t = np.linspace(0.0, 1.0, 9)
            s = 1.0 / (1.0 + np.exp(-10.0 * (t - 0.5)))
            s = (s - s[0]) / (s[-1] - s[0])
            return lo + t * (hi - lo), 0.8 * s
        if opacity == "flat":
            return np.array([lo, lo + (hi - lo) / COLORMAP_KNOTS, hi]), np.array([0.0, 0.3, 0.3])
        raise InputError(f"{name}: expected one of {', '.join(OPACITY_PRESETS)} or a list of opacities; "
                         f"got {opacity!r}", field=name)
    try:
        o = np.array(opacity, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: expected a preset name ({', '.join(OPACITY_PRESETS)}) or a list of "
                         f"opacities in [0, 1], got {opacity!r}", field=name) from exc
    if not o.size:
        raise InputError(f"{name}: the list of opacities is empty", field=name)
    bad = np.nonzero(~(np.isfinite(o) & (o >= 0) & (o <= 1)))[0]
    if bad.size:
        i = int(bad[0])
        raise InputError(f"{name}[{i}] = {float(o[i])!r}: opacities must be in [0, 1]", field=name)
    if o.size == 1:
        return np.array([0.5 * (lo + hi)]), o
    return np.linspace(lo, hi, o.size), o


@dataclass(frozen=True)
class Material:
    """Phong coefficients applied to every sample; ``shading=False``: emission-absorption only."""

    ka: float = 0.1
    kd: float = 0.7
    ks: float = 0.2
    shininess: float = 32.0
    shading: bool = True

    def __post_init__(self):
        for name in ("ka", "kd", "ks", "shininess"):
            object.__setattr__(self, name, _scalar(getattr(self, name), f"Material.{name}", minimum=0.0))
        v = self.shading
        if not (isinstance(v, (bool, np.bool_)) or (isinstance(v, (int, np.integer)) and v in (0, 1))):
            raise InputError(f"Material.shading: expected True or False, got {v!r}", field="Material.shading")
        object.__setattr__(self, "shading", bool(v))


# ----------------------------------------------------------------------------- lights


def _light_common(self, kind: str) -> None:
    object.__setattr__(self, "color", _vec(self.color, 3, f"{kind}.color", nonnegative=True))
    object.__setattr__(self, "intensity", _scalar(self.intensity, f"{kind}.intensity", minimum=0.0))
    for name in ("diffuse", "specular"):
        if hasattr(self, name):
            object.__setattr__(self, name, _scalar(getattr(self, name), f"{kind}.{name}", minimum=0.0))
    if hasattr(self, "shadows"):
        object.__setattr__(self, "shadows", _flag(self.shadows, f"{kind}.shadows"))


def _unit(v, name: str) -> tuple[float, float, float]:
    """``v / |v|``, scaled by its largest component first so that neither |v|^2 overflows (1e300)
    nor underflows (1e-320)."""
    a = np.array(_vec(v, 3, name))
    m = float(np.max(np.abs(a)))
    if not m > 0:
        raise InputError(f"{name}: must be a non-zero vector", field=name)
    a = a / m
    return tuple(float(x) for x in a / float(np.linalg.norm(a)))


@dataclass(frozen=True)
class AmbientLight:
    """Uniform environment light (an untextured UsdLux DomeLight): ``E = color * intensity``."""

    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    intensity: float = 1.0

    def __post_init__(self):
        _light_common(self, "AmbientLight")

    @property
    def strength(self) -> np.ndarray:
        return np.asarray(self.color) * self.intensity


# shadows (SPEC 11.4) is keyword-only: it goes after every positional field, also SpotLight's
_SHADOWS = dict(default=False, kw_only=True)


@dataclass(frozen=True)
class DirectionalLight:
    """Light travelling along ``direction`` (world; normalised on construction).

    ``shadows``: E at a sample is attenuated by the volume between it and the domain's boundary,
    toward the light (SPEC 11.4).
    """

    direction: tuple[float, float, float] = (0.0, 0.0, -1.0)
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    intensity: float = 1.0
    diffuse: float = 1.0
    specular: float = 1.0
    shadows: bool = field(**_SHADOWS)

    def __post_init__(self):
        object.__setattr__(self, "direction", _unit(self.direction, "DirectionalLight.direction"))
        _light_common(self, "DirectionalLight")

    @property
    def strength(self) -> np.ndarray:
        return np.asarray(self.color) * self.intensity


@dataclass(frozen=True)
class PointLight:
    """Inverse-square point light at ``position`` (world); ``radius`` only bounds 1/r^2 near it.

    ``shadows``: E at a sample is attenuated by the volume between it and the light (or the domain's
    boundary, whichever comes first; SPEC 11.4).
    """

    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius: float = 0.0
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    intensity: float = 1.0
    diffuse: float = 1.0
    specular: float = 1.0
    shadows: bool = field(**_SHADOWS)

    def __post_init__(self):
        object.__setattr__(self, "position", _vec(self.position, 3, f"{type(self).__name__}.position"))
        object.__setattr__(self, "radius", _scalar(self.radius, f"{type(self).__name__}.radius", minimum=0.0))
        _light_common(self, type(self).__name__)

    @property
    def strength(self) -> np.ndarray:
        return np.asarray(self.color) * self.intensity


@dataclass(frozen=True)
class SpotLight(PointLight):
    """A point light shaped by a cone around ``axis`` (world; UsdLux ShapingAPI semantics, rendering model §5).

    ``cone_angle`` is the half-angle in degrees, ``softness`` in [0, 1], ``focus`` >= 0.
    """

    axis: tuple[float, float, float] = (0.0, 0.0, -1.0)
    cone_angle: float = 90.0
    softness: float = 0.0
    focus: float = 0.0
    focus_tint: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(self, "axis", _unit(self.axis, "SpotLight.axis"))
        object.__setattr__(self, "cone_angle", _scalar(self.cone_angle, "SpotLight.cone_angle",
                                                       minimum=0.0, maximum=180.0))
        object.__setattr__(self, "softness", _scalar(self.softness, "SpotLight.softness", minimum=0.0, maximum=1.0))
        object.__setattr__(self, "focus", _scalar(self.focus, "SpotLight.focus", minimum=0.0))
        object.__setattr__(self, "focus_tint", _vec(self.focus_tint, 3, "SpotLight.focus_tint", nonnegative=True))


# ----------------------------------------------------------------------------- camera


@dataclass(frozen=True, eq=False)
class Camera:
    """A UsdGeom.Camera: looks down its local -Z with +Y up (rendering model §6).

    Focal length, apertures and offsets are in tenths of a scene unit (USD's
    convention); ``clipping_range`` is (near, far) depth in world units.
    ``clipping_planes`` (UsdGeom ``clippingPlanes``, SPEC 11.6): planes (a, b, c, d) in camera space
    (the camera's local space, looking down -Z, +Y up); a sample at camera-space (x, y, z) is cut
    off where ``a x + b y + c z + d < 0``.
    """

    world_from_camera: np.ndarray
    projection: str = "perspective"
    focal_length: float = 50.0
    horizontal_aperture: float = 20.955
    vertical_aperture: float = 15.2908
    horizontal_aperture_offset: float = 0.0
    vertical_aperture_offset: float = 0.0
    clipping_range: tuple[float, float] = (1e-3, 1e6)
    exposure_scale: float = 1.0
    clipping_planes: tuple[tuple[float, float, float, float], ...] = ()

    def __post_init__(self):
        object.__setattr__(self, "world_from_camera", _affine(self.world_from_camera, "Camera.world_from_camera"))
        object.__setattr__(self, "clipping_planes", _clipping_planes(self.clipping_planes))
        _choice(self.projection, "Camera.projection", ("perspective", "orthographic"))
        for name in ("focal_length", "horizontal_aperture", "vertical_aperture"):
            object.__setattr__(self, name, _scalar(getattr(self, name), f"Camera.{name}", positive=True))
        for name in ("horizontal_aperture_offset", "vertical_aperture_offset"):
            object.__setattr__(self, name, _scalar(getattr(self, name), f"Camera.{name}"))
        near, far = _vec(self.clipping_range, 2, "Camera.clipping_range")
        if not far > near:
            raise InputError(f"Camera.clipping_range: far must exceed near, got ({near}, {far})",
                             field="Camera.clipping_range")
        if self.projection == "perspective" and not near > 0:
            raise InputError(f"Camera.clipping_range: a perspective camera needs near > 0, got {near}",
                             field="Camera.clipping_range")
        object.__setattr__(self, "clipping_range", (near, far))
        object.__setattr__(self, "exposure_scale", _scalar(self.exposure_scale, "Camera.exposure_scale", minimum=0.0))

    @classmethod
    def look_at(cls, eye, target, up=(0.0, 1.0, 0.0), projection: str = "perspective",
                focal_length: float = 50.0, horizontal_aperture: float = 20.955,
                vertical_aperture: float = 15.2908, **kwargs) -> "Camera":
        """A camera at ``eye`` looking at ``target`` with ``up`` roughly up (world)."""
        eye = np.array(_vec(eye, 3, "Camera.look_at eye"))
        target = np.array(_vec(target, 3, "Camera.look_at target"))
        up = np.array(_vec(up, 3, "Camera.look_at up"))
        fwd = target - eye
        if not np.linalg.norm(fwd) > 0:
            raise InputError("Camera.look_at: eye and target coincide", field="Camera.look_at")
        fwd /= np.linalg.norm(fwd)
        right = np.cross(fwd, up)
        if not np.linalg.norm(right) > 1e-12:
            raise InputError("Camera.look_at: up is parallel to the view direction", field="Camera.look_at")
        right /= np.linalg.norm(right)
        true_up = np.cross(right, fwd)
        m = np.eye(4)
        m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = right, true_up, -fwd, eye
        return cls(m, projection=projection, focal_length=focal_length,
                   horizontal_aperture=horizontal_aperture, vertical_aperture=vertical_aperture, **kwargs)

    @classmethod
    def frame(cls, volume, direction=(1.0, 0.7, 0.4), up=None, projection: str = "perspective",
              margin: float = 0.05, aspect: float = 1.0, focal_length: float = 50.0) -> "Camera":
        """A camera that looks at the centre of ``volume``'s world box from ``direction`` (SPEC 11.1).

        ``direction``: from the target toward the eye (world). ``up``: world +Y, or +Z when the
        direction is nearly parallel to +Y. The whole box is in view for an image of ``aspect``
        (W/H) with ``margin`` (a fraction of the frame's half-extent) left free on the tighter
        axis: the outermost corner projects at ``1 / (1 + margin)`` of the half-frame.
        """
        return _framed_camera(cls, volume, direction, up, projection, margin, aspect, focal_length)

    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(eye, right, up, forward) in world space; the three axes are unit vectors."""
        m = self.world_from_camera
        axes = [m[:3, c] / np.linalg.norm(m[:3, c]) for c in range(3)]
        return m[:3, 3].copy(), axes[0], axes[1], -axes[2]

    def world_clipping_planes(self) -> np.ndarray:
        """The clipping planes as world-space rows (n, 4) (float64): a world point p is cut off where
        ``plane @ [p, 1] < 0``. Camera space is ``inv(world_from_camera) @ [p, 1]``, so the rows are
        ``plane @ inv(world_from_camera)`` (exact also for a camera transform with scale)."""
        planes = np.array(self.clipping_planes, dtype=np.float64).reshape(-1, 4)
        return planes @ np.linalg.inv(self.world_from_camera)

    def conformed_apertures(self, width: int, height: int) -> tuple[float, float]:
        """(horizontal, vertical) aperture expanded to the image aspect (UsdRender expandAperture)."""
        hap, vap = self.horizontal_aperture, self.vertical_aperture
        if width / height > hap / vap:
            hap = vap * width / height
        else:
            vap = hap * height / width
        return hap, vap


FRAME_APERTURE = 20.955  # the perspective frame's longer aperture side (tenths of a unit)


def _clipping_planes(planes) -> tuple[tuple[float, float, float, float], ...]:
    """Camera.clipping_planes as a tuple of (a, b, c, d) float tuples (frozen; camera space)."""
    name = "Camera.clipping_planes"
    try:
        a = np.array(planes, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: expected a list of (a, b, c, d) planes, got {planes!r}", field=name) from exc
    if a.size == 0:
        return ()
    if a.ndim == 1 and a.size == 4:
        raise InputError(f"{name}: expected a list of planes, got a single plane (write clipping_planes=[plane])",
                         field=name)
    if a.ndim != 2 or a.shape[1] != 4:
        raise InputError(f"{name}: expected planes of 4 numbers (a, b, c, d), got shape {a.shape}", field=name)
    for i, plane in enumerate(a):
        if not np.all(np.isfinite(plane)):
            raise InputError(f"{name}[{i}] = {plane.tolist()}: values must be finite", field=name)
        if not np.any(plane[:3] != 0):
            raise InputError(f"{name}[{i}] = {plane.tolist()}: the normal (a, b, c) must be non-zero", field=name)
    return tuple(tuple(float(v) for v in plane) for plane in a)


def _frame_basis(direction, up):
    """(back, right, true_up): ``back`` from the target toward the eye."""
    back = np.array(_unit(direction, "Camera.frame direction"))
    if up is None:
        up = (0.0, 0.0, 1.0) if abs(back[1]) > 0.99 else (0.0, 1.0, 0.0)
    up = np.array(_unit(up, "Camera.frame up"))
    right = np.cross(-back, up)
    if not np.linalg.norm(right) > 1e-6:
        raise InputError("Camera.frame up: parallel to the view direction", field="Camera.frame.up")
    right /= np.linalg.norm(right)
    return back, right, np.cross(right, -back), up


def _framed_camera(cls, volume, direction, up, projection, margin, aspect, focal_length):
    if not isinstance(volume, Volume):
        raise InputError(f"Camera.frame volume: expected vrwarp.Volume, got {type(volume).__name__}",
                         field="Camera.frame.volume")
    _choice(projection, "Camera.frame projection", ("perspective", "orthographic"))
    margin = _scalar(margin, "Camera.frame margin", minimum=0.0, maximum=10.0)
    aspect = _scalar(aspect, "Camera.frame aspect", positive=True)
    focal = _scalar(focal_length, "Camera.frame focal_length", positive=True)
    back, right, true_up, up = _frame_basis(direction, up)
    corners = volume.corners_world()
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    centre = 0.5 * (lo + hi)
    rel = corners - centre
    x, y, w = np.abs(rel @ right), np.abs(rel @ true_up), rel @ back
    radius = float(np.max(np.linalg.norm(rel, axis=1)))
    fill = 1.0 / (1.0 + margin)  # the outermost corner's place, as a fraction of the half-frame
    if projection == "perspective":
        hap, vap = (FRAME_APERTURE, FRAME_APERTURE / aspect) if aspect >= 1 else (FRAME_APERTURE * aspect,
                                                                                  FRAME_APERTURE)
        tx, ty = 0.5 * hap / focal, 0.5 * vap / focal  # half-frame tangents
        # a corner at depth D - w projects at x / ((D - w) tx) of the half-frame: solve for D
        dist = float(np.max(np.maximum(w + x / (tx * fill), w + y / (ty * fill))))
        dist = max(dist, float(np.max(w)) + 1e-6 * radius)
        depth_near, depth_far = dist - float(np.max(w)), dist - float(np.min(w))
        clip = (0.5 * depth_near, 2.0 * depth_far)
    else:
        half_w, half_h = float(np.max(x)) / fill, float(np.max(y)) / fill
        half_w, half_h = max(half_w, half_h * aspect), max(half_h, half_w / aspect)
        hap, vap = 20.0 * half_w, 20.0 * half_h  # world half-width = 0.1 * hap / 2
        dist = 2.0 * radius
        clip = (0.5 * radius, 3.5 * radius)
    eye = centre + dist * back
    return cls.look_at(eye, centre, up=tuple(up), projection=projection, focal_length=focal,
                       horizontal_aperture=hap, vertical_aperture=vap, clipping_range=clip)


# ----------------------------------------------------------------------------- scene and precision


@dataclass(frozen=True, eq=False)
class Scene:
    """What to render. ``crop_box`` ((x0, y0, z0), (x1, y1, z1)), grid-local units: only samples inside
    that closed box are live (SPEC 11.6). ``color_volume``: a Volume on the same grid, shape and
    placement as ``volume`` whose value (reconstructed at the same sample) gives the TF colour; the
    opacity and the normals stay ``volume``'s (SPEC 11.7)."""

    volume: Volume
    transfer: TransferFunction
    camera: Camera
    material: Material = field(default_factory=Material)
    lights: tuple = ()
    crop_box: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    color_volume: Volume | None = None

    def __post_init__(self):
        if not isinstance(self.volume, Volume):
            raise InputError(f"Scene.volume: expected vrwarp.Volume, got {type(self.volume).__name__}",
                             field="Scene.volume")
        if not isinstance(self.transfer, TransferFunction):
            raise InputError(f"Scene.transfer: expected vrwarp.TransferFunction, got {type(self.transfer).__name__}",
                             field="Scene.transfer")
        if not isinstance(self.camera, Camera):
            raise InputError(f"Scene.camera: expected vrwarp.Camera, got {type(self.camera).__name__}",
                             field="Scene.camera")
        if not isinstance(self.material, Material):
            raise InputError(f"Scene.material: expected vrwarp.Material, got {type(self.material).__name__}",
                             field="Scene.material")
        if isinstance(self.lights, (AmbientLight, DirectionalLight, PointLight)):
            raise InputError(f"Scene.lights: expected a list of lights, got a single {type(self.lights).__name__} "
                             f"(write lights=[light])", field="Scene.lights")
        try:
            lights = tuple(self.lights)
        except TypeError as exc:
            raise InputError(f"Scene.lights: expected a list of vrwarp lights, got "
                             f"{type(self.lights).__name__}", field="Scene.lights") from exc
        for i, light in enumerate(lights):
            if not isinstance(light, (AmbientLight, DirectionalLight, PointLight)):
                raise InputError(f"Scene.lights[{i}]: expected a vrwarp light, got {type(light).__name__}",
                                 field=f"Scene.lights[{i}]")
        object.__setattr__(self, "lights", lights)
        if self.crop_box is not None:
            object.__setattr__(self, "crop_box", _crop_box(self.crop_box))
        if self.color_volume is not None:
            _check_color_volume(self.color_volume, self.volume)

    def unit_distance(self) -> float:
        """L_ref in local units: the transfer function's, else the smallest node spacing."""
        u = self.transfer.unit_distance
        return float(u) if u is not None else self.volume.smallest_spacing()

    def replace(self, **changes) -> "Scene":
        return dataclasses.replace(self, **changes)


def _crop_box(box) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Scene.crop_box as ((x0, y0, z0), (x1, y1, z1)) floats with x0 < x1, y0 < y1, z0 < z1 (grid-local)."""
    name = "Scene.crop_box"
    try:
        a = np.array(box, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: expected ((x0, y0, z0), (x1, y1, z1)), got {box!r}", field=name) from exc
    if a.shape != (2, 3):
        raise InputError(f"{name}: expected 2 corners of 3 numbers ((x0, y0, z0), (x1, y1, z1)), got shape "
                         f"{a.shape}", field=name)
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name}: values must be finite, got {a.tolist()}", field=name)
    for axis, (lo, hi) in zip("xyz", a.T.tolist()):
        if not lo < hi:
            raise InputError(f"{name}: expected {axis}0 < {axis}1, got {axis}0 = {lo!r}, {axis}1 = {hi!r}",
                             field=name)
    return tuple(float(v) for v in a[0]), tuple(float(v) for v in a[1])


def _grid_text(volume: Volume) -> str:
    g = volume.grid
    if isinstance(g, UniformGrid):
        return f"UniformGrid(origin={g.origin}, spacing={g.spacing})"
    lo, hi = volume.bounds()
    return f"RectilinearGrid over {tuple(lo.tolist())}..{tuple(hi.tolist())}"


def _same_grid(a: Volume, b: Volume) -> bool:
    if type(a.grid) is not type(b.grid):
        return False
    if isinstance(a.grid, UniformGrid):
        return a.grid == b.grid
    return all(np.array_equal(p, q) for p, q in zip(a.axes(), b.axes()))


def _check_color_volume(color: Volume, volume: Volume) -> None:
    """The colour field must sit on exactly the volume's nodes: same shape, grid and placement (SPEC 11.7)."""
    name = "Scene.color_volume"
    if not isinstance(color, Volume):
        raise InputError(f"{name}: expected vrwarp.Volume or None, got {type(color).__name__}", field=name)
    if color.shape != volume.shape:
        raise InputError(f"{name}: shape {color.shape} differs from the volume's {volume.shape} (the colour "
                         f"field needs the same nodes)", field=name)
    if not _same_grid(color, volume):
        raise InputError(f"{name}: grid {_grid_text(color)} differs from the volume's {_grid_text(volume)} "
                         f"(the colour field needs the same nodes)", field=name)
    if not np.array_equal(color.world_from_grid, volume.world_from_grid):
        raise InputError(f"{name}: world_from_grid {color.world_from_grid.tolist()} differs from the volume's "
                         f"{volume.world_from_grid.tolist()} (the colour field needs the same placement)",
                         field=name)


_F32_MAX = float(np.finfo(np.float32).max)


def _f32_finite(values, name: str, field: str | None = None) -> None:
    a = np.asarray(values, dtype=np.float64)
    big = np.abs(a) > _F32_MAX
    if np.any(big):
        count = int(np.count_nonzero(big))
        if a.ndim:
            first = np.unravel_index(int(np.argmax(big.reshape(-1))), a.shape)
            at = f"; first at index [{', '.join(str(int(i)) for i in first)}] = {float(a[first])!r}"
        else:
            at = f": {float(a)!r}"
        raise InputError(f"{name}: {count} value(s) beyond the float32 range (|x| > {_F32_MAX:.7g}){at}; "
                         f"render with precision='float64'", field=field or name)


def _f32_increasing(coords, name: str, field: str | None = None) -> None:
    a = np.asarray(coords, dtype=np.float64)
    _f32_finite(a, name, field)
    with np.errstate(over="ignore"):
        same = np.nonzero(np.diff(a.astype(np.float32)) <= 0)[0]
    if same.size:
        i = int(same[0])
        raise InputError(f"{name}: {name}[{i}] = {float(a[i])!r} and {name}[{i + 1}] = {float(a[i + 1])!r} "
                         f"are the same float32 number, so float32 cannot keep them strictly increasing; "
                         f"render with precision='float64'", field=field or name)


def check_values_float32(volume: Volume) -> None:
    """Refuse a NumPy volume holding values beyond the float32 range (an InputError on ``Volume.values``).

    The O(n) part of :func:`check_precision` for float32, split out so that a caller that renders a
    volume many times can run it once per volume and :attr:`Volume.version`. Integer data always
    fits; the values of a Warp array volume are checked on the device.
    """
    values = volume.values
    if volume.sparse:  # a NanoVDB float grid: float32 values
        return
    if is_device_array(values) or not np.issubdtype(values.dtype, np.floating) or not values.size:
        return
    if float(np.max(np.abs(values))) > _F32_MAX:
        _f32_finite(values, "Volume.values")


def check_precision(scene: Scene, precision: str, *, check_values: bool = True) -> None:
    """Refuse a scene that ``precision`` cannot represent (rendering model §8): an InputError naming the field.

    float64 holds every valid scene. float32 cannot hold values beyond +-3.4e38, and rounding to it
    can merge grid coordinates or transfer-function knots that are distinct in float64 (a silently
    different image, or 0/0 in a cell of zero width). A shininess or spot focus that underflows to 0
    would turn ``max(x, 0)^n`` into ``0^0 = 1``. Values of a Warp array volume are checked on the device.
    ``check_values=False`` skips the O(n) scan of the volume's values (:func:`check_values_float32`),
    for a caller that knows it already passed for this volume and version; everything else is O(grid + knots).
    """
    _choice(precision, "precision", PRECISIONS)
    if precision == "float64":
        return
    vol, tf, mat, cam = scene.volume, scene.transfer, scene.material, scene.camera
    if check_values:
        check_values_float32(vol)
    grid = type(vol.grid).__name__
    for axis, coords in zip("xyz", vol.axes()):
        if grid == "RectilinearGrid":
            _f32_increasing(coords, f"{grid}.{axis}")
        else:
            _f32_increasing(coords, f"{grid} axis {axis}", "Volume.grid")
    m = vol.world_from_grid
    _f32_finite(m, "Volume.world_from_grid")
    _f32_finite(np.linalg.inv(m), "Volume.world_from_grid (its inverse)", "Volume.world_from_grid")
    _f32_increasing(tf.color_positions, "TransferFunction.color_positions")
    _f32_increasing(tf.opacity_positions, "TransferFunction.opacity_positions")
    _f32_finite(tf.colors, "TransferFunction.colors")
    for name in ("ka", "kd", "ks", "shininess"):
        _f32_finite(getattr(mat, name), f"Material.{name}")
    if mat.shininess > 0.0 and np.float32(mat.shininess) == 0.0:
        raise InputError(f"Material.shininess: {mat.shininess!r} underflows to 0 in float32, where 0^0 = 1 "
                         f"changes the specular term; use 0 or render with precision='float64'",
                         field="Material.shininess")
    _f32_finite(cam.world_from_camera, "Camera.world_from_camera")
    _check_effects_float32(scene, check_values)
    for i, light in enumerate(scene.lights):
        kind, path = f"Scene.lights[{i}] ({type(light).__name__})", f"Scene.lights[{i}]"
        _f32_finite(light.strength, f"{kind} color * intensity", f"{path}.intensity")
        if isinstance(light, PointLight):
            _f32_finite(light.position, f"{kind}.position", f"{path}.position")
            _f32_finite(light.radius, f"{kind}.radius", f"{path}.radius")
        if isinstance(light, SpotLight):
            _f32_finite(light.focus, f"{kind}.focus", f"{path}.focus")
            if light.focus > 0.0 and np.float32(light.focus) == 0.0:
                raise InputError(f"{kind}.focus: {light.focus!r} underflows to 0 in float32, where 0^0 = 1 "
                                 f"changes the focus term; use 0 or render with precision='float64'",
                                 field=f"{path}.focus")


def _check_effects_float32(scene: Scene, check_values: bool) -> None:
    """float32 checks of the effects beyond the paper (SPEC 11.4-11.7)."""
    tf = scene.transfer
    if tf.has_gradient_opacity:
        _f32_increasing(tf.gradient_opacity_positions, "TransferFunction.gradient_opacity_positions")
    if scene.camera.clipping_planes:
        _f32_finite(scene.camera.clipping_planes, "Camera.clipping_planes")
    if scene.crop_box is not None:
        box = np.array(scene.crop_box)
        for axis in range(3):
            _f32_increasing(box[:, axis], "Scene.crop_box")
    if scene.color_volume is not None and check_values:
        values = scene.color_volume.values
        if not is_device_array(values) and np.issubdtype(values.dtype, np.floating) and values.size:
            if float(np.max(np.abs(values))) > _F32_MAX:
                _f32_finite(values, "Scene.color_volume values", "Scene.color_volume")
