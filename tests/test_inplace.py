"""Volumes backed by Warp arrays: rendered in place, and re-rendered correctly after in-place changes."""

import numpy as np
import pytest

import vrwarp as vr
import device_helpers  # tests/device_helpers.py


def _scene(values, grid=None):
    grid = grid or vr.UniformGrid(spacing=(0.3, 0.25, 0.2))
    tf = vr.TransferFunction([0.0, 1.0], [[1, 0.5, 0.2], [0.2, 0.5, 1.0]], [0.0, 0.3, 1.0], [0.0, 0.0, 0.7])
    return vr.Scene(volume=vr.Volume(values, grid), transfer=tf, camera=vr.Camera.look_at((4, 3, 5), (0.75, 0.75, 0.7)),
                    lights=[vr.AmbientLight(), vr.DirectionalLight((-1, -1, -1))])


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_warp_array_renders_like_numpy_without_a_copy(wp, precision):
    values = np.random.default_rng(0).random((6, 7, 8)).astype(np.float32)
    arr = wp.array(values, dtype=wp.float32, device="cpu")
    st = vr.RenderSettings(width=20, height=16, precision=precision)
    a = vr.render(_scene(values), st)
    scene = _scene(arr)
    b = vr.render(scene, st)
    assert np.array_equal(a, b)
    if precision == "float32":
        assert device_helpers.device_volume(scene.volume, precision, "cpu", False).values.ptr == arr.ptr, "rendered in place"


def test_updated_recomputes_gradients_and_ranges(wp):
    rng = np.random.default_rng(1)
    values = rng.random((6, 7, 8)).astype(np.float32)
    arr = wp.array(values, dtype=wp.float32, device="cpu")
    scene = _scene(arr)
    st = vr.RenderSettings(width=20, height=16)
    vr.render(scene, st)
    new = (rng.random((6, 7, 8)) ** 3).astype(np.float32)
    arr.assign(new)  # the simulation wrote new data into the same array
    scene.volume.updated()
    assert np.array_equal(vr.render(scene, st), vr.render(_scene(new), st)), "no stale gradient or range"


def test_nonfinite_in_a_warp_array_is_refused_or_replaced(wp):
    values = np.ones((4, 5, 6), dtype=np.float32)
    values[1, 2, 3] = np.inf
    values[2, 0, 0] = np.nan
    with pytest.raises(vr.InputError, match=r"2 non-finite value\(s\).*first at index \[1, 2, 3\]"):
        vr.render(_scene(wp.array(values, dtype=wp.float32)), vr.RenderSettings(width=4, height=4))
    vol = vr.Volume(wp.array(values, dtype=wp.float32), vr.UniformGrid(spacing=(0.3, 0.25, 0.2)), nonfinite=0.0)
    clean = np.where(np.isfinite(values), values, 0.0)
    s = _scene(clean)
    img = vr.render(s.replace(volume=vol), vr.RenderSettings(width=8, height=6))
    assert np.array_equal(img, vr.render(s, vr.RenderSettings(width=8, height=6)))


def test_warp_array_of_integers_is_refused(wp):
    with pytest.raises(vr.InputError, match="float32 or float64"):
        vr.Volume(wp.zeros((3, 3, 3), dtype=wp.int32))
