"""NIfTI-1/2 scans (``.nii``, ``.nii.gz``) through nibabel, as a :class:`vrwarp.Volume` placed by the
image's affine. nibabel is imported inside the functions: ``pip install "vrwarp[medical]"``.

Placement: the affine ``A`` maps a voxel index ``(i, j, k)`` to world millimetres. Its column
lengths (the voxel sizes) become the grid spacing and the rest, a rotation (or reflection) and the
translation, becomes ``world_from_grid``: ``world_from_grid @ (i*dx, j*dy, k*dz, 1) = A @ (i, j,
k, 1)``. So the local unit is the millimetre, the default opacity unit distance (the smallest
spacing) is the smallest voxel size, and ``s = |det|^(1/3)`` is 1 for any oblique scan (rendering
model §4's opacity correction is exact; only a sheared affine, rare, makes it approximate).
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np

from ...errors import InputError
from ...scene import UniformGrid, Volume
from ._args import _index
from ._files import _err, memory_budget, regular_file
from ._grid import _volume

EXTRA_HINT = 'pip install "vrwarp[medical]"'


def read_nifti(path, time: int | None = None, *, nonfinite=None) -> Volume:
    """The Volume of a NIfTI image: values scaled by ``scl_slope``/``scl_inter`` when the header sets
    them (else the stored type is kept), placed by the image's affine (module docstring).

    A 4-D image is a series of volumes: ``time`` picks one (0-based); None takes volume 0, with a
    warning when there are more.
    """
    p = Path(path)
    img = _load(p)
    shape = tuple(int(n) for n in img.shape)
    index = _volume_index(p, shape, time)
    _check_budget(p, img, shape)
    values = np.asanyarray(img.dataobj[index])  # nibabel's proxy reads this volume only, scaled
    grid, world_from_grid = _placement(p, img.affine)
    return _volume(p, values, grid, world_from_grid, nonfinite=nonfinite, attrs=_attrs(img, shape, index))


def _load(p: Path):
    try:
        import nibabel
    except ImportError:
        raise InputError(f"{p}: reading NIfTI needs the nibabel package: {EXTRA_HINT}") from None
    regular_file(p)
    try:
        img = nibabel.load(p)
    except (nibabel.filebasedimages.ImageFileError, OSError, ValueError, EOFError) as exc:
        raise _err(p, f"cannot read as NIfTI: {_first_line(exc)}") from None
    if not hasattr(img, "affine") or not hasattr(img, "dataobj"):
        raise _err(p, f"is a {type(img).__name__}, not a NIfTI image")
    return img


def _first_line(exc) -> str:
    lines = [s.strip() for s in str(exc).splitlines() if s.strip()]
    return lines[0][:300] if lines else type(exc).__name__


def _volume_index(p: Path, shape, time) -> tuple:
    """The index of one 3-D volume in an image of ``shape`` (3-D, or 4-D: a series; 5-D: components)."""
    if len(shape) < 3 or shape[2] < 2:
        raise _err(p, f"is a 2-D image (shape {shape}); a volume needs 3 axes of at least 2 voxels")
    if any(n != 1 for n in shape[4:]):
        raise _err(p, f"holds {math.prod(shape[4:])} values per voxel (shape {shape}: a vector or tensor image); "
                      f"vrwarp renders scalars")
    steps = shape[3] if len(shape) > 3 else 1
    if time is None:
        if steps > 1:
            warnings.warn(f"{p}: a 4-D image of {steps} volumes; showing volume 0 (time= or --time picks another)",
                          UserWarning, stacklevel=3)
        i = 0
    else:
        try:
            i = _index(time, steps, "time", f"the image holds {steps} volume{'s' if steps != 1 else ''}")
        except InputError as exc:
            raise _err(p, str(exc)) from None
    return (slice(None),) * 3 + ((i,) if len(shape) > 3 else ()) + (0,) * max(len(shape) - 4, 0)


def _check_budget(p: Path, img, shape) -> None:
    slope, inter = getattr(img.dataobj, "slope", 1.0), getattr(img.dataobj, "inter", 0.0)
    scaled = slope != 1 or inter != 0
    itemsize = 8 if scaled else np.dtype(img.get_data_dtype()).itemsize  # scaled data comes back float64
    need = math.prod(shape[:3]) * itemsize
    budget = memory_budget()
    if need > budget:
        raise _err(p, f"one {' x '.join(map(str, shape[:3]))} volume is {need / 2**30:.2f} GiB, more than the "
                      f"{budget / 2**30:.2f} GiB this process can use")


def _placement(p: Path, affine) -> tuple[UniformGrid, np.ndarray]:
    """Voxel sizes as the grid spacing, the affine's rotation and translation as world_from_grid."""
    a = np.asarray(affine, dtype=np.float64)
    if a.shape != (4, 4) or not np.all(np.isfinite(a)):
        raise _err(p, f"the image's affine is not a finite 4x4 matrix: {a.tolist()}")
    zooms = np.linalg.norm(a[:3, :3], axis=0)  # column a: the world step of index axis a (mm)
    if not np.all(zooms > 0):
        raise _err(p, f"the image's affine has a zero column (voxel sizes {zooms.tolist()}): it places no volume")
    world_from_grid = np.eye(4)
    world_from_grid[:3, :3] = a[:3, :3] / zooms
    world_from_grid[:3, 3] = a[:3, 3]
    return UniformGrid(origin=(0.0, 0.0, 0.0), spacing=tuple(zooms.tolist())), world_from_grid


def _attrs(img, shape, index) -> tuple[tuple[str, str], ...]:
    """What the header says besides the data: units, where the affine came from, scaling, description."""
    h = img.header
    out = []
    space, t = h.get_xyzt_units() if hasattr(h, "get_xyzt_units") else ("unknown", "unknown")
    if space != "unknown":
        out += [(f"{axis}.units", space) for axis in "xyz"]
    for code in ("sform_code", "qform_code"):
        if code in h and int(h[code]) > 0:
            out.append(("affine", f"{code[:5]} ({h.get_value_label(code)})"))
            break
    slope, inter = getattr(img.dataobj, "slope", 1.0), getattr(img.dataobj, "inter", 0.0)
    if slope != 1 or inter != 0:
        out.append(("scaling", f"value = {slope:g} * stored + {inter:g} (scl_slope, scl_inter)"))
    if len(shape) > 3:
        out.append(("volume", f"{index[3]} of {shape[3]}"))
        if t != "unknown":
            out.append(("t.units", t))
    descrip = h["descrip"].item() if "descrip" in h else b""
    descrip = descrip.decode("latin-1", "replace").strip("\x00 ") if isinstance(descrip, bytes) else str(descrip)
    if descrip:
        out.append(("description", descrip))
    return tuple(out)
