"""RenderSettings(shading="table") (docs/accuracy.md): directional lights shaded from a per-frame table over
quantized normal directions. Each test compares against the exact shading the renderer already has
(rendering model §5), never against the table's own code."""

import dataclasses

import numpy as np
import pytest

import beyond_scenes as bs
import vrwarp as vr
import vrwarp.device.args as device_args
from vrwarp.errors import InputError
from vrwarp.kernels import lighting, shading_table, sweep

W, H, PLANES = 40, 32, 40
# the table and exact shading differ in the order of their float32 products (D = E kd N.L times c, against
# kd N.L c times E) and in where they saturate: a few ulps of the pixel's largest channel
ROUNDING = 2e-6
# nearest-node lookup is first order in the node spacing: each 4x finer table cuts the rms error by about
# 4 (measured 3.5-4.5 on the blob); at least 2 says it converges, and a wrong map (no fold, a mirrored
# axis, a half-cell shift) stalls or grows instead
FALL_PER_4X = 2.0
# the blob at R = 1024 (measured 5.9e-5; 3.6e-3, 1.0e-3, 2.3e-4 at R = 16, 64, 256): the table converges
# to the exact image
FINE_RMS = 1.5e-4


def _settings(**kw):
    return vr.RenderSettings(**{**dict(width=W, height=H, samples_per_ray=PLANES, threads=1), **kw})


def _ortho():
    return vr.Camera.look_at((2.4, 1.5, 3.3), (0.0, 0.0, 0.0), projection="orthographic",
                             horizontal_aperture=32.0, vertical_aperture=32.0)


def _blob(lights=None, camera=None):
    """The blob of tests/beyond_scenes.py, ambient + one directional light, orthographic."""
    lights = lights or [vr.AmbientLight(intensity=0.4), vr.DirectionalLight((-1.0, -0.6, -0.8), intensity=1.3)]
    return bs.scene().replace(camera=camera or _ortho(), lights=lights)


def _render(scene, resolution=None, monkeypatch=None, **kw):
    if resolution is not None:
        monkeypatch.setattr(device_args, "SHADING_TABLE_RESOLUTION", resolution)
    return vr.Renderer().render(scene, _settings(**kw))


def _rms(a, b):
    return float(np.sqrt(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)))


def test_table_converges_to_the_exact_image(monkeypatch):
    """Orthographic (one view direction: the table is exact at its nodes): the error falls with R, by
    about the node spacing, and is small at R = 1024."""
    scene = _blob()
    exact = _render(scene)
    errors = [_rms(_render(scene, r, monkeypatch, shading="table"), exact) for r in (16, 64, 256, 1024)]
    assert errors[0] > 0.0  # the table is used at all
    assert all(coarse > FALL_PER_4X * fine for coarse, fine in zip(errors, errors[1:])), errors
    assert errors[-1] < FINE_RMS, errors


def _ramp_scene():
    """A linear ramp along x whose every gradient is (0.25, 0, 0) exactly (a power of two: the normal is
    exactly +x), seen obliquely, lit so that both diffuse and specular terms are on."""
    n = 9
    x = np.arange(n, dtype=np.float64) * 0.25
    values = np.broadcast_to(x[:, None, None], (n, n, n)).copy()
    tf = vr.TransferFunction([0.0, 2.0], [(0.9, 0.5, 0.2), (0.2, 0.6, 0.9)], [0.0, 2.0], [0.05, 0.3])
    camera = vr.Camera.look_at((12.0, 7.0, 9.0), (4.0, 4.0, 4.0), projection="orthographic",
                               horizontal_aperture=120.0, vertical_aperture=120.0)
    return vr.Scene(volume=vr.Volume(values, vr.UniformGrid(spacing=(1.0, 1.0, 1.0))), transfer=tf, camera=camera,
                    lights=[vr.AmbientLight(intensity=0.3), vr.DirectionalLight((-1.0, -0.5, -0.3), intensity=1.4)],
                    material=vr.Material(ka=0.3, kd=0.7, ks=0.5, shininess=12))


def test_a_normal_on_a_table_direction_is_shaded_exactly(monkeypatch):
    """Every normal is +x, a node of any even-R table: even a coarse R = 8 gives the exact image up to
    rounding, where the blob's varied normals at R = 8 are off by far more."""
    scene = _ramp_scene()
    exact = _render(scene)
    table = _render(scene, 8, monkeypatch, shading="table")
    peak = float(exact[..., :3].max())
    assert peak > 0.1  # lit
    assert np.abs(table - exact).max() <= ROUNDING * peak
    blob_error = np.abs(_render(_blob(), 8, monkeypatch, shading="table") - _render(_blob())).max()
    assert blob_error > 1000 * ROUNDING * peak  # the check above could tell a table lookup from exact shading


def test_four_quarter_lights_equal_one(monkeypatch):
    """The table sums every unshadowed directional light (E_l kd kd_l N.L and E_l ks ks_l spec per light):
    four lights of a quarter the intensity are one light, the specular power and kd/ks products included."""
    key = vr.DirectionalLight((-1.0, -0.6, -0.8), intensity=1.3)
    quarter = dataclasses.replace(key, intensity=1.3 / 4)
    amb = vr.AmbientLight(intensity=0.4)
    one = _render(_blob([amb, key]), 64, monkeypatch, shading="table")
    four = _render(_blob([amb] + [quarter] * 4), 64, monkeypatch, shading="table")
    assert np.abs(one - four).max() <= ROUNDING * float(one[..., :3].max())
    first_only = _render(_blob([amb, quarter]), 64, monkeypatch, shading="table")
    assert np.abs(one - first_only).max() > 0.05  # a table of the first light alone would be caught


def test_exact_shading_is_the_default_and_unchanged_by_a_table_frame(monkeypatch):
    scene = _blob()
    renderer = vr.Renderer()
    default = renderer.render(scene, _settings())
    assert np.array_equal(renderer.render(scene, _settings(shading="exact")), default)
    table = renderer.render(scene, _settings(shading="table"))
    assert not np.array_equal(table, default)
    assert np.array_equal(renderer.render(scene.replace(lights=list(scene.lights)), _settings()), default)
    assert "-st" in vr.effect_set(scene, _settings(shading="table")).variant_name()
    assert "-st" not in vr.effect_set(scene, _settings()).variant_name()


def test_point_spot_and_shadowed_lights_stay_exact():
    """The table holds only unshadowed directional lights: with the directional light shadowed (and point
    and spot lights), shading="table" is the exact image bit for bit; so is a scene with a point light only."""
    shadowed = bs.scene(shadows=True)
    settings = bs.settings("float32", threads=1)
    exact = vr.Renderer().render(shadowed, settings)
    table = vr.Renderer().render(shadowed, dataclasses.replace(settings, shading="table"))
    assert vr.effect_set(shadowed, dataclasses.replace(settings, shading="table")).shading_table
    assert np.array_equal(table, exact)
    point = bs.scene().replace(lights=[vr.AmbientLight(intensity=0.4), vr.PointLight((1.6, 1.9, 1.2), intensity=4.0)])
    assert np.array_equal(vr.Renderer().render(point, dataclasses.replace(settings, shading="table")),
                          vr.Renderer().render(point, settings))


def test_same_image_for_every_tiling_and_thread_count():
    scene = _blob()
    base = vr.Renderer().render(scene, _settings(shading="table"))
    split = vr.Renderer().render(scene, _settings(shading="table", threads=2, tile_size=(7, 5)))
    assert np.array_equal(base, split)


def test_float64_refuses_the_table():
    with pytest.raises(InputError, match="float32"):
        vr.RenderSettings(precision="float64", shading="table")


FACTORIES = (sweep.tile_kernel, shading_table.build_table_kernel, lighting.shade_funcs, lighting.light_funcs)


def test_moving_lights_camera_or_resolution_never_compiles(monkeypatch):
    """The table is values: a new light, view or R builds no kernel (the factories are keyed on kinds)."""
    scene = _blob()
    vr.Renderer().render(scene, _settings(shading="table"))
    before = sum(f.cache_info().misses for f in FACTORIES)
    moved = scene.replace(lights=[vr.AmbientLight(intensity=0.2), vr.DirectionalLight((0.3, -1.0, 0.2)),
                                  vr.DirectionalLight((1.0, 0.2, -0.5), intensity=0.5)],
                          camera=vr.Camera.look_at((-3.0, 1.0, 2.5), (0.0, 0.0, 0.0), projection="orthographic",
                                                   horizontal_aperture=30.0, vertical_aperture=30.0))
    image = _render(moved, 32, monkeypatch, shading="table")
    assert sum(f.cache_info().misses for f in FACTORIES) == before
    assert _rms(image, _render(moved)) < 0.01  # and the moved frame's table is the moved scene's
