"""NIfTI scans through nibabel: the affine (oblique, anisotropic) becomes grid spacing + world_from_grid
exactly, values and scaling, 4-D series, the errors that name the file, --save-usd, a render."""

from __future__ import annotations

import sys
import warnings

import numpy as np
import pytest

import vrwarp as vr
from vrwarp.errors import InputError
from vrwarp.readers import format_for, read_nifti, read_volume

nib = pytest.importorskip("nibabel")

SHAPE = (6, 7, 8)
ZOOMS = (0.8, 0.9, 2.5)  # mm: anisotropic, as most clinical scans
# world_from_grid @ (i*dx, j*dy, k*dz, 1) and affine @ (i, j, k, 1) differ only by the rounding of
# dividing a column by its norm and multiplying back: a few ulps of the coordinates (~100 mm)
AFFINE_RTOL = 1e-12
# the file stores the affine as float32 (sform): against the float64 matrix we wrote, float32 rounding
FLOAT32_RTOL = 1e-6
SROW_X_OFFSET = 280  # NIfTI-1 header: byte offset of srow_x, the sform's first row (4 float32)


def _oblique_affine() -> np.ndarray:
    """Rotated 20 deg about z and 10 deg about x, anisotropic voxels, a translation."""
    a, b = np.radians(20.0), np.radians(10.0)
    rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, np.cos(b), -np.sin(b)], [0, np.sin(b), np.cos(b)]])
    m = np.eye(4)
    m[:3, :3] = rz @ rx @ np.diag(ZOOMS)
    m[:3, 3] = (-90.0, 12.5, 40.0)
    return m


def _write(path, data, affine=None, slope=None):
    img = nib.Nifti1Image(data, _oblique_affine() if affine is None else affine)
    img.header.set_xyzt_units("mm", "sec")
    if slope is not None:
        img.header.set_slope_inter(*slope)
    nib.save(img, path)
    return path


def _data(shape=SHAPE, dtype=np.int16):
    return (np.random.default_rng(19).random(shape) * 1000).astype(dtype)


def test_oblique_affine_places_every_voxel(tmp_path):
    path = _write(tmp_path / "head.nii.gz", _data())
    assert format_for(path) == "nifti" and format_for("t1.nii") == "nifti"
    vol = read_volume(path)
    affine = nib.load(path).affine
    i, j, k = (g.reshape(-1) for g in np.meshgrid(*(np.arange(n) for n in SHAPE), indexing="ij"))
    local = np.stack([c[idx] for c, idx in zip(vol.axes(), (i, j, k))] + [np.ones(i.size)])  # grid nodes
    expected = affine @ np.stack([i, j, k, np.ones(i.size)])
    np.testing.assert_allclose(vol.world_from_grid @ local, expected, rtol=AFFINE_RTOL, atol=AFFINE_RTOL * 100)
    np.testing.assert_allclose(affine, _oblique_affine(), rtol=FLOAT32_RTOL, atol=FLOAT32_RTOL * 100)
    # the zooms are the spacing (L_ref = the smallest voxel, mm) and the rest is a rotation: s = 1
    np.testing.assert_allclose(vol.grid.spacing, ZOOMS, rtol=FLOAT32_RTOL)
    assert vol.world_scale() == pytest.approx(1.0, rel=FLOAT32_RTOL)
    assert vol.smallest_spacing() == pytest.approx(min(ZOOMS), rel=FLOAT32_RTOL)


def test_values_keep_their_type_or_are_scaled(tmp_path):
    data = _data()
    vol = read_nifti(_write(tmp_path / "raw.nii", data))
    assert vol.values.dtype == np.int16
    np.testing.assert_array_equal(vol.values, data)
    vol = read_nifti(_write(tmp_path / "scaled.nii", data, slope=(0.5, -20.0)))
    np.testing.assert_allclose(vol.values, data * 0.5 - 20.0, rtol=0, atol=0)
    attrs = dict(vol.attrs)
    assert attrs["x.units"] == "mm" and "0.5 * stored + -20" in attrs["scaling"]


def test_four_d_series(tmp_path):
    data = _data(SHAPE + (3,), np.float32)
    path = _write(tmp_path / "fmri.nii.gz", data)
    with pytest.warns(UserWarning, match="3 volumes; showing volume 0"):
        vol = read_nifti(path)
    np.testing.assert_array_equal(vol.values, data[..., 0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a chosen volume warns about nothing
        vol = read_volume(path, time=2)
    np.testing.assert_array_equal(vol.values, data[..., 2])
    assert dict(vol.attrs)["volume"] == "2 of 3"
    with pytest.raises(InputError, match=r"fmri.nii.gz: time=3: expected an index 0\.\.2"):
        read_nifti(path, time=3)


@pytest.mark.parametrize("shape, words", [
    ((6, 7), "2-D image"),
    ((6, 7, 1), "2-D image"),
    ((6, 7, 8, 1, 3), "3 values per voxel"),
])
def test_bad_shapes_name_the_file(tmp_path, shape, words):
    path = _write(tmp_path / "bad.nii", _data(shape, np.float32))
    with pytest.raises(InputError, match=words) as info:
        read_nifti(path)
    assert "bad.nii" in str(info.value)


def test_bad_files_and_arguments(tmp_path, monkeypatch):
    path = _write(tmp_path / "ok.nii", _data())
    with pytest.raises(InputError, match=r"ok.nii: time=1: expected an index 0\.\.0 \(the image holds 1 volume\)"):
        read_nifti(path, time=1)
    junk = tmp_path / "junk.nii"
    junk.write_bytes(b"\x00" * 400)
    with pytest.raises(InputError, match="junk.nii: cannot read as NIfTI"):
        read_nifti(junk)
    zero = _write(tmp_path / "zero.nii", _data(), affine=np.diag(ZOOMS + (1.0,)))
    with open(zero, "r+b") as f:  # nibabel writes no singular affine: zero the sform's first row by hand
        f.seek(SROW_X_OFFSET)
        f.write(np.zeros(4, dtype="<f4").tobytes())
    with pytest.raises(InputError, match="zero.nii: .*zero column"):
        read_nifti(zero)
    monkeypatch.setitem(sys.modules, "nibabel", None)
    with pytest.raises(InputError, match=r'pip install "vrwarp\[medical\]"'):
        read_nifti(path)


def test_save_usd_keeps_the_placement(tmp_path):
    pytest.importorskip("pxr")
    from vrwarp.usd.write import FieldFile, write_scene

    path = _write(tmp_path / "head.nii.gz", _data())
    vol = read_nifti(path)
    stage = write_scene(tmp_path / "scene.usda", vr.default_scene(vol), vr.RenderSettings(width=16, height=16),
                        source=FieldFile(path, "nifti"))
    assert 'vrwarp:fileFormat = "nifti"' in stage.read_text()
    back, _ = vr.load_usd(stage)
    np.testing.assert_array_equal(back.volume.values, vol.values)
    np.testing.assert_allclose(back.volume.world_from_grid, vol.world_from_grid, rtol=AFFINE_RTOL, atol=AFFINE_RTOL)


def test_render_smoke(tmp_path):
    vol = read_nifti(_write(tmp_path / "head.nii.gz", _data()))
    image = vr.render(vr.default_scene(vol), vr.RenderSettings(width=16, height=16))
    assert image.shape == (16, 16, 4) and np.all(np.isfinite(image)) and image[..., 3].max() > 0
