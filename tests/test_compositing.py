"""Compositing (process 4) through whole renders of a homogeneous box, against closed forms.

An orthographic camera looks straight down -z through a box of constant value,
so every pixel's samples are identical and the front-to-back sums have closed forms.
"""

import warnings

import numpy as np
import pytest

import vrwarp as vr
from vrwarp import PaperClampWarning

# float32 accumulation over <= 64 planes
F32_TOL = 1e-5
F64_TOL = 1e-12


def _box_scene(a, color=(0.8, 0.4, 0.2), depth_nodes=9, unit_distance=None):
    values = np.full((4, 4, depth_nodes), 0.5)
    grid = vr.UniformGrid(origin=(-1.5, -1.5, 0.0), spacing=(1.0, 1.0, 0.5))
    tf = vr.TransferFunction([0.0, 1.0], [color, color], [0.0, 1.0], [a, a], unit_distance=unit_distance)
    depth = (depth_nodes - 1) * 0.5
    cam = vr.Camera.look_at((0.0, 0.0, depth + 5.0), (0.0, 0.0, 0.0), projection="orthographic",
                            horizontal_aperture=20.0, vertical_aperture=20.0)  # a 2x2 window, inside the box
    scene = vr.Scene(volume=vr.Volume(values, grid), transfer=tf, camera=cam, material=vr.Material(shading=False))
    return scene, depth


@pytest.mark.parametrize("precision,tol", [("float64", F64_TOL), ("float32", F32_TOL)])
@pytest.mark.parametrize("planes", [1, 3, 8, 64])
def test_paper_mode_closed_form(planes, precision, tol):
    a = 0.3
    scene, depth = _box_scene(a)
    settings = vr.RenderSettings(width=3, height=2, samples_per_ray=planes, compositing="paper",
                                 precision=precision, early_termination=0.0)
    l_ref = 0.5  # smallest spacing
    ratio = (depth / planes) / l_ref
    t, c = 1.0, 0.0
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        img = vr.render(scene, settings)
    for _ in range(planes):
        c += a * t
        t = min(t, t * (1 - a) * ratio)
    np.testing.assert_allclose(img[..., 3], 1 - t, atol=tol, err_msg="paper alpha")
    np.testing.assert_allclose(img[..., :3], np.broadcast_to(np.array([0.8, 0.4, 0.2]) * c, img[..., :3].shape),
                               atol=tol * max(1, c), err_msg="paper colour")
    clamped = (1 - a) * ratio > 1
    got = [w for w in caught if issubclass(w.category, PaperClampWarning)]
    assert len(got) == (1 if clamped else 0), "the clamp is reported exactly once per render call"


def test_paper_clamp_reported_once_per_call():
    scene, _ = _box_scene(0.1)
    settings = vr.RenderSettings(width=4, height=4, samples_per_ray=2, compositing="paper")
    for _ in range(2):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("default")
            vr.render(scene, settings)
        assert sum(issubclass(w.category, PaperClampWarning) for w in caught) == 1


@pytest.mark.parametrize("eps_t", [0.0, 1e-4, 0.05])
def test_early_termination_keeps_transmittance_and_bounds_the_error(eps_t):
    a = 0.6
    scene, depth = _box_scene(a, depth_nodes=33)
    full = vr.render(scene, vr.RenderSettings(width=2, height=2, samples_per_ray=64, precision="float64",
                                              early_termination=0.0))
    cut = vr.render(scene, vr.RenderSettings(width=2, height=2, samples_per_ray=64, precision="float64",
                                             early_termination=eps_t))
    ratio = (depth / 64) / 0.5
    big_a = (1 - a) ** ratio
    t = 1.0
    while t >= eps_t and eps_t > 0:
        t *= big_a
    if eps_t > 0:
        np.testing.assert_allclose(cut[..., 3], 1 - t, atol=F64_TOL, err_msg="a terminated ray keeps its T")
    # the colour error is bounded by eps_T times the largest shaded radiance (0.8 here), alpha's by eps_T
    assert np.max(np.abs(cut - full)[..., :3]) <= eps_t * 0.8 + F64_TOL
    assert np.max(np.abs(cut - full)[..., 3]) <= eps_t + F64_TOL


def test_background_and_exposure():
    scene, depth = _box_scene(0.2)
    cam = scene.camera
    scene = scene.replace(camera=vr.Camera(cam.world_from_camera, projection="orthographic", horizontal_aperture=20.0,
                                           vertical_aperture=20.0, exposure_scale=2.0))
    bg = (0.1, 0.2, 0.3)
    img = vr.render(scene, vr.RenderSettings(width=2, height=2, samples_per_ray=4, precision="float64",
                                             background=bg, early_termination=0.0))
    t = (0.8 ** ((depth / 4) / 0.5)) ** 4
    c = np.array([0.8, 0.4, 0.2]) * (1 - t)
    np.testing.assert_allclose(img[0, 0, :3], 2.0 * (c + t * np.array(bg)), atol=F64_TOL)
    np.testing.assert_allclose(img[0, 0, 3], 1 - t, atol=F64_TOL)


def test_volume_behind_camera_gives_background():
    scene, _ = _box_scene(0.5)
    cam = vr.Camera.look_at((0.0, 0.0, -10.0), (0.0, 0.0, -20.0), projection="perspective")
    img = vr.render(scene.replace(camera=cam), vr.RenderSettings(width=3, height=2, background=(0.25, 0.5, 1.0)))
    np.testing.assert_array_equal(img[..., :3], np.broadcast_to([0.25, 0.5, 1.0], (2, 3, 3)).astype(np.float32))
    np.testing.assert_array_equal(img[..., 3], 0.0)
