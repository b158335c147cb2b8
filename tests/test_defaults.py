"""A first picture with no knobs (SPEC 11.1): colormap transfer functions over the robust range,
framed cameras for both projections and any aspect, the default scene, and the empty-TF check."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import vrwarp as vr
from vrwarp.defaults import EmptyTransferWarning, check_transfer_covers, key_light_direction
from vrwarp.scene import ROBUST_PERCENTILES, robust_range, srgb_to_linear

pytest.importorskip("cmap")


def _grid_values(n=(12, 9, 7)):
    axes = [np.linspace(-1.0, 1.0, k) for k in n]
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    return np.exp(-(X ** 2 + 1.5 * Y ** 2 + 2.0 * Z ** 2) / (2 * 0.5 ** 2))


def _rotation(axis, degrees):
    a = np.asarray(axis, dtype=np.float64)
    a /= np.linalg.norm(a)
    t = np.radians(degrees)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(t) * K + (1 - np.cos(t)) * K @ K


def _volumes():
    v = _grid_values()
    rot = np.eye(4)
    rot[:3, :3] = _rotation((1.0, 2.0, 0.5), 37.0) @ np.diag([1.0, 3.0, 0.5])
    rot[:3, 3] = (5.0, -2.0, 11.0)
    return {
        "cubic": vr.Volume(v, vr.UniformGrid((0, 0, 0), (1.0, 1.0, 1.0))),
        "slab": vr.Volume(v, vr.UniformGrid((100.0, -40.0, 7.0), (2.0, 0.1, 0.5))),
        "rectilinear": vr.Volume(v, vr.RectilinearGrid(np.cumsum(np.linspace(0.1, 1.0, 12)),
                                                       np.linspace(-3.0, 3.0, 9) ** 3, np.geomspace(1, 50, 7))),
        "rotated": vr.Volume(v, vr.UniformGrid((1.0, 2.0, 3.0), (0.3, 0.2, 0.7)), world_from_grid=rot),
    }


# ----------------------------------------------------------------------------- transfer functions


def test_from_colormap_samples_linear_rgb_over_the_range():
    import cmap

    tf = vr.TransferFunction.from_colormap("viridis", value_range=(2.0, 6.0))
    assert tf.color_positions[0] == 2.0 and tf.color_positions[-1] == 6.0 and tf.colors.shape == (32, 3)
    srgb = np.asarray(cmap.Colormap("viridis")(np.linspace(0, 1, 32)))[:, :3]
    np.testing.assert_allclose(tf.colors, srgb_to_linear(srgb), atol=1e-12)
    # the sRGB curve: 0.5 encoded is about 0.214 linear; the ends stay put
    np.testing.assert_allclose(srgb_to_linear([0.0, 0.5, 1.0]), [0.0, 0.21404, 1.0], atol=1e-5)
    gray = vr.TransferFunction.from_colormap("gray", value_range=(0.0, 1.0))
    np.testing.assert_allclose(gray.colors[0], 0.0, atol=1e-6)
    np.testing.assert_allclose(gray.colors[-1], 1.0, atol=1e-6)
    assert gray.colors[16, 0] < 0.5 * (gray.colors[0, 0] + gray.colors[-1, 0])  # decoded: darker than encoded
    assert tf.unit_distance is None and tf.scale == "linear"


def test_robust_range_is_the_documented_percentiles():
    rng = np.random.default_rng(3)
    v = rng.normal(10.0, 2.0, (20, 20, 20))
    v[0, 0, 0] = 1e9  # an outlier does not stretch the range
    vol = vr.Volume(v)
    lo, hi = robust_range(vol)
    np.testing.assert_allclose((lo, hi), np.percentile(v, ROBUST_PERCENTILES))
    assert ROBUST_PERCENTILES == (0.5, 99.5) and hi < 100.0
    tf = vr.TransferFunction.from_colormap("inferno", volume=vol)
    assert (tf.color_positions[0], tf.color_positions[-1]) == (lo, hi)
    assert (tf.opacity_positions[0], tf.opacity_positions[-1]) == (lo, hi)


def test_robust_range_log10_uses_positive_values_in_decades():
    v = np.geomspace(1e-3, 1e5, 1000).reshape(10, 10, 10).copy()
    v[0, 0, :] = -5.0  # non-positive values are left out
    vol = vr.Volume(v)
    tf = vr.TransferFunction.from_colormap("magma", volume=vol, scale="log10")
    expect = np.percentile(np.log10(v[v > 0]), ROBUST_PERCENTILES)
    np.testing.assert_allclose((tf.color_positions[0], tf.color_positions[-1]), expect)
    assert tf.scale == "log10" and -3.0 <= expect[0] < expect[1] <= 5.0
    # an explicit range is in data units, placed at its log10
    tf2 = vr.TransferFunction.from_colormap("magma", value_range=(1e-2, 1e3), scale="log10")
    np.testing.assert_allclose((tf2.opacity_positions[0], tf2.opacity_positions[-1]), (-2.0, 3.0))
    with pytest.raises(vr.InputError, match="positive"):
        vr.TransferFunction.from_colormap("magma", volume=vr.Volume(-np.ones((3, 3, 3))), scale="log10")


def test_constant_volume_gets_a_small_symmetric_range():
    lo, hi = robust_range(vr.Volume(np.full((4, 4, 4), 7.0)))
    assert lo < 7.0 < hi and np.isclose(7.0 - lo, hi - 7.0) and hi - lo < 0.1
    lo, hi = robust_range(vr.Volume(np.zeros((3, 3, 3))))
    assert lo < 0.0 < hi and np.isclose(-lo, hi)


def test_opacity_presets_and_lists():
    r = vr.TransferFunction.from_colormap("viridis", value_range=(0.0, 10.0), opacity="ramp")
    np.testing.assert_allclose(r.opacity_at([0.0, 5.0, 10.0, 20.0]), [0.0, 0.4, 0.8, 0.8])
    s = vr.TransferFunction.from_colormap("viridis", value_range=(0.0, 10.0), opacity="sigmoid")
    assert s.opacities.size == 9 and s.opacities[0] == 0.0 and np.isclose(s.opacities[-1], 0.8)
    assert np.isclose(s.opacity_at(5.0), 0.4) and np.all(np.diff(s.opacities) > 0)
    assert s.opacity_at(2.0) < 0.4 * 2.0 / 5.0  # a smooth step, not a ramp
    f = vr.TransferFunction.from_colormap("viridis", value_range=(0.0, 10.0), opacity="flat")
    assert f.opacity_at(0.0) == 0.0 and np.allclose(f.opacity_at([1.0, 5.0, 10.0]), 0.3)
    lst = vr.TransferFunction.from_colormap("viridis", value_range=(0.0, 10.0), opacity=[0.0, 0.1, 0.9])
    np.testing.assert_allclose(lst.opacity_positions, [0.0, 5.0, 10.0])
    np.testing.assert_allclose(lst.opacities, [0.0, 0.1, 0.9])


@pytest.mark.parametrize("kwargs, message", [
    (dict(cmap="virdis", value_range=(0, 1)), "viridis"),  # a close match is suggested
    (dict(cmap="no-such-colormap-at-all", value_range=(0, 1)), "unknown colormap"),
    (dict(cmap=3, value_range=(0, 1)), "TransferFunction.from_colormap cmap"),
    (dict(cmap="viridis"), "TransferFunction.from_colormap value_range"),  # no range and no volume
    (dict(cmap="viridis", value_range=(1, 1)), "lo < hi"),
    (dict(cmap="viridis", value_range=(0, 1), opacity="ramps"), "ramp, sigmoid, flat"),
    (dict(cmap="viridis", value_range=(0, 1), opacity=[0.1, 1.5]), "opacity[1] = 1.5"),
    (dict(cmap="viridis", value_range=(0, 1), opacity=[]), "empty"),
    (dict(cmap="viridis", value_range=(-1, 1), scale="log10"), "positive"),
    (dict(cmap="viridis", value_range=(0, 1), scale="ln"), "scale"),
    (dict(cmap="viridis", volume=np.ones((3, 3, 3))), "expected vrwarp.Volume"),
])
def test_from_colormap_refuses_bad_arguments(kwargs, message):
    with pytest.raises(vr.InputError) as info:
        vr.TransferFunction.from_colormap(**kwargs)
    assert type(info.value) is vr.InputError and message in str(info.value)
    assert info.value.field.startswith("TransferFunction.from_colormap")


# ----------------------------------------------------------------------------- framing


def _project(camera, corners, width, height):
    """The corners' NDC (x, y) exactly as the renderer's rays see them (rendering model §6)."""
    eye, right, up, fwd = camera.basis()
    hap, vap = camera.conformed_apertures(width, height)
    rel = corners - eye
    x, y, depth = rel @ right, rel @ up, rel @ fwd
    if camera.projection == "perspective":
        assert np.all(depth > camera.clipping_range[0]) and np.all(depth < camera.clipping_range[1])
        fx, fy = camera.focal_length * x / depth, camera.focal_length * y / depth
    else:
        assert np.all(depth > camera.clipping_range[0]) and np.all(depth < camera.clipping_range[1])
        fx, fy = 10.0 * x, 10.0 * y  # orthographic: world offset = 0.1 * film coordinate
    return (fx - camera.horizontal_aperture_offset) / (hap / 2), (fy - camera.vertical_aperture_offset) / (vap / 2)


def _size(aspect, height=200):
    return int(round(aspect * height)), height


@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
@pytest.mark.parametrize("name", ["cubic", "slab", "rectilinear", "rotated"])
@pytest.mark.parametrize("direction", [(1.0, 0.7, 0.4), (0.0, 0.0, 1.0), (-1.0, 0.2, -3.0), (0.0, 1.0, 0.0)])
@pytest.mark.parametrize("aspect", [0.5, 1.0, 2.3])
def test_frame_puts_the_whole_box_in_view_with_the_margin(projection, name, direction, aspect):
    vol = _volumes()[name]
    margin = 0.05
    cam = vr.Camera.frame(vol, direction=direction, projection=projection, margin=margin, aspect=aspect)
    width, height = _size(aspect)
    corners = vol.corners_world()
    nx, ny = _project(cam, corners, width, height)
    extent = max(np.max(np.abs(nx)), np.max(np.abs(ny)))
    assert np.all(np.abs(nx) <= 1.0) and np.all(np.abs(ny) <= 1.0)
    # the outermost corner sits at the margin: 1 / (1 + margin) of the half-frame
    assert extent == pytest.approx(1.0 / (1.0 + margin), rel=1e-6)
    # every corner inside the image's pixels (with a pixel to spare: the margin)
    cols, rows = (nx + 1) / 2 * width, (1 - ny) / 2 * height
    assert np.all((cols > 1) & (cols < width - 1) & (rows > 1) & (rows < height - 1))
    # it looks at the box's centre from ``direction``
    eye, _, _, fwd = cam.basis()
    centre = 0.5 * (corners.min(axis=0) + corners.max(axis=0))
    d = np.asarray(direction, dtype=np.float64) / np.linalg.norm(direction)
    np.testing.assert_allclose(-fwd, d, atol=1e-9)
    np.testing.assert_allclose(np.cross(centre - eye, fwd), 0.0, atol=1e-7 * np.linalg.norm(centre - eye))


def test_frame_margin_and_up():
    vol = _volumes()["slab"]
    for margin in (0.0, 0.2, 1.0):
        cam = vr.Camera.frame(vol, margin=margin, aspect=1.3)
        nx, ny = _project(cam, vol.corners_world(), 130, 100)
        assert max(np.abs(nx).max(), np.abs(ny).max()) == pytest.approx(1.0 / (1.0 + margin), rel=1e-6)
    _, _, up, _ = vr.Camera.frame(vol, direction=(1.0, 0.0, 0.0)).basis()
    np.testing.assert_allclose(up, (0.0, 1.0, 0.0), atol=1e-12)
    _, _, up, _ = vr.Camera.frame(vol, direction=(0.0, 1.0, 0.0)).basis()  # straight down: +Z is up
    np.testing.assert_allclose(up, (0.0, 0.0, 1.0), atol=1e-12)
    _, _, up, _ = vr.Camera.frame(vol, direction=(1.0, 0.0, 0.0), up=(0.0, 0.0, 2.0)).basis()
    np.testing.assert_allclose(up, (0.0, 0.0, 1.0), atol=1e-12)
    with pytest.raises(vr.InputError, match="Camera.frame up"):
        vr.Camera.frame(vol, direction=(1.0, 0.0, 0.0), up=(2.0, 0.0, 0.0))
    with pytest.raises(vr.InputError, match="Camera.frame direction"):
        vr.Camera.frame(vol, direction=(0.0, 0.0, 0.0))
    with pytest.raises(vr.InputError, match="Camera.frame projection"):
        vr.Camera.frame(vol, projection="fisheye")
    with pytest.raises(vr.InputError, match="Camera.frame aspect"):
        vr.Camera.frame(vol, aspect=0.0)
    with pytest.raises(vr.InputError, match="Camera.frame volume"):
        vr.Camera.frame(np.zeros((3, 3, 3)))


def test_frame_agrees_with_the_reference_rays():
    """The corner rays of a framed image just miss the box's extreme corner: the reference camera
    model (tests/reference.py) sees the same framing as the projection above."""
    from reference import camera_rays

    vol = _volumes()["rotated"]
    for projection in ("perspective", "orthographic"):
        cam = vr.Camera.frame(vol, projection=projection, aspect=2.3, margin=0.0)
        o, d = camera_rays(cam, 230, 100)
        # the film edge (one half pixel beyond the edge pixels' centres) bounds every corner
        nx, ny = _project(cam, vol.corners_world(), 230, 100)
        eye, right, up, fwd = cam.basis()
        if projection == "perspective":
            slope_x = np.abs((d @ right) / (d @ fwd)).max()
            corner_x = np.abs(((vol.corners_world() - eye) @ right) / ((vol.corners_world() - eye) @ fwd)).max()
        else:
            slope_x = np.abs((o - eye) @ right).max()
            corner_x = np.abs((vol.corners_world() - eye) @ right).max()
        edge = 1.0 - 1.0 / 230  # the last pixel centre's NDC
        assert corner_x <= slope_x / edge * (1 + 1e-9)
        assert np.abs(nx).max() <= 1.0 + 1e-9 and np.abs(ny).max() <= 1.0 + 1e-9


# ----------------------------------------------------------------------------- the default scene


def _blob():
    x = np.linspace(-1.0, 1.0, 40)
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    values = np.exp(-(X ** 2 + 1.5 * Y ** 2 + 2.0 * Z ** 2) / (2 * 0.5 ** 2))
    return vr.Volume(values, vr.UniformGrid((3.0, -1.0, 0.0), (0.1, 0.2, 0.05)))


def _silicon():
    from vrwarp.studies.scenes import silicon_scene

    return silicon_scene().volume


def test_default_scene_parts():
    vol = _blob()
    sc = vr.default_scene(vol)
    assert isinstance(sc, vr.Scene) and sc.volume is vol and sc.material == vr.Material()
    kinds = sorted(type(light).__name__ for light in sc.lights)
    assert kinds == ["AmbientLight", "DirectionalLight"]
    key = next(light for light in sc.lights if isinstance(light, vr.DirectionalLight))
    assert key.direction == pytest.approx(key_light_direction(sc.camera))
    _, right, up, fwd = sc.camera.basis()
    toward = -np.asarray(key.direction)
    assert toward @ -fwd > 0.5 and toward @ up > 0 and toward @ right > 0  # from over the camera's shoulder
    flat = vr.default_scene(vol, shaded=False, colormap="gray", opacity="flat", projection="orthographic")
    assert flat.lights == () and flat.material.shading is False and flat.camera.projection == "orthographic"
    with pytest.raises(vr.InputError, match="default_scene volume"):
        vr.default_scene(np.zeros((3, 3, 3)))
    with pytest.raises(vr.InputError, match="unknown colormap"):
        vr.default_scene(vol, colormap="nope-nope")


@pytest.mark.parametrize("shaded", [True, False])
@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
@pytest.mark.parametrize("which", ["blob", "silicon"])
def test_default_scene_renders_a_framed_exposed_picture(which, projection, shaded):
    vol = _blob() if which == "blob" else _silicon()
    sc = vr.default_scene(vol, projection=projection, shaded=shaded)
    img = vr.render(sc, vr.RenderSettings(width=64, height=64))
    alpha, rgb = img[..., 3], img[..., :3]
    assert alpha.max() > 0.05
    assert (alpha > 0.05).mean() >= 0.2, "the object fills too little of the frame"
    border = np.concatenate([alpha[0], alpha[-1], alpha[:, 0], alpha[:, -1]])
    assert border.max() < 0.01, "the object touches the border"
    assert (rgb.max(axis=-1) > 0.98).mean() < 0.05, "blown out"
    assert rgb[alpha > 0.05].mean() > 0.01, "too dark"


# ----------------------------------------------------------------------------- the empty-TF check


def test_check_transfer_covers():
    vol = vr.Volume(np.linspace(0.0, 10.0, 27).reshape(3, 3, 3))
    white = [[1.0, 1.0, 1.0]]
    assert check_transfer_covers(vol, vr.TransferFunction.from_colormap("viridis", volume=vol)) is None
    outside = vr.TransferFunction([0.0], white, [100.0, 200.0], [0.0, 1.0])
    text = check_transfer_covers(vol, outside)
    assert text and "[0.0, 10.0]" in text and "[200.0, 200.0]" in text
    # non-zero between knots just inside the range is enough, and so is a knot inside it
    assert check_transfer_covers(vol, vr.TransferFunction([0.0], white, [9.0, 20.0], [0.0, 1.0])) is None
    assert check_transfer_covers(vol, vr.TransferFunction([0.0], white, [-5.0, 5.0, 50.0],
                                                          [0.0, 0.5, 0.0])) is None
    # clamped ends: an opacity that holds below the first knot covers the range
    assert check_transfer_covers(vol, vr.TransferFunction([0.0], white, [50.0], [0.3])) is None
    assert "all its opacities are 0" in check_transfer_covers(vol, vr.TransferFunction([0.0], white, [1.0], [0.0]))
    # constant interpolation: a step from a knot below the range holds over it
    step = vr.TransferFunction([0.0], white, [-1.0, 10.5], [0.0, 1.0], interpolation="constant")
    assert "[0.0, 10.0]" in check_transfer_covers(vol, step)
    assert check_transfer_covers(vol, vr.TransferFunction([0.0], white, [-1.0, 9.5], [0.0, 1.0],
                                                          interpolation="constant")) is None
    # log10: knots in decades
    logvol = vr.Volume(np.geomspace(1.0, 1e3, 27).reshape(3, 3, 3))
    assert check_transfer_covers(logvol, vr.TransferFunction([0.0], white, [5.0, 6.0], [0.0, 1.0],
                                                             scale="log10")) is not None
    assert check_transfer_covers(logvol, vr.TransferFunction([0.0], white, [2.0, 6.0], [0.0, 1.0],
                                                             scale="log10")) is None
    with pytest.warns(EmptyTransferWarning, match="whole value range"):
        warnings.warn(check_transfer_covers(vol, outside), EmptyTransferWarning, stacklevel=1)
    assert issubclass(EmptyTransferWarning, UserWarning)


def test_render_warns_when_the_transfer_function_hides_the_whole_volume():
    """The frictions' worst: a TF outside the data's range gave an empty image with no word."""
    import warnings

    values = np.linspace(0.0, 1.0, 6 * 7 * 8).reshape(6, 7, 8)
    volume = vr.Volume(values, vr.UniformGrid(origin=(0, 0, 0), spacing=(1, 1, 1)))
    off = vr.TransferFunction(color_positions=[0.0], colors=[[1, 1, 1]], opacity_positions=[5.0, 6.0],
                              opacities=[0.0, 1.0])
    scene = vr.default_scene(volume).replace(transfer=off)
    with pytest.warns(vr.EmptyTransferWarning, match=r"value range \[0.0, 1.0\].*knots lie in \[6.0, 6.0\]"):
        image = vr.render(scene, vr.RenderSettings(width=16, height=16, samples_per_ray=8))
    assert image[..., 3].max() == 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("error", vr.EmptyTransferWarning)  # a TF that shows something: no warning
        vr.render(vr.default_scene(volume), vr.RenderSettings(width=16, height=16, samples_per_ray=8))


def test_empty_and_saturated_frames_say_why():
    values = np.linspace(0.0, 1.0, 6 * 7 * 8).reshape(6, 7, 8)
    volume = vr.Volume(values, vr.UniformGrid(origin=(0, 0, 0), spacing=(1, 1, 1)))
    settings = vr.RenderSettings(width=16, height=16, samples_per_ray=8)
    scene = vr.default_scene(volume)
    behind = scene.replace(camera=vr.Camera.look_at((3, 3, -50), (3, 3, -100)))
    with pytest.warns(vr.EmptyFrameWarning, match="not in the camera's view"):
        vr.render(behind, settings)
    blinding = scene.replace(lights=(vr.AmbientLight(intensity=1e4),))
    with pytest.warns(vr.SaturatedFrameWarning, match=r"AmbientLight E \(10000.0, 10000.0, 10000.0\)"):
        vr.render(blinding, settings)
