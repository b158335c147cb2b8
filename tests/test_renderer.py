"""The Renderer owns every cache, buffer and thread: images do not depend on which Renderer renders
them or on what it rendered before, close() frees its memory, and levers are values, not globals."""

from __future__ import annotations

import threading

import numpy as np
import pytest

import vrwarp as vr
from vrwarp.studies.scenes import silicon_scene

SETTINGS = vr.RenderSettings(width=48, height=40, samples_per_ray=24, threads=2)


@pytest.fixture(scope="module")
def scene():
    return silicon_scene()


def test_images_do_not_depend_on_the_renderer(scene):
    want = vr.render(scene, SETTINGS)
    with vr.Renderer() as a, vr.Renderer() as b:
        other = scene.replace(camera=vr.Camera.look_at((0, 0, 200), (0, 0, 0), projection="orthographic",
                                                       horizontal_aperture=850, vertical_aperture=850))
        a.render(other, SETTINGS)  # a has rendered something else first; b nothing
        np.testing.assert_array_equal(a.render(scene, SETTINGS), want)
        np.testing.assert_array_equal(b.render(scene, SETTINGS), want)


def test_close_frees_caches_and_buffers_and_the_renderer_still_works(scene):
    r = vr.Renderer()
    first = r.render(scene, SETTINGS)
    assert r.pool.nbytes > 0 and r._executor is not None
    r.close()
    assert r.pool.nbytes == 0 and r._executor is None and not r._prepared
    assert not r.device_cache.values_checked(scene.volume)
    np.testing.assert_array_equal(r.render(scene, SETTINGS), first)  # starts afresh
    r.close()


def test_levers_are_values_of_a_renderer(scene):
    want = vr.render(scene, SETTINGS)
    for levers in (vr.Levers(empty_space_skipping=False), vr.Levers(keep_rays=False),
                   vr.Levers(fused_sweep=False)):
        with vr.Renderer(levers) as r:
            np.testing.assert_array_equal(r.render(scene, SETTINGS), want, err_msg=str(levers))
    assert vr.Levers() == vr.Levers() and hash(vr.Levers()) == hash(vr.Levers())
    with pytest.raises(vr.InputError, match="levers"):
        vr.Renderer(levers={"keep_rays": False})


def test_renders_from_several_threads_share_one_renderer(scene):
    want = vr.render(scene, SETTINGS)
    got, errors = [], []
    with vr.Renderer() as r:
        def work():
            try:
                got.append(r.render(scene, SETTINGS))
            except Exception as exc:  # noqa: BLE001 - reported below
                errors.append(exc)
        threads = [threading.Thread(target=work) for _ in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    assert not errors and len(got) == 4
    for image in got:
        np.testing.assert_array_equal(image, want)


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_stats_report_the_bytes_a_node_holds_and_each_threads_busy_time(scene, precision):
    """bytes_per_node against the device arrays the Renderer actually holds for the volume (values, node
    gradients, per-cell value range and visibility; per cell counted as per node: cells < nodes), and one
    busy time per thread that together cover at most the frame's tile work (2 threads)."""
    import device_helpers as dev  # tests/device_helpers.py

    with vr.Renderer() as r:
        stats = {}
        settings = vr.RenderSettings(width=48, height=40, samples_per_ray=24, threads=2, precision=precision)
        r.render(scene, settings, stats=stats)
        dv = dev.device_volume(scene.volume, precision, need_gradients=True, renderer=r)
        nodes = dv.values.size
        held = sum(a.capacity for a in (dv.values, dv.nodes, dv.cell_min, dv.cell_max, dv.visible))
        cells = dv.cell_min.size
        s = 4 if precision == "float32" else 8
        # the formula counts the per-cell arrays once a node: exact up to the (nodes - cells) surplus
        assert stats["bytes_per_node"] * nodes - held == (nodes - cells) * (2 * s + 1)
        assert stats["bytes_per_node"] == (5 + 2) * s + 1  # value, (gradient, value), range, visibility
        busy = stats["thread_busy_s"]
        assert len(busy) == 2 and all(b > 0 for b in busy)
        assert sum(busy) <= 2 * stats["seconds"]
