"""Whole-pipeline analytic checks through ``vrwarp.render`` (no reference renderer involved).

Expected values come from closed forms of SPEC 4-6 and from USD's camera
conventions worked out by hand: a UsdGeom.Camera looks down its local -Z with
+Y up and +X right; image row 0 is the top, column 0 the left (the camera's
-right side).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import vrwarp as vr

PRECISIONS = ["float64", "float32"]
# Tolerances (max abs) for closed-form answers.
TOL = {
    "float64": 1e-9,  # double precision kernels; plus the final float32 output rounding (below)
    "float32": 2e-5,  # ~1e-7 relative per operation over <= 30 planes, pow() in single precision
}
OUTPUT_ROUNDING = 2.0 ** -24  # vr.render returns float32 even from the float64 path: half an ulp
LINEARITY_TOL = {
    "float64": 1e-12,  # 4 x (E/4) vs E: the same sum regrouped, double rounding
    "float32": 2e-6,  # the same in single precision on O(1) values
}


def assert_close(got, want, precision, tol=None, what=""):
    got = np.asarray(got, dtype=np.float64)
    want = np.broadcast_to(np.asarray(want, dtype=np.float64), got.shape)
    tol = TOL[precision] if tol is None else tol
    allowed = tol + OUTPUT_ROUNDING * np.abs(want)
    err = np.abs(got - want)
    i = np.unravel_index(int(np.argmax(err / allowed)), err.shape) if err.size else ()
    assert np.all(err <= allowed), (f"{what} ({precision}): got {got[i]!r}, expected {want[i]!r} at {i} "
                                    f"(|diff| {err[i]:.3g}, allowed {allowed[i]:.3g})")


def translate(x, y, z):
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


# ----------------------------------------------------------------------------- homogeneous slab

L_LOCAL = 0.6  # slab thickness along z (local units)
L_REF = 0.25  # opacity unit distance (local units)
COLOR = np.array([0.2, 0.6, 1.0])


def slab_scene(a, *, world_from_grid=None, projection="orthographic", eye_z=3.0, material=None, lights=()):
    """A constant field over a box wide in x and y and L_LOCAL thick in z, seen straight down -Z."""
    vals = np.full((5, 5, 4), 0.5)
    grid = vr.UniformGrid(origin=(-2.0, -2.0, -0.3), spacing=(1.0, 1.0, 0.2))
    vol = vr.Volume(vals, grid, world_from_grid=np.eye(4) if world_from_grid is None else world_from_grid)
    tf = vr.TransferFunction(color_positions=[0.0], colors=[COLOR], opacity_positions=[0.0], opacities=[a],
                             unit_distance=L_REF)
    cam = vr.Camera(translate(0.0, 0.0, eye_z), projection=projection)
    return vr.Scene(volume=vol, transfer=tf, camera=cam, material=material or vr.Material(shading=False),
                    lights=lights)


def scaled_rotation_z(scale, deg):
    t = math.radians(deg)
    m = np.eye(4)
    m[:3, :3] = scale * np.array([[math.cos(t), -math.sin(t), 0], [math.sin(t), math.cos(t), 0], [0, 0, 1]])
    return m


STEPS = [dict(samples_per_ray=1), dict(samples_per_ray=2), dict(samples_per_ray=7), dict(samples_per_ray=30),
         dict(sampling_distance=0.2), dict(sampling_distance=0.05), dict(sampling_distance=0.6)]


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("placement", ["identity", "rotated_scaled"])
@pytest.mark.parametrize("steps", STEPS, ids=lambda d: "-".join(f"{k}={v}" for k, v in d.items()))
def test_homogeneous_slab_alpha(steps, placement, precision):
    """alpha = 1 - (1-a)^(L/L_ref) for any step count that tiles L; RGB = c * alpha (shading off)."""
    a = 0.35
    m = None if placement == "identity" else scaled_rotation_z(2.5, 30.0)  # s = 2.5; L_world = 1.5
    sc = slab_scene(a, world_from_grid=m, eye_z=3.0 if m is None else 5.0)
    img = vr.render(sc, vr.RenderSettings(width=8, height=6, precision=precision, early_termination=0.0, **steps))
    alpha = 1.0 - (1.0 - a) ** (L_LOCAL / L_REF)
    assert_close(img[..., 3], alpha, precision, what="slab alpha")
    assert_close(img[..., :3], COLOR * alpha, precision, what="slab colour")


@pytest.mark.parametrize("precision", PRECISIONS)
def test_homogeneous_slab_perspective_path_length(precision):
    """Perspective rays cross the slab obliquely: alpha = 1 - (1-a)^(L / (cos(angle) L_ref))."""
    a, w, h = 0.3, 9, 7
    sc = slab_scene(a, projection="perspective", eye_z=4.0)
    img = vr.render(sc, vr.RenderSettings(width=w, height=h, precision=precision, samples_per_ray=6,
                                          early_termination=0.0))
    cam = sc.camera
    hap = cam.horizontal_aperture  # 9/7 < 20.955/15.2908: the vertical aperture is expanded
    vap = hap * h / w
    fx = ((2 * (np.arange(w) + 0.5) / w - 1) * hap / 2)[None, :]
    fy = ((1 - 2 * (np.arange(h) + 0.5) / h) * vap / 2)[:, None]
    cos = 1.0 / np.sqrt(1.0 + (fx / cam.focal_length) ** 2 + (fy / cam.focal_length) ** 2)
    assert_close(img[..., 3], 1.0 - (1.0 - a) ** (L_LOCAL / (cos * L_REF)), precision, what="oblique alpha")


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("n", [2, 5, 12])
def test_homogeneous_slab_paper_mode(n, precision):
    """Paper compositing: T_N = ((1-a) dt/L_ref)^N, C = c a sum_k T_k -- it depends on N (no convergence)."""
    a = 0.3
    img = vr.render(slab_scene(a), vr.RenderSettings(width=4, height=3, precision=precision, samples_per_ray=n,
                                                     compositing="paper", early_termination=0.0))
    r = (L_LOCAL / n) / L_REF
    assert (1 - a) * r <= 1.0  # no clamping in these cases
    t = ((1 - a) * r) ** np.arange(n)
    assert_close(img[..., 3], 1.0 - ((1 - a) * r) ** n, precision, what="paper alpha")
    assert_close(img[..., :3], COLOR * a * t.sum(), precision, what="paper colour")


@pytest.mark.parametrize("precision", PRECISIONS)
def test_constant_field_is_ambient_only(precision):
    """A constant field has no normal anywhere: only ka * c * ambient remains, no NaN."""
    a = 0.5
    lights = (vr.AmbientLight(color=(1.0, 0.5, 0.25), intensity=2.0), vr.DirectionalLight(direction=(0, 0, -1)),
              vr.PointLight(position=(0.0, 0.0, 0.05)), vr.SpotLight(position=(0, 0, 1), axis=(0, 0, -1)))
    sc = slab_scene(a, material=vr.Material(ka=0.4, kd=1.0, ks=1.0, shininess=0.0), lights=lights)
    img = vr.render(sc, vr.RenderSettings(width=5, height=4, precision=precision, samples_per_ray=4,
                                          early_termination=0.0))
    alpha = 1.0 - (1.0 - a) ** (L_LOCAL / L_REF)
    assert np.all(np.isfinite(img))
    assert_close(img[..., :3], 0.4 * COLOR * np.array([2.0, 1.0, 0.5]) * alpha, precision, what="ambient only")


# ----------------------------------------------------------------------------- Phong on a linear field


def ramp_scene(lights, material, *, a=0.3, n=(7, 7, 5), half=1.2, gz=0.3):
    """Field 0.5 + gz*z on a box |x|, |y| <= half, z in [-0.5, 0.5]: every grid-local gradient is (0, 0, gz)."""
    grid = vr.UniformGrid(origin=(-half, -half, -0.5), spacing=(2 * half / (n[0] - 1), 2 * half / (n[1] - 1),
                                                                1.0 / (n[2] - 1)))
    z = -0.5 + np.arange(n[2]) * (1.0 / (n[2] - 1))
    vals = np.broadcast_to(0.5 + gz * z, n).copy()
    tf = vr.TransferFunction(color_positions=[0.0], colors=[COLOR], opacity_positions=[0.0], opacities=[a])
    cam = vr.Camera(translate(0.0, 0.0, 3.0), projection="orthographic")
    return vr.Scene(volume=vr.Volume(vals, grid), transfer=tf, camera=cam, material=material, lights=tuple(lights))


@pytest.mark.parametrize("precision", PRECISIONS)
def test_directional_phong_on_linear_field(precision):
    """N = -g/|g| = -z flipped to face the viewer (+z); then I = ka c E_a + kd c cos(phi) + ks cos(phi)^n."""
    phi = math.radians(35.0)
    mat = vr.Material(ka=0.2, kd=0.6, ks=0.5, shininess=7.0)
    lights = [vr.AmbientLight(intensity=0.5),
              vr.DirectionalLight(direction=(0.0, -math.sin(phi), -math.cos(phi)), intensity=1.5, diffuse=0.8,
                                  specular=0.6)]
    sc = ramp_scene(lights, mat)
    img = vr.render(sc, vr.RenderSettings(width=6, height=5, precision=precision, samples_per_ray=4,
                                          early_termination=0.0))
    # R = 2 (N.L) N - L = (0, -sin, cos) and V = +z, so R.V = cos(phi)
    shaded = 0.2 * COLOR * 0.5 + 1.5 * (0.6 * 0.8 * COLOR * math.cos(phi) + 0.5 * 0.6 * math.cos(phi) ** 7.0)
    alpha = 1.0 - (1.0 - 0.3) ** (1.0 / 0.25)  # L = 1, L_ref = smallest spacing = 0.25 (z)
    assert_close(img[..., 3], alpha, precision, what="ramp alpha")
    assert_close(img[..., :3], shaded * alpha, precision, what="Phong on a ramp")


# ----------------------------------------------------------------------------- lights add linearly


def quarter_lights(kind):
    if kind == "ambient":
        make = lambda i: vr.AmbientLight(color=(1.0, 0.7, 0.4), intensity=i)  # noqa: E731
    elif kind == "directional":
        make = lambda i: vr.DirectionalLight(direction=(-0.4, -0.5, -1.0), intensity=i, specular=0.7)  # noqa: E731
    elif kind == "point":
        make = lambda i: vr.PointLight(position=(0.6, 0.8, 1.5), radius=0.1, intensity=4 * i)  # noqa: E731
    else:
        make = lambda i: vr.SpotLight(position=(0.5, 0.7, 1.6), axis=(-0.3, -0.4, -1.0), cone_angle=30.0,  # noqa: E731
                                      softness=0.4, focus=2.0, focus_tint=(0.2, 0.0, 0.5), intensity=5 * i)
    return [make(1.0)], [make(0.25) for _ in range(4)]


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("kind", ["ambient", "directional", "point", "spot"])
def test_four_quarter_lights_equal_one(kind, precision):
    one, four = quarter_lights(kind)
    rng = np.random.default_rng(2)
    n = (6, 7, 8)
    vals = rng.uniform(0.0, 1.0, n)
    grid = vr.UniformGrid(origin=(-0.5, -0.45, -0.35), spacing=(0.2, 0.15, 0.1))
    tf = vr.TransferFunction(color_positions=[0.0, 1.0], colors=[[1.0, 0.3, 0.1], [0.2, 0.5, 1.0]],
                             opacity_positions=[0.0, 1.0], opacities=[0.05, 0.3])
    cam = vr.Camera.look_at((1.1, 0.9, 2.7), (0.02, 0.01, 0.0))
    mat = vr.Material(ka=0.3, kd=0.7, ks=0.4, shininess=9.0)
    base = vr.Scene(volume=vr.Volume(vals, grid), transfer=tf, camera=cam, material=mat, lights=one)
    st = vr.RenderSettings(width=16, height=12, precision=precision, sampling_distance=0.05)
    img1 = vr.render(base, st)
    img4 = vr.render(base.replace(lights=tuple(four)), st)
    assert np.ptp(img1[..., :3]) > 0.05, "the light must light something"
    assert_close(img4, img1, precision, tol=LINEARITY_TOL[precision], what=f"4 x quarter {kind} vs one")


# ----------------------------------------------------------------------------- spot cone


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("softness,focus", [(0.0, 0.0), (0.4, 3.0)])
def test_spot_factor_one_on_axis_zero_outside(softness, focus, precision):
    """Seen down the spot's axis: the axis pixel equals a point light, pixels outside the cone are black."""
    cone = 20.0
    spot_z = 2.0
    mat = vr.Material(ka=0.0, kd=0.9, ks=0.3, shininess=5.0)
    spot = vr.SpotLight(position=(0.0, 0.0, spot_z), axis=(0.0, 0.0, -1.0), cone_angle=cone, softness=softness,
                        focus=focus, focus_tint=(0.3, 0.1, 0.5), intensity=3.0)
    point = vr.PointLight(position=(0.0, 0.0, spot_z), intensity=3.0)
    w = h = 21  # odd: the centre pixel's orthographic ray is x = y = 0, the spot's axis
    st = vr.RenderSettings(width=w, height=h, precision=precision, samples_per_ray=8, early_termination=0.0)
    img_s = vr.render(ramp_scene([spot], mat), st)
    img_p = vr.render(ramp_scene([point], mat), st)
    c = w // 2
    assert img_p[c, c, :3].min() > 0.05
    assert_close(img_s[c, c], img_p[c, c], precision, tol=LINEARITY_TOL[precision] * 10, what="spot on its axis")
    # pixel centres in world x, y (orthographic: 0.1 * film coordinate; square image, hap = vap)
    hap = 20.955
    coords = 0.1 * (2 * (np.arange(w) + 0.5) / w - 1) * hap / 2
    rho = np.hypot(coords[None, :], -coords[:, None])
    # the box spans z in [-0.5, 0.5]: samples are 1.5 .. 2.5 below the spot
    outside = rho > math.tan(math.radians(cone)) * (spot_z + 0.5) + 0.02
    assert outside.sum() > 20
    assert np.all(img_s[outside][:, :3] == 0.0), "outside the cone a spot gives no light"
    assert np.all(img_s[outside][:, 3] > 0.5)  # the volume is there, just unlit
    assert np.all(img_s[..., :3] <= img_p[..., :3] * (1 + 1e-5) + 1e-7)  # cone * focus <= 1
    if softness == 0.0 and focus == 0.0:
        inside = rho < math.tan(math.radians(cone)) * (spot_z - 0.5) - 0.02
        assert inside.sum() > 20
        assert_close(img_s[inside], img_p[inside], precision, tol=LINEARITY_TOL[precision] * 10,
                     what="hard spot inside its cone equals a point light")


# ----------------------------------------------------------------------------- image orientation


def corner_scene(camera):
    """A 8^3 grid over [-0.5, 0.5]^3, 0 everywhere except 1 on the nodes of the (+x, +y, +z) corner octant."""
    n = 8
    vals = np.zeros((n, n, n))
    vals[6:, 6:, 6:] = 1.0  # nodes at 0.357.. and 0.5
    grid = vr.UniformGrid(origin=(-0.5, -0.5, -0.5), spacing=(1 / 7, 1 / 7, 1 / 7))
    tf = vr.TransferFunction(color_positions=[0.0], colors=[[1.0, 1.0, 1.0]], opacity_positions=[0.5, 1.0],
                             opacities=[0.0, 1.0])
    return vr.Scene(volume=vr.Volume(vals, grid), transfer=tf, camera=camera, material=vr.Material(shading=False))


def rot_y(deg):
    t = math.radians(deg)
    m = np.eye(4)
    m[:3, :3] = [[math.cos(t), 0, math.sin(t)], [0, 1, 0], [-math.sin(t), 0, math.cos(t)]]
    return m


def rot_x(deg):
    t = math.radians(deg)
    m = np.eye(4)
    m[:3, :3] = [[1, 0, 0], [0, math.cos(t), -math.sin(t)], [0, math.sin(t), math.cos(t)]]
    return m


# (name, world_from_camera, expected quadrant of the +x+y+z corner as (vertical, horizontal))
ORIENTATIONS = [
    # identity rotation at z = 4: looks down -Z, right = +X, up = +Y -> top right
    ("front", translate(0, 0, 4), ("top", "right")),
    # rotated 180 deg about Y, at z = -4: looks down +Z, right = -X -> top left
    ("back", translate(0, 0, -4) @ rot_y(180), ("top", "left")),
    # rolled 180 deg about its view axis: right = -X, up = -Y -> bottom left
    ("upside_down", translate(0, 0, 4) @ np.diag([-1.0, -1.0, 1.0, 1.0]), ("bottom", "left")),
    # rotated +90 deg about Y, at x = 4: looks down -X, right = -Z -> top left (+z is on its left)
    ("side", translate(4, 0, 0) @ rot_y(90), ("top", "left")),
    # rotated -90 deg about X, at y = 4: looks down -Y, right = +X, up = -Z -> bottom right
    ("top", translate(0, 4, 0) @ rot_x(-90), ("bottom", "right")),
]


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
@pytest.mark.parametrize("name,matrix,quadrant", ORIENTATIONS, ids=[o[0] for o in ORIENTATIONS])
def test_marked_corner_lands_in_expected_quadrant(name, matrix, quadrant, projection, precision):
    w, h = 24, 18
    cam = vr.Camera(matrix, projection=projection)
    img = vr.render(corner_scene(cam), vr.RenderSettings(width=w, height=h, precision=precision))
    alpha = img[..., 3].astype(np.float64)
    assert alpha.max() > 0.5, "the marked corner must be visible"
    rows, cols = np.nonzero(alpha > 1e-3)
    vertical = "top" if rows.max() < h / 2 else ("bottom" if rows.min() >= h / 2 else "both")
    horizontal = "left" if cols.max() < w / 2 else ("right" if cols.min() >= w / 2 else "both")
    assert (vertical, horizontal) == quadrant, f"{name}: corner seen at {vertical} {horizontal}"


@pytest.mark.parametrize("precision", PRECISIONS)
def test_marked_corner_orthographic_footprint(precision):
    """Front orthographic view: pixel centres at x, y = 0.1 * film coords; the corner covers x, y > 0.29 only."""
    w, h = 50, 38  # 50/38 < hap/vap: vap = hap * 38/50
    img = vr.render(corner_scene(vr.Camera(translate(0, 0, 4), projection="orthographic")),
                    vr.RenderSettings(width=w, height=h, precision=precision))
    hap = 20.955
    vap = hap * h / w
    xs = 0.1 * (2 * (np.arange(w) + 0.5) / w - 1) * hap / 2
    ys = 0.1 * (1 - 2 * (np.arange(h) + 0.5) / h) * vap / 2
    X, Y = np.meshgrid(xs, ys)
    # between the nodes at 2/7-0.5+... the field ramps 0 -> 1; opacity > 0 needs value > 0.5, so x, y > 0.2857
    lit = img[..., 3] > 0
    assert not np.any(lit & ((X < 0.28) | (Y < 0.28))), "opacity outside the marked corner"
    core = (X > 0.37) & (X < 0.49) & (Y > 0.37) & (Y < 0.49)
    assert core.sum() >= 2 and np.all(img[..., 3][core] > 0.9), "the marked corner must be opaque"


# ----------------------------------------------------------------------------- early termination threshold


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("eps,alpha", [(0.0, 1 - 0.5 ** 4), (0.25, 0.875), (0.3, 0.75), (1.0, 0.5)])
def test_early_termination_threshold_is_inclusive(eps, alpha, precision):
    """Exactly representable slab: each of 4 planes halves T (a = 0.5, LEN = L_ref), so T = 1, .5, .25, .125.
    A sample is live while T >= eps_T (SPEC 6): eps_T = 0.25 still takes the third sample."""
    vals = np.full((3, 3, 5), 0.5)
    grid = vr.UniformGrid(origin=(-2.0, -2.0, -0.5), spacing=(2.0, 2.0, 0.25))  # z in [-0.5, 0.5]
    tf = vr.TransferFunction(color_positions=[0.0], colors=[COLOR], opacity_positions=[0.0], opacities=[0.5],
                             unit_distance=0.25)
    cam = vr.Camera(translate(0.0, 0.0, 3.5), projection="orthographic")  # depths 3 .. 4, exactly
    sc = vr.Scene(volume=vr.Volume(vals, grid), transfer=tf, camera=cam, material=vr.Material(shading=False))
    img = vr.render(sc, vr.RenderSettings(width=4, height=3, precision=precision, samples_per_ray=4,
                                          early_termination=eps))
    assert_close(img[..., 3], alpha, precision, tol=0.0, what=f"alpha with eps_T = {eps}")
