"""Placing a reader's grid and building its Volume: lattice step vectors -> grid + world_from_grid,
the periodic closing planes, and the Volume whose validation errors name the file."""

from __future__ import annotations

import math

import numpy as np

from ...errors import InputError, SceneFileError
from ...scene import UniformGrid, Volume
from ._files import _err

# Lattice axes whose unit directions have |cos(angle)| below this are orthogonal, and
# directions within it of the x, y, z unit vectors are axis-aligned. Text files print
# 6 decimals, so a rotated orthogonal cell shows ~1e-6; the mildest real skews
# (monoclinic cells a few degrees off 90) are ~1e-2 and above.
AXIS_TOLERANCE = 1e-4


def _lattice_grid(path, where: str, origin, steps, skewed: str):
    """UniformGrid + world_from_grid for nodes at ``origin + i*steps[0] + j*steps[1] + k*steps[2]``.

    Axis-aligned steps (the common case): UniformGrid(origin, |steps|), identity transform.
    Orthogonal but rotated/reflected: grid at the origin with spacing |steps| and a
    rotation in world_from_grid. Non-orthogonal: an error, unless skewed="affine" (the
    shear goes into world_from_grid; geometry is exact, opacity correction uses rendering model §4's
    s = |det|^(1/3), exact only for rotations).
    """
    steps = np.asarray(steps, dtype=np.float64)
    lengths = np.linalg.norm(steps, axis=1)
    for a in range(3):
        if not lengths[a] > 0 or not math.isfinite(lengths[a]):
            raise _err(path, f"{where}: axis {a + 1} step vector {steps[a].tolist()} has zero length")
    dirs = steps / lengths[:, None]
    cos = dirs @ dirs.T
    off = [(a, b) for a, b in ((0, 1), (0, 2), (1, 2)) if abs(cos[a, b]) > AXIS_TOLERANCE]
    if off and skewed != "affine":
        angles = ", ".join(f"axes {a + 1}-{b + 1} at {math.degrees(math.acos(np.clip(cos[a, b], -1, 1))):.4g} deg"
                           for a, b in off)
        raise _err(path, f"{where}: the grid axes are not orthogonal ({angles}); vrwarp grids are "
                         f"rectilinear. Pass skewed='affine' to place the volume with a sheared "
                         f"world_from_grid, or resample the data onto an orthogonal grid")
    origin = tuple(float(v) for v in origin)
    if np.allclose(dirs, np.eye(3), rtol=0.0, atol=AXIS_TOLERANCE):
        return UniformGrid(origin=origin, spacing=tuple(lengths.tolist())), np.eye(4)
    m = np.eye(4)
    m[:3, :3] = dirs.T  # column a = direction of array axis a
    m[:3, 3] = origin
    if abs(np.linalg.det(m[:3, :3])) < 1e-6:
        raise _err(path, f"{where}: the grid axes are (nearly) coplanar")
    return UniformGrid(origin=(0.0, 0.0, 0.0), spacing=tuple(lengths.tolist())), m


def _close_periodic(values: np.ndarray) -> np.ndarray:
    """Append the index-0 plane on every axis: shape (n+1, ...), node n at the cell edge."""
    return np.pad(values, ((0, 1), (0, 1), (0, 1)), mode="wrap")


def _volume(path, values, grid, world=None, nonfinite=None, attrs=()) -> Volume:
    try:
        return Volume(np.ascontiguousarray(values), grid,
                      world_from_grid=np.eye(4) if world is None else world, nonfinite=nonfinite, attrs=attrs)
    except SceneFileError:
        raise
    except InputError as exc:
        raise _err(path, str(exc)) from None
