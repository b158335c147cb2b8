"""Whole images: ``vrwarp.render`` against the independent float64 NumPy reference (tests/reference.py).

Every scene is rendered at both precisions. Scenes are small (about 24x20
pixels, a smooth random-ish field on a 6x7x9 anisotropic grid) and placed so
that no plane is parallel to a domain face. Pixels where a live sample sits
within rounding of one of the model's discontinuities (a domain face, a
nearest-node midpoint, a constant-TF knot, a hard spot edge, the specular
N.L > 0 switch, the early-termination threshold) may legitimately differ
between two correct implementations; the reference reports them and they are
left out of the comparison, with a bound on how many there may be.
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest

import vrwarp as vr
from reference import fragile_pixels, render_reference

# Tolerances (max abs, linear RGBA), plus a relative part for the final rounding of the output.
TOL = {
    "float64": 1e-9,  # same model in double precision: only summation-order rounding differs
    "float32": 2e-3,  # single precision kernels: ~1e-7 relative per operation over <= a few hundred planes
}
# vr.render always returns float32 (SPEC 6), so even the float64 path is rounded once at the end:
# half an ulp, at most 2^-24 of the value, comes on top of TOL.
OUTPUT_ROUNDING = 2.0 ** -24
# Margins (relative, see reference.fragile_pixels) below which a pixel may flip a discontinuity.
FRAGILE = {
    "float64": 1e-9,  # double rounding of sample positions/values is ~1e-15 relative; 1e-9 is a safe bound
    "float32": 1e-5,  # single precision positions/values carry ~1e-7..1e-6 relative error; 10x that is safe
}
MAX_FRAGILE_FRACTION = 0.05  # a scene where more pixels than this are fragile is a badly chosen scene
PRECISIONS = ["float64", "float32"]

SHAPE = (6, 7, 9)
SPACING = (0.2, 0.15, 0.1)
ORIGIN = (-0.47, -0.43, -0.41)
W, H = 24, 20


# ----------------------------------------------------------------------------- scene pieces


def field(shape=SHAPE, spacing=SPACING, origin=ORIGIN, seed=1):
    """A smooth random-ish field in about [0, 1] at the nodes of a uniform grid."""
    rng = np.random.default_rng(seed)
    x, y, z = (origin[a] + np.arange(shape[a]) * spacing[a] for a in range(3))
    X, Y, Z = np.meshgrid(x, y, z, indexing="ij")
    f = (0.5 + 0.25 * np.sin(3.1 * X + 0.4) * np.cos(2.3 * Y - 0.2) + 0.2 * np.sin(2.7 * Z + 1.3 * X + 0.5)
         + 0.04 * rng.normal(size=shape))
    return f


def volume(world_from_grid=None, **kw):
    return vr.Volume(field(**kw), vr.UniformGrid(origin=kw.get("origin", ORIGIN), spacing=kw.get("spacing", SPACING)),
                     world_from_grid=np.eye(4) if world_from_grid is None else world_from_grid)


def transfer(interpolation="linear", unit_distance=None, opacity_scale=1.0):
    return vr.TransferFunction(
        color_positions=[0.0, 0.35, 0.7, 1.0],
        colors=[[0.9, 0.2, 0.1], [0.2, 0.8, 0.3], [0.1, 0.3, 1.0], [1.0, 1.0, 0.8]],
        opacity_positions=[0.15, 0.4, 0.6, 0.95],
        opacities=list(np.minimum(1.0, opacity_scale * np.array([0.0, 0.35, 0.1, 0.8]))),
        interpolation=interpolation, unit_distance=unit_distance)


MATERIAL = vr.Material(ka=0.3, kd=0.8, ks=0.5, shininess=12.0)


def all_lights():
    """Several lights of each of the four kinds, with non-default multipliers, cones and tints."""
    return [
        vr.AmbientLight(color=(1.0, 1.0, 1.0), intensity=0.6),
        vr.AmbientLight(color=(0.2, 0.4, 1.0), intensity=0.5),
        vr.DirectionalLight(direction=(-1.0, -1.0, -1.0), intensity=0.8),
        vr.DirectionalLight(direction=(1.0, -0.3, -0.5), color=(1.0, 0.8, 0.6), intensity=0.6, diffuse=0.7,
                            specular=1.5),
        vr.DirectionalLight(direction=(0.2, 0.1, 1.0), intensity=0.4),
        vr.PointLight(position=(1.5, 1.2, 1.8), intensity=6.0),
        vr.PointLight(position=(-1.2, 0.4, 1.0), radius=0.3, color=(0.5, 0.7, 1.0), intensity=3.0, diffuse=1.3),
        vr.PointLight(position=(0.3, -1.0, 0.6), radius=0.2, intensity=1.5, specular=0.3),
        # inside the volume: samples within its radius take r_min = radius
        vr.PointLight(position=(0.12, -0.08, 0.1), radius=0.25, color=(1.0, 0.9, 0.5), intensity=0.3),
        vr.SpotLight(position=(2.0, 2.0, 2.0), axis=(-1.0, -1.0, -1.0), cone_angle=25.0, softness=0.3, focus=2.0,
                     focus_tint=(0.1, 0.2, 0.3), intensity=8.0),
        vr.SpotLight(position=(-2.0, 1.0, 1.5), axis=(2.0, -1.0, -1.5), cone_angle=15.0, intensity=6.0),
        vr.SpotLight(position=(0.0, -2.5, 0.5), axis=(0.0, 1.0, -0.2), cone_angle=40.0, softness=1.0, focus=5.0,
                     intensity=5.0, diffuse=1.2, specular=0.5),
    ]


EYE = (1.9, 1.4, 3.1)
TARGET = (0.04, -0.03, 0.02)


def camera(projection="perspective", eye=EYE, target=TARGET, **kw):
    return vr.Camera.look_at(eye, target, projection=projection, **kw)


def scene(projection="perspective", lights=None, material=MATERIAL, tf=None, vol=None, cam=None):
    return vr.Scene(volume=vol if vol is not None else volume(), transfer=tf if tf is not None else transfer(),
                    material=material, lights=tuple(all_lights() if lights is None else lights),
                    camera=cam if cam is not None else camera(projection))


DEVICE = {"name": "cpu"}  # set per test by the autouse fixture below (pytest --device cuda)


@pytest.fixture(autouse=True)
def _image_device(render_device):
    DEVICE["name"] = render_device


def settings(precision, **kw):
    kw.setdefault("width", W)
    kw.setdefault("height", H)
    kw.setdefault("sampling_distance", 0.04)
    kw.setdefault("device", DEVICE["name"])
    return vr.RenderSettings(precision=precision, **kw)


def rotation(axis, deg):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    t = math.radians(deg)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(t) * k + (1 - math.cos(t)) * k @ k


def compare(sc, st, *, min_coverage=0.2, exclude_fragile=True):
    """Render with vrwarp and the reference; assert agreement to TOL outside fragile pixels.

    Returns ``(vrwarp image, reference image, reference info)``.
    """
    got = vr.render(sc, st)
    ref, info = render_reference(sc, st, return_info=True)
    assert got.shape == (st.height, st.width, 4), got.shape
    assert got.dtype == np.float32, got.dtype
    assert np.all(np.isfinite(got)), "non-finite pixels"
    covered = float(np.mean(ref[..., 3] > 1e-3))
    assert covered >= min_coverage, f"scene too empty to test anything: {covered:.0%} of pixels covered"
    fragile = fragile_pixels(info, FRAGILE[st.precision])
    if not exclude_fragile:
        fragile[:] = False
    assert fragile.mean() <= MAX_FRAGILE_FRACTION, (
        f"{fragile.sum()} of {fragile.size} pixels are within rounding of a discontinuity: choose another scene")
    # error in units of the allowed error: <= 1 passes
    allowed = TOL[st.precision] + OUTPUT_ROUNDING * np.abs(ref)
    err = np.abs(got.astype(np.float64) - ref) / allowed
    err[fragile] = 0.0
    worst = np.unravel_index(int(np.argmax(err)), err.shape)
    r, c, ch = worst
    assert err[worst] <= 1.0, (
        f"{st.precision}: |vrwarp - reference| = {abs(got[worst] - ref[worst]):.3g} > "
        f"{TOL[st.precision]:g} + 2^-24 |ref| at row {r}, "
        f"col {c}, channel {'RGBA'[ch]}: vrwarp {got[r, c].tolist()} vs reference {ref[r, c].tolist()} "
        f"({int(np.sum(err.max(axis=-1) > 1.0))} pixels over; planes {info['n_planes']}, "
        f"{int(fragile.sum())} fragile pixels skipped)")
    return got, ref, info


# ----------------------------------------------------------------------------- lights, projections, compositing


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
def test_all_light_kinds(projection, precision):
    _, ref, _ = compare(scene(projection), settings(precision))
    assert np.ptp(ref[..., :3]) > 0.1  # lit, not flat


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
def test_paper_compositing(projection, precision):
    # sampling distance 0.04 < L_ref = 0.1: LEN/(s L_ref) < 1, so no clamping here
    st = settings(precision, compositing="paper")
    with warnings.catch_warnings():
        warnings.simplefilter("error", vr.PaperClampWarning)  # no clamp, so no clamp warning
        compare(scene(projection), st)


@pytest.mark.parametrize("precision", PRECISIONS)
def test_paper_compositing_clamped_warns_once(precision):
    # dt = L_ref and perspective LEN = dt/cos > dt: transparent samples would grow T; clamped, warned once
    st = settings(precision, compositing="paper", sampling_distance=None)
    _, info = render_reference(scene(), st, return_info=True)
    assert info["paper_clamped"]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        compare(scene(), st)
    paper = [w for w in caught if issubclass(w.category, UserWarning) and "paper" in str(w.message).lower()]
    assert len(paper) == 1, [str(w.message) for w in caught]


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
def test_rotated_nonuniformly_scaled_volume(projection, precision):
    m = np.eye(4)
    m[:3, :3] = rotation((0.3, 1.0, -0.4), 37.0) @ np.diag([1.3, 0.8, 1.15])
    m[:3, 3] = (0.07, -0.05, 0.11)
    sc = scene(projection, vol=volume(world_from_grid=m))
    compare(sc, settings(precision, sampling_distance=0.05))


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
def test_camera_inside_volume(projection, precision):
    cam = camera(projection, eye=(0.06, 0.03, 0.12), target=(-0.5, -0.2, -0.9), clipping_range=(0.03, 100.0),
                 focal_length=18.0, horizontal_aperture=20.955 if projection == "perspective" else 6.0,
                 vertical_aperture=15.2908 if projection == "perspective" else 4.5)
    compare(scene(projection, cam=cam), settings(precision), min_coverage=0.9)


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
@pytest.mark.parametrize("size", [(24, 20), (30, 14)], ids=["taller", "wider"])
def test_aperture_offsets_nonsquare(size, projection, precision):
    # (24, 20): W/H < hap/vap, vap expanded; (30, 14): W/H > hap/vap, hap expanded
    cam = camera(projection, horizontal_aperture_offset=1.7, vertical_aperture_offset=-2.3)
    compare(scene(projection, cam=cam), settings(precision, width=size[0], height=size[1]))


# ----------------------------------------------------------------------------- model switches


@pytest.mark.parametrize("precision", PRECISIONS)
def test_shading_off(precision):
    compare(scene(material=vr.Material(shading=False)), settings(precision))


SUBSETS = {
    # SPEC 7: terms that are exactly 0 for the frame may be compiled out; the image must not change
    "ambient_only": (vr.Material(ka=0.6, kd=0.8, ks=0.5, shininess=12.0), ["ambient"]),
    "no_ambient_term": (vr.Material(ka=0.0, kd=0.8, ks=0.5, shininess=12.0), None),
    "no_specular": (vr.Material(ka=0.3, kd=0.8, ks=0.0, shininess=12.0), None),
    "specular_only_shininess_0": (vr.Material(ka=0.0, kd=0.0, ks=0.4, shininess=0.0), None),
    "spots_only": (MATERIAL, ["spot"]),
    "points_and_directional": (MATERIAL, ["point", "directional"]),
}


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("subset", list(SUBSETS))
def test_specialised_variants(subset, precision):
    mat, kinds = SUBSETS[subset]
    lights = [l for l in all_lights()
              if kinds is None or type(l).__name__.replace("Light", "").lower() in kinds]
    assert lights
    compare(scene(lights=lights, material=mat), settings(precision))


@pytest.mark.parametrize("precision", PRECISIONS)
def test_scaled_camera_transform_uses_unit_axes(precision):
    # SPEC 6: right, up, forward are the camera's *unit* axes: a scaled camera matrix changes nothing
    base = camera()
    m = base.world_from_camera.copy()
    m[:3, :3] = m[:3, :3] @ np.diag([2.0, 0.5, 3.0])
    cam = vr.Camera(m, focal_length=base.focal_length)
    got, ref, _ = compare(scene(cam=cam), settings(precision))
    np.testing.assert_allclose(ref, render_reference(scene(), settings(precision)), atol=1e-12)


@pytest.mark.parametrize("precision", PRECISIONS)
def test_integer_data(precision):
    vals = np.round(field() * 200).clip(0, 255).astype(np.uint8)
    vol = vr.Volume(vals, vr.UniformGrid(origin=ORIGIN, spacing=SPACING))
    tf = vr.TransferFunction(color_positions=[0, 90, 200], colors=[[1, 0.5, 0], [0, 1, 0.5], [0.5, 0, 1]],
                             opacity_positions=[40, 120, 190], opacities=[0.0, 0.4, 0.7])
    compare(scene(vol=vol, tf=tf), settings(precision))


@pytest.mark.parametrize("precision", PRECISIONS)
def test_no_normal_on_plateau(precision):
    # a sub-box where the field is 0.45 tilted by 1e-8 per unit: local |g| ~ 4e-8 < g_eps ~ 1e-6 there,
    # so those samples have no normal (ambient only); a renderer ignoring g_eps would light them
    vals = field()
    vals[1:5, 1:6, 2:8] = 0.45
    x, y, z = (ORIGIN[a] + np.arange(SHAPE[a]) * SPACING[a] for a in range(3))
    X, Y, Z = np.meshgrid(x, y, z, indexing="ij")
    vals[1:5, 1:6, 2:8] += 1e-8 * (X + 2 * Y + 3 * Z)[1:5, 1:6, 2:8]
    vol = vr.Volume(vals, vr.UniformGrid(origin=ORIGIN, spacing=SPACING))
    compare(scene(vol=vol), settings(precision))


@pytest.mark.parametrize("precision", PRECISIONS)
def test_nearest_interpolation(precision):
    compare(scene(), settings(precision, interpolation="nearest"))


@pytest.mark.parametrize("precision", PRECISIONS)
def test_constant_transfer_function(precision):
    compare(scene(tf=transfer("constant", unit_distance=0.13)), settings(precision))


@pytest.mark.parametrize("precision", PRECISIONS)
def test_background_and_exposure(precision):
    cam = camera(exposure_scale=0.7)
    got, ref, _ = compare(scene(cam=cam), settings(precision, background=(0.2, 0.5, 0.9)))
    empty = ref[..., 3] == 0
    assert empty.any()
    np.testing.assert_allclose(got[empty][:, :3], np.broadcast_to([0.14, 0.35, 0.63], (int(empty.sum()), 3)),
                               rtol=1e-6, err_msg="empty pixels must show exposure * background")


@pytest.mark.parametrize("precision", PRECISIONS)
def test_early_termination(precision):
    sc = scene(tf=transfer(opacity_scale=4.0), material=vr.Material(ka=0.3, kd=0.8, ks=0.5, shininess=12.0))
    st = settings(precision)
    on, ref_on, info = compare(sc, st)
    assert info["terminated"].sum() >= 5, "scene must terminate some rays"
    off, ref_off, _ = compare(sc, dataclasses.replace(st, early_termination=0.0))
    assert np.any(ref_on != ref_off)
    assert np.max(np.abs(ref_on - ref_off)) < 1e-3  # what termination drops is at most ~eps_T * I


@pytest.mark.parametrize("precision", PRECISIONS)
def test_samples_per_ray_wins_and_clipping(precision):
    cam = camera(clipping_range=(3.55, 4.1))  # cuts through the front and the back of the volume
    st = settings(precision, samples_per_ray=23, sampling_distance=0.5)
    _, _, info = compare(scene(cam=cam), st, min_coverage=0.1)
    assert info["n_planes"] == 23
    assert info["t_near"] == 3.55 and info["t_far"] == 4.1


@pytest.mark.parametrize("precision", PRECISIONS)
def test_volume_behind_camera_is_background(precision):
    cam = camera(eye=EYE, target=(3.8, 2.8, 6.2), exposure_scale=2.0)
    got = vr.render(scene(cam=cam), settings(precision, background=(0.1, 0.2, 0.3)))
    ref = render_reference(scene(cam=cam), settings(precision, background=(0.1, 0.2, 0.3)))
    np.testing.assert_allclose(got, ref, rtol=1e-6, atol=0)
    np.testing.assert_allclose(ref[0, 0], [0.2, 0.4, 0.6, 0.0])


def test_many_samples_per_ray_float32():
    # SPEC 8: accumulated quantities stay in range for >= 10,000 samples per ray
    sc = scene(material=vr.Material(shading=False))
    st = settings("float32", width=6, height=5, samples_per_ray=10_000, early_termination=0.0)
    # At 10,000 planes some samples always sit within 1e-5 of a face, but one sample then spans only
    # LEN/L_ref ~ 1.5e-3 of a unit step, so a flipped one moves a pixel by ~1e-3 * I at most (in this
    # fixed scene the whole error is ~2e-5); nothing is excluded here.
    compare(sc, st, exclude_fragile=False)


def test_same_render_twice_is_bit_identical():
    for precision in PRECISIONS:
        st = settings(precision)
        a = vr.render(scene(), st)
        b = vr.render(scene(), st)
        assert np.array_equal(a, b), f"{precision}: two renders differ"


@pytest.mark.parametrize("lookup", ["table", "search"])
@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
@pytest.mark.parametrize("precision", PRECISIONS)
def test_rectilinear_grid(precision, projection, lookup):
    rng = np.random.default_rng(5)
    axes = [ORIGIN[a] + np.concatenate([[0.0], np.cumsum(SPACING[a] * rng.uniform(0.6, 1.4, SHAPE[a] - 1))])
            for a in range(3)]
    vol = vr.Volume(field(), vr.RectilinearGrid(*axes))
    compare(scene(vol=vol, projection=projection), settings(precision, cell_lookup=lookup))


@pytest.mark.parametrize("precision", PRECISIONS)
def test_rectilinear_grid_rotated_scaled(precision):
    """Geometric spacing (widths over two decades) on a rotated, non-uniformly scaled volume."""
    axes = [ORIGIN[a] + SPACING[a] * SHAPE[a] * (1.6 ** np.arange(SHAPE[a]) - 1) / (1.6 ** (SHAPE[a] - 1) - 1)
            for a in range(3)]
    m = np.eye(4)
    c, s_ = np.cos(0.5), np.sin(0.5)
    m[:3, :3] = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]]) @ np.diag([1.3, 0.8, 1.1])
    m[:3, 3] = (0.05, -0.02, 0.03)
    vol = vr.Volume(field(), vr.RectilinearGrid(*axes), world_from_grid=m)
    compare(scene(vol=vol), settings(precision))


@pytest.mark.parametrize("precision", PRECISIONS)
def test_log10_transfer_scale(precision):
    """A field over six decades with knots in decades (scale="log10"); zeros take the first knot."""
    rng = np.random.default_rng(12)
    values = 10.0 ** rng.uniform(-6.0, 0.0, SHAPE)
    values[0, :, :] = 0.0
    vol = vr.Volume(values, vr.UniformGrid(origin=ORIGIN, spacing=SPACING))
    tf = vr.TransferFunction([-6.0, -3.0, 0.0], [[0.1, 0.2, 1.0], [0.2, 1.0, 0.3], [1.0, 0.3, 0.1]],
                             [-6.0, -2.0, 0.0], [0.0, 0.3, 0.9], scale="log10")
    compare(scene(vol=vol, tf=tf), settings(precision))
