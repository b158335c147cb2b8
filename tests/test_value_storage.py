"""Compact node storage (issue 19): integer values keep their type on the device, widened in the kernels.

Every uint8, int8, uint16 and int16 is a float32 exactly, and the kernels widen each node before the
arithmetic the float path does: images must be bit-identical to the same data given as float32.
"""

import dataclasses

import numpy as np
import pytest

import vrwarp as vr
from vrwarp.driver.levers import Levers
from vrwarp.driver.plan import bytes_per_node
from vrwarp.effects import effect_set


def quantized(dtype, shape=(10, 9, 8), seed=5):
    """A smooth field quantized to ``dtype``'s range (the integer data and the same values as float32)."""
    info = np.iinfo(dtype)
    x, y, z = (np.linspace(-1, 1, n) for n in shape)
    X, Y, Z = np.meshgrid(x, y, z, indexing="ij")
    f = 0.5 + 0.3 * np.sin(2.7 * X + 0.4) * np.cos(2.2 * Y) + 0.2 * np.sin(2.4 * Z + X)
    f = f + 0.01 * np.random.default_rng(seed).normal(size=shape)
    lo, hi = max(info.min, -30000), min(info.max, 60000)
    q = np.round(lo + (hi - lo) * np.clip(f, 0, 1)).astype(dtype)
    return q, (lo, hi)


def scene(values, value_range, grid=None, lights=None, **kw):
    lo, hi = value_range
    span = hi - lo
    tf = vr.TransferFunction(color_positions=[lo, lo + 0.5 * span, hi],
                             colors=[[0.1, 0.3, 1.0], [1.0, 0.6, 0.2], [1.0, 1.0, 1.0]],
                             opacity_positions=[lo, lo + 0.35 * span, lo + 0.6 * span, hi],
                             opacities=[0.0, 0.05, 0.5, 0.9])
    grid = grid or vr.UniformGrid(origin=(-0.5, -0.45, -0.4), spacing=(0.11, 0.12, 0.13))
    vol = vr.Volume(values, grid)
    shadowed = vr.DirectionalLight(direction=(-1.0, -0.4, -0.6), intensity=0.8, shadows=True)
    lights = lights if lights is not None else (vr.AmbientLight(intensity=0.3),
                                                vr.DirectionalLight(direction=(-1.0, -0.2, -0.4), intensity=1.0),
                                                vr.PointLight(position=(1.5, 1.0, 0.8), intensity=2.0))
    return vr.Scene(volume=vol, transfer=tf, camera=vr.Camera.frame(vol, direction=(1.0, 0.5, 0.3)),
                    lights=lights, material=vr.Material(ka=0.3, kd=0.7, ks=0.3, shininess=10.0), **kw), shadowed


def pair(sc, as_float):
    """The scene with its values (and colour field) replaced by the float32 copies."""
    out = sc.replace(volume=vr.Volume(as_float(sc.volume.values), sc.volume.grid))
    if sc.color_volume is not None:
        out = out.replace(color_volume=vr.Volume(as_float(sc.color_volume.values), sc.color_volume.grid))
    return out


def settings(**kw):
    return vr.RenderSettings(**{"width": 30, "height": 26, "samples_per_ray": 40, **kw})


F32 = lambda v: np.asarray(v, dtype=np.float32)  # noqa: E731


@pytest.mark.parametrize("dtype", [np.uint8, np.int8, np.uint16, np.int16])
def test_integer_values_render_as_their_float32_copy(wp, dtype):
    values, rng = quantized(dtype)
    sc, _ = scene(values, rng)
    stats = {}
    image = vr.Renderer().render(sc, settings(), stats=stats)
    assert stats["variant"].endswith("-v" + np.dtype(dtype).name[0] + np.dtype(dtype).name.lstrip("uint"))
    assert np.array_equal(image, vr.Renderer().render(pair(sc, F32), settings()))
    assert image[..., 3].max() > 0.1  # the scene shows something


CASES = {
    "nearest": dict(settings=dict(interpolation="nearest")),
    "analytic gradient": dict(settings=dict(gradient="analytic")),
    "central gradient": dict(settings=dict(gradient="central")),
    "preintegrated": dict(settings=dict(compositing="preintegrated")),
    "paper compositing": dict(settings=dict(compositing="paper")),
    "float64": dict(settings=dict(precision="float64")),
    "mip": dict(settings=dict(blend="mip")),
    "average": dict(settings=dict(blend="average")),
    "shadows (march)": dict(shadows=True),
    "shadows (sweep)": dict(shadows=True, settings=dict(shadow_method="sweep")),
    "gradient opacity": dict(gop=True),
    "colour field": dict(color=True),
    "float16 gradients and table": dict(settings=dict(gradient_storage="float16", transfer_table=300)),
    "rectilinear table": dict(rect=True),
    "rectilinear search": dict(rect=True, settings=dict(cell_lookup="search")),
    "launch per plane": dict(levers=Levers(fused_sweep=False)),
    "gpu-style launches": dict(levers=Levers(fused_sweep=False, gpu_style_launches=True)),
}


@pytest.mark.filterwarnings("ignore::vrwarp.errors.BlendLightsWarning")
@pytest.mark.parametrize("case", sorted(CASES))
def test_every_path_widens_integer_values_exactly(wp, case):
    c = CASES[case]
    values, rng = quantized(np.int16)
    grid = None
    if c.get("rect"):
        x = np.cumsum(np.linspace(0.06, 0.16, values.shape[0]))
        grid = vr.RectilinearGrid(x - x.mean(), np.linspace(-0.5, 0.5, values.shape[1]) ** 3 + np.linspace(
            -0.5, 0.5, values.shape[1]), np.linspace(-0.4, 0.4, values.shape[2]))
    sc, shadowed = scene(values, rng, grid=grid)
    if c.get("shadows"):
        sc = sc.replace(lights=(vr.AmbientLight(intensity=0.3), shadowed))
    if c.get("gop"):
        sc = sc.replace(transfer=dataclasses.replace(sc.transfer, gradient_opacity_positions=[0.0, 2e5],
                                                     gradient_opacities=[0.0, 1.0]))
    if c.get("color"):
        sc = sc.replace(color_volume=vr.Volume(values[::-1].copy(), sc.volume.grid))
    s = settings(**c.get("settings", {}))
    levers = c.get("levers", Levers())
    image = vr.Renderer(levers).render(sc, s)
    assert np.array_equal(image, vr.Renderer(levers).render(pair(sc, F32), s))
    assert image[..., 3].max() > 0.05


def test_wider_integers_and_device_arrays_are_cast_as_before(wp):
    """int32 (not every one is a float32) and float data keep the precision's float on the device."""
    values, rng = quantized(np.int16)
    for cast in (np.int32, np.float64):
        sc, _ = scene(values.astype(cast), rng)
        assert effect_set(sc, settings()).value_type == ""
    sc, _ = scene(values, rng)
    assert effect_set(sc, settings()).value_type == "int16"


def test_bytes_per_node_count_the_stored_type(wp):
    """uint8 values: 1 byte; with float16 node gradients the CT-style frame holds 18 bytes a node, not 29."""
    values, rng = quantized(np.uint8)
    sc, _ = scene(values, rng)
    stats = {}
    vr.Renderer().render(sc, settings(), stats=stats)
    assert stats["bytes_per_node"] == 1 + 16 + 8 + 1
    vr.Renderer().render(sc, settings(gradient_storage="float16"), stats=stats)
    assert stats["bytes_per_node"] == 1 + 8 + 8 + 1
    assert bytes_per_node("float32", True) == 29
    assert bytes_per_node("float32", True, value_type="int16", gradient_storage="float16") == 19
    # and the renderer really holds that: the device values are the data's own bytes
    r = vr.Renderer()
    r.render(sc, settings())
    from vrwarp.device.precision import precision_of

    dv = r.device_cache.volume(sc.volume, precision_of("float32"), "cpu", need_gradients=False)
    assert dv.values.dtype.__name__ == "uint8" and np.array_equal(dv.values.numpy(), values)


def test_a_volume_used_as_its_own_colour_field(wp):
    """The same Volume object as data (kept integer) and colour field (float): two device copies, no clash."""
    values, rng = quantized(np.uint16)
    sc, _ = scene(values, rng)
    sc = sc.replace(color_volume=sc.volume)
    assert np.array_equal(vr.Renderer().render(sc, settings()), vr.Renderer().render(
        sc.replace(volume=vr.Volume(F32(values), sc.volume.grid),
                   color_volume=vr.Volume(F32(values), sc.volume.grid)), settings()))
