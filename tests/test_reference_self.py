"""Sanity tests of the float64 NumPy reference (tests/reference.py) alone, against analytic answers.

Nothing here runs vrwarp's renderer; vrwarp is used only to build the scene
dataclasses the reference reads.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import vrwarp as vr
from reference import (
    camera_rays, composite, composite_step, conform_apertures, find_cell, light_terms, max_gradient_norm,
    nearest, node_gradients, normals, opacity_correction, render_reference, shade, slab_planes, smoothstep,
    tf_eval, trilinear, world_gradient, world_scale,
)

EXACT = 1e-12  # float64 evaluation of exactly representable-by-the-scheme answers: rounding only


def _aniso_axes(rectilinear: bool):
    """A 5x7x11 anisotropic grid: uniform spacing (0.3, 0.17, 0.05) or jittered rectilinear axes."""
    rng = np.random.default_rng(7)
    axes = []
    for n, h, o in ((5, 0.3, -0.4), (7, 0.17, 0.2), (11, 0.05, -0.1)):
        if rectilinear:
            steps = h * rng.uniform(0.4, 1.6, n - 1)
            axes.append(o + np.concatenate([[0.0], np.cumsum(steps)]))
        else:
            axes.append(o + np.arange(n) * h)
    return axes


def _trilinear_poly(c, x, y, z):
    return (c[0] + c[1] * x + c[2] * y + c[3] * z + c[4] * x * y + c[5] * y * z + c[6] * x * z
            + c[7] * x * y * z)


# ----------------------------------------------------------------------------- reconstruction


@pytest.mark.parametrize("rectilinear", [False, True], ids=["uniform", "rectilinear"])
def test_trilinear_reproduces_trilinear_polynomial(rectilinear):
    x, y, z = _aniso_axes(rectilinear)
    coef = np.array([0.3, -1.2, 0.7, 2.1, 0.9, -0.4, 1.3, -2.2])
    X, Y, Z = np.meshgrid(x, y, z, indexing="ij")
    values = _trilinear_poly(coef, X, Y, Z)
    rng = np.random.default_rng(3)
    lo = np.array([x[0], y[0], z[0]])
    hi = np.array([x[-1], y[-1], z[-1]])
    pts = lo + rng.uniform(size=(500, 3)) * (hi - lo)
    # nodes, faces, edges and the far corner (half-open lookup, last cell takes the last node)
    pts = np.vstack([pts, [lo, hi, [hi[0], lo[1], hi[2]], [x[2], y[3], z[4]], [x[-1], y[1], 0.5 * (z[0] + z[1])]]])
    got = trilinear(values, x, y, z, pts)
    want = _trilinear_poly(coef, pts[:, 0], pts[:, 1], pts[:, 2])
    np.testing.assert_allclose(got, want, rtol=0, atol=EXACT * 10, err_msg="trilinear != polynomial")
    # vector-valued data (node gradients) interpolate per component
    vec = np.stack([values, 2 * values, -values], axis=-1)
    np.testing.assert_allclose(trilinear(vec, x, y, z, pts), np.stack([want, 2 * want, -want], -1),
                               rtol=0, atol=EXACT * 30)


def test_find_cell_half_open():
    x = np.array([0.0, 0.5, 1.5, 2.0])
    i, u = find_cell(x, np.array([0.0, 0.25, 0.5, 1.5, 1.99, 2.0]))
    assert i.tolist() == [0, 0, 1, 2, 2, 2]
    np.testing.assert_allclose(u, [0.0, 0.5, 0.0, 0.0, 0.98, 1.0], atol=EXACT)


def test_nearest_ties_to_lower_index():
    x = np.array([0.0, 1.0, 2.0])
    y = np.array([0.0, 2.0])
    z = np.array([0.0, 4.0])
    vals = np.arange(12, dtype=float).reshape(3, 2, 2)
    pts = np.array([[0.5, 1.0, 2.0],    # ties on every axis -> (0, 0, 0)
                    [0.51, 1.01, 2.01],  # just past -> (1, 1, 1)
                    [1.5, 0.0, 4.0],    # tie in x -> 1; far corner in z
                    [2.0, 2.0, 4.0]])   # last node
    want = [vals[0, 0, 0], vals[1, 1, 1], vals[1, 0, 1], vals[2, 1, 1]]
    assert nearest(vals, x, y, z, pts).tolist() == want


@pytest.mark.parametrize("rectilinear", [False, True], ids=["uniform", "rectilinear"])
def test_node_gradients_of_linear_field_exact(rectilinear):
    x, y, z = _aniso_axes(rectilinear)
    X, Y, Z = np.meshgrid(x, y, z, indexing="ij")
    g = node_gradients(2.5 * X - 1.5 * Y + 0.75 * Z + 4.0, x, y, z)
    assert g.shape == X.shape + (3,)
    np.testing.assert_allclose(g.reshape(-1, 3), np.broadcast_to([2.5, -1.5, 0.75], (X.size, 3)),
                               rtol=0, atol=1e-9)


def test_node_gradients_central_and_one_sided():
    x = np.array([0.0, 1.0, 3.0, 4.0])
    y = np.array([0.0, 1.0])
    z = np.array([0.0, 1.0])
    d = np.zeros((4, 2, 2))
    d[:, :, :] = np.array([1.0, 2.0, 7.0, 5.0])[:, None, None]
    gx = node_gradients(d, x, y, z)[:, 0, 0, 0]
    np.testing.assert_allclose(gx, [1.0, (7 - 1) / 3.0, (5 - 2) / 3.0, -2.0], atol=EXACT)
    # quadratic on a uniform grid: central differences are exact inside
    xs = np.linspace(-1, 1, 9)
    q = np.broadcast_to((xs ** 2)[:, None, None], (9, 2, 2))
    gq = node_gradients(q, xs, y, z)[:, 0, 0, 0]
    np.testing.assert_allclose(gq[1:-1], 2 * xs[1:-1], atol=1e-12)


def test_world_gradient_is_inverse_transpose():
    rng = np.random.default_rng(11)
    m = np.eye(4)
    m[:3, :3] = rng.normal(size=(3, 3)) + 2 * np.eye(3)
    m[:3, 3] = [0.3, -1.0, 2.0]
    w = np.array([0.7, -1.1, 0.4])  # f(p_local) = w . p_local
    f_world = lambda pw: (np.linalg.solve(m[:3, :3], (pw - m[:3, 3]).T).T) @ w  # noqa: E731
    pw = np.array([[0.2, 0.5, -0.3]])
    h = 1e-6
    fd = np.array([(f_world(pw + h * e) - f_world(pw - h * e))[0] / (2 * h) for e in np.eye(3)])
    np.testing.assert_allclose(world_gradient(w[None], m)[0], fd, rtol=1e-7)


def test_normals_flip_and_no_normal():
    g = np.array([[0.0, 0.0, 2.0], [0.0, 0.0, -2.0], [0.0, 0.0, 1e-9], [0.0, 0.0, 0.0]])
    view = np.array([[0.0, 0.0, 1.0]] * 4)
    n, has = normals(g, np.eye(4), view, g_eps=1e-6)
    assert has.tolist() == [True, True, False, False]
    np.testing.assert_allclose(n[:2], [[0, 0, 1], [0, 0, 1]], atol=EXACT)  # both face the viewer
    assert np.all(n[2:] == 0) and np.all(np.isfinite(n))
    assert max_gradient_norm(np.array([[[[3.0, 4.0, 0.0]]]])) == 5.0


# ----------------------------------------------------------------------------- transfer function, lights


def test_tf_eval_linear_constant_clamped():
    pos = [0.0, 1.0, 3.0]
    vals = [0.0, 1.0, 0.5]
    v = np.array([-1.0, 0.0, 0.5, 1.0, 2.0, 3.0, 9.0])
    np.testing.assert_allclose(tf_eval(pos, vals, v, "linear"), [0, 0, 0.5, 1, 0.75, 0.5, 0.5], atol=EXACT)
    assert tf_eval(pos, vals, v, "constant").tolist() == [0, 0, 0, 1, 1, 0.5, 0.5]
    cols = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    np.testing.assert_allclose(tf_eval(pos, cols, np.array([0.5, 2.0]), "linear"),
                               [[0.5, 0.5, 0], [0, 0.5, 0.5]], atol=EXACT)
    assert tf_eval([0.4], [[0.1, 0.2, 0.3]], np.array([-5.0, 5.0])).tolist() == [[0.1, 0.2, 0.3]] * 2


def test_smoothstep_rules():
    np.testing.assert_allclose(smoothstep(0.0, 2.0, np.array([-1.0, 0.0, 1.0, 2.0, 3.0])),
                               [0, 0, 0.5, 1, 1], atol=EXACT)
    assert smoothstep(1.0, 1.0, np.array([0.5, 1.0, 1.0 + 1e-15])).tolist() == [0.0, 0.0, 1.0]


def test_light_terms_point_and_directional():
    p = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0], [0.0, 0.0, 0.0]])
    lp = vr.PointLight(position=(1.0, 2.0, 3.0), radius=0.0, color=(1.0, 0.5, 0.25), intensity=2.0)
    L, S, E = light_terms(lp, p)
    r2 = 14.0
    np.testing.assert_allclose(L[0], np.array([1, 2, 3]) / math.sqrt(r2), atol=EXACT)
    assert np.all(L[1] == 0)  # light exactly at the sample
    np.testing.assert_allclose(S[0], 1.0 / r2, rtol=EXACT)
    assert np.all(np.isfinite(S)) and S[1, 0] == pytest.approx(1e12)  # r_min = 1e-6
    np.testing.assert_allclose(E, [2.0, 1.0, 0.5], atol=EXACT)
    lr = vr.PointLight(position=(0.0, 0.0, 0.1), radius=0.5)
    assert light_terms(lr, p[:1])[1][0, 0] == pytest.approx(4.0)  # 1/max(0.1, 0.5)^2
    ld = vr.DirectionalLight(direction=(0.0, -2.0, 0.0), intensity=3.0)
    L, S, E = light_terms(ld, p)
    np.testing.assert_allclose(L, [[0, 1, 0]] * 3, atol=EXACT)
    assert np.all(S == 1) and E.tolist() == [3.0, 3.0, 3.0]


def test_light_terms_spot_cone_and_focus():
    spot = vr.SpotLight(position=(0.0, 0.0, 2.0), axis=(0.0, 0.0, -1.0), cone_angle=30.0, softness=0.0)
    ang = np.radians([0.0, 20.0, 29.9, 30.1, 60.0])
    p = np.stack([2 * np.tan(ang), np.zeros_like(ang), np.zeros_like(ang)], -1)  # on z = 0
    _, S, _ = light_terms(spot, p)
    r2 = 4.0 / np.cos(ang) ** 2
    np.testing.assert_allclose(S[:, 0] * r2, [1, 1, 1, 0, 0], atol=1e-12)
    soft = vr.SpotLight(position=(0.0, 0.0, 2.0), axis=(0.0, 0.0, -1.0), cone_angle=30.0, softness=0.5)
    _, S, _ = light_terms(soft, p)
    t = (20.0 - 15.0) / 15.0
    np.testing.assert_allclose(S[:, 0] * r2, [1, 1 - t * t * (3 - 2 * t), 1 - smoothstep(15, 30, 29.9), 0, 0],
                               atol=1e-9)
    foc = vr.SpotLight(position=(0.0, 0.0, 2.0), axis=(0.0, 0.0, -1.0), cone_angle=90.0, focus=3.0,
                       focus_tint=(0.2, 0.0, 1.0))
    _, S, _ = light_terms(foc, p[:2])
    c = math.cos(ang[1])
    np.testing.assert_allclose(S[0] * r2[0], [1, 1, 1], atol=1e-12)  # on axis: factor 1
    np.testing.assert_allclose(S[1] * r2[1], [0.2 + 0.8 * c ** 3, c ** 3, 1.0], atol=1e-12)


def test_shade_phong_terms():
    mat = vr.Material(ka=0.5, kd=0.25, ks=2.0, shininess=0.0)
    c = np.array([[0.2, 0.4, 0.8], [0.2, 0.4, 0.8]])
    n = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    view = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    p = np.zeros((2, 3))
    lights = [vr.AmbientLight(intensity=0.5), vr.AmbientLight(color=(1, 0, 0), intensity=1.0),
              vr.DirectionalLight(direction=(0, -1, -1), intensity=2.0, diffuse=0.5, specular=0.25)]
    I = shade(c, n, np.array([True, False]), view, p, lights, mat)
    amb = 0.5 * c[0] * np.array([1.5, 0.5, 0.5])
    nl = 1 / math.sqrt(2)
    # shininess 0: max(R.V, 0)^0 = 1 (0^0 = 1) since N.L > 0; specular untinted
    want0 = amb + 2.0 * (0.25 * 0.5 * c[0] * nl + 2.0 * 0.25 * 1.0)
    np.testing.assert_allclose(I[0], want0, atol=EXACT)
    np.testing.assert_allclose(I[1], amb, atol=EXACT)  # no normal: ambient only


def test_opacity_correction_and_composite_closed_form():
    assert opacity_correction(1.0, 0.3, 1.0, 0.1) == 0.0
    np.testing.assert_allclose(opacity_correction(0.36, 0.5, 2.0, 0.5), 0.8, atol=EXACT)
    K, a, seg, sc, lr = 7, 0.3, 0.05, 1.5, 0.1
    I = np.ones((K, 1, 3)) * [0.5, 1.0, 2.0]
    C, T = composite(I, np.full((K, 1), a), seg, np.ones((K, 1), bool), sc, lr, "physical", 0.0)
    T_want = (1 - a) ** (K * seg / (sc * lr))
    np.testing.assert_allclose(T, [T_want], atol=EXACT)
    np.testing.assert_allclose(C[0], np.array([0.5, 1.0, 2.0]) * (1 - T_want), atol=EXACT)
    # paper mode: A = 1-a, T <- T*A*r (r = LEN/(s L_ref)); clamped when A*r > 1
    C, T = composite(I, np.full((K, 1), a), seg, np.ones((K, 1), bool), sc, lr, "paper", 0.0)
    r = seg / (sc * lr)
    np.testing.assert_allclose(T, [((1 - a) * r) ** K], atol=EXACT)
    _, T2, cl = composite_step(np.zeros((1, 3)), np.array([0.5]), np.ones((1, 3)), np.array([0.0]),
                               np.array([3.0]), 1.0, 1.0, "paper")
    assert T2.tolist() == [0.5] and cl.tolist() == [True]
    # early termination: a terminated ray keeps its T
    C, T = composite(I, np.full((K, 1), 0.99), seg * 10, np.ones((K, 1), bool), 1.0, 0.5, "physical", 0.5)
    np.testing.assert_allclose(T, [0.01], atol=EXACT)


# ----------------------------------------------------------------------------- camera and slabs


def test_conform_apertures():
    assert conform_apertures(20.0, 10.0, 40, 10) == (40.0, 10.0)  # W/H > hap/vap: widen hap
    assert conform_apertures(20.0, 10.0, 10, 10) == (20.0, 20.0)  # else: heighten vap


def test_camera_rays_perspective_and_orthographic():
    cam = vr.Camera.look_at((1.0, 2.0, 3.0), (1.0, 2.0, 0.0), focal_length=20.0, horizontal_aperture=10.0,
                            vertical_aperture=10.0 * 5 / 7)
    o, d = camera_rays(cam, 7, 5)
    assert o.shape == d.shape == (5, 7, 3)
    np.testing.assert_allclose(d[2, 3], [0, 0, -1], atol=EXACT)  # centre pixel: forward
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0, atol=EXACT)
    # top-left pixel: ndc (-6/7, 4/5) -> film (-6/7*5, 4/5*25/7) tenths
    fx, fy = -6 / 7 * 5.0, 4 / 5 * (10.0 * 5 / 7) / 2
    want = np.array([fx / 20.0, fy / 20.0, -1.0])
    np.testing.assert_allclose(d[0, 0], want / np.linalg.norm(want), atol=EXACT)
    ortho = vr.Camera.look_at((1.0, 2.0, 3.0), (1.0, 2.0, 0.0), projection="orthographic",
                              horizontal_aperture=10.0, vertical_aperture=10.0 * 5 / 7,
                              horizontal_aperture_offset=1.0, vertical_aperture_offset=-2.0)
    o, d = camera_rays(ortho, 7, 5)
    np.testing.assert_allclose(d.reshape(-1, 3), np.broadcast_to([0, 0, -1], (35, 3)), atol=EXACT)
    np.testing.assert_allclose(o[2, 3], [1.0 + 0.1, 2.0 - 0.2, 3.0], atol=EXACT)  # offsets shift the centre
    np.testing.assert_allclose(o[0, 0], [1.0 + 0.1 * (fx + 1.0), 2.0 + 0.1 * (fy - 2.0), 3.0], atol=EXACT)


def test_slab_planes():
    corners = np.array([[0, 0, z] for z in (-1.0, -3.0)] * 4, dtype=float)
    eye, f = np.zeros(3), np.array([0.0, 0.0, -1.0])
    t0, t1, dt, K = slab_planes(corners, eye, f, (1e-3, 1e6), dt_world=0.3)
    assert (t0, t1, K) == (1.0, 3.0, 7) and dt == 0.3
    assert slab_planes(corners, eye, f, (1e-3, 1e6), dt_world=0.3, samples_per_ray=4)[2:] == (0.5, 4)
    assert slab_planes(corners, eye, f, (1.5, 2.5), dt_world=0.25)[:4] == (1.5, 2.5, 0.25, 4)
    assert slab_planes(corners, eye, -f, (1e-3, 1e6), dt_world=0.3) is None  # behind the camera


# ----------------------------------------------------------------------------- whole reference images


def _slab_scene(a, value=0.5, scale=1.0, projection="orthographic", eye_z=3.0):
    """A constant field over a box wide in x, y and 0.6 local units thick in z, viewed down -Z."""
    vals = np.full((5, 5, 4), value)
    grid = vr.UniformGrid(origin=(-2.0, -2.0, -0.3), spacing=(1.0, 1.0, 0.2))
    m = np.diag([scale, scale, scale, 1.0])
    vol = vr.Volume(vals, grid, world_from_grid=m)
    tf = vr.TransferFunction(color_positions=[0.0], colors=[[0.2, 0.6, 1.0]], opacity_positions=[0.0],
                             opacities=[a], unit_distance=0.25)
    cam = vr.Camera.look_at((0.0, 0.0, eye_z), (0.0, 0.0, 0.0), projection=projection)
    return vr.Scene(volume=vol, transfer=tf, camera=cam, material=vr.Material(shading=False))


@pytest.mark.parametrize("scale", [1.0, 2.5])
@pytest.mark.parametrize("steps", [dict(samples_per_ray=1), dict(samples_per_ray=3), dict(samples_per_ray=16),
                                   dict(sampling_distance=0.2), dict(sampling_distance=0.05)])
def test_reference_homogeneous_slab(steps, scale):
    a = 0.4
    img = render_reference(_slab_scene(a, scale=scale), vr.RenderSettings(width=6, height=4, early_termination=0,
                                                                          **steps))
    alpha = 1 - (1 - a) ** (0.6 / 0.25)
    np.testing.assert_allclose(img[..., 3], alpha, atol=1e-12)
    np.testing.assert_allclose(img[..., :3], alpha * np.array([0.2, 0.6, 1.0]) * np.ones((4, 6, 1)), atol=1e-12)


def test_reference_perspective_slab_path_length():
    a = 0.3
    scene = _slab_scene(a, projection="perspective", eye_z=4.0)
    img = render_reference(scene, vr.RenderSettings(width=8, height=6, samples_per_ray=5, early_termination=0))
    _, d = camera_rays(scene.camera, 8, 6)
    cos = -d[..., 2]
    np.testing.assert_allclose(img[..., 3], 1 - (1 - a) ** (0.6 / (0.25 * cos)), atol=1e-12)


def test_reference_paper_mode_closed_form():
    a, n = 0.2, 6
    img, info = render_reference(_slab_scene(a), vr.RenderSettings(width=3, height=3, samples_per_ray=n,
                                                                   compositing="paper", early_termination=0),
                                 return_info=True)
    r = (0.6 / n) / 0.25
    T = np.array([((1 - a) * r) ** k for k in range(n)])
    np.testing.assert_allclose(img[..., 3], 1 - ((1 - a) * r) ** n, atol=1e-12)
    np.testing.assert_allclose(img[..., 0], 0.2 * a * T.sum(), atol=1e-12)
    assert not info["paper_clamped"]
    _, info = render_reference(_slab_scene(0.1), vr.RenderSettings(width=3, height=3, samples_per_ray=1,
                                                                   compositing="paper"), return_info=True)
    assert info["paper_clamped"]  # r = 2.4, A*r > 1


def test_reference_background_when_behind_camera():
    scene = _slab_scene(0.5)
    cam = vr.Camera.look_at((0.0, 0.0, 3.0), (0.0, 0.0, 6.0), exposure_scale=0.5)
    img = render_reference(scene.replace(camera=cam), vr.RenderSettings(width=4, height=3, background=(1, 2, 3)))
    np.testing.assert_allclose(img.reshape(-1, 4), np.broadcast_to([0.5, 1.0, 1.5, 0.0], (12, 4)), atol=0)


def test_reference_constant_field_ambient_only_no_nan():
    scene = _slab_scene(0.5).replace(material=vr.Material(ka=0.5, kd=1.0, ks=1.0),
                                     lights=(vr.AmbientLight(intensity=2.0), vr.PointLight(position=(0, 0, 0.1)),
                                             vr.DirectionalLight()))
    img = render_reference(scene, vr.RenderSettings(width=4, height=3, samples_per_ray=3, early_termination=0))
    assert np.all(np.isfinite(img))
    alpha = 1 - 0.5 ** (0.6 / 0.25)
    np.testing.assert_allclose(img[..., :3], alpha * 0.5 * 2.0 * np.array([0.2, 0.6, 1.0]) * np.ones((3, 4, 1)),
                               atol=1e-12)


def test_reference_fast_enough():
    rng = np.random.default_rng(0)
    vol = vr.Volume(rng.uniform(size=(6, 7, 9)), vr.UniformGrid(origin=(-0.5, -0.45, -0.4), spacing=(0.2, 0.15, 0.1)))
    tf = vr.TransferFunction(color_positions=[0, 1], colors=[[1, 0, 0], [0, 0, 1]], opacity_positions=[0, 1],
                             opacities=[0.0, 0.2])
    lights = [vr.AmbientLight(), vr.DirectionalLight(direction=(-1, -1, -1)), vr.PointLight(position=(1, 2, 3)),
              vr.SpotLight(position=(2, 2, 2), axis=(-1, -1, -1), cone_angle=20, softness=0.3)]
    scene = vr.Scene(volume=vol, transfer=tf, camera=vr.Camera.look_at((2.0, 1.5, 3.0), (0, 0, 0)), lights=lights)
    settings = vr.RenderSettings(width=24, height=20, samples_per_ray=100)
    render_reference(scene, settings)  # its speed is a benchmark matter, not asserted here
    assert world_scale(np.diag([2.0, 4.0, 1.0, 1.0])) == pytest.approx(2.0)
