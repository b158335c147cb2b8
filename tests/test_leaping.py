"""Brick leaping (issue 19): process 1 cuts each ray's planes to its first and last visible brick.

Only samples in cells the transfer function leaves empty are dropped, so the image is bit-identical
with the lever on and off, the samples taken are the same, and process 2 tests fewer candidates.
"""

import numpy as np
import pytest

import vrwarp as vr
from vrwarp.driver.levers import Levers
from vrwarp.renderer import Renderer

TF = vr.TransferFunction([0.0, 1.0], [[1.0, 0.6, 0.2], [0.2, 0.5, 1.0]], [0.0, 0.3, 1.0], [0.0, 0.0, 0.6])
LIGHTS = [vr.AmbientLight(intensity=0.3), vr.DirectionalLight((-1.0, -0.5, -1.0))]


def _blob_volume(n=40, spacing=0.1, seed=None):
    """A soft blob off the middle of a bigger box, zero around it (most of the box is empty space)."""
    x = (np.arange(n) - (n - 1) / 2) / (n / 2)
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    v = np.exp(-((X - 0.15) ** 2 + (Y + 0.1) ** 2 + (Z - 0.05) ** 2) / 0.04)
    v[v < 0.05] = 0.0
    if seed is not None:  # a few scattered specks besides: visible cells in otherwise empty bricks
        rng = np.random.default_rng(seed)
        for _ in range(6):
            i, j, k = rng.integers(0, n, 3)
            v[i, j, k] = rng.uniform(0.5, 1.0)
    return vr.Volume(v, vr.UniformGrid(spacing=(spacing, spacing * 1.1, spacing * 0.9)))


def _scene(volume, eye=(6.0, 4.5, 7.0), projection="perspective", **kw):
    lo, hi = volume.bounds()
    centre = tuple((np.asarray(lo) + np.asarray(hi)) / 2)
    aperture = {"horizontal_aperture": 60.0, "vertical_aperture": 45.0} if projection == "orthographic" else {}
    camera = vr.Camera.look_at(eye, centre, projection=projection, **aperture, **kw.pop("camera", {}))
    return vr.Scene(volume=volume, transfer=kw.pop("transfer", TF), camera=camera, lights=LIGHTS, **kw)


def _pair(scene, settings):
    """(image, stats) with brick leaping on, then off (each Renderer with its own caches)."""
    out = []
    for leap in (True, False):
        with Renderer(Levers(brick_leaping=leap)) as r:
            stats = {}
            out.append((r.render(scene, settings, stats), stats))
    return out


def _assert_same(scene, settings, fewer=True):
    (on, s_on), (off, s_off) = _pair(scene, settings)
    assert on[..., 3].max() > 0.1, "the test scene shows something"
    np.testing.assert_array_equal(on, off, err_msg="brick leaping must not change the image")
    assert s_on["samples_taken"] == s_off["samples_taken"]
    if fewer:
        assert s_on["candidates"] < s_off["candidates"], (s_on["candidates"], s_off["candidates"])
    return s_on, s_off


@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
def test_same_image_fewer_candidates(projection, precision):
    scene = _scene(_blob_volume(), projection=projection)
    s_on, s_off = _assert_same(scene, vr.RenderSettings(width=40, height=30, precision=precision, threads=1))
    assert s_on["candidates"] < 0.6 * s_off["candidates"], "most of the box is empty: most candidates go"


def test_same_image_with_crop_and_clipping_planes():
    volume = _blob_volume()
    lo, hi = volume.bounds()
    mid = (np.asarray(lo) + np.asarray(hi)) / 2
    crop = (tuple(np.asarray(lo) + 0.3), tuple(mid + 0.8))
    scene = _scene(volume, crop_box=crop, camera={"clipping_planes": ((0.3, 0.1, 1.0, 8.2),)})
    _assert_same(scene, vr.RenderSettings(width=40, height=30, threads=1))


@pytest.mark.parametrize("seed", range(5))
def test_same_image_random_views(seed):
    """Scattered visible specks (single cells in empty bricks), views from all around, some from inside."""
    rng = np.random.default_rng(seed)
    volume = _blob_volume(n=int(rng.integers(20, 44)), seed=seed)
    lo, hi = (np.asarray(b) for b in volume.bounds())
    direction = rng.normal(size=3)
    eye = (lo + hi) / 2 + direction / np.linalg.norm(direction) * rng.uniform(0.3, 4.0) * np.linalg.norm(hi - lo)
    scene = _scene(volume, eye=tuple(eye))
    settings = vr.RenderSettings(width=32, height=24, threads=1, jitter=bool(seed % 2),
                                 samples_per_ray=int(rng.integers(20, 300)))
    (on, s_on), (off, s_off) = _pair(scene, settings)
    np.testing.assert_array_equal(on, off)
    assert s_on["samples_taken"] == s_off["samples_taken"]
    assert s_on["candidates"] <= s_off["candidates"]


def test_same_image_one_launch_per_process():
    """The GPU path's launches (one worker per item) leap the same."""
    scene = _scene(_blob_volume())
    settings = vr.RenderSettings(width=24, height=20, threads=1)
    images = []
    for leap in (True, False):
        with Renderer(Levers(brick_leaping=leap, fused_sweep=False, gpu_style_launches=True)) as r:
            images.append(r.render(scene, settings))
    np.testing.assert_array_equal(*images)


def _two_blobs():
    """Blob A (value 1) and blob B (value 0.5) in different bricks of a zero box."""
    n = 40
    v = np.zeros((n, n, n))
    v[6:12, 8:14, 6:12] = 1.0
    v[26:33, 25:31, 27:34] = 0.5
    return vr.Volume(v, vr.UniformGrid(spacing=(0.1, 0.1, 0.1)))


def test_transfer_edit_recomputes_the_ranges():
    """Rays kept for the same camera: a TF showing other bricks must give a fresh Renderer's image."""
    only_a = vr.TransferFunction([0.0, 1.0], [[1, 1, 1]] * 2, [0.0, 0.8, 1.0], [0.0, 0.0, 0.8])
    only_b = vr.TransferFunction([0.0, 1.0], [[1, 0.5, 0]] * 2, [0.0, 0.3, 0.5, 0.7, 1.0], [0.0, 0.0, 0.8, 0.0, 0.0])
    first = _scene(_two_blobs(), transfer=only_a)
    second = first.replace(transfer=only_b)  # the same camera and volume objects
    settings = vr.RenderSettings(width=40, height=30, threads=1)
    with Renderer(Levers(brick_leaping=True)) as kept:
        kept.render(first, settings)
        again = kept.render(second, settings)
    with Renderer(Levers(brick_leaping=True)) as fresh:
        want = fresh.render(second, settings)
    assert want[..., 3].max() > 0.1
    np.testing.assert_array_equal(again, want)


def test_data_edit_recomputes_the_ranges():
    """Volume.updated() (new values in place) makes new visibility, so new ranges, as a TF edit does."""
    scene = _scene(_two_blobs(), transfer=TF)
    settings = vr.RenderSettings(width=40, height=30, threads=1)
    with Renderer(Levers(brick_leaping=True)) as kept:
        kept.render(scene, settings)
        scene.volume.values[16:22, 16:22, 16:22] = 0.9  # a new blob in bricks that were empty
        scene.volume.updated()
        again = kept.render(scene, settings)
    with Renderer(Levers(brick_leaping=True)) as fresh:
        want = fresh.render(scene, settings)
    np.testing.assert_array_equal(again, want)


def test_brick_visibility_matches_numpy(wp):
    from vrwarp.device.bricks import BRICK_CELLS, build_bricks

    rng = np.random.default_rng(3)
    cells = (rng.random((19, 8, 26)) > 0.995).astype(np.uint8)
    got = build_bricks(wp.array(cells, dtype=wp.uint8, device="cpu"), "cpu").numpy()
    b = BRICK_CELLS
    want = np.zeros(tuple(-(-n // b) for n in cells.shape), dtype=np.uint8)
    for i, j, k in np.ndindex(*want.shape):  # the brick and its one-cell apron
        want[i, j, k] = cells[max(i * b - 1, 0):i * b + b + 1, max(j * b - 1, 0):j * b + b + 1,
                              max(k * b - 1, 0):k * b + b + 1].any()
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("seed", range(8))
def test_same_image_hard_views(seed):
    """Specks on the box faces and brick corners, views along an axis (steps with zero components) or a
    diagonal, from near and far, few and many planes, both precisions."""
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(10, 40))
    v = np.zeros((n, n + int(rng.integers(0, 5)), n - int(rng.integers(0, 5))))
    for _ in range(int(rng.integers(5, 5 + v.size // 200))):
        idx = [int(rng.integers(0, s)) for s in v.shape]
        if rng.random() < 0.5:  # on a face of the box
            idx[int(rng.integers(0, 3))] = 0 if rng.random() < 0.5 else 10**6
        v[tuple(min(i, s - 1) for i, s in zip(idx, v.shape))] = rng.uniform(0.4, 1.0)
    sp = float(rng.uniform(0.01, 2.0))
    volume = vr.Volume(v, vr.UniformGrid(spacing=(sp, sp * rng.uniform(0.5, 2), sp * rng.uniform(0.5, 2)),
                                         origin=tuple(rng.uniform(-50, 50, 3))))
    lo, hi = (np.asarray(b) for b in volume.bounds())
    d = [np.eye(3)[seed % 3] * (-1) ** seed, np.array([1.0, 1.0, 1.0]) * rng.choice([-1, 1], 3),
         rng.normal(size=3)][seed % 3]
    d = d / np.linalg.norm(d)
    eye = (lo + hi) / 2 + d * [0.2, 1.5, 5.0, 50.0][seed % 4] * np.linalg.norm(hi - lo)
    projection = ["perspective", "orthographic"][(seed // 2) % 2]
    size = 10 * float(np.linalg.norm(hi - lo))
    aperture = {"horizontal_aperture": size, "vertical_aperture": size} if projection == "orthographic" else {}
    camera = vr.Camera.look_at(tuple(eye), tuple((lo + hi) / 2), up=(0, 1, 0) if abs(d[1]) < 0.9 else (1, 0, 0),
                               projection=projection, **aperture)
    tf = vr.TransferFunction([0.0, 1.0], [[1, 1, 1]] * 2, [0.0, 0.3, 1.0], [0.0, 0.0, 1.0])
    scene = vr.Scene(volume=volume, transfer=tf, camera=camera, lights=[vr.AmbientLight()])
    settings = vr.RenderSettings(width=31, height=23, threads=1, precision=["float32", "float64"][seed % 2],
                                 samples_per_ray=[5, 40, 300, 1500][(seed // 2) % 4])
    (on, s_on), (off, s_off) = _pair(scene, settings)
    np.testing.assert_array_equal(on, off)
    assert s_on["samples_taken"] == s_off["samples_taken"]
    assert s_on["candidates"] <= s_off["candidates"]
