"""Kernel-level tests of each process against small NumPy float64 computations written here.

Each test drives one Warp kernel of the package directly (not the whole render)
and checks it against the formula of SPEC.md recomputed in NumPy.
"""

import math

import numpy as np
import pytest
import warp as wp

import vrwarp as vr
import device_helpers as dev  # tests/device_helpers.py
from vrwarp.effects import EffectSet, active_lights
from vrwarp.kernels.keys import CodePaths
from vrwarp.kernels.launches import advance_kernel, entrant_kernels, ray_setup_kernel
from vrwarp.kernels.types import DTYPES, types_for
from vrwarp.driver.plan import plan_slabs

import reference as ref  # tests/reference.py: the independent float64 building blocks
from kernel_probes import gradient_points_kernel, interpolate_kernel, light_terms_kernel

# float64 kernels vs float64 NumPy: only reassociation differs
F64_TOL = 1e-12
# float32 kernels: ~1e-7 relative per operation, a few dozen operations
F32_TOL = 2e-5


def _tol(precision):
    return F64_TOL if precision == "float64" else F32_TOL


def _anisotropic_volume(values=None, world_from_grid=None):
    shape = (5, 7, 11)
    if values is None:
        rng = np.random.default_rng(7)
        values = rng.random(shape)
    grid = vr.UniformGrid(origin=(-1.0, 0.5, 2.0), spacing=(0.5, 0.25, 0.2))
    return vr.Volume(values, grid, world_from_grid=np.eye(4) if world_from_grid is None else world_from_grid)


def _rotation(axis, deg):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    t = math.radians(deg)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(t) * k + (1 - math.cos(t)) * k @ k


# ----------------------------------------------------------------------------- process 1


def _numpy_rays(camera: vr.Camera, w, h):
    """SPEC 6 camera rays in float64: (origin, unit direction) per pixel, row-major."""
    m = camera.world_from_camera
    eye = m[:3, 3]
    right, up, back = (m[:3, c] / np.linalg.norm(m[:3, c]) for c in range(3))
    fwd = -back
    hap, vap = camera.horizontal_aperture, camera.vertical_aperture
    if w / h > hap / vap:
        hap = vap * w / h
    else:
        vap = hap * h / w
    col, row = np.meshgrid(np.arange(w), np.arange(h))
    ndc_x = 2 * (col.ravel() + 0.5) / w - 1
    ndc_y = 1 - 2 * (row.ravel() + 0.5) / h
    fx = ndc_x * hap / 2 + camera.horizontal_aperture_offset
    fy = ndc_y * vap / 2 + camera.vertical_aperture_offset
    if camera.projection == "perspective":
        d = (fx / camera.focal_length)[:, None] * right + (fy / camera.focal_length)[:, None] * up + fwd
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        o = np.broadcast_to(eye, d.shape)
    else:
        o = eye + 0.1 * (fx[:, None] * right + fy[:, None] * up)
        d = np.broadcast_to(fwd, o.shape)
    return o, d, eye, fwd


def _run_ray_setup(scene, w, h, precision):
    wp = pytest.importorskip("warp")
    dev.ensure_warp()
    dtype = DTYPES[precision]
    T = types_for(dtype)
    plan = plan_slabs(scene, vr.RenderSettings(width=w, height=h, precision=precision))
    dv = dev.device_volume(scene.volume, precision, "cpu", need_gradients=False)
    grid = dev.grid_arg(scene.volume, dv, precision)
    view = dev.view_arg(scene.camera, scene.volume, w, h, plan.t_near, plan.dt, plan.plane_count,
                        plan.ref_length_world, precision)
    n = w * h
    # colour and transmittance accumulators are float64 at both precisions
    outs = [wp.empty(n, dtype=T.vec3) for _ in range(5)] + [wp.empty(n, dtype=dtype), wp.empty(n, dtype=wp.vec2i),
                                                           wp.empty(n, dtype=wp.vec3d), wp.empty(n, dtype=wp.float64),
                                                           wp.empty(n, dtype=wp.int32)]
    whole_image = wp.vec4i(0, 1, 0, w)  # one tile: rows 0, 1, ..., all columns
    setup_kernel = ray_setup_kernel(dtype)
    # worker loops: one worker (the CPU's launch) and one worker per item (a GPU's) give the same result
    gpu_style = [wp.empty_like(o) for o in outs]
    depths = wp.array([plan.plane_depth(k) for k in range(plan.plane_count)], dtype=dtype)
    wp.launch(setup_kernel, dim=1, inputs=[view, grid, whole_image, n, 1, depths], outputs=outs, device="cpu")
    wp.launch(setup_kernel, dim=n, inputs=[view, grid, whole_image, n, n, depths], outputs=gpu_style, device="cpu")
    for a, b in zip(outs, gpu_style):
        np.testing.assert_array_equal(a.numpy(), b.numpy(), err_msg="one worker or one per pixel: the same rays")
    return plan, [o.numpy().astype(np.float64) if o.dtype != wp.vec2i else o.numpy() for o in outs]


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
def test_ray_setup_matches_spec_rays(precision, projection):
    rot = np.eye(4)
    rot[:3, :3] = _rotation((1, 2, 3), 25) @ np.diag([1.5, 0.7, 1.1])
    rot[:3, 3] = (0.3, -0.2, 0.1)
    volume = _anisotropic_volume(world_from_grid=rot)
    aperture = 60.0 if projection == "orthographic" else 20.955
    camera = vr.Camera.look_at((4.0, 3.0, 9.0), (0.0, 1.0, 3.0), projection=projection,
                               horizontal_aperture=aperture, vertical_aperture=aperture * 0.73,
                               horizontal_aperture_offset=1.5, vertical_aperture_offset=-0.75)
    tf = vr.TransferFunction([0, 1], [[1, 1, 1]] * 2, [0, 1], [0, 0.5])
    scene = vr.Scene(volume=volume, transfer=tf, camera=camera)
    w, h = 9, 5
    plan, (o_w, step_w, o_g, step_g, view_dir, ratio, prange, color, trans, _) = _run_ray_setup(scene, w, h, precision)
    o, d, eye, fwd = _numpy_rays(camera, w, h)
    tol = _tol(precision)
    np.testing.assert_allclose(view_dir, -d, atol=tol, err_msg="view vector V = -d")
    cos = d @ fwd
    np.testing.assert_allclose(step_w, d / cos[:, None], atol=tol * 10, err_msg="world step per unit depth")
    # the sample of plane k is the point of the pixel ray at depth t_k
    t = plan.plane_depth(3)
    p_w = o_w + t * step_w
    np.testing.assert_allclose((p_w - eye) @ fwd, t, atol=tol * 100, err_msg="sample depth")
    along = np.cross(p_w - o, d)  # on the ray: (p - o) parallel to d
    np.testing.assert_allclose(along, 0, atol=tol * 100, err_msg="sample on the pixel ray")
    grid_from_world = np.linalg.inv(rot)
    p_g = o_g + t * step_g
    np.testing.assert_allclose(p_g, p_w @ grid_from_world[:3, :3].T + grid_from_world[:3, 3], atol=tol * 100,
                               err_msg="grid-local sample position")
    s = abs(np.linalg.det(rot[:3, :3])) ** (1 / 3)
    seg_len = plan.dt / cos
    np.testing.assert_allclose(ratio, seg_len / (s * volume.smallest_spacing()), rtol=tol * 10,
                               err_msg="LEN / (s L_ref)")
    np.testing.assert_array_equal(color, 0)
    np.testing.assert_array_equal(trans, 1)


@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_plane_range_is_exactly_the_inside_samples(projection, precision):
    """A pixel's plane range holds exactly the planes whose sample lies in the closed domain
    (process 2 no longer tests it): none inside is left out, none outside is let in."""
    volume = _anisotropic_volume()
    camera = vr.Camera.look_at((3.0, 4.0, 7.0), (0.0, 1.2, 3.0), projection=projection,
                               horizontal_aperture=40.0 if projection == "orthographic" else 30.0,
                               vertical_aperture=40.0 if projection == "orthographic" else 30.0)
    tf = vr.TransferFunction([0, 1], [[1, 1, 1]] * 2, [0, 1], [0, 0.5])
    scene = vr.Scene(volume=volume, transfer=tf, camera=camera)
    w, h = 31, 23
    plan, (_, _, o_g, step_g, _, _, prange, _, _, _) = _run_ray_setup(scene, w, h, precision)
    f = np.float64 if precision == "float64" else np.float32
    lo, hi = (b.astype(f) for b in volume.bounds())
    ks = np.arange(plan.plane_count)
    t = (plan.t_near + (ks + 0.5) * plan.dt).astype(f)  # the kernels' t_k, rounded as theirs
    o_g, step_g = o_g.astype(f), step_g.astype(f)  # (exact: the float32 outputs were widened)
    # the sample as the kernels form it, operation by operation in the kernels' precision
    p = o_g[:, None, :] + (t[None, :, None] * step_g[:, None, :]).astype(f)
    inside = np.all((p >= lo) & (p <= hi), axis=2)
    in_range = (ks[None, :] >= prange[:, 0:1]) & (ks[None, :] <= prange[:, 1:2])
    assert inside.sum() > 100, "the test camera must see the volume"
    assert not np.any(inside & ~in_range), "an inside sample lies outside its pixel's plane range"
    assert not np.any(in_range & ~inside), "a plane range holds a sample outside the domain"


# ----------------------------------------------------------------------------- process 2


@pytest.mark.parametrize("packed_list", [True, False])
def test_compaction_lists_exactly_the_live_pixels(packed_list):
    """Plane by plane, the live list holds exactly the pixels whose sample is inside the domain
    and not past their last plane; the active list keeps the pixels not yet past it. (Process 4
    moves a pixel's last plane up where its T falls below eps_T: here some pixels end early.)
    ``packed_list``: the list as records or as three arrays (CodePaths.packed_list)."""
    wp = pytest.importorskip("warp")
    volume = _anisotropic_volume(values=np.random.default_rng(9).random((13, 11, 15)))
    camera = vr.Camera.look_at((3.0, 4.0, 7.0), (0.0, 1.2, 3.0), projection="perspective",
                               horizontal_aperture=30.0, vertical_aperture=30.0)
    tf = vr.TransferFunction([0, 1], [[1, 1, 1]] * 2, [0, 1], [0, 0.5])
    scene = vr.Scene(volume=volume, transfer=tf, camera=camera)
    w, h = 17, 13
    n_pix = w * h
    plan, (_, _, o_g, step_g, _, _, prange, _, _, _) = _run_ray_setup(scene, w, h, "float64")
    dv = dev.device_volume(volume, "float64", "cpu", need_gradients=False)
    grid = dev.grid_arg(volume, dv, "float64")
    rng = np.random.default_rng(3)
    # as if process 4 had ended some rays early: their last plane is a random one of their range
    ends_early = rng.random(n_pix) < 0.3
    last = prange[:, 1].copy()
    early = ends_early & (prange[:, 0] <= prange[:, 1])
    last[early] = rng.integers(prange[early, 0], prange[early, 1] + 1)

    # the pixels listed by first plane, as the driver does with its entrant kernels
    count_entrants, scatter_entrants = entrant_kernels(wp.float64)
    per_plane = wp.zeros(plan.plane_count, dtype=wp.int32)
    wp.launch(count_entrants, dim=n_pix, inputs=[wp.array(prange, dtype=wp.vec2i)], outputs=[per_plane], device="cpu")
    starts = np.concatenate([[0], np.cumsum(per_plane.numpy())])
    entrants = wp.empty(n_pix, dtype=wp.int32)
    wp.launch(scatter_entrants, dim=n_pix, inputs=[wp.array(prange, dtype=wp.vec2i),
                                                    wp.array(starts[:-1].astype(np.int32))],
              outputs=[entrants], device="cpu")
    nonempty = np.nonzero(prange[:, 0] <= prange[:, 1])[0]
    np.testing.assert_array_equal(entrants.numpy()[:int(starts[-1])],
                                  nonempty[np.argsort(prange[nonempty, 0], kind="stable")],
                                  err_msg="entrants: the pixels sorted by first plane")
    T = types_for(wp.float64)
    rays = T.RayArg()
    rays.origin_grid = wp.array(o_g, dtype=wp.vec3d)
    rays.step_grid = wp.array(step_g, dtype=wp.vec3d)
    rays.plane_range = wp.array(prange, dtype=wp.vec2i)
    rays.last_plane = wp.empty(n_pix, dtype=wp.int32)  # set from the range as each pixel enters
    lists = T.ListArg()
    lists.plane_depth = wp.array([plan.plane_depth(k) for k in range(plan.plane_count)], dtype=wp.float64)
    lists.entrants = entrants
    lists.entrants_start = wp.array(starts.astype(np.int32))
    lists.active = wp.empty(2 * n_pix, dtype=wp.int32)
    lists.counts = wp.zeros((plan.plane_count, 2), dtype=wp.int32)
    lists.live_cell = wp.empty(1 if packed_list else n_pix, dtype=wp.vec3i)
    lists.live_fraction = wp.empty(1 if packed_list else n_pix, dtype=wp.vec3d)
    no_entries = wp.zeros(n_pix if packed_list else 1, dtype=T.LiveEntry).numpy()
    no_entries["pixel"] = -1
    lo, hi = volume.bounds()
    x, y, z = volume.axes()
    checked = 0
    placeholder = wp.zeros((1, 1, 1), dtype=wp.float64, device="cpu")  # cell bounds, values: not read here
    for k in range(plan.plane_count):
        t = plan.plane_depth(k)
        lists.live = wp.full(1 if packed_list else n_pix, -1, dtype=wp.int32)
        lists.live_entry = wp.array(no_entries, dtype=T.LiveEntry)
        # a worker loop: one worker (the CPU's launch) on even planes, one per pixel (a GPU's) on odd ones
        stride = 1 if k % 2 == 0 else n_pix
        wp.launch(advance_kernel(wp.float64, "uniform", skip_empty=False, code=CodePaths(packed_list=packed_list)),
                  dim=stride,
                  inputs=[k, stride, grid, rays, dev.dummy_visibility("cpu"), placeholder, placeholder, placeholder,
                          types_for(wp.float64).ShadeArg()], outputs=[lists], device="cpu")
        if k < plan.plane_count - 1:  # process 4's early ends, set after the pixels entered
            entered = prange[:, 0] <= k
            lp = rays.last_plane.numpy()
            lp[entered] = last[entered]
            rays.last_plane.assign(lp)
        n_live, n_active = (int(c) for c in lists.counts.numpy()[k])
        p = o_g + t * step_g
        in_range = (prange[:, 0] <= k) & (k <= np.where(prange[:, 0] < k, last, prange[:, 1]))
        expected = np.all((p >= lo) & (p <= hi), axis=1) & in_range
        assert n_active == np.count_nonzero(in_range), f"active pixels after plane {k}"
        entries = lists.live_entry.numpy()
        got = entries["pixel"] if packed_list else lists.live.numpy()
        cells = entries["cell"] if packed_list else lists.live_cell.numpy()
        fractions = entries["fraction"] if packed_list else lists.live_fraction.numpy()
        np.testing.assert_array_equal(np.sort(got[:n_live]), np.nonzero(expected)[0], err_msg=f"live list of plane {k}")
        assert len(set(got[:n_live])) == n_live, "each pixel at most once a plane"
        assert np.all(got[n_live:] == -1), "nothing written past the count"
        q = p[got[:n_live]]
        for axis, coords in enumerate((x, y, z)):  # each live sample carries its SPEC 2 cell and fraction
            i, u = ref.find_cell(coords, q[:, axis])
            np.testing.assert_array_equal(cells[:n_live, axis], i, err_msg=f"cells, axis {axis}")
            np.testing.assert_allclose(fractions[:n_live, axis], u, rtol=0, atol=1e-12)
        checked += n_live
    assert checked > 50


def _grid_points(volume, rng, n):
    lo, hi = volume.bounds()
    pts = lo + rng.random((n, 3)) * (hi - lo)
    x, y, z = volume.axes()
    # include nodes, the last node on every axis, and cell faces
    nodes = np.stack([rng.choice(x, n // 4), rng.choice(y, n // 4), rng.choice(z, n // 4)], axis=1)
    return np.concatenate([pts, nodes, hi[None, :], lo[None, :]])


def _interpolate(volume, points, precision, nearest=False):
    wp = pytest.importorskip("warp")
    dev.ensure_warp()
    dtype = DTYPES[precision]
    T = types_for(dtype)
    dv = dev.device_volume(volume, precision, "cpu", need_gradients=False)
    out = wp.empty(len(points), dtype=dtype)
    wp.launch(interpolate_kernel(dtype, "uniform", nearest), dim=len(points),
              inputs=[dev.grid_arg(volume, dv, precision), dv.values, wp.array(points, dtype=T.vec3)],
              outputs=[out], device="cpu")
    return out.numpy().astype(np.float64)


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_trilinear_reproduces_trilinear_polynomial(precision):
    c = np.array([0.3, -1.2, 0.7, 2.0, 0.5, -0.25, 1.5, -0.8])

    def poly(x, y, z):
        return c[0] + c[1] * x + c[2] * y + c[3] * z + c[4] * x * y + c[5] * y * z + c[6] * x * z + c[7] * x * y * z

    shape = (5, 7, 11)
    grid = vr.UniformGrid(origin=(-1.0, 0.5, 2.0), spacing=(0.5, 0.25, 0.2))
    x, y, z = grid.axes(shape)
    X, Y, Z = np.meshgrid(x, y, z, indexing="ij")
    volume = vr.Volume(poly(X, Y, Z), grid)
    pts = _grid_points(volume, np.random.default_rng(11), 400)
    got = _interpolate(volume, pts, precision)
    np.testing.assert_allclose(got, poly(*pts.T), atol=1e-11 if precision == "float64" else 5e-5,
                               err_msg="trilinear is exact for a + bx + cy + dz + exy + fyz + gxz + hxyz")


def test_nearest_takes_the_nearest_node_ties_to_lower():
    volume = _anisotropic_volume()
    x, y, z = volume.axes()
    rng = np.random.default_rng(5)
    pts = _grid_points(volume, rng, 200)
    # exact midpoints between nodes along x: ties go to the lower index
    mid = np.array([[0.5 * (x[1] + x[2]), y[3], z[4]], [x[0], 0.5 * (y[0] + y[1]), 0.5 * (z[9] + z[10])]])
    pts = np.concatenate([pts, mid])
    got = _interpolate(volume, pts, "float64", nearest=True)

    def nearest(axis, v):
        i = np.clip(np.searchsorted(axis, v, side="right") - 1, 0, axis.size - 2)
        return np.where(v - axis[i] <= axis[i + 1] - v, i, i + 1)

    idx = [nearest(a, pts[:, n]) for n, a in enumerate((x, y, z))]
    np.testing.assert_array_equal(got, volume.values[idx[0], idx[1], idx[2]])


# ----------------------------------------------------------------------------- process 3


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_node_gradients_central_and_one_sided(precision):
    wp = pytest.importorskip("warp")
    dev.ensure_warp()
    volume = _anisotropic_volume()
    dv = dev.device_volume(volume, precision, "cpu", need_gradients=True)
    got = dv.gradients.numpy().astype(np.float64)
    d = volume.values.astype(np.float32 if precision == "float32" else np.float64).astype(np.float64)
    for axis, coords in enumerate(volume.axes()):
        dm = np.moveaxis(d, axis, 0)
        g = np.empty_like(dm)
        g[1:-1] = (dm[2:] - dm[:-2]) / (coords[2:] - coords[:-2]).reshape((-1,) + (1,) * 2)
        g[0] = (dm[1] - dm[0]) / (coords[1] - coords[0])
        g[-1] = (dm[-1] - dm[-2]) / (coords[-1] - coords[-2])
        np.testing.assert_allclose(got[..., axis], np.moveaxis(g, 0, axis), rtol=1e-5 if precision == "float32"
                                   else 1e-12, atol=1e-5 if precision == "float32" else 1e-12,
                                   err_msg=f"node gradient along axis {axis}")
    norms = np.linalg.norm(got, axis=-1)
    assert dv.g_eps == pytest.approx(1e-6 * norms.max(), rel=1e-6)


def test_constant_field_has_zero_gradient_and_zero_eps():
    volume = _anisotropic_volume(values=np.full((5, 7, 11), 0.4))
    dv = dev.device_volume(volume, "float64", "cpu", need_gradients=True)
    assert np.all(dv.gradients.numpy() == 0)
    assert dv.g_eps == 0.0


# ----------------------------------------------------------------------------- process 4: lights


def _phong_numpy(c, p, n, v, material, lights):
    """SPEC 5 in float64 for one sample; n may be the zero vector (no normal)."""
    out = np.zeros(3)
    for light in lights:
        e = np.asarray(light.color) * light.intensity
        if isinstance(light, vr.AmbientLight):
            out += material.ka * c * e
            continue
        if isinstance(light, vr.DirectionalLight):
            to_l, s = -np.asarray(light.direction), np.ones(3)
        else:
            d = np.asarray(light.position) - p
            r = np.linalg.norm(d)
            to_l = d / r if r > 0 else np.zeros(3)
            s = np.ones(3) / max(r, max(light.radius, 1e-6)) ** 2
            if isinstance(light, vr.SpotLight):
                cos_t = float(np.dot(-to_l, light.axis))
                theta = math.acos(min(max(cos_t, -1), 1))
                tc = math.radians(light.cone_angle)
                if theta > tc:
                    cone = 0.0
                else:
                    e0, e1 = tc * (1 - light.softness), tc
                    if e0 == e1:
                        sm = 0.0 if theta <= e0 else 1.0
                    else:
                        t = min(max((theta - e0) / (e1 - e0), 0), 1)
                        sm = t * t * (3 - 2 * t)
                    cone = 1 - sm
                ft = np.asarray(light.focus_tint)
                s = s * cone * (ft + (1 - ft) * max(cos_t, 0) ** light.focus)
        ndl = float(np.dot(n, to_l))
        diff = material.kd * light.diffuse * c * max(ndl, 0)
        spec = 0.0
        if ndl > 0:
            r_vec = 2 * ndl * n - to_l
            spec = max(float(np.dot(r_vec, v)), 0.0) ** material.shininess
        out += s * e * (diff + material.ks * light.specular * spec)
    return out


def _random_unit(rng, n):
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


LIGHT_CASES = {
    "ambient": [vr.AmbientLight(color=(0.5, 0.8, 1.0), intensity=0.7), vr.AmbientLight(intensity=0.2)],
    "directional": [vr.DirectionalLight(direction=(-1, -2, -0.5), color=(1, 0.9, 0.8), intensity=1.3, diffuse=0.8,
                                        specular=0.6),
                    vr.DirectionalLight(direction=(0.3, -1, 0.2), intensity=0.5)],
    "point": [vr.PointLight(position=(1.0, 2.0, 0.5), intensity=3.0, color=(1, 0.5, 0.2), specular=0.4),
              vr.PointLight(position=(0.0, 0.0, 0.0), radius=0.3, intensity=0.9)],
    "spot": [vr.SpotLight(position=(0.0, 3.0, 0.0), axis=(0.1, -1.0, 0.0), cone_angle=40.0, softness=0.3,
                          focus=2.0, focus_tint=(0.2, 0.1, 0.0), intensity=6.0),
             vr.SpotLight(position=(2.0, 0.5, 0.5), axis=(-1.0, 0.0, 0.0), cone_angle=70.0, softness=0.0,
                          intensity=2.0)],
}


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("kind", list(LIGHT_CASES))
def test_each_light_kind_matches_phong(kind, precision):
    wp = pytest.importorskip("warp")
    dev.ensure_warp()
    lights = LIGHT_CASES[kind]
    material = vr.Material(ka=0.3, kd=0.6, ks=0.4, shininess=12.0)
    volume = _anisotropic_volume()
    tf = vr.TransferFunction([0, 1], [[1, 1, 1]] * 2, [0, 1], [0, 0.5])
    scene = vr.Scene(volume=volume, transfer=tf, material=material, lights=lights,
                     camera=vr.Camera.look_at((0, 0, 5), (0, 0, 0)))
    effects = vr.effect_set(scene, vr.RenderSettings(precision=precision))
    assert getattr(effects, kind), f"{kind} must be in the effect set"
    rng = np.random.default_rng(2)
    n = 300
    c = rng.random((n, 3))
    p = rng.normal(size=(n, 3)) * 1.5
    normal = _random_unit(rng, n)
    normal[:10] = 0.0  # no normal: ambient only
    v = _random_unit(rng, n)
    p[10] = lights[0].position if kind in ("point", "spot") else p[10]  # light exactly at the sample
    dtype = DTYPES[precision]
    T = types_for(dtype)
    la = dev.lights_arg(active_lights(scene), precision, "cpu")
    sa = dev.shade_arg(material, volume, 0.0, 1e-4, precision)
    out = wp.empty(n, dtype=T.vec3)
    wp.launch(light_terms_kernel(effects), dim=n,
              inputs=[la, sa] + [wp.array(a, dtype=T.vec3) for a in (c, p, normal, v)]
              + [wp.ones((1, 1, 1, 1), dtype=T.dtype)], outputs=[out], device="cpu")
    got = out.numpy().astype(np.float64)
    expected = np.array([_phong_numpy(c[i], p[i], normal[i], v[i], material, lights) for i in range(n)])
    assert np.all(np.isfinite(got))
    np.testing.assert_allclose(got, expected, rtol=1e-10 if precision == "float64" else 2e-4,
                               atol=1e-10 if precision == "float64" else 2e-5, err_msg=f"{kind} lights")


def test_unshaded_variant_returns_the_transfer_colour():
    wp = pytest.importorskip("warp")
    dev.ensure_warp()
    effects = EffectSet(precision="float64", shading=False)
    T = types_for(wp.float64)
    volume = _anisotropic_volume()
    scene = vr.Scene(volume=volume, transfer=vr.TransferFunction([0], [[1, 1, 1]], [0], [1]),
                     material=vr.Material(shading=False), camera=vr.Camera.look_at((0, 0, 5), (0, 0, 0)),
                     lights=LIGHT_CASES["directional"])
    la = dev.lights_arg(active_lights(scene), "float64", "cpu")
    sa = dev.shade_arg(scene.material, volume, 0.0, 1e-4, "float64")
    c = np.random.default_rng(0).random((8, 3))
    out = wp.empty(8, dtype=T.vec3)
    z = np.zeros((8, 3))
    wp.launch(light_terms_kernel(effects), dim=8, inputs=[la, sa] + [wp.array(a, dtype=T.vec3) for a in (c, z, z, z)]
              + [wp.ones((1, 1, 1, 1), dtype=T.dtype)],
              outputs=[out], device="cpu")
    np.testing.assert_array_equal(out.numpy(), c)


def _sample_gradients(volume, points, mode, grid_kind="uniform"):
    wp = pytest.importorskip("warp")

    dv = dev.device_volume(volume, "float64", "cpu", need_gradients=True)
    out = wp.empty(len(points), dtype=wp.vec3d)
    wp.launch(gradient_points_kernel(wp.float64, grid_kind, mode), dim=len(points),
              inputs=[dev.grid_arg(volume, dv, "float64"), dv.values, dv.nodes, wp.array(points, dtype=wp.vec3d)],
              outputs=[out], device="cpu")
    return out.numpy()


@pytest.mark.parametrize("mode", ["paper", "analytic", "central"])
def test_gradient_modes_are_exact_for_a_linear_field(mode):
    shape = (5, 7, 11)
    grid = vr.UniformGrid(origin=(-1.0, 0.5, 2.0), spacing=(0.5, 0.25, 0.2))
    X, Y, Z = np.meshgrid(*grid.axes(shape), indexing="ij")
    coef = np.array([0.7, -1.3, 2.1])
    volume = vr.Volume(0.4 + coef[0] * X + coef[1] * Y + coef[2] * Z, grid)
    pts = _grid_points(volume, np.random.default_rng(4), 300)
    np.testing.assert_allclose(_sample_gradients(volume, pts, mode), np.broadcast_to(coef, pts.shape), atol=1e-9,
                               err_msg=f"{mode} gradient of a linear field")


def test_analytic_gradient_is_the_derivative_of_the_trilinear_interpolant():
    shape = (5, 7, 11)
    grid = vr.UniformGrid(origin=(-1.0, 0.5, 2.0), spacing=(0.5, 0.25, 0.2))
    volume = vr.Volume(np.random.default_rng(8).random(shape), grid)
    rng = np.random.default_rng(5)
    lo, hi = volume.bounds()
    pts = lo + (hi - lo) * (0.02 + 0.96 * rng.random((200, 3)))
    h = 1e-6
    fd = np.stack([(_interpolate(volume, pts + h * e, "float64") - _interpolate(volume, pts - h * e, "float64"))
                   / (2 * h) for e in np.eye(3)], axis=1)
    got = _sample_gradients(volume, pts, "analytic")
    # away from cell faces the interpolant is smooth; a few points straddle a face: compare the rest
    ok = np.all(np.abs(got - fd) < 1e-5, axis=1)
    assert ok.mean() > 0.95


@pytest.mark.parametrize("interpolation", ["linear", "constant"])
def test_merged_knots_give_both_transfer_functions(interpolation):
    """One search on the merged knots (colour and opacity knots together) gives the colour, the opacity
    and 1 - opacity of their own knots: each function is linear (or constant) between merged knots."""
    tf = vr.TransferFunction([0.0, 0.3, 0.35, 1.0], [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]],
                             [-0.2, 0.1, 0.35, 0.9, 1.4], [0.0, 0.4, 0.1, 0.95, 0.5], interpolation=interpolation)
    x, rgb, a, t = dev.merged_knots(tf, np.float64)
    assert np.array_equal(x, np.union1d(tf.color_positions, tf.opacity_positions)), "every knot of either list"
    v = np.concatenate([np.linspace(-0.5, 1.6, 2001), x])  # between, at and outside the knots

    def merged(y):
        return ref.tf_eval(x, y, v, interpolation)

    # float64 throughout: the merged values differ from the originals' by rounding only
    np.testing.assert_allclose(merged(rgb), ref.tf_eval(tf.color_positions, tf.colors, v, interpolation), atol=1e-12)
    np.testing.assert_allclose(merged(a), ref.tf_eval(tf.opacity_positions, tf.opacities, v, interpolation),
                               atol=1e-12)
    np.testing.assert_allclose(merged(t), 1 - ref.tf_eval(tf.opacity_positions, tf.opacities, v, interpolation),
                               atol=1e-12)


def _search_probe(wp, dtype):
    """A kernel giving, for each value, search_cell and knot_interval as the loop and as the unrolled search."""
    from vrwarp.kernels.search import cell_search_func
    from vrwarp.kernels.transfer import transfer_funcs

    loop, unrolled = cell_search_func(dtype, False), cell_search_func(dtype, True)
    tf_loop, tf_unrolled = transfer_funcs(dtype, False), transfer_funcs(dtype, True)

    @wp.kernel(enable_backward=False, module="unique")
    def search_probe(x: wp.array(dtype=dtype), inv: wp.array(dtype=dtype), top: int, constant: int,
                     v: wp.array(dtype=dtype), out_i: wp.array2d(dtype=int), out_w: wp.array2d(dtype=dtype)):
        t = wp.tid()
        out_i[t, 0] = loop(x, top, v[t])
        out_i[t, 1] = unrolled(x, top, v[t])
        i0, w0 = tf_loop.knot_interval(x, inv, constant, top, v[t])
        i1, w1 = tf_unrolled.knot_interval(x, inv, constant, top, v[t])
        out_i[t, 2] = i0
        out_i[t, 3] = i1
        out_w[t, 0] = w0
        out_w[t, 1] = w1

    return search_probe


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_unrolled_search_is_the_loop(precision):
    """CodePaths.unrolled_search: the same interval and weight as the loop for every value (at, between, just
    off, below and above the knots, infinities, NaN), every knot count up to a deep search, both TF kinds."""
    wp = pytest.importorskip("warp")
    from vrwarp.device.args import search_step

    np_t = np.float32 if precision == "float32" else np.float64
    kernel = _search_probe(wp, DTYPES[precision])
    rng = np.random.default_rng(20)
    for n in (1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 15, 16, 17, 18, 33, 34, 63, 64, 65, 66, 100, 257, 1025, 70000):
        x = np.unique(rng.normal(size=n).astype(np_t))
        while x.size < n:  # normal draws are distinct in practice; pad if not
            x = np.unique(np.concatenate([x, rng.normal(size=n - x.size).astype(np_t)]))
        below, above = np.nextafter(x, np_t(-np.inf)), np.nextafter(x, np_t(np.inf))
        v = np.concatenate([x, below, above, (x[:-1] + x[1:]) / 2, rng.uniform(x[0] - 1, x[-1] + 1, 300),
                            [-np.inf, np.inf, np.nan, x[0] - 1e3, x[-1] + 1e3]]).astype(np_t)
        inv = np.ones(1, np_t) if n < 2 else (1.0 / np.diff(x.astype(np.float64))).astype(np_t)
        expect = np.clip(np.searchsorted(x, v, side="right") - 1, 0, max(n - 2, 0))
        expect[np.isnan(v)] = 0  # every probe of NaN fails: the first cell
        for constant in (0, 1):
            out_i = wp.zeros((v.size, 4), dtype=int)
            out_w = wp.zeros((v.size, 2), dtype=DTYPES[precision])
            wp.launch(kernel, dim=v.size, inputs=[wp.array(x), wp.array(inv), search_step(n), constant, wp.array(v)],
                      outputs=[out_i, out_w], device="cpu")
            got_i, got_w = out_i.numpy(), out_w.numpy()
            np.testing.assert_array_equal(got_i[:, 0], expect, err_msg=f"loop search, n={n}")
            np.testing.assert_array_equal(got_i[:, 1], got_i[:, 0], err_msg=f"unrolled search, n={n}")
            np.testing.assert_array_equal(got_i[:, 3], got_i[:, 2], err_msg=f"knot interval, n={n}")
            np.testing.assert_array_equal(got_w[:, 1], got_w[:, 0], err_msg=f"knot weight, n={n}")


# a few float64 ulps, times 1 + |y ln x|: two Taylor series after exact range reductions, but y ln x itself
# is rounded to float64, which exp turns into a relative error of |y ln x| ulps (kernels/powers.py)
POW64_REL_TOL = 2e-14


def test_opacity_power_is_correctly_rounded():
    """The opacity correction's (1 - a)^(LEN / L_ref) of float32 frames (kernels/powers.py, one body for the
    generic and the batched pass): the float32 power is the correctly rounded x^y (against NumPy's extended
    precision) at every argument tried, the float64 one is within a few ulps down to 2^-1000 and 0 below;
    0^y = 0, 1^y = 1, and a power below float32's range is 0 or its subnormal, never NaN."""
    from kernel_probes import power_kernel

    if np.finfo(np.longdouble).nmant < 60:
        pytest.skip("needs an extended-precision long double for the reference")
    rng = np.random.default_rng(3)
    n = 200_000
    x = np.concatenate([rng.random(n // 2), 1.0 - rng.random(n // 4) ** 4 * 1e-3, rng.random(n // 4) ** 8,
                        [0.0, 1.0, 0.5, 1e-30, np.nextafter(np.float32(1.0), np.float32(0.0))]])
    y = np.concatenate([rng.uniform(0.05, 20.0, x.size - 5), [1.3, 2.7, 1.0, 4.0, 0.7]])
    x32, y32 = x.astype(np.float32), y.astype(np.float32)
    out32 = wp.zeros(x.size, dtype=wp.float32, device="cpu")
    out64 = wp.zeros(x.size, dtype=wp.float64, device="cpu")
    wp.launch(power_kernel(), dim=x.size, inputs=[wp.array(x32), wp.array(y32), wp.array(x), wp.array(y)],
              outputs=[out32, out64], device="cpu")
    got32, got64 = out32.numpy(), out64.numpy()
    exact32 = np.power(x32.astype(np.longdouble), y32.astype(np.longdouble))
    np.testing.assert_array_equal(got32, exact32.astype(np.float32))
    exact64 = np.power(x.astype(np.longdouble), y.astype(np.longdouble))
    normal = exact64 > 2.0 ** -1000  # below, the power is flushed to 0 (an opaque segment's transparency)
    rel = np.abs(got64[normal] - exact64[normal]) / exact64[normal]
    exponent = np.abs(y[normal] * np.log(x[normal]))
    assert float((rel / (1.0 + exponent)).max()) < POW64_REL_TOL
    assert np.all(got64[~normal] == 0.0) and np.count_nonzero(~normal) > 0
    assert got32[-5] == 0.0 and got32[-4] == 1.0 and got64[-5] == 0.0 and got64[-4] == 1.0
    assert np.all(np.isfinite(got32)) and np.all(np.isfinite(got64))


def test_spot_acos_is_correctly_rounded():
    """A spot light's angle in its soft edge (kernels/powers.py vr_acos, shared by the generic and the batched
    pass): the correctly rounded float32 arccos (against extended precision) at every argument tried in
    [-1, 1], the ends and |x| = 1/2 (where the reduction switches) included."""
    from kernel_probes import acos_kernel

    if np.finfo(np.longdouble).nmant < 60:
        pytest.skip("needs an extended-precision long double for the reference")
    rng = np.random.default_rng(7)
    half = np.float32(0.5)
    x32 = np.concatenate([rng.uniform(-1.0, 1.0, 200_000), 1.0 - rng.random(20_000) ** 3, rng.random(20_000) ** 3 - 1.0,
                          [-1.0, 1.0, 0.0, -0.0, half, -half, np.nextafter(half, np.float32(1)),
                           np.nextafter(half, np.float32(0))]]).astype(np.float32)
    out32 = wp.zeros(x32.size, dtype=wp.float32, device="cpu")
    wp.launch(acos_kernel(), dim=x32.size, inputs=[wp.array(x32)], outputs=[out32], device="cpu")
    np.testing.assert_array_equal(out32.numpy(), np.arccos(x32.astype(np.longdouble)).astype(np.float32))


def test_table_exp_is_correctly_rounded():
    """The transfer table's exp(ratio ln(1 - a)) of float32 frames (kernels/powers.py vr_exp, shared by the
    generic and the batched pass): float32 correctly rounded (against extended precision) at every argument
    tried in [-100, 0], float64 within POW64_REL_TOL of it (|x| < 1e-3, the faint media it serves, and
    beyond), 0 below -693 and at -inf."""
    from kernel_probes import exp_kernel

    if np.finfo(np.longdouble).nmant < 60:
        pytest.skip("needs an extended-precision long double for the reference")
    rng = np.random.default_rng(5)
    x = np.concatenate([-rng.random(100_000) * 100.0, -rng.random(50_000) * 1e-3, [0.0, -1e-30, -700.0, -np.inf]])
    x32 = x.astype(np.float32)
    out32 = wp.zeros(x.size, dtype=wp.float32, device="cpu")
    out64 = wp.zeros(x.size, dtype=wp.float64, device="cpu")
    wp.launch(exp_kernel(), dim=x.size, inputs=[wp.array(x32), wp.array(x)], outputs=[out32, out64], device="cpu")
    got32, got64 = out32.numpy(), out64.numpy()
    np.testing.assert_array_equal(got32[:-2], np.exp(x32[:-2].astype(np.longdouble)).astype(np.float32))
    exact64 = np.exp(x[:-2].astype(np.longdouble))
    assert float((np.abs(got64[:-2] - exact64) / exact64).max()) < POW64_REL_TOL
    assert got32[-4] == 1.0 and got64[-4] == 1.0 and got64[-2] == 0.0 and got64[-1] == 0.0 and got32[-1] == 0.0
