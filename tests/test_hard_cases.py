"""Hard cases: numerically extreme but valid input must give a valid, accurate image.

"Valid" is the output contract of SPEC 6: float32 (H, W, 4), finite, RGB >= 0, alpha
in [0, 1] -- checked on every render here. "Accurate" is a closed form of SPEC 4/6
where there is one (homogeneous slabs seen along an axis), else the float64 path
against the independent float64 NumPy reference (``tests/reference.py``) and the
float32 path against the float64 one. Pixels with a live sample within rounding of one
of the model's discontinuities (domain faces, a hard cone edge, the specular N.L switch,
the termination threshold, ...) are left out of reference comparisons.

Known defects would be ``xfail(strict=True)`` with the reason (none at present).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import vrwarp as vr
from reference import fragile_pixels, render_reference
from strategies import assert_close, assert_valid_image, radiance_bound, sample_margins
from vrwarp import PaperClampWarning

PRECISIONS = ["float32", "float64"]

# ----------------------------------------------------------------------------- tolerances

# closed forms in float64: double rounding over <= 10^4 planes of O(1) values
CLOSED_F64 = 1e-9
# closed forms in float32: ~2^-24 per operation, a pow() per sample, <= a few hundred planes
CLOSED_F32 = 2e-5
CLOSED = {"float64": CLOSED_F64, "float32": CLOSED_F32}
# float64 kernels vs the float64 reference, relative to the scene's radiance bound (summation order only)
REF_F64 = 1e-9
# float32 vs float64 (relative to the radiance bound) for scenes of <= a few hundred planes
F32_VS_F64 = 1e-4
# the bound for >= 10,000 samples per ray: float32 within 1e-3 of float64 (alpha absolute,
# RGB relative to the radiance bound); measured ~7e-5
MANY_SAMPLES_F32 = 1e-3
# relative bound on alpha for a faint medium in float32 (what a transmittance accumulator must achieve)
FAINT_F32_REL = 1e-3
# faint medium in float64: 10^5 products of (1 - 1e-12)-ish factors each round by ~1e-16 (abs 1e-11 on T)
FAINT_F64_ABS = 1e-10
# a float32 transmittance next to 1 has ulp 2^-24 ~ 6e-8: below ~16 ulps alpha cannot be resolved
FAINT_F32_ABS = 1e-6
# equivalent scenes (scaled world, scaled data): the same arithmetic up to rounding of the scale factor
SCALED = {"float64": 1e-9, "float32": 1e-4}
# float32 subnormals carry fewer bits: 1e-40 / 2^-149 ~ 7e4, i.e. ~1.4e-5 relative per value
SUBNORMAL_F32 = 1e-3
# a pixel within this relative distance of a discontinuity may flip it
FRAGILE = {"float64": 1e-9, "float32": 1e-5}


# ----------------------------------------------------------------------------- helpers


def render(scene, settings):
    img = vr.render(scene, settings)
    assert_valid_image(img, settings, f"{settings.precision}")
    return img


def both(scene, **kw):
    """Render at both precisions (warnings silenced); every image checked for validity."""
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PaperClampWarning)
        for p in PRECISIONS:
            out[p] = render(scene, vr.RenderSettings(precision=p, **kw))
    return out


def check_reference(scene, imgs, *, min_checked=0.5, faces_only=False, **kw):
    """float64 vs the reference and float32 vs float64, fragile pixels excluded; returns the reference.

    ``faces_only``: exclude only pixels with a sample near a domain face (for scenes built to sit exactly
    on another discontinuity, with exactly representable numbers, so that both precisions agree on it).
    """
    st64 = vr.RenderSettings(precision="float64", **kw)
    ref, info = render_reference(scene, st64, return_info=True)
    scale = max(1.0, radiance_bound(scene, st64))
    margins = sample_margins(scene, st64)
    switch = margins["face"] if faces_only else np.minimum(margins["face"], margins["normal"])
    skip64 = switch < FRAGILE["float64"]
    skip32 = switch < FRAGILE["float32"]
    if not faces_only:
        skip64 |= fragile_pixels(info, FRAGILE["float64"])
        skip32 |= fragile_pixels(info, FRAGILE["float32"])
    assert skip32.mean() <= 1.0 - min_checked, f"{int(skip32.sum())} of {skip32.size} pixels fragile: bad scene"
    assert_close(imgs["float64"], ref, REF_F64, scale, skip64, "float64 vs reference")
    assert_close(imgs["float32"], imgs["float64"], F32_VS_F64, scale, skip32, "float32 vs float64")
    return ref


def translate(x, y, z):
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def smooth_field(shape=(6, 7, 9), seed=1):
    rng = np.random.default_rng(seed)
    x, y, z = (np.linspace(-0.5, 0.5, n) for n in shape)
    X, Y, Z = np.meshgrid(x, y, z, indexing="ij")
    return (0.5 + 0.25 * np.sin(3.1 * X + 0.4) * np.cos(2.3 * Y - 0.2) + 0.2 * np.sin(2.7 * Z + 1.3 * X + 0.5)
            + 0.04 * rng.normal(size=shape))


GRID = vr.UniformGrid(origin=(-0.47, -0.43, -0.41), spacing=(0.2, 0.15, 0.1))  # 6x7x9 nodes: 1.0 x 0.9 x 0.8
CENTRE = (0.03, 0.02, -0.01)


def field_volume(world_from_grid=None, values=None):
    return vr.Volume(smooth_field() if values is None else values, GRID,
                     world_from_grid=np.eye(4) if world_from_grid is None else world_from_grid)


def field_tf(opacity_scale=1.0, positions_scale=1.0):
    return vr.TransferFunction(
        color_positions=list(positions_scale * np.array([0.0, 0.35, 0.7, 1.0])),
        colors=[[0.9, 0.2, 0.1], [0.2, 0.8, 0.3], [0.1, 0.3, 1.0], [1.0, 1.0, 0.8]],
        opacity_positions=list(positions_scale * np.array([0.15, 0.4, 0.6, 0.95])),
        opacities=list(np.minimum(1.0, opacity_scale * np.array([0.0, 0.35, 0.1, 0.8]))))


MATERIAL = vr.Material(ka=0.3, kd=0.8, ks=0.5, shininess=12.0)


def lights(scale=1.0):
    """One or two of each kind, outside the volume (so r_min never matters)."""
    return [vr.AmbientLight(intensity=0.5),
            vr.DirectionalLight(direction=(-1.0, -1.0, -1.0), intensity=0.8),
            vr.PointLight(position=(1.5 * scale, 1.2 * scale, 1.8 * scale), intensity=6.0 * scale ** 2),
            vr.SpotLight(position=(2.0 * scale, 2.0 * scale, 2.0 * scale), axis=(-1.0, -1.0, -1.0), cone_angle=25.0,
                         softness=0.3, focus=2.0, focus_tint=(0.1, 0.2, 0.3), intensity=8.0 * scale ** 2)]


def field_scene(cam=None, **kw):
    base = dict(volume=field_volume(), transfer=field_tf(), material=MATERIAL, lights=lights(),
                camera=cam if cam is not None else vr.Camera.look_at((1.9, 1.4, 3.1), CENTRE))
    base.update(kw)
    return vr.Scene(**base)


# homogeneous box [0, 2]^3 (3x3x3 nodes, spacing 1, L_ref = 1) for closed forms
SLAB_COLOR = np.array([0.8, 0.5, 0.25])


def slab(a, *, shape=(3, 3, 3), value=0.5, material=None, lights_=(), unit_distance=None):
    """(volume, TF, material, lights) of a homogeneous box [0, nx-1] x [0, ny-1] x [0, nz-1] of opacity a."""
    vol = vr.Volume(np.full(shape, value), vr.UniformGrid())
    tf = vr.TransferFunction([0.0], [SLAB_COLOR], [0.0], [a], unit_distance=unit_distance)
    return vol, tf, material or vr.Material(shading=False), tuple(lights_)


def ortho_down(x, y, z=10.0, aperture=1.0, target_z=0.0):
    """Orthographic, looking down -Z from (x, y, z); an ``aperture``-unit-wide window (horizontal)."""
    return vr.Camera.look_at((x, y, z), (x, y, target_z), projection="orthographic",
                             horizontal_aperture=10 * aperture, vertical_aperture=10 * aperture)


def slab_alpha(a, length, l_ref=1.0):
    return 1.0 - (1.0 - a) ** (length / l_ref)


# ============================================================================= many samples per ray


@pytest.mark.parametrize("opacity_scale", [1.0, 0.01], ids=["moderate", "faint"])
def test_ten_thousand_samples_float32_tracks_float64(opacity_scale):
    scene = field_scene(transfer=field_tf(opacity_scale))
    imgs = both(scene, width=4, height=3, samples_per_ray=10_000, early_termination=0.0)
    scale = max(1.0, radiance_bound(scene))
    assert_close(imgs["float32"], imgs["float64"], MANY_SAMPLES_F32, scale, what="10^4 samples: float32 vs float64")
    assert imgs["float64"][..., 3].max() > 0.01 * opacity_scale, "the scene must be visible"


def test_ten_thousand_samples_float64_matches_reference():
    scene = field_scene()
    kw = dict(width=3, height=2, samples_per_ray=10_000, early_termination=0.0)
    img = render(scene, vr.RenderSettings(precision="float64", **kw))
    ref, info = render_reference(scene, vr.RenderSettings(precision="float64", **kw), return_info=True)
    assert_close(img, ref, REF_F64, max(1.0, radiance_bound(scene)), fragile_pixels(info, FRAGILE["float64"]),
                 "10^4 samples: float64 vs reference")


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("compositing", ["physical", "paper"])
def test_twenty_thousand_opaque_samples_keep_transmittance_in_range(compositing, precision):
    """T underflows towards 0 (and, in paper mode, is multiplied by LEN/L_ref << 1): never < 0, never > 1."""
    vol, tf, mat, _ = slab(0.9)
    scene = vr.Scene(volume=vol, transfer=tf, camera=ortho_down(1.0, 1.0), material=mat)
    with warnings.catch_warnings():
        warnings.simplefilter("error", PaperClampWarning)  # LEN/L_ref = 1e-4: nothing to clamp
        img = render(scene, vr.RenderSettings(width=2, height=2, samples_per_ray=20_000, precision=precision,
                                              compositing=compositing, early_termination=0.0))
    if compositing == "paper":  # T_N = ((1 - a) LEN/L_ref)^N = (1e-5)^20000: exactly 0
        np.testing.assert_array_equal(img[..., 3], 1.0)
    else:
        tol = CLOSED_F64 if precision == "float64" else MANY_SAMPLES_F32
        assert_close(img[..., 3], slab_alpha(0.9, 2.0), tol, what="alpha over 20,000 slabs")


# ============================================================================= very opaque, very faint


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("compositing", ["physical", "paper"])
@pytest.mark.parametrize("samples", [1, 2, 7, 1000])
def test_fully_opaque_takes_the_first_sample(samples, compositing, precision):
    """a = 1: A = 0 for any LEN, so C = I of the first live sample and alpha = 1 exactly."""
    vol, tf, mat, _ = slab(1.0)
    scene = vr.Scene(volume=vol, transfer=tf, camera=ortho_down(1.0, 1.0), material=mat)
    img = render(scene, vr.RenderSettings(width=3, height=2, samples_per_ray=samples, precision=precision,
                                          compositing=compositing, early_termination=0.0))
    np.testing.assert_array_equal(img[..., 3], 1.0)
    assert_close(img[..., :3], SLAB_COLOR, 0.0, what="opaque colour")  # only output rounding


@pytest.mark.parametrize("precision", PRECISIONS)
def test_fully_opaque_random_field_matches_reference(precision):
    scene = field_scene(transfer=vr.TransferFunction([0.0, 1.0], [[1.0, 0.2, 0.1], [0.1, 0.4, 1.0]], [0.0], [1.0]))
    kw = dict(width=6, height=5, samples_per_ray=37)
    imgs = both(scene, **kw)
    check_reference(scene, imgs, **kw)
    covered = imgs[precision][..., 3] > 0
    assert covered.any() and np.all(imgs[precision][..., 3][covered] == 1.0)


FAINT_A = 1e-7
FAINT_SLABS = 100_000


def _faint(unit_distance):
    vol, tf, mat, _ = slab(FAINT_A, shape=(2, 2, 2), unit_distance=unit_distance)  # depth 1
    return vr.Scene(volume=vol, transfer=tf, camera=ortho_down(0.5, 0.5, aperture=0.5), material=mat)


@pytest.mark.parametrize("precision", PRECISIONS)
def test_faint_medium_thin_converges_to_closed_form(precision):
    """a = 1e-7 over a depth of one L_ref, cut into 10^5 slabs: alpha = 1 - (1 - a)^1 = 1e-7."""
    img = render(_faint(1.0), vr.RenderSettings(width=1, height=1, samples_per_ray=FAINT_SLABS,
                                                precision=precision, early_termination=0.0))
    want = slab_alpha(FAINT_A, 1.0)
    tol = FAINT_F64_ABS if precision == "float64" else FAINT_F32_ABS
    assert abs(float(img[0, 0, 3]) - want) <= tol
    np.testing.assert_allclose(img[0, 0, :3], SLAB_COLOR * want, atol=tol)


def _faint_thick(precision):
    """a = 1e-7 per slab over 10^5 slabs of one L_ref each: alpha = 1 - (1 - a)^(10^5) ~ 0.00995."""
    img = render(_faint(1.0 / FAINT_SLABS), vr.RenderSettings(width=1, height=1, samples_per_ray=FAINT_SLABS,
                                                              precision=precision, early_termination=0.0))
    return img, slab_alpha(FAINT_A, float(FAINT_SLABS))


def test_faint_medium_thick_float64_converges_to_closed_form():
    img, want = _faint_thick("float64")
    assert abs(float(img[0, 0, 3]) - want) <= FAINT_F64_ABS + 2.0 ** -24 * want
    np.testing.assert_allclose(img[0, 0, :3], SLAB_COLOR * want, rtol=2.0 ** -24, atol=FAINT_F64_ABS)


def test_faint_medium_thick_float32_converges_to_closed_form():
    img, want = _faint_thick("float32")
    assert abs(float(img[0, 0, 3]) - want) <= FAINT_F32_REL * want
    np.testing.assert_allclose(img[0, 0, :3], SLAB_COLOR * want, rtol=FAINT_F32_REL)


# ============================================================================= early termination


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("eps_t", [1e-4, 1e-2, 0.2])
def test_early_termination_error_is_bounded(eps_t, precision):
    """|image(eps_T) - image(0)| <= eps_T * (largest shaded radiance) in RGB, <= eps_T in alpha."""
    scene = field_scene(transfer=field_tf(opacity_scale=4.0))
    kw = dict(width=6, height=5, sampling_distance=0.03, precision=precision)
    full = render(scene, vr.RenderSettings(early_termination=0.0, **kw)).astype(np.float64)
    cut = render(scene, vr.RenderSettings(early_termination=eps_t, **kw)).astype(np.float64)
    r = radiance_bound(scene)
    rounding = CLOSED[precision] * max(1.0, r)
    diff = np.abs(cut - full)
    assert diff[..., :3].max() <= eps_t * r + rounding, (diff[..., :3].max(), eps_t * r)
    assert diff[..., 3].max() <= eps_t + CLOSED[precision]
    opaque = full[..., 3] >= 1.0 - eps_t
    assert opaque.sum() >= 3, "the scene must have opaque pixels"
    assert diff[opaque][:, :3].max() <= eps_t * r + rounding
    # a terminated ray keeps its T: alpha stays >= 1 - eps_T on those pixels, never reaches beyond 1
    assert np.all(cut[opaque][:, 3] >= 1.0 - eps_t - CLOSED[precision])


@pytest.mark.parametrize("precision", PRECISIONS)
def test_early_termination_one_stops_after_the_first_sample(precision):
    """eps_T = 1: only a ray's first live sample (T = 1 >= 1) is composited."""
    vol, tf, mat, _ = slab(0.4)
    scene = vr.Scene(volume=vol, transfer=tf, camera=ortho_down(1.0, 1.0), material=mat)
    img = render(scene, vr.RenderSettings(width=2, height=2, samples_per_ray=8, precision=precision,
                                          early_termination=1.0))
    want = slab_alpha(0.4, 2.0 / 8)
    assert_close(img, np.concatenate([SLAB_COLOR * want, [want]]), CLOSED[precision], what="eps_T = 1")


# ============================================================================= gradients: none, tiny, threshold


AMBIENT_AND_ALL = [vr.AmbientLight(color=(1.0, 0.9, 0.8), intensity=0.7)] + lights()[1:]


@pytest.mark.parametrize("precision", PRECISIONS)
def test_constant_field_is_ambient_only(precision):
    """Zero gradient everywhere: g_eps = 0 and |g| = 0 <= g_eps, so only ka * c * E_ambient remains."""
    mat = vr.Material(ka=0.4, kd=0.9, ks=0.7, shininess=0.0)  # 0^0 = 1 would light everything if N leaked
    vol, tf, _, _ = slab(0.3)
    scene = vr.Scene(volume=vol, transfer=tf, camera=ortho_down(1.0, 1.0), material=mat, lights=AMBIENT_AND_ALL)
    img = render(scene, vr.RenderSettings(width=3, height=2, samples_per_ray=9, precision=precision))
    alpha = slab_alpha(0.3, 2.0)
    want_rgb = 0.4 * SLAB_COLOR * np.array([1.0, 0.9, 0.8]) * 0.7 * alpha
    assert_close(img, np.concatenate([want_rgb, [alpha]]), CLOSED[precision], what="constant field")


def _threshold_scene(k):
    """Node gradients (s, 0, 0) with s = k * g_eps on cells x in [0, 3], and slope 1 (the maximum) beyond x = 4."""
    s = k * 1e-6
    f = np.array([s * i if i <= 4 else 4 * s + (i - 4) for i in range(8)])
    vol = vr.Volume(np.broadcast_to(f[:, None, None], (8, 3, 3)).copy(), vr.UniformGrid())
    tf = vr.TransferFunction([0.0], [SLAB_COLOR], [0.0], [0.3])
    cam = vr.Camera.look_at((1.5, 1.0, 10.0), (1.5, 1.0, 0.0), projection="orthographic", horizontal_aperture=20.0,
                            vertical_aperture=10.0)  # x in [0.5, 2.5], y in [0.5, 1.5]
    mat = vr.Material(ka=0.2, kd=0.8, ks=0.0)
    # N = (-1, 0, 0); L = -(1, 0, -1)/sqrt2: N.L = 1/sqrt2
    return vr.Scene(volume=vol, transfer=tf, camera=cam, material=mat,
                    lights=[vr.AmbientLight(), vr.DirectionalLight(direction=(1.0, 0.0, -1.0))])


THRESHOLD_ALPHA = slab_alpha(0.3, 2.0)
NO_NORMAL = 0.2 * SLAB_COLOR * THRESHOLD_ALPHA
WITH_NORMAL = (0.2 + 0.8 / math.sqrt(2.0)) * SLAB_COLOR * THRESHOLD_ALPHA


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("k,want", [(0.5, NO_NORMAL), (2.0, WITH_NORMAL)], ids=["half_g_eps", "twice_g_eps"])
def test_gradient_near_g_eps(k, want, precision):
    img = render(_threshold_scene(k), vr.RenderSettings(width=4, height=2, samples_per_ray=8, precision=precision))
    assert_close(img, np.concatenate([want, [THRESHOLD_ALPHA]]), CLOSED[precision], what=f"|g| = {k} g_eps")


@pytest.mark.parametrize("precision", PRECISIONS)
def test_gradient_exactly_g_eps(precision):
    """|g| = g_eps up to rounding: each sample may go either way, but never NaN, and nothing in between."""
    img = render(_threshold_scene(1.0), vr.RenderSettings(width=4, height=2, samples_per_ray=8, precision=precision))
    tol = CLOSED[precision] + 2.0 ** -24 * WITH_NORMAL  # + the float32 output rounding
    assert np.all(img[..., :3] >= NO_NORMAL - tol) and np.all(img[..., :3] <= WITH_NORMAL + tol)
    assert_close(img[..., 3], THRESHOLD_ALPHA, CLOSED[precision], what="alpha")


@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
def test_single_nonzero_node(projection):
    """Zero gradient except around one node: no NaN; ambient-only where there is no normal (as the reference)."""
    values = np.zeros((6, 7, 9))
    values[2, 4, 5] = 1.0
    tf = vr.TransferFunction([0.0, 1.0], [[0.2, 0.4, 0.9], [1.0, 0.8, 0.2]], [0.0, 0.5, 1.0], [0.05, 0.5, 0.9])
    cam = vr.Camera.look_at((1.9, 1.4, 3.1), CENTRE, projection=projection, horizontal_aperture=20.955,
                            vertical_aperture=15.2908)
    scene = field_scene(cam=cam, volume=field_volume(values=values), transfer=tf, lights=AMBIENT_AND_ALL)
    kw = dict(width=6, height=5, sampling_distance=0.05)
    imgs = both(scene, **kw)
    check_reference(scene, imgs, **kw)
    ambient_only = render(scene.replace(lights=AMBIENT_AND_ALL[:1]), vr.RenderSettings(precision="float64", **kw))
    assert np.any(np.abs(imgs["float64"] - ambient_only) > 1e-3), "the node's neighbourhood must be lit"


# ============================================================================= lights


def _spot(cone, softness, focus, position=(1.3, 0.9, 1.6), intensity=5.0, radius=0.0):
    aim = np.asarray(CENTRE) - np.asarray(position)
    return vr.SpotLight(position=position, axis=tuple(aim + np.array([0.05, -0.03, 0.02])), cone_angle=cone,
                        softness=softness, focus=focus, focus_tint=(0.2, 0.1, 0.0), radius=radius,
                        intensity=intensity)


SPOT_KW = dict(width=6, height=5, sampling_distance=0.05)


@pytest.mark.parametrize("focus", [0.0, 1e4])
@pytest.mark.parametrize("softness", [0.0, 1.0])
@pytest.mark.parametrize("cone", [0.0, 90.0, 180.0])
def test_spot_shaping_extremes(cone, softness, focus):
    scene = field_scene(lights=[vr.AmbientLight(intensity=0.2), _spot(cone, softness, focus)])
    check_reference(scene, both(scene, **SPOT_KW), **SPOT_KW)


@pytest.mark.parametrize("precision", PRECISIONS)
def test_spot_cone_zero_lights_nothing_off_axis(precision):
    """cone 0: lit only where theta == 0 exactly; no sample of this scene is on the axis."""
    amb = vr.AmbientLight(intensity=0.2)
    with_spot = render(field_scene(lights=[amb, _spot(0.0, 0.0, 0.0)]), vr.RenderSettings(precision=precision,
                                                                                        **SPOT_KW))
    without = render(field_scene(lights=[amb]), vr.RenderSettings(precision=precision, **SPOT_KW))
    assert_close(with_spot, without, CLOSED[precision], what="cone 0")


@pytest.mark.parametrize("precision", PRECISIONS)
def test_spot_cone_180_without_focus_is_a_point_light(precision):
    """cone 180, softness 0: cone factor 1 everywhere; focus 0: max(cos, 0)^0 = 1 (0^0 = 1): S = 1/r^2."""
    pos = (1.3, 0.9, 1.6)
    spot = vr.SpotLight(position=pos, axis=(0.3, -1.0, 0.2), cone_angle=180.0, softness=0.0, focus=0.0,
                        intensity=5.0)
    a = render(field_scene(lights=[spot]), vr.RenderSettings(precision=precision, **SPOT_KW))
    b = render(field_scene(lights=[vr.PointLight(position=pos, intensity=5.0)]),
               vr.RenderSettings(precision=precision, **SPOT_KW))
    assert_close(a, b, CLOSED[precision], max(1.0, float(b[..., :3].max())), what="spot 180 vs point")


@pytest.mark.parametrize("shininess", [0.0, 1e4])
def test_shininess_extremes(shininess):
    scene = field_scene(material=vr.Material(ka=0.2, kd=0.6, ks=0.9, shininess=shininess))
    check_reference(scene, both(scene, **SPOT_KW), **SPOT_KW)


def _on_sample_scene(light, colors=((1.0, 1.0, 1.0), (1.0, 0.5, 0.2))):
    """Orthographic 3x3 view down -Z; the centre ray is x = y = 0 exactly and samples_per_ray=4 puts its samples
    at z = 0.75, 0.25, -0.25, -0.75 exactly (box [-1, 1]^3, eye at z = 5)."""
    vals = np.linspace(0.0, 1.0, 27).reshape(3, 3, 3)
    vol = vr.Volume(vals, vr.UniformGrid(origin=(-1.0, -1.0, -1.0)))
    tf = vr.TransferFunction([0.0, 1.0], list(colors), [0.0, 1.0], [0.3, 0.6])
    cam = vr.Camera.look_at((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), projection="orthographic", horizontal_aperture=15.0,
                            vertical_aperture=15.0)  # pixel rays at x, y in {-0.5, 0, 0.5}
    return vr.Scene(volume=vol, transfer=tf, camera=cam, material=vr.Material(), lights=[light])


ON_SAMPLE_KW = dict(width=3, height=3, samples_per_ray=4)


@pytest.mark.parametrize("radius", [0.0, 0.1])
@pytest.mark.parametrize("kind", ["point", "spot"])
def test_light_exactly_at_a_sample(kind, radius):
    """r = 0 at that sample: L = 0, no diffuse or specular from it; S stays 1/r_min^2 elsewhere."""
    pos = (0.0, 0.0, 0.25)
    light = (vr.PointLight(position=pos, radius=radius, intensity=2.0) if kind == "point" else
             vr.SpotLight(position=pos, axis=(0.0, 0.0, -1.0), cone_angle=60.0, softness=0.5, radius=radius,
                          intensity=2.0))
    scene = _on_sample_scene(light)
    # the centre pixel's sample at the light has N.L = 0 exactly (L = 0) in both precisions: not fragile here
    check_reference(scene, both(scene, **ON_SAMPLE_KW), faces_only=True, **ON_SAMPLE_KW)


@pytest.mark.parametrize("kind", ["point", "spot"])
def test_light_inside_the_volume(kind):
    pos = (0.11, -0.07, 0.05)
    light = (vr.PointLight(position=pos, intensity=0.5) if kind == "point" else
             vr.SpotLight(position=pos, axis=(0.2, 1.0, -0.3), cone_angle=70.0, softness=0.4, focus=3.0,
                          intensity=0.5))
    scene = field_scene(lights=[vr.AmbientLight(intensity=0.2), light])
    check_reference(scene, both(scene, **SPOT_KW), **SPOT_KW)


@pytest.mark.parametrize("kind", ["directional", "point", "spot", "ambient"])
def test_intensity_1e30(kind):
    """Radiance ~1e30 is far inside float32's range: finite and as accurate, relative to it, as intensity 1."""
    light = {"directional": vr.DirectionalLight(direction=(-1.0, -1.0, -1.0), intensity=1e30),
             "point": vr.PointLight(position=(1.5, 1.2, 1.8), intensity=1e30),
             "spot": _spot(40.0, 0.5, 1.0, intensity=1e30),
             "ambient": vr.AmbientLight(intensity=1e30)}[kind]
    scene = field_scene(lights=[light])
    check_reference(scene, both(scene, **SPOT_KW), **SPOT_KW)


@pytest.mark.parametrize("precision", PRECISIONS)
def test_intensity_0_is_no_light(precision):
    base = field_scene(lights=[vr.AmbientLight(intensity=0.3)])
    dark = base.replace(lights=list(base.lights) + [vr.PointLight(position=(0.0, 0.0, 0.0), intensity=0.0),
                                                    vr.SpotLight(position=(1.0, 1.0, 1.0), intensity=0.0),
                                                    vr.DirectionalLight(intensity=0.0)])
    st_ = vr.RenderSettings(precision=precision, **SPOT_KW)
    np.testing.assert_array_equal(render(dark, st_), render(base, st_))


@pytest.mark.parametrize("precision,offset", [("float32", 1e-5), ("float64", 2e-6)])
def test_intensity_1e30_next_to_a_sample_stays_finite(precision, offset):
    """E/r^2 beyond FLT_MAX (float32 kernel; the float64 path's float32 pixels), and 0 * inf in a zero colour
    channel: saturated, never inf or NaN."""
    light = vr.PointLight(position=(0.0, 0.0, 0.75 + offset), intensity=1e30)
    scene = _on_sample_scene(light, colors=((1.0, 0.0, 1.0), (1.0, 0.0, 0.2)))  # green 0: 0 * inf
    render(scene, vr.RenderSettings(precision=precision, **ON_SAMPLE_KW))


# ============================================================================= rays, faces, views


FACE_RAYS = {"face_x0": (0.0, 1.0), "face_x2": (2.0, 1.0), "face_y0": (1.0, 0.0), "face_y2": (1.0, 2.0),
             "edge_00": (0.0, 0.0), "edge_22": (2.0, 2.0), "edge_02": (0.0, 2.0), "interior": (1.3, 0.7)}


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("ray", list(FACE_RAYS))
def test_rays_grazing_faces_and_edges(ray, precision):
    """A ray lying in a face or an edge of the closed box is inside it all the way: full path length."""
    x, y = FACE_RAYS[ray]
    vol, tf, mat, _ = slab(0.3)
    cam = vr.Camera.look_at((x, y, 10.0), (x, y, 0.0), projection="orthographic")
    img = render(vr.Scene(volume=vol, transfer=tf, camera=cam, material=mat),
                 vr.RenderSettings(width=1, height=1, samples_per_ray=6, precision=precision))
    alpha = slab_alpha(0.3, 2.0)
    assert_close(img[0, 0], np.concatenate([SLAB_COLOR * alpha, [alpha]]), CLOSED[precision], what=ray)


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("where", [(-1e-5, 1.0), (2.0 + 1e-5, 1.0), (1.0, -1e-5), (-1e-5, -1e-5)])
def test_rays_just_outside_faces_miss(where, precision):
    x, y = where
    vol, tf, mat, _ = slab(0.3)
    cam = vr.Camera.look_at((x, y, 10.0), (x, y, 0.0), projection="orthographic")
    img = render(vr.Scene(volume=vol, transfer=tf, camera=cam, material=mat),
                 vr.RenderSettings(width=1, height=1, samples_per_ray=6, precision=precision))
    np.testing.assert_array_equal(img, 0.0)


@pytest.mark.parametrize("precision", PRECISIONS)
def test_ray_touching_a_corner(precision):
    """A diagonal ray through the corner (2, 2, 0) only: at most one sample's opacity, and finite."""
    vol, tf, mat, _ = slab(0.3)
    d = np.array([1.0, -1.0, 1.0]) / math.sqrt(3.0)  # (2 + u, 2 - u, u): outside the box for every u != 0
    corner = np.array([2.0, 2.0, 0.0])
    cam = vr.Camera.look_at(tuple(corner + 5 * d), tuple(corner), up=(0.0, 0.0, 1.0), projection="orthographic")
    st_ = vr.RenderSettings(width=1, height=1, samples_per_ray=7, precision=precision)
    img = render(vr.Scene(volume=vol, transfer=tf, camera=cam, material=mat), st_)
    assert img[0, 0, 3] <= slab_alpha(0.3, 2.0 * math.sqrt(3.0) / 7) + CLOSED[precision]


@pytest.mark.parametrize("precision", PRECISIONS)
def test_sample_exactly_on_the_back_face(precision):
    """Box depth 3, sampling distance 2: planes at depths 1 and 3 into the box; the second is on the back face
    (closed box: live, with its full LEN = 2). alpha = 1 - (1 - a)^4."""
    vol, tf, mat, _ = slab(0.3, shape=(3, 3, 4))
    scene = vr.Scene(volume=vol, transfer=tf, camera=ortho_down(1.0, 1.0), material=mat)
    img = render(scene, vr.RenderSettings(width=2, height=2, sampling_distance=2.0, precision=precision))
    alpha = slab_alpha(0.3, 4.0)
    assert_close(img, np.concatenate([SLAB_COLOR * alpha, [alpha]]), CLOSED[precision], what="back face sample")


# view direction -> (axis, side of the eye, up): "-x" looks down -X from the +X side
AXES = {"-x": (0, 1.0, (0, 0, 1)), "+x": (0, -1.0, (0, 1, 0)), "-y": (1, 1.0, (0, 0, 1)),
        "+y": (1, -1.0, (1, 0, 0)), "-z": (2, 1.0, (0, 1, 0)), "+z": (2, -1.0, (1, 0, 0))}


def _axis_eye(axis, centre, distance):
    a, side, up = AXES[axis]
    eye = np.array(centre, dtype=float)
    eye[a] += side * distance
    return eye, up


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("axis", list(AXES))
def test_axis_aligned_orthographic_views_closed_form(axis, precision):
    """View directions with components exactly 0 and +-1 through a 2 x 3 x 4 box: alpha over the axis's extent."""
    vol = vr.Volume(np.full((3, 4, 5), 0.5), vr.UniformGrid())  # box [0, 2] x [0, 3] x [0, 4]
    tf = vr.TransferFunction([0.0], [SLAB_COLOR], [0.0], [0.2])
    centre = (1.0, 1.5, 2.0)
    eye, up = _axis_eye(axis, centre, 10.0)
    cam = vr.Camera.look_at(tuple(eye), centre, up=up, projection="orthographic", horizontal_aperture=10.0,
                            vertical_aperture=10.0)  # a 1 x 1 window inside every face
    assert set(np.abs(cam.basis()[3])) == {0.0, 1.0}
    img = render(vr.Scene(volume=vol, transfer=tf, camera=cam, material=vr.Material(shading=False)),
                 vr.RenderSettings(width=3, height=2, samples_per_ray=5, precision=precision))
    alpha = slab_alpha(0.2, (2.0, 3.0, 4.0)[AXES[axis][0]])
    assert_close(img, np.concatenate([SLAB_COLOR * alpha, [alpha]]), CLOSED[precision], what=f"view {axis}")


@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
@pytest.mark.parametrize("axis", list(AXES))
def test_axis_aligned_views_match_reference(axis, projection):
    eye, up = _axis_eye(axis, CENTRE, 3.0)
    cam = vr.Camera.look_at(tuple(eye), CENTRE, up=up, projection=projection, horizontal_aperture=14.0,
                            vertical_aperture=12.0, focal_length=25.0)
    scene = field_scene(cam=cam)
    kw = dict(width=6, height=5, sampling_distance=0.037)
    check_reference(scene, both(scene, **kw), **kw)


FOV179 = 20.955 / 2.0 / math.tan(math.radians(179.0 / 2.0))


@pytest.mark.parametrize("where", ["outside", "inside"])
def test_perspective_179_degrees(where):
    # pixel rays are 57..87 degrees off axis: the outside eye is 0.004 above the top face (z = 0.39)
    eye, target = {"outside": ((0.03, 0.02, 0.394), (0.03, 0.02, -1.0)),
                   "inside": ((0.05, -0.03, 0.1), (0.3, 0.2, -2.0))}[where]
    cam = vr.Camera.look_at(eye, target, focal_length=FOV179, clipping_range=(1e-3, 100.0))
    scene = field_scene(cam=cam)
    kw = dict(width=6, height=5, samples_per_ray=300)
    imgs = both(scene, **kw)
    check_reference(scene, imgs, min_checked=0.3, **kw)
    assert imgs["float64"][..., 3].max() > 0.05, "the wide view must see the volume"


CAMERAS = {
    "inside_perspective": lambda: vr.Camera.look_at((0.06, 0.03, 0.12), (-0.5, -0.2, -0.9), focal_length=18.0,
                                                    clipping_range=(0.03, 100.0)),
    "inside_orthographic": lambda: vr.Camera.look_at((0.06, 0.03, 0.12), (-0.5, -0.2, -0.9),
                                                     projection="orthographic", horizontal_aperture=6.0,
                                                     vertical_aperture=4.5),
    # the box's z faces are at -0.41 and 0.39 (grid origin -0.41, 9 nodes of 0.1)
    "on_face_looking_in": lambda: vr.Camera.look_at((0.05, 0.02, 0.39), (0.05, 0.02, -1.0), focal_length=20.0),
    "near_clip_cuts": lambda: vr.Camera.look_at((1.9, 1.4, 3.1), CENTRE, clipping_range=(3.6, 100.0)),
    "far_clip_cuts": lambda: vr.Camera.look_at((1.9, 1.4, 3.1), CENTRE, clipping_range=(0.1, 3.7)),
    "both_clips_cut": lambda: vr.Camera.look_at((1.9, 1.4, 3.1), CENTRE, clipping_range=(3.55, 3.75)),
}


@pytest.mark.parametrize("camera", list(CAMERAS))
def test_camera_placements_match_reference(camera):
    scene = field_scene(cam=CAMERAS[camera]())
    kw = dict(width=6, height=5, sampling_distance=0.04)
    imgs = both(scene, **kw)
    check_reference(scene, imgs, **kw)
    assert imgs["float64"][..., 3].max() > 0.01, "the volume must be seen"


@pytest.mark.parametrize("camera", [
    "behind", "on_face_looking_out", "clipped_before", "clipped_after"])
def test_camera_sees_nothing_gives_background(camera):
    cam = {
        "behind": vr.Camera.look_at((0.0, 0.0, 3.0), (0.0, 0.0, 6.0)),
        "on_face_looking_out": vr.Camera.look_at((0.05, 0.02, 0.39), (0.05, 0.02, 2.0)),
        "clipped_before": vr.Camera.look_at((1.9, 1.4, 3.1), CENTRE, clipping_range=(0.1, 2.0)),
        "clipped_after": vr.Camera.look_at((1.9, 1.4, 3.1), CENTRE, clipping_range=(10.0, 20.0)),
    }[camera]
    bg = (0.25, 0.5, 1.0)
    for p in PRECISIONS:
        img = render(field_scene(cam=cam), vr.RenderSettings(width=4, height=3, precision=p, background=bg))
        np.testing.assert_array_equal(img[..., :3], np.broadcast_to(np.float32(bg), (3, 4, 3)))
        np.testing.assert_array_equal(img[..., 3], 0.0)


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("clip", [(10.5, 100.0), (0.1, 11.5), (10.25, 11.0)])
def test_clipping_range_cuts_slab_closed_form(clip, precision):
    """Orthographic down -Z from z = 12 through the box z in [0, 2]: the clipped depth range is what is seen."""
    vol, tf, mat, _ = slab(0.3)
    cam = vr.Camera.look_at((1.0, 1.0, 12.0), (1.0, 1.0, 0.0), projection="orthographic", horizontal_aperture=10.0,
                            vertical_aperture=10.0, clipping_range=clip)
    img = render(vr.Scene(volume=vol, transfer=tf, camera=cam, material=mat),
                 vr.RenderSettings(width=2, height=2, samples_per_ray=16, precision=precision))
    seen = min(clip[1], 12.0) - max(clip[0], 10.0)
    alpha = slab_alpha(0.3, seen)
    assert_close(img, np.concatenate([SLAB_COLOR * alpha, [alpha]]), CLOSED[precision], what=f"clip {clip}")


# ============================================================================= sizes and scales


@pytest.mark.parametrize("size", [(1, 1), (1, 7), (7, 1), (13, 2)], ids=lambda s: f"{s[0]}x{s[1]}")
def test_degenerate_image_sizes(size):
    scene = field_scene()
    kw = dict(width=size[0], height=size[1], sampling_distance=0.04)
    imgs = both(scene, **kw)
    check_reference(scene, imgs, min_checked=0.0, **kw)


@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
def test_two_by_two_by_two_volume(projection):
    values = np.array([[[0.1, 0.9], [0.4, 0.3]], [[0.8, 0.2], [0.6, 0.7]]])
    vol = vr.Volume(values, vr.UniformGrid(origin=(-0.5, -0.45, -0.4), spacing=(1.0, 0.9, 0.8)))
    cam = vr.Camera.look_at((1.9, 1.4, 3.1), CENTRE, projection=projection, horizontal_aperture=20.955,
                            vertical_aperture=15.2908)
    scene = field_scene(cam=cam, volume=vol)
    kw = dict(width=6, height=5, sampling_distance=0.07)
    check_reference(scene, both(scene, **kw), **kw)


def _scaled(s, projection):
    m = np.diag([s, s, s, 1.0])
    eye = np.array([1.9, 1.4, 3.1]) * s
    cam = vr.Camera.look_at(tuple(eye), tuple(np.asarray(CENTRE) * s), projection=projection,
                            horizontal_aperture=20.955 * (s if projection == "orthographic" else 1.0),
                            vertical_aperture=15.2908 * (s if projection == "orthographic" else 1.0),
                            clipping_range=(1e-3 * s, 1e6 * s))
    return field_scene(cam=cam, volume=field_volume(world_from_grid=m), lights=lights(s))


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
@pytest.mark.parametrize("s", [1e6, 1e-6])
def test_world_scale(s, projection, precision):
    """Scaling the world (volume, camera, lights; point intensities by s^2) leaves the image unchanged."""
    _assert_scale_free(lambda f: _scaled(f, projection), s, precision, f"world scale {s:g}")


def _assert_scale_free(scene_at, factor, precision, what):
    """scene_at(factor) renders as scene_at(1), up to SCALED[precision] outside fragile pixels."""
    kw = dict(width=6, height=5, sampling_distance=0.04, precision=precision)
    base = render(scene_at(1.0), vr.RenderSettings(**kw))
    scaled = render(scene_at(factor), vr.RenderSettings(**kw))
    _, info = render_reference(scene_at(1.0), vr.RenderSettings(**{**kw, "precision": "float64"}), return_info=True)
    assert_close(scaled, base, SCALED[precision], max(1.0, float(base.max())),
                 fragile_pixels(info, FRAGILE[precision]), what)


def _data_scaled(factor, shading, dtype=np.float64):
    vol = field_volume(values=(smooth_field() * factor).astype(dtype))
    mat = MATERIAL if shading else vr.Material(shading=False)
    return field_scene(volume=vol, transfer=field_tf(positions_scale=factor), material=mat)


@pytest.mark.parametrize("shading", [False, True], ids=["unshaded", "shaded"])
@pytest.mark.parametrize("precision,factor", [
    ("float64", 1e30), ("float64", 1e-30), ("float32", 1e30), ("float32", 1e-30), ("float64", 1e-310)])
def test_data_scale(factor, precision, shading):
    """Data and TF positions scaled by the same factor: the same image (normals are scale-free, g_eps relative;
    |g| must not overflow or underflow in g.g: |g| ~ 1e30 or 1e-30 in float32, 1e-309 in float64)."""
    _assert_scale_free(lambda f: _data_scaled(f, shading), factor, precision, f"data x {factor:g}")


@pytest.mark.parametrize("shading", [False, True], ids=["unshaded", "shaded"])
def test_float32_subnormal_data(shading):
    """float32 data and TF positions around 1e-40 (subnormal): valid output, close to the unit-scale image
    when unshaded (subnormals carry ~16 bits); shaded samples must at least stay finite."""
    kw = dict(width=6, height=5, sampling_distance=0.04, precision="float32")
    scaled = render(_data_scaled(1e-40, shading, np.float32), vr.RenderSettings(**kw))
    assert np.isfinite(scaled).all()
    if not shading:
        base = render(_data_scaled(1.0, shading), vr.RenderSettings(**kw))
        assert_close(scaled, base, SUBNORMAL_F32, max(1.0, float(base.max())), what="subnormal data")


# ============================================================================= paper compositing clamp


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("a", [0.0, 0.2, 0.75])
def test_paper_clamp_closed_form_and_reported_once(a, precision):
    """LEN/L_ref = 3: (1 - a) * 3 > 1 would grow T; it is clamped (T never grows) and warned once per render."""
    vol, tf, mat, _ = slab(a, unit_distance=2.0 / 3 / 3)  # depth 2, 3 planes: dt = 2/3 = 3 L_ref
    scene = vr.Scene(volume=vol, transfer=tf, camera=ortho_down(1.0, 1.0), material=mat)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        img = render(scene, vr.RenderSettings(width=2, height=2, samples_per_ray=3, precision=precision,
                                              compositing="paper", early_termination=0.0))
    t, c = 1.0, 0.0
    for _ in range(3):
        c += a * t
        t = min(t, t * (1.0 - a) * 3.0)
    assert_close(img, np.concatenate([SLAB_COLOR * c, [1.0 - t]]), CLOSED[precision], what=f"paper a={a}")
    clamped = (1.0 - a) * 3.0 > 1.0
    assert sum(issubclass(w.category, PaperClampWarning) for w in caught) == (1 if clamped else 0)
    assert 0.0 <= img[..., 3].min() and img[..., 3].max() <= 1.0


@pytest.mark.parametrize("precision", PRECISIONS)
def test_paper_clamp_random_scene_matches_reference(precision):
    """Perspective rays (LEN/L_ref varies per pixel, > 1 at the sides) over a random field: as the reference."""
    scene = field_scene()
    kw = dict(width=6, height=5, sampling_distance=0.1, compositing="paper")
    _, info = render_reference(scene, vr.RenderSettings(precision="float64", **kw), return_info=True)
    assert info["paper_clamped"], "the scene must need the clamp"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        render(scene, vr.RenderSettings(precision=precision, **kw))
    assert sum(issubclass(w.category, PaperClampWarning) for w in caught) == 1
    check_reference(scene, both(scene, **kw), **kw)


@pytest.mark.parametrize("view", ["volume_in_view", "volume_out_of_view"])
def test_huge_exposure_and_background_stay_finite(view):
    """exposure * (C + T * background) = 1e20 * 1e20: saturated at the float32 maximum, in the kernels and in
    the background-only path."""
    vol, tf, mat, _ = slab(0.5)
    target = (1.0, 1.0, 0.0) if view == "volume_in_view" else (1.0, 1.0, 20.0)
    cam = vr.Camera.look_at((1.0, 1.0, 10.0), target, exposure_scale=1e20)
    for p in PRECISIONS:
        render(vr.Scene(volume=vol, transfer=tf, camera=cam, material=mat),
               vr.RenderSettings(width=2, height=2, precision=p, background=(1e20, 0.0, 1.0)))


def test_nearly_opaque_thin_slabs_float32_tracks_float64():
    vol, tf, mat, _ = slab(0.999999, unit_distance=10.0)  # depth 2, one sample: LEN/L_ref = 0.2
    scene = vr.Scene(volume=vol, transfer=tf, camera=ortho_down(1.0, 1.0), material=mat)
    imgs = both(scene, width=2, height=2, samples_per_ray=1)
    assert_close(imgs["float64"][..., 3], slab_alpha(0.999999, 2.0, 10.0), CLOSED_F64, what="float64")
    assert_close(imgs["float32"], imgs["float64"], CLOSED_F32, what="float32 vs float64 near a = 1")


@pytest.mark.parametrize("precision,big", [("float32", 3e38), ("float64", 1.7e308)])
@pytest.mark.parametrize("compositing", ["physical", "paper"])
def test_data_near_the_float_maximum(compositing, precision, big):
    """Data and knots scaled to near the float maximum: the image of the same scene at unit scale."""
    def scene(scale):
        vals = np.linspace(-1.0, 1.0, 27).reshape(3, 3, 3) * scale
        vol = vr.Volume(vals, vr.UniformGrid(origin=(-1.0, -1.0, -1.0)))
        tf = vr.TransferFunction([-scale, scale], [[1.0, 1.0, 1.0], [1.0, 0.5, 0.2]], [-scale, scale], [0.3, 0.6])
        cam = vr.Camera.look_at((0.3, 0.2, 5.0), (0.0, 0.0, 0.0), projection="orthographic",
                                horizontal_aperture=15.0, vertical_aperture=15.0)
        return vr.Scene(volume=vol, transfer=tf, camera=cam, material=vr.Material(shading=False))

    kw = dict(width=4, height=3, samples_per_ray=10, compositing=compositing)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PaperClampWarning)
        want = render(scene(1.0), vr.RenderSettings(precision="float64", **kw))
        img = render(scene(big), vr.RenderSettings(precision=precision, **kw))
    assert_close(img, want, SCALED[precision], what="near the float maximum")


@pytest.mark.parametrize("case", ["kd_times_colour", "ks_times_specular"])
def test_coefficient_products_beyond_float32(case):
    """Each input is a valid float32 number, only their product is not: the image must still follow float64."""
    mat, colors, light = {
        "kd_times_colour": (vr.Material(ka=0.0, kd=1e30, ks=0.0), ((1e30, 1.0, 1.0), (1e30, 1.0, 1.0)),
                            vr.DirectionalLight(direction=(-1.0, -1.0, -1.0), color=(0.0, 1.0, 1.0))),
        "ks_times_specular": (vr.Material(ka=0.0, kd=0.0, ks=1e30), ((1.0, 1.0, 1.0), (1.0, 1.0, 1.0)),
                              vr.DirectionalLight(direction=(-1.0, -1.0, -1.0), color=(0.0, 1.0, 1.0),
                                                  specular=1e30)),
    }[case]
    scene = _on_sample_scene(light, colors=colors).replace(material=mat)
    imgs = both(scene, **ON_SAMPLE_KW)
    np.testing.assert_array_equal(imgs["float64"][..., 0], 0.0)  # the light has no red
    np.testing.assert_array_equal(imgs["float32"][..., 0], 0.0)
