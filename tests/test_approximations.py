"""The opt-in approximations of RenderSettings (docs/accuracy.md): a baked transfer-function table
(``transfer_table``) and float16 node gradients (``gradient_storage``); their names, keys and refusals.

``shading="table"`` has its own file (test_shading_table.py).
"""

import dataclasses

import numpy as np
import pytest

import vrwarp as vr
from vrwarp.device.args import TABLE_LN_FLOOR, transfer_table
from vrwarp.errors import InputError
from vrwarp.jobs import settings_metadata

import reference as ref

# float32 kernels against each other: positions, weights and exp against pow round differently (~1e-7
# relative per operation over a few hundred planes); well below any visible difference
FLOAT32_AGREE = 2e-5
# float16 keeps 11 significant bits: each stored component is within 2^-11 of its value, relative
HALF_RTOL = 2.0 ** -11
# PSNR (peak 1) of a float16-gradient frame against the exact one on these scenes: the normals move by
# ~1e-3 rad at most, which leaves the images far above the 40 dB an eye can tell
HALF_MIN_PSNR_DB = 70.0


def field(shape=(9, 8, 7), seed=3):
    rng = np.random.default_rng(seed)
    x, y, z = (np.linspace(-1, 1, n) for n in shape)
    X, Y, Z = np.meshgrid(x, y, z, indexing="ij")
    return (0.5 + 0.3 * np.sin(2.9 * X + 0.3) * np.cos(2.1 * Y) + 0.15 * np.sin(2.5 * Z + X)
            + 0.02 * rng.normal(size=shape))


def scene(values=None, tf=None, lights=None, projection="perspective"):
    values = field() if values is None else values
    grid = vr.UniformGrid(origin=(-0.5, -0.45, -0.4), spacing=(0.125, 0.13, 0.14))
    vol = vr.Volume(values, grid)
    tf = tf or vr.TransferFunction(color_positions=[0.0, 0.25, 0.5, 0.75, 1.0],
                                   colors=[[0.1, 0.2, 0.9], [0.2, 0.8, 0.3], [0.9, 0.9, 0.2], [1.0, 0.4, 0.1],
                                           [1.0, 1.0, 1.0]],
                                   opacity_positions=[0.0, 0.25, 0.5, 0.75, 1.0],
                                   opacities=[0.0, 0.05, 0.4, 0.8, 1.0])
    cam = vr.Camera.frame(vol, direction=(1.0, 0.6, 0.35), projection=projection)
    lights = lights if lights is not None else (vr.AmbientLight(intensity=0.4),
                                                vr.DirectionalLight(direction=(-1.0, -0.3, -0.5), intensity=1.0))
    return vr.Scene(volume=vol, transfer=tf, camera=cam, lights=lights,
                    material=vr.Material(ka=0.3, kd=0.7, ks=0.4, shininess=12.0))


def settings(**kw):
    return vr.RenderSettings(**{"width": 40, "height": 36, "samples_per_ray": 60, **kw})


def psnr(a, b):
    mse = float(np.mean((np.asarray(a, np.float64)[..., :3] - np.asarray(b, np.float64)[..., :3]) ** 2))
    return np.inf if mse == 0 else 10 * np.log10(1.0 / mse)


# ----------------------------------------------------------------------------- the transfer table


def test_table_entries_are_the_transfer_function_at_their_positions():
    tf = scene().transfer
    table = transfer_table(tf, 33)
    pos = table["lo"] + np.arange(33) / table["inv_h"]
    a = ref.tf_eval(tf.opacity_positions, tf.opacities, pos)  # the reference's own TF evaluation
    rgb = np.stack([ref.tf_eval(tf.color_positions, tf.colors[:, c], pos) for c in range(3)], axis=1)
    np.testing.assert_allclose(table["rgba"][:, 3], a, atol=1e-12)
    np.testing.assert_allclose(table["rgba"][:, :3], rgb, atol=1e-12)
    # ln(1 - a), floored where a = 1 (the last knot here)
    expected = np.maximum(np.log(np.maximum(1.0 - a, 1e-300)), TABLE_LN_FLOOR)
    np.testing.assert_allclose(table["lt"], expected, rtol=1e-12, atol=1e-12)
    assert table["lt"][-1] == TABLE_LN_FLOOR


def test_table_whose_entries_hold_the_knots_renders_as_the_knots(wp):
    """Knots at 0, 0.25, ..., 1 and 4k + 1 entries: the table is the piecewise-linear TF itself, so only
    rounding separates the images."""
    sc = scene()
    exact = vr.Renderer().render(sc, settings())
    tabled = vr.Renderer().render(sc, settings(transfer_table=4 * 64 + 1))
    assert np.abs(tabled - exact).max() <= FLOAT32_AGREE


def test_table_error_falls_as_it_grows(wp):
    """Knots off the table's lattice: the smoothed intervals narrow as N grows, and the error with them."""
    sc = scene(tf=vr.TransferFunction(color_positions=[0.0, 0.37, 0.61, 1.0],
                                      colors=[[0.1, 0.2, 0.9], [0.9, 0.3, 0.1], [0.2, 0.9, 0.4], [1, 1, 1]],
                                      opacity_positions=[0.0, 0.41, 0.47, 0.7, 1.0],
                                      opacities=[0.0, 0.0, 0.9, 0.1, 0.6]))
    exact = vr.Renderer().render(sc, settings())
    errors = [np.abs(vr.Renderer().render(sc, settings(transfer_table=n)) - exact).max() for n in (16, 64, 256, 4096)]
    assert all(b < a for a, b in zip(errors, errors[1:])), errors
    assert errors[0] > 10 * FLOAT32_AGREE  # the coarse table is visibly an approximation
    assert errors[-1] < 20 * FLOAT32_AGREE


def test_table_with_a_log_scale_and_constant_interpolation(wp):
    """The lookup position (log10) and a constant TF go through the table like the knots: a fine table
    comes close to the exact image (a constant TF's steps are smoothed over one entry)."""
    values = 10.0 ** (2.0 * field())
    tf = vr.TransferFunction(color_positions=[0.0, 1.0, 2.0], colors=[[0.2, 0.3, 1.0], [1.0, 0.5, 0.2], [1, 1, 1]],
                             opacity_positions=[0.0, 1.0, 2.0], opacities=[0.0, 0.3, 0.7], scale="log10")
    sc = scene(values=values, tf=tf)
    exact = vr.Renderer().render(sc, settings())
    assert psnr(vr.Renderer().render(sc, settings(transfer_table=8192)), exact) > 60.0
    step = dataclasses.replace(tf, interpolation="constant")
    sc = scene(values=values, tf=step)
    exact = vr.Renderer().render(sc, settings())
    coarse, fine = (psnr(vr.Renderer().render(sc, settings(transfer_table=n)), exact) for n in (64, 16384))
    assert fine > coarse and fine > 40.0


def test_table_is_the_same_image_for_every_split_and_thread_count(wp):
    sc = scene()
    one = vr.Renderer().render(sc, settings(transfer_table=512, gradient_storage="float16", threads=1))
    split = vr.Renderer().render(sc, settings(transfer_table=512, gradient_storage="float16", threads=2,
                                              tile_size=(7, 5)))
    assert np.array_equal(one, split)


def test_table_with_paper_compositing_gradient_opacity_and_a_colour_field(wp):
    """Every point-sampled path that reads the TF takes the table: close to the knots at a fine table."""
    sc = scene()
    for s, sc2 in ((settings(compositing="paper"), sc),
                   (settings(), sc.replace(transfer=dataclasses.replace(
                       sc.transfer, gradient_opacity_positions=[0.0, 2.0], gradient_opacities=[0.2, 1.0]))),
                   (settings(), sc.replace(color_volume=vr.Volume(1.0 - field(), sc.volume.grid)))):
        exact = vr.Renderer().render(sc2, s)
        tabled = vr.Renderer().render(sc2, dataclasses.replace(s, transfer_table=4 * 256 + 1))
        assert np.abs(tabled - exact).max() <= 5 * FLOAT32_AGREE


# ----------------------------------------------------------------------------- float16 node gradients


def test_float16_node_gradients_are_the_rounded_gradients(wp):
    """The stored vec4h times the power-of-two scale is each node gradient of the reference, rounded."""
    sc = scene()
    r = vr.Renderer()
    stats = {}
    r.render(sc, settings(gradient_storage="float16"), stats=stats)
    from vrwarp.device.precision import precision_of

    dv = r.device_cache.volume(sc.volume, precision_of("float32"), "cpu", need_gradients=True, gradient_storage="float16")
    half = dv.nodes_half.numpy().view(np.float16).reshape(*sc.volume.shape, 4).astype(np.float64)
    axes = sc.volume.axes()
    g = ref.node_gradients(sc.volume.values, *axes)
    scale = dv.gradient_scale
    assert scale == 2.0 ** np.round(np.log2(scale))  # a power of two: scaling back is exact
    assert np.abs(g).max() / scale < 2.0 ** 15  # below float16's top exponent (max 65504)
    np.testing.assert_allclose(half[..., :3] * scale, g, rtol=HALF_RTOL, atol=1e-6 * np.abs(g).max())
    assert np.all(half[..., 3] == 0)
    assert stats["bytes_per_node"] == 21  # value 4 + vec4h 8 + value range 8 + visibility 1 (exact: 29)


@pytest.mark.parametrize("interpolation", ["trilinear", "nearest"])
@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
def test_float16_node_gradients_render_close_to_exact(wp, interpolation, projection):
    sc = scene(projection=projection)
    exact = vr.Renderer().render(sc, settings(interpolation=interpolation))
    half = vr.Renderer().render(sc, settings(interpolation=interpolation, gradient_storage="float16"))
    assert not np.array_equal(half, exact)  # the variant does read the rounded gradients
    assert psnr(half, exact) >= HALF_MIN_PSNR_DB


def test_float16_with_gradient_opacity_scales_the_magnitude_back(wp):
    """|grad v| feeds g(|grad v|): the stored gradients must be scaled back to the data's units."""
    sc = scene()
    gop = dataclasses.replace(sc.transfer, gradient_opacity_positions=[0.0, 1.5], gradient_opacities=[0.0, 1.0])
    sc = sc.replace(transfer=gop, material=vr.Material(shading=False))
    exact = vr.Renderer().render(sc, settings())
    half = vr.Renderer().render(sc, settings(gradient_storage="float16"))
    assert psnr(half, exact) >= HALF_MIN_PSNR_DB


def test_exact_and_float16_frames_share_one_renderer(wp):
    """One Renderer, both storages: each frame reads its own nodes (no stale scale, no stale array)."""
    sc = scene()
    r = vr.Renderer()
    a = r.render(sc, settings())
    b = r.render(sc, settings(gradient_storage="float16"))
    c = r.render(sc, settings())
    assert np.array_equal(a, c)
    assert np.array_equal(b, vr.Renderer().render(sc, settings(gradient_storage="float16")))


def test_float16_is_keyed_only_where_node_gradients_are_read():
    from vrwarp.effects import effect_set

    sc = scene()
    assert effect_set(sc, settings(gradient_storage="float16")).gradient_storage == "float16"
    # analytic gradients read no node gradients; an unshaded scene none at all: the exact variant
    assert effect_set(sc, settings(gradient_storage="float16", gradient="analytic")).gradient_storage == "exact"
    unshaded = sc.replace(material=vr.Material(shading=False))
    assert effect_set(unshaded, settings(gradient_storage="float16")).gradient_storage == "exact"
    assert effect_set(sc, settings()).variant_name() + "-g16" == effect_set(
        sc, settings(gradient_storage="float16")).variant_name()


# ----------------------------------------------------------------------------- names, refusals, records


def test_approximations_are_listed_and_recorded():
    s = settings(shading="table", transfer_table=1024, gradient_storage="float16")
    assert s.approximations == ("shading=table", "transfer_table=1024", "gradient_storage=float16")
    assert settings().approximations == ()
    meta = settings_metadata(s)
    assert meta["approximations"] == "shading=table, transfer_table=1024, gradient_storage=float16"
    assert settings_metadata(settings())["approximations"] == "none"


@pytest.mark.parametrize("bad, field", [
    (dict(precision="float64", transfer_table=256), "RenderSettings.transfer_table"),
    (dict(precision="float64", gradient_storage="float16"), "RenderSettings.gradient_storage"),
    (dict(precision="float64", shading="table"), "RenderSettings.shading"),
    (dict(transfer_table=1), "RenderSettings.transfer_table"),
    (dict(transfer_table=2.5), "RenderSettings.transfer_table"),
    (dict(gradient_storage="int8"), "RenderSettings.gradient_storage"),
    (dict(shading="fast"), "RenderSettings.shading"),
])
def test_bad_approximation_settings_are_refused(bad, field):
    with pytest.raises(InputError) as e:
        settings(**bad)
    assert field in str(e.value)


def test_a_transfer_table_with_preintegration_is_refused(wp):
    with pytest.raises(InputError, match="transfer_table"):
        vr.Renderer().render(scene(), settings(compositing="preintegrated", transfer_table=256))


def test_usd_round_trip_keeps_the_approximations(tmp_path):
    from vrwarp.usd import load_usd
    from vrwarp.usd.write import write_scene

    s = settings(shading="table", transfer_table=777, gradient_storage="float16")
    path = tmp_path / "approx.usda"
    write_scene(path, scene(), s)
    back = load_usd(path)[1]
    assert (back.shading, back.transfer_table, back.gradient_storage) == ("table", 777, "float16")
    write_scene(tmp_path / "exact.usda", scene(), settings())
    assert load_usd(tmp_path / "exact.usda")[1].approximations == ()
