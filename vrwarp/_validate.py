"""Argument checks shared by :mod:`vrwarp.scene` and :mod:`vrwarp.settings` (below both; imports only errors).

Each takes the argument's path ``name`` (``"Camera.focal_length"``) and raises an
:class:`~vrwarp.errors.InputError` whose message starts with it and whose ``field`` is it.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import InputError


def vec(value, n: int, name: str, *, nonnegative: bool = False) -> tuple[float, ...]:
    """A tuple of n finite floats, or an InputError naming the argument."""
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: expected {n} numbers, got {value!r}", field=name) from exc
    if arr.size != n:
        raise InputError(f"{name}: expected {n} numbers, got {arr.size}", field=name)
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name}: values must be finite, got {tuple(arr.tolist())}", field=name)
    if nonnegative and np.any(arr < 0):
        raise InputError(f"{name}: values must be >= 0, got {tuple(arr.tolist())}", field=name)
    return tuple(float(v) for v in arr)


def scalar(value, name: str, *, minimum: float | None = None, maximum: float | None = None,
           positive: bool = False) -> float:
    """A finite float within the bounds, or an InputError naming the argument."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: expected a number, got {value!r}", field=name) from exc
    if not math.isfinite(v):
        raise InputError(f"{name}: must be finite, got {v}", field=name)
    if positive and not v > 0:
        raise InputError(f"{name}: must be > 0, got {v}", field=name)
    if minimum is not None and v < minimum:
        raise InputError(f"{name}: must be >= {minimum}, got {v}", field=name)
    if maximum is not None and v > maximum:
        raise InputError(f"{name}: must be <= {maximum}, got {v}", field=name)
    return v


def choice(value, name: str, options: tuple[str, ...]) -> str:
    """One of ``options`` (strings), or an InputError listing them."""
    if not isinstance(value, str) or value not in options:
        raise InputError(f"{name}: expected one of {', '.join(options)}; got {value!r}", field=name)
    return value


def affine(matrix, name: str) -> np.ndarray:
    """A read-only 4x4 float64 affine, invertible matrix."""
    try:
        m = np.array(matrix, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: expected a 4x4 matrix", field=name) from exc
    if m.shape != (4, 4):
        raise InputError(f"{name}: expected a 4x4 matrix, got shape {m.shape}", field=name)
    if not np.all(np.isfinite(m)):
        raise InputError(f"{name}: matrix entries must be finite", field=name)
    if not np.array_equal(m[3], [0.0, 0.0, 0.0, 1.0]):
        raise InputError(f"{name}: must be affine (last row 0, 0, 0, 1), got last row {m[3].tolist()}", field=name)
    lin = m[:3, :3]
    det = float(np.linalg.det(lin))
    # Relative test: a 1e-6 uniform scale is fine, a rank-deficient matrix is not.
    if det == 0.0 or not math.isfinite(det) or np.linalg.cond(lin) > 1e12:
        raise InputError(f"{name}: linear part is singular (det = {det:g})", field=name)
    m.setflags(write=False)
    return m


def increasing(coords, name: str) -> np.ndarray:
    """A read-only float64 array of at least 2 finite, strictly increasing coordinates."""
    try:
        a = np.array(coords, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: expected a list of numbers", field=name) from exc
    if a.size < 2:
        raise InputError(f"{name}: needs at least 2 node coordinates, got {a.size}", field=name)
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name}: coordinates must be finite", field=name)
    bad = np.nonzero(np.diff(a) <= 0)[0]
    if bad.size:
        i = int(bad[0])
        raise InputError(f"{name}: coordinates must be strictly increasing; "
                         f"{name}[{i}] = {float(a[i])!r} >= {name}[{i + 1}] = {float(a[i + 1])!r}", field=name)
    a.setflags(write=False)
    return a


def positive_int(value, name: str, *, optional: bool = False) -> int | None:
    """A positive int (not a bool); None passes when ``optional``."""
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        what = "a positive integer or None" if optional else "a positive integer"
        raise InputError(f"{name}: expected {what}, got {value!r}", field=name)
    return int(value)


def flag(value, name: str) -> bool:
    """True or False (a NumPy bool too; not 0/1), or an InputError naming the argument."""
    if not isinstance(value, (bool, np.bool_)):
        raise InputError(f"{name}: expected True or False, got {value!r}", field=name)
    return bool(value)
