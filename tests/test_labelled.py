"""Labelled files through xarray: ``Volume.from_xarray`` (coordinates -> grid, dims order, selection,
laziness, attributes), ``read_xarray`` on NetCDF-4 (h5netcdf) and Zarr, the errors that name the
variable or dimension, the quick look's --var/--time, and --save-usd reading the file in place."""

from __future__ import annotations

import sys
import warnings

import numpy as np
import pytest

import vrwarp as vr
from vrwarp.errors import InputError
from vrwarp.readers import format_for, read_volume, read_xarray
from vrwarp.scene import UNIFORM_TOLERANCE

xr = pytest.importorskip("xarray")
pytest.importorskip("dask")

NX, NY, NZ, NT = 6, 5, 4, 3
# float32 coordinates (what NetCDF files store) round a linspace to ~1e-7 of its extent: a grid built
# from them matches the float64 linspace to this relative tolerance
COORD_RTOL = 1e-6


def _data(nt=NT):
    """values[t, k, j, i] at (x_i, y_j, z_k): the CF order (time, z, y, x)."""
    rng = np.random.default_rng(19)
    return rng.random((nt, NZ, NY, NX), dtype=np.float32)


def _dataset(y=None):
    x = np.linspace(-1.0, 1.0, NX).astype(np.float32)
    y = np.linspace(0.0, 2.0, NY) if y is None else np.asarray(y, dtype=np.float64)
    ds = xr.Dataset(
        {"rho": (("time", "z", "y", "x"), _data(), {"units": "kg m-3", "long_name": "density"}),
         "mask": (("y", "x"), np.ones((NY, NX), dtype=np.int8))},
        coords={"x": ("x", x, {"units": "m"}), "y": ("y", y, {"units": "m"}), "time": np.arange(NT) * 0.5})
    return ds


@pytest.fixture
def netcdf(tmp_path):
    pytest.importorskip("h5netcdf")
    pytest.importorskip("h5py")  # recent h5netcdf leaves its HDF5 backend to an extra
    path = tmp_path / "run.nc"
    _dataset().to_netcdf(path, engine="h5netcdf")
    return path


@pytest.fixture
def zarr_store(tmp_path):
    pytest.importorskip("zarr")
    path = tmp_path / "run.zarr"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # zarr 3: consolidated metadata "not part of the v3 spec"
        _dataset(y=[0.0, 0.5, 1.5, 3.0, 5.0]).to_zarr(path, mode="w")
    return path


# ----------------------------------------------------------------------------- from_xarray


def test_uniform_coordinates_give_a_uniform_grid():
    da = _dataset()["rho"].isel(time=1)
    vol = vr.Volume.from_xarray(da)
    assert isinstance(vol.grid, vr.UniformGrid)
    np.testing.assert_allclose(vol.grid.origin, (-1.0, 0.0, 0.0), rtol=COORD_RTOL, atol=COORD_RTOL)
    np.testing.assert_allclose(vol.grid.spacing, (2.0 / (NX - 1), 2.0 / (NY - 1), 1.0), rtol=COORD_RTOL)
    np.testing.assert_array_equal(vol.values, _data()[1].transpose(2, 1, 0))


def test_uneven_coordinates_give_a_rectilinear_grid():
    y = [0.0, 0.5, 1.5, 3.0, 5.0]
    vol = vr.Volume.from_xarray(_dataset(y=y)["rho"].isel(time=0))
    assert isinstance(vol.grid, vr.RectilinearGrid)
    np.testing.assert_array_equal(vol.grid.y, y)
    np.testing.assert_array_equal(vol.grid.z, np.arange(NZ))  # no coordinate: index coordinates


@pytest.mark.parametrize("deviation, uniform", [(0.5, True), (2.0, False)])
def test_the_uniform_tolerance(deviation, uniform):
    """A node off the even fit by less than UNIFORM_TOLERANCE of a spacing is uniform; more is kept exactly."""
    y = np.linspace(0.0, 2.0, NY)
    y[2] += deviation * UNIFORM_TOLERANCE * (y[1] - y[0])
    vol = vr.Volume.from_xarray(_dataset(y=y)["rho"].isel(time=0))
    assert isinstance(vol.grid, vr.UniformGrid) is uniform


def test_dims_order_transposes():
    """A (z, y, x) array read with dims=("x", "y", "z") is values[i, j, k]; other names map as told."""
    a = _data()[0]
    da = xr.DataArray(a, dims=("z", "y", "x"), name="f")
    np.testing.assert_array_equal(vr.Volume.from_xarray(da, dims=("x", "y", "z")).values, a.transpose(2, 1, 0))
    da = xr.DataArray(a, dims=("lev", "lat", "lon"), name="f")
    vol = vr.Volume.from_xarray(da, dims=("lat", "lon", "lev"))
    np.testing.assert_array_equal(vol.values, a.transpose(1, 2, 0))
    assert ("x.dim", "lat") in vol.attrs and ("z.dim", "lev") in vol.attrs


def test_a_decreasing_coordinate_is_reversed_with_its_data():
    a = _data()[0]
    lat = np.linspace(80.0, -80.0, NY)  # north to south, as many files store latitude
    da = xr.DataArray(a, dims=("z", "lat", "x"), coords={"lat": lat}, name="f")
    vol = vr.Volume.from_xarray(da, dims=("x", "lat", "z"))
    np.testing.assert_allclose(vol.axes()[1], lat[::-1])
    np.testing.assert_array_equal(vol.values, a[:, ::-1, :].transpose(2, 1, 0))


def test_size_one_dims_are_squeezed_and_attributes_kept():
    da = _dataset()["rho"].isel(time=slice(2, 3))  # time of size 1: squeezed, its value kept
    vol = vr.Volume.from_xarray(da)
    attrs = dict(vol.attrs)
    assert attrs["variable"] == "rho" and attrs["units"] == "kg m-3" and attrs["long_name"] == "density"
    assert attrs["x.units"] == "m" and attrs["y.units"] == "m"
    np.testing.assert_array_equal(vol.values, _data()[2].transpose(2, 1, 0))


class _Recording:
    """An array-like that records which time steps were read (the laziness check)."""

    def __init__(self, data):
        self.data, self.shape, self.dtype, self.ndim = data, data.shape, data.dtype, data.ndim
        self.steps_read: set[int] = set()

    def __getitem__(self, key):
        out = self.data[key]
        if out.size:  # dask probes with empty slices for the array's meta
            self.steps_read.update(np.arange(self.shape[0])[key[0]].reshape(-1).tolist())
        return out


def _lazy_rho():
    import dask.array as dsa

    rec = _Recording(_data(nt=8))
    lazy = dsa.from_array(rec, chunks=(1, NZ, NY, NX))
    return rec, xr.DataArray(lazy, dims=("time", "z", "y", "x"), name="rho")


def test_time_selection_on_dask_reads_one_step():
    rec, da = _lazy_rho()
    vol = vr.Volume.from_xarray(da.isel(time=3))
    np.testing.assert_array_equal(vol.values, rec.data[3].transpose(2, 1, 0))
    assert rec.steps_read == {3}


def test_read_xarray_loads_only_the_selected_step(monkeypatch, netcdf):
    rec, da = _lazy_rho()
    monkeypatch.setattr(xr, "open_dataset", lambda *a, **k: xr.Dataset({"rho": da}))
    vol = read_xarray(netcdf, time=5)
    np.testing.assert_array_equal(vol.values, rec.data[5].transpose(2, 1, 0))
    assert rec.steps_read == {5}


# ----------------------------------------------------------------------------- files


def test_netcdf_time_step(netcdf):
    assert format_for(netcdf) == "netcdf" and format_for("a/b.nc4") == "netcdf" and format_for("c.h5") == "netcdf"
    vol = read_volume(netcdf, time=2)
    np.testing.assert_array_equal(vol.values, _data()[2].transpose(2, 1, 0))
    assert isinstance(vol.grid, vr.UniformGrid)
    attrs = dict(vol.attrs)
    assert attrs["units"] == "kg m-3" and attrs["x.units"] == "m" and attrs["time"] == "1.0"


def test_zarr_store(zarr_store):
    assert format_for(zarr_store) == "zarr"
    vol = read_volume(zarr_store, var="rho", time=1)
    np.testing.assert_array_equal(vol.values, _data()[1].transpose(2, 1, 0))
    assert isinstance(vol.grid, vr.RectilinearGrid)
    assert dict(vol.attrs)["long_name"] == "density"


def test_default_dims_follow_the_cf_order(tmp_path):
    """Without x/y/z dims, the last three non-time dims reversed: (time, lev, lat, lon) -> x = lon."""
    pytest.importorskip("h5py")
    a = _data()
    path = tmp_path / "atm.nc"
    xr.Dataset({"T": (("time", "lev", "lat", "lon"), a)}).to_netcdf(path, engine="h5netcdf")
    vol = read_xarray(path, time=0)
    np.testing.assert_array_equal(vol.values, a[0].transpose(2, 1, 0))
    assert ("x.dim", "lon") in vol.attrs


# ----------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("make, words", [
    (lambda: (xr.DataArray(np.zeros((3, 4, 5)), dims=("z", "y", "x"), name="f"), ("x", "y", "w")), ("'w'", "'f'")),
    (lambda: (xr.DataArray(np.zeros((4, 5)), dims=("y", "x"), name="f"), ("x", "y", "z")), ("'f'", "2-D")),
    (lambda: (xr.DataArray(np.zeros((3, 4, 5)), dims=("z", "y", "x"), coords={"y": [0.0, 2.0, 1.0, 3.0]},
                           name="f"), ("x", "y", "z")), ("'y'", "monotonic")),
    (lambda: (xr.DataArray(np.zeros((3, 4, 5)), dims=("z", "y", "x"),
                           coords={"x": [0.0, 1.0, np.nan, 3.0, 4.0]}, name="f"), ("x", "y", "z")), ("'x'", "NaN")),
    (lambda: (xr.DataArray(np.full((3, 4, 5), "a"), dims=("z", "y", "x"), name="label"), ("x", "y", "z")),
     ("'label'", "numeric")),
    (lambda: (_dataset()["rho"], ("x", "y", "z")), ("'rho'", "'time'", "--time")),
    (lambda: (np.zeros((3, 4, 5)), ("x", "y", "z")), ("DataArray",)),
    (lambda: (xr.DataArray(np.zeros((3, 4, 5)), dims=("z", "y", "x")), ("x", "x", "z")), ("3 distinct",)),
])
def test_bad_arrays_name_the_problem(make, words):
    data, dims = make()
    with pytest.raises(InputError) as info:
        vr.Volume.from_xarray(data, dims=dims)
    for w in words:
        assert w in str(info.value), (w, str(info.value))


def test_bad_file_selections_name_the_problem(netcdf, tmp_path):
    with pytest.raises(InputError, match=r"no variable 'nope' \(variables: rho\(time, z, y, x\), mask\(y, x\)\)"):
        read_xarray(netcdf, var="nope")
    with pytest.raises(InputError, match=r"time=3: expected an index 0\.\.2 .*3 steps along 'time'"):
        read_xarray(netcdf, time=3)
    with pytest.raises(InputError, match="'time'.*--time"):
        read_xarray(netcdf)
    with pytest.raises(InputError, match="'mask' has no time dimension"):
        read_xarray(netcdf, var="mask", time=0)
    with pytest.raises(InputError, match="'mask' is 2-D"):
        read_xarray(netcdf, var="mask")
    two = tmp_path / "two.nc"
    xr.Dataset({"a": (("z", "y", "x"), np.zeros((2, 3, 4))), "b": (("z", "y", "x"), np.ones((2, 3, 4)))}).to_netcdf(
        two, engine="h5netcdf")
    with pytest.raises(InputError, match=r"2 variables of 3 or more dimensions \(a, b\).*--var"):
        read_xarray(two)
    junk = tmp_path / "junk.nc"
    junk.write_bytes(b"not a netcdf file at all")
    with pytest.raises(InputError, match="junk.nc: neither NetCDF-4/HDF5 nor NetCDF-3"):
        read_xarray(junk)


def test_a_missing_package_names_the_extra(monkeypatch, netcdf):
    monkeypatch.setitem(sys.modules, "xarray", None)  # import xarray now raises ImportError
    with pytest.raises(InputError, match=r'pip install "vrwarp\[xarray\]"'):
        read_xarray(netcdf, time=0)


# ----------------------------------------------------------------------------- Volume, CLI, USD, render


def test_volume_identity_and_version_are_unchanged():
    a = np.zeros((2, 3, 4))
    v, w = vr.Volume(a), vr.Volume(a, attrs={"units": "K"})
    assert v.attrs == () and w.attrs == (("units", "K"),)
    assert v == v and v != vr.Volume(a) and w != vr.Volume(a, attrs={"units": "K"})  # identity, as before
    assert {v: 1, w: 2}[w] == 2 and v.version == 0 and v.updated().version == 1
    with pytest.raises(InputError, match="Volume.attrs"):
        vr.Volume(a, attrs=[("units",)])


def test_quicklook_flags_and_info(netcdf, tmp_path, capsys):
    from vrwarp.cli import main
    from vrwarp.cli.quicklook import reader_args

    assert reader_args(netcdf, "rho", 1) == {"var": "rho", "time": 1}
    assert reader_args("f.vtk", "density", None) == {"array": "density"}
    with pytest.raises(InputError, match="--var .*no named variables"):
        reader_args("f.npy", "rho", None)
    with pytest.raises(InputError, match="--time .*no time axis"):
        reader_args("f.cube", None, 2)
    assert main(["info", str(netcdf)]) == 0
    out = capsys.readouterr().out
    assert "rho(time: 3, z: 4, y: 5, x: 6) float32 [kg m-3]" in out
    assert "step 0 of 3 along time" in out and "units = kg m-3" in out and "x.units = m" in out


def test_save_usd_reads_the_file_in_place(netcdf, tmp_path):
    pytest.importorskip("pxr")
    from vrwarp.usd.write import FieldFile, write_scene

    vol = read_xarray(netcdf, time=2)
    scene = vr.default_scene(vol)
    stage = write_scene(tmp_path / "out" / "scene.usda", scene, vr.RenderSettings(width=16, height=16),
                        source=FieldFile(netcdf, "netcdf", "rho", 2))
    assert not (tmp_path / "out" / "scene.npy").exists()
    text = stage.read_text()
    assert 'vrwarp:fileFormat = "netcdf"' in text and 'fieldName = "rho"' in text and "vrwarp:timeIndex = 2" in text
    back, _ = vr.load_usd(stage)
    np.testing.assert_array_equal(back.volume.values, vol.values)
    np.testing.assert_allclose(back.volume.grid.spacing, vol.grid.spacing)
    np.testing.assert_array_equal(back.volume.world_from_grid, vol.world_from_grid)
    assert dict(back.volume.attrs)["units"] == "kg m-3"


def test_render_smoke(netcdf):
    vol = read_xarray(netcdf, time=1)
    image = vr.render(vr.default_scene(vol), vr.RenderSettings(width=16, height=16))
    assert image.shape == (16, 16, 4) and np.all(np.isfinite(image)) and image[..., 3].max() > 0
