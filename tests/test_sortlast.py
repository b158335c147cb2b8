"""Sort-last bricks (vrwarp/studies/sortlast.py, docs/scale.md): 8 bricks composited in depth order give
one render of the whole volume (early_termination=0), for both projections, uniform and rectilinear grids,
samples exactly on the shared faces, an eye inside the volume, and through a Dask LocalCluster.

TOL: every render's output is float32 (rendering model §6), so each brick's RGBA is rounded to 2^-24
relative before it is composited, and the reference once more. With pixel values of at most about 1 and
8 bricks, the composite differs from the reference by at most about (1 + 2 * 8) * 2^-24 ~ 1e-6; a float64
render cannot do better through float32 images (measured: 6e-8, one float32 step below 1). A sample
counted twice or missed, or one brick out of order, costs 1e-2 or more (tested below).
"""

import dataclasses

import numpy as np
import pytest

import vrwarp as vr
from vrwarp.studies import sortlast as sl

TOL = 1e-6
SIZE = dict(width=24, height=24, threads=1)
SHAPE = (13, 11, 9)


def _values():
    x, y, z = np.meshgrid(*[np.linspace(-1, 1, k) for k in SHAPE], indexing="ij")
    return np.exp(-2 * (x**2 + 1.3 * y**2 + 0.7 * z**2)) + 0.3 * np.sin(3 * x + 2 * y) * np.cos(2 * z)


TRANSFER = vr.TransferFunction(color_positions=[-0.3, 0.5, 1.2],
                               colors=[[0.1, 0.2, 0.9], [0.2, 0.9, 0.3], [0.9, 0.3, 0.1]],
                               opacity_positions=[-0.3, 0.2, 1.2], opacities=[0.0, 0.2, 0.9])
LIGHTS = (vr.AmbientLight(intensity=1.0), vr.DirectionalLight(direction=(-1.0, -1.0, -0.6), intensity=1.2))
MATERIAL = vr.Material(ka=0.3, kd=0.7, ks=0.3, shininess=20.0)


def _uniform():
    return vr.Volume(_values(), vr.UniformGrid(origin=(-6.0, -5.0, -4.0), spacing=(1.0, 1.0, 1.0)))


def _rectilinear():
    rng = np.random.default_rng(7)
    axes = [np.cumsum(np.r_[0.0, 0.5 + rng.random(n - 1)]) - 3.0 for n in SHAPE]
    return vr.Volume(_values(), vr.RectilinearGrid(*axes))


def _scene(volume, camera):
    return vr.Scene(volume, TRANSFER, camera, material=MATERIAL, lights=LIGHTS)


def _check(scene, settings, counts=(2, 2, 2)):
    ref = vr.render(scene, dataclasses.replace(settings, early_termination=0.0))
    stats = {}
    got = sl.render_sortlast(scene, settings, counts, stats=stats)
    assert got.shape == ref.shape and got.dtype == np.float32
    assert (ref[..., 3] > 0.05).mean() > 0.2  # a real picture, not an empty frame
    assert np.abs(got - ref).max() <= TOL, np.abs(got - ref).max()
    return got, ref, stats


def test_bricks_own_every_cell_once_and_read_one_ghost_layer():
    bricks = sl.split_bricks(SHAPE, (2, 2, 2))
    assert len(bricks) == 8 and sum(b.cells for b in bricks) == np.prod([n - 1 for n in SHAPE])
    for b in bricks:
        for a in range(3):
            (lo, hi), (rlo, rhi) = b.owned[a], b.read[a]
            assert rlo == max(lo - 1, 0) and rhi == min(hi + 1, SHAPE[a] - 1)
            assert b.last[a] == (hi == SHAPE[a] - 1)


@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
def test_eight_bricks_equal_one_render_float64(projection):
    volume = _uniform()
    camera = vr.Camera.frame(volume, direction=(1.0, 0.7, 0.4), projection=projection)
    _, _, stats = _check(_scene(volume, camera), vr.RenderSettings(precision="float64", **SIZE))
    assert stats["order"][0] == (1, 1, 1) and stats["order"][-1] == (0, 0, 0)  # the eye is on the +++ side


def test_eight_bricks_float32_and_the_settings_early_termination_is_ignored():
    volume = _uniform()
    camera = vr.Camera.frame(volume, direction=(-0.5, 0.8, -0.3), projection="orthographic")
    _check(_scene(volume, camera), vr.RenderSettings(precision="float32", early_termination=1e-2, **SIZE))


def test_rectilinear_grid_perspective():
    volume = _rectilinear()
    camera = vr.Camera.frame(volume, direction=(-0.6, 0.8, 0.5), projection="perspective")
    _check(_scene(volume, camera), vr.RenderSettings(precision="float64", **SIZE), counts=(2, 3, 2))


def test_samples_exactly_on_the_shared_faces_count_once(monkeypatch):
    """Orthographic along -x with dt = 1 and a near clip at half a node: every plane sits on a node
    layer, the shared face x = 0 included. A closed crop box there counts those samples twice."""
    volume = _uniform()
    camera = vr.Camera.look_at((100.0, 0.3, 0.2), (0.0, 0.3, 0.2), projection="orthographic",
                               horizontal_aperture=140.0, vertical_aperture=140.0, clipping_range=(94.5, 1000.0))
    scene, settings = _scene(volume, camera), vr.RenderSettings(precision="float64", sampling_distance=1.0, **SIZE)
    plan = sl.global_plan(scene, settings)
    assert (plan.t_near, plan.dt) == (94.5, 1.0)  # planes at depth 95, 96, ...: x = 5, 4, ..., 0, ...
    _, ref, _ = _check(scene, settings)
    monkeypatch.setattr(sl, "_below", lambda x, precision: x)  # closed faces
    assert np.abs(sl.render_sortlast(scene, settings) - ref).max() > 1e-2


def test_eye_inside_the_volume():
    volume = _uniform()
    camera = vr.Camera.look_at((-2.5, 1.2, -0.7), (6.0, 5.0, 4.0), projection="perspective",
                               clipping_range=(0.01, 1000.0), focal_length=10.0)
    _check(_scene(volume, camera), vr.RenderSettings(precision="float64", **SIZE))


def test_a_wrong_order_is_seen():
    volume = _uniform()
    scene = _scene(volume, vr.Camera.frame(volume, direction=(1.0, 0.7, 0.4), projection="orthographic"))
    settings = sl.brick_settings(vr.RenderSettings(precision="float64", **SIZE))
    plan, bricks = sl.global_plan(scene, settings), sl.split_bricks(volume.shape)
    images = [sl.render_brick(sl.brick_scene(scene, b, "float64"), settings, plan)[0] for b in bricks]
    order = sl.visibility_order(scene, bricks)
    ref = vr.render(scene, settings)
    assert np.abs(sl.composite(images, order) - ref).max() <= TOL
    assert np.abs(sl.composite(images, order[::-1]) - ref).max() > 1e-2


@pytest.mark.parametrize("change", [dict(compositing="preintegrated"), dict(blend="mip"), dict(gradient="central")])
def test_what_sort_last_cannot_do_exactly_is_refused(change):
    volume = _uniform()
    scene = _scene(volume, vr.Camera.frame(volume))
    with pytest.raises(vr.InputError, match="sort-last"):
        sl.render_sortlast(scene, vr.RenderSettings(**SIZE, **change))


def test_shadows_are_refused():
    volume = _uniform()
    scene = _scene(volume, vr.Camera.frame(volume)).replace(
        lights=(vr.DirectionalLight(direction=(0.0, 0.0, -1.0), shadows=True),))
    with pytest.raises(vr.InputError, match="shadow"):
        sl.render_sortlast(scene, vr.RenderSettings(**SIZE))


def test_eight_bricks_as_dask_tasks_on_two_processes():
    pytest.importorskip("distributed")
    volume = _uniform()
    scene = _scene(volume, vr.Camera.frame(volume, direction=(0.3, -0.8, 0.6), projection="perspective"))
    settings = vr.RenderSettings(precision="float64", **SIZE)
    ref = vr.render(scene, dataclasses.replace(settings, early_termination=0.0))
    cluster, client = sl.local_cluster(2)
    try:
        stats = {}
        got = sl.render_on_dask(scene, settings, client=client, stats=stats)
        assert np.abs(got - ref).max() <= TOL
        assert len(stats["tasks"]) == 8 and stats["workers"] == 2
        assert sum(t["samples_taken"] for t in stats["tasks"]) > 0
        # the bricks left on the workers, a frame of another camera: only the camera travels
        resident = sl.scatter_bricks(client, scene, (2, 2, 2), "float64")
        other = scene.replace(camera=vr.Camera.frame(volume, direction=(-1.0, 0.2, 0.3), projection="orthographic"))
        got = sl.render_on_dask(other, settings, client=client, resident=resident)
        assert np.abs(got - vr.render(other, dataclasses.replace(settings, early_termination=0.0))).max() <= TOL
    finally:
        client.close()
        cluster.close()


def test_the_example_runs(tmp_path):
    pytest.importorskip("distributed")
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "s.png"
    res = subprocess.run([sys.executable, str(root / "examples" / "sortlast_dask.py"), "--width", "24", "--height",
                          "20", "--samples-per-ray", "16", "--rounds", "3", "--out", str(out)],
                         capture_output=True, text=True, cwd=root, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    assert res.stdout.count("max |composite - one render|") == 3 and out.is_file()
