"""Hypothesis strategies for random *valid* vrwarp scenes, and helpers shared by the fuzz tests.

Scenes are small on purpose (grids of 2..5 nodes per axis, images of at most 6x5
pixels, a few dozen planes) so that a render takes milliseconds and a fuzz run of
hundreds of examples stays well inside a CI budget. The number of distinct kernel
variants (SPEC 7) is kept moderate: a shaded scene always has lights of all four
kinds and ka, kd, ks > 0, so its effect set is "everything"; an unshaded scene is
emission-absorption only. With two precisions, two grid kinds, two
reconstructions and two compositing modes that is 32 variants at most.

Helpers:

* :func:`radiance_bound` -- an upper bound on the shaded radiance of any sample of a
  scene (SPEC 5), times the exposure; tolerances scale with it.
* :func:`sample_margins` -- per pixel, how close its samples come to discontinuities
  (or ill-conditioned spots) of the model that the reference does not report: samples
  near a face whether live or not, normals near the two-sided flip ``N.V = 0`` or the
  no-normal test ``|g| <= g_eps``, and opacities just below 1.
"""

from __future__ import annotations

import math
import os

import numpy as np
from hypothesis import strategies as st

import vrwarp as vr
from reference import (camera_frame, camera_rays, domain_corners, grid_axes, max_gradient_norm, nearest,
                       node_gradients, slab_planes, tf_eval, trilinear, unit_distance, world_gradient, world_scale)

# ----------------------------------------------------------------------------- budget

#: Examples per fuzz test; CI uses the default, a long run sets e.g. VRWARP_FUZZ_EXAMPLES=2000.
FUZZ_EXAMPLES = int(os.environ.get("VRWARP_FUZZ_EXAMPLES", "0") or 0)
LONG_RUN = FUZZ_EXAMPLES > 0
#: Render device of the fuzz tests (e.g. VRWARP_FUZZ_DEVICE=cuda:0, where atomic list order varies run to run).
FUZZ_DEVICE = os.environ.get("VRWARP_FUZZ_DEVICE", "cpu")

IMAGE_SIZES = [(6, 5), (6, 5), (6, 5), (6, 5), (1, 1), (1, 5), (6, 1), (3, 4)]
MAX_PLANES = 120  # keeps one example's renders (and the NumPy reference) in the millisecond range


def examples(default: int) -> int:
    """The example count of a fuzz test: ``default`` in CI, VRWARP_FUZZ_EXAMPLES in a long run."""
    return FUZZ_EXAMPLES if LONG_RUN else default


# ----------------------------------------------------------------------------- small building blocks

unit_floats = st.floats(0.0, 1.0, allow_nan=False, allow_infinity=False)


def _floats(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


@st.composite
def unit_vectors(draw):
    v = np.array([draw(_floats(-1.0, 1.0)) for _ in range(3)])
    n = float(np.linalg.norm(v))
    if n < 1e-3:
        # degenerate draw: pick an axis (keeps exact 0 and +-1 components in the mix)
        axis = draw(st.integers(0, 2))
        v = np.zeros(3)
        v[axis] = draw(st.sampled_from([-1.0, 1.0]))
        return v
    return v / n


@st.composite
def rotations(draw):
    """A random rotation (normalised quaternion), or an axis permutation/sign flip, or identity."""
    kind = draw(st.sampled_from(["identity", "axes", "random"]))
    if kind == "identity":
        return np.eye(3)
    if kind == "axes":
        perm = draw(st.permutations([0, 1, 2]))
        signs = [draw(st.sampled_from([-1.0, 1.0])) for _ in range(3)]
        m = np.zeros((3, 3))
        for r, c in enumerate(perm):
            m[r, c] = signs[r]
        if np.linalg.det(m) < 0:
            m[:, 0] *= -1
        return m
    q = np.array([draw(_floats(-1.0, 1.0)) for _ in range(4)])
    if np.linalg.norm(q) < 1e-3:
        return np.eye(3)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


# ----------------------------------------------------------------------------- volume


@st.composite
def grids(draw, shape):
    """A UniformGrid or a RectilinearGrid for a data array of ``shape`` (local spacings 0.25 .. 1.2)."""
    if draw(st.booleans()):
        origin = tuple(draw(_floats(-2.0, 2.0)) for _ in range(3))
        spacing = tuple(draw(_floats(0.25, 1.2)) for _ in range(3))
        return vr.UniformGrid(origin=origin, spacing=spacing)
    axes = []
    for n in shape:
        start = draw(_floats(-2.0, 2.0))
        gaps = [draw(_floats(0.25, 1.2)) for _ in range(n - 1)]
        axes.append(start + np.concatenate([[0.0], np.cumsum(gaps)]))
    return vr.RectilinearGrid(*axes)


@st.composite
def fields(draw, shape):
    """Node values in about [0, 1]: random, smooth, constant (zero gradient), or a single non-zero node."""
    kind = draw(st.sampled_from(["random", "random", "smooth", "constant", "single_node", "ramp"]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    if kind == "random":
        return rng.random(shape)
    if kind == "smooth":
        i, j, k = np.meshgrid(*(np.linspace(0, 1, n) for n in shape), indexing="ij")
        a, b, c = rng.uniform(0.5, 3.0, 3)
        return 0.5 + 0.45 * np.sin(a * i + 0.3) * np.cos(b * j - 0.2) * np.cos(c * k + 0.1)
    if kind == "constant":
        # off the TF knot lattice (multiples of 1/16), so constant-TF lookups are never on a knot
        return np.full(shape, draw(st.sampled_from([0.0, 0.03, 0.41, 0.77, 1.0])) + 1.0 / 64)
    if kind == "single_node":
        v = np.zeros(shape)
        v[tuple(int(rng.integers(0, n)) for n in shape)] = 1.0
        return v
    i = np.arange(shape[0], dtype=float)[:, None, None] * np.ones(shape)
    return i / max(shape[0] - 1, 1)


@st.composite
def world_transforms(draw):
    """Identity, or rotation x anisotropic scale (0.5 .. 2 per axis) + translation."""
    if draw(st.booleans()):
        return np.eye(4)
    m = np.eye(4)
    scale = np.diag([draw(_floats(0.5, 2.0)) for _ in range(3)])
    m[:3, :3] = draw(rotations()) @ scale
    m[:3, 3] = [draw(_floats(-1.0, 1.0)) for _ in range(3)]
    return m


@st.composite
def volumes(draw):
    shape = tuple(draw(st.integers(2, 5)) for _ in range(3))
    return vr.Volume(draw(fields(shape)), draw(grids(shape)), world_from_grid=draw(world_transforms()))


# ----------------------------------------------------------------------------- transfer function, material


@st.composite
def knot_positions(draw, min_size=1, max_size=4):
    """Strictly increasing positions on a 1/16 lattice over [-0.25, 1.25] (exact in float32, gaps >= 1/16)."""
    ticks = draw(st.lists(st.integers(-4, 20), min_size=min_size, max_size=max_size, unique=True))
    return [t / 16.0 for t in sorted(ticks)]


@st.composite
def transfer_functions(draw):
    cp = draw(knot_positions())
    colors = [[draw(unit_floats) for _ in range(3)] for _ in cp]
    op = draw(knot_positions())
    # not in (0.999, 1): float32 forms 1 - a with an error of 2^-24 / (1 - a) relative, and A = (1 - a)^r
    # (r < 1) is steep there (see test_hard_cases.test_nearly_opaque_thin_slabs_float32_tracks_float64)
    opacity = st.one_of(st.sampled_from([0.0, 1.0, 0.5]), _floats(0.0, 0.999))
    opacities = [draw(opacity) for _ in op]
    unit = draw(st.one_of(st.none(), _floats(0.2, 2.0)))
    return vr.TransferFunction(cp, colors, op, opacities, interpolation=draw(st.sampled_from(["linear", "constant"])),
                               unit_distance=unit)


@st.composite
def shaded_materials(draw):
    # not in (0, 1): there x^n is steep at x = R.V = 0, so float32 and float64 may legitimately differ
    # a lot on a sample with R.V within rounding of 0 (0 itself is exact: 0^0 = 1 on both sides)
    shininess = draw(st.one_of(st.sampled_from([0.0, 1.0, 32.0, 1e4]), _floats(1.0, 100.0)))
    return vr.Material(ka=draw(_floats(0.05, 1.5)), kd=draw(_floats(0.05, 1.5)), ks=draw(_floats(0.05, 1.5)),
                       shininess=shininess)


# ----------------------------------------------------------------------------- lights


def _box_frame(volume):
    """(centre, radius) of the world-space bounding sphere of the volume's domain."""
    corners = volume.corners_world()
    centre = corners.mean(axis=0)
    return centre, float(np.max(np.linalg.norm(corners - centre, axis=1)))


@st.composite
def point_in_volume(draw, volume):
    lo, hi = volume.bounds()
    local = np.array([lo[a] + draw(unit_floats) * (hi[a] - lo[a]) for a in range(3)])
    m = volume.world_from_grid
    return m[:3, :3] @ local + m[:3, 3]


@st.composite
def light_positions(draw, volume):
    """(position, minimum radius): outside on a sphere around the volume, or inside it (then radius >= 0.05)."""
    centre, radius = _box_frame(volume)
    if draw(st.booleans()):
        return draw(point_in_volume(volume)), 0.05
    return centre + draw(unit_vectors()) * radius * draw(_floats(1.1, 3.0)), 0.0


def _color(draw):
    return tuple(0.05 + 0.95 * draw(unit_floats) for _ in range(3))


@st.composite
def lights_all_kinds(draw, volume):
    """1..2 lights of each of the four kinds, with positive strength and multipliers."""
    centre, _ = _box_frame(volume)
    out = []
    for _ in range(draw(st.integers(1, 2))):
        out.append(vr.AmbientLight(color=_color(draw), intensity=draw(_floats(0.05, 2.0))))
    for _ in range(draw(st.integers(1, 2))):
        out.append(vr.DirectionalLight(direction=tuple(draw(unit_vectors())), color=_color(draw),
                                       intensity=draw(_floats(0.05, 2.0)), diffuse=draw(_floats(0.1, 1.5)),
                                       specular=draw(_floats(0.1, 1.5))))
    for _ in range(draw(st.integers(1, 2))):
        pos, rmin = draw(light_positions(volume))
        out.append(vr.PointLight(position=tuple(pos), radius=max(rmin, draw(st.sampled_from([0.0, 0.1, 0.4]))),
                                 color=_color(draw), intensity=draw(_floats(0.05, 8.0)),
                                 diffuse=draw(_floats(0.1, 1.5)), specular=draw(_floats(0.1, 1.5))))
    for _ in range(draw(st.integers(1, 2))):
        pos, rmin = draw(light_positions(volume))
        aim = centre - pos
        axis = aim / np.linalg.norm(aim) if np.linalg.norm(aim) > 1e-6 else np.array([0.0, 0.0, -1.0])
        if draw(st.booleans()):
            axis = draw(unit_vectors())
        cone = draw(st.one_of(st.sampled_from([0.0, 15.0, 45.0, 90.0, 135.0, 180.0]), _floats(0.0, 180.0)))
        softness = draw(st.one_of(st.sampled_from([0.0, 1.0]), unit_floats))
        # not in (0, 1): as for shininess, max(cos, 0)^f is steep at cos = 0 there
        focus = draw(st.one_of(st.sampled_from([0.0, 1.0, 1e4]), _floats(1.0, 20.0)))
        out.append(vr.SpotLight(position=tuple(pos), axis=tuple(axis), cone_angle=cone, softness=softness,
                                focus=focus, focus_tint=tuple(draw(unit_floats) for _ in range(3)),
                                radius=max(rmin, draw(st.sampled_from([0.0, 0.1, 0.4]))), color=_color(draw),
                                intensity=draw(_floats(0.05, 8.0)), diffuse=draw(_floats(0.1, 1.5)),
                                specular=draw(_floats(0.1, 1.5))))
    return out


# ----------------------------------------------------------------------------- camera


def _look_at(eye, target, up, **kw):
    fwd = np.asarray(target, float) - np.asarray(eye, float)
    if np.linalg.norm(np.cross(fwd / np.linalg.norm(fwd), up)) < 1e-3:
        up = np.array([1.0, 0.0, 0.0]) if abs(fwd[0]) < 0.9 * np.linalg.norm(fwd) else np.array([0.0, 1.0, 0.0])
    return vr.Camera.look_at(tuple(eye), tuple(target), up=tuple(up), **kw)


@st.composite
def cameras(draw, volume):
    """Perspective or orthographic; outside looking at the volume, or inside it; sometimes clipped."""
    centre, radius = _box_frame(volume)
    projection = draw(st.sampled_from(["perspective", "orthographic"]))
    inside = draw(st.integers(0, 3)) == 0
    if inside:
        eye = draw(point_in_volume(volume))
        target = eye + draw(unit_vectors())
        distance = radius
    else:
        distance = radius * draw(_floats(1.3, 4.0))
        eye = centre + draw(unit_vectors()) * distance
        target = centre + draw(unit_vectors()) * radius * draw(_floats(0.0, 0.3))
    up = draw(unit_vectors())
    kw = {}
    if projection == "perspective":
        fov = math.radians(draw(st.one_of(st.sampled_from([20.0, 60.0, 120.0]), _floats(15.0, 150.0))))
        kw["focal_length"] = 20.955 / 2.0 / math.tan(fov / 2.0)
    else:
        width = 10.0 * 2.0 * radius * draw(_floats(0.5, 1.4))  # tenths of a unit
        kw["horizontal_aperture"] = width
        kw["vertical_aperture"] = width * draw(_floats(0.6, 1.2))
    if draw(st.integers(0, 3)) == 0:  # a clipping range that cuts the volume
        depth = float(np.linalg.norm(np.asarray(target) - eye))
        near = max(1e-3, depth * draw(_floats(0.0, 1.0)))
        far = near + radius * draw(_floats(0.2, 3.0))
        kw["clipping_range"] = (near, far)
    return _look_at(eye, target, up, projection=projection, **kw)


# ----------------------------------------------------------------------------- scenes and settings


@st.composite
def scenes(draw, shaded=None):
    """A random valid scene; ``shaded`` None draws it (shaded with all light kinds, or unshaded)."""
    volume = draw(volumes())
    shaded = draw(st.booleans()) if shaded is None else shaded
    if shaded:
        material, lights = draw(shaded_materials()), draw(lights_all_kinds(volume))
    else:
        material, lights = vr.Material(shading=False), []
    return vr.Scene(volume=volume, transfer=draw(transfer_functions()), camera=draw(cameras(volume)),
                    material=material, lights=lights)


def plane_count(scene, settings) -> int:
    """Planes the render will use (SPEC 6), 0 when the volume is out of view."""
    vol = scene.volume
    axes = grid_axes(vol.grid, vol.values.shape)
    m = vol.world_from_grid
    eye, _, _, fwd = camera_frame(scene.camera)
    dt = (settings.sampling_distance or unit_distance(scene.transfer, axes)) * world_scale(m)
    slabs = slab_planes(domain_corners(axes, m), eye, fwd, scene.camera.clipping_range, dt_world=dt,
                        samples_per_ray=settings.samples_per_ray)
    return 0 if slabs is None else slabs[3]


@st.composite
def render_settings(draw, scene, precision="float32"):
    """Tiny images, either a sample count or a sampling distance (planes capped at MAX_PLANES)."""
    width, height = draw(st.sampled_from(IMAGE_SIZES))
    kw = dict(width=width, height=height, precision=precision, device=FUZZ_DEVICE,
              early_termination=draw(st.sampled_from([0.0, 1e-4, 1e-2, 0.3])),
              compositing=draw(st.sampled_from(["physical", "physical", "paper"])),
              interpolation=draw(st.sampled_from(["trilinear", "trilinear", "nearest"])),
              background=tuple(draw(st.sampled_from([0.0, 0.0, 0.25, 1.0])) for _ in range(3)))
    if draw(st.booleans()):
        kw["samples_per_ray"] = draw(st.integers(1, 40))
    else:
        l_ref = scene.unit_distance()
        kw["sampling_distance"] = l_ref * draw(_floats(0.3, 1.5))
    settings = vr.RenderSettings(**kw)
    if settings.samples_per_ray is None and plane_count(scene, settings) > MAX_PLANES:
        settings = vr.RenderSettings(**{**kw, "sampling_distance": None, "samples_per_ray": MAX_PLANES})
    return settings


# ----------------------------------------------------------------------------- tolerances' scale


def radiance_bound(scene, settings=None) -> float:
    """An upper bound on ``exposure * I`` for any sample of ``scene`` (SPEC 5), and on the background term.

    Unshaded: the largest TF colour. Shaded: ``ka c E_ambient`` plus, per light,
    ``E S_max (kd kd_l c + ks ks_l)`` with ``S_max = 1/max(d, r_min)^2`` (``d``: a lower bound
    on the light's distance to the domain; 0 for a light inside the bounding sphere) and
    spot shaping at most ``max(1, focus_tint)``.
    """
    cmax = float(np.max(scene.transfer.colors))
    mat = scene.material
    if not mat.shading:
        r = cmax
    else:
        centre, radius = _box_frame(scene.volume)
        amb = sum((np.asarray(l.strength) for l in scene.lights if isinstance(l, vr.AmbientLight)), np.zeros(3))
        r = mat.ka * cmax * float(np.max(amb))
        for l in scene.lights:
            if isinstance(l, vr.AmbientLight):
                continue
            per = float(np.max(l.strength)) * (mat.kd * l.diffuse * cmax + mat.ks * l.specular)
            if isinstance(l, vr.PointLight):
                d = max(float(np.linalg.norm(np.asarray(l.position) - centre)) - radius, 0.0)
                per /= max(d, l.radius, 1e-6) ** 2
                if isinstance(l, vr.SpotLight):
                    per *= max(1.0, float(np.max(l.focus_tint)))
            r += per
    bg = 0.0 if settings is None else float(np.max(settings.background))
    return scene.camera.exposure_scale * max(r, bg)


def sample_margins(scene, settings) -> dict:
    """Per pixel (H, W), distances of its samples to discontinuities the reference does not report.

    * ``face``: min over *all* samples (live or not) of the box distance to the domain boundary /
      the largest extent (the reference's own ``face`` margin covers live samples only, but a sample
      just outside a face can become live in another precision);
    * ``normal``: min over in-domain samples of ``|N.V|`` (the two-sided flip of SPEC 3) and of
      ``| |g| - g_eps | / max |g|`` (the no-normal test); ``inf`` where no normals are computed;
    * ``opacity``: min over in-domain samples with ``a < 1`` of ``1 - a``: float32 forms ``1 - a`` with an
      absolute error of a few 2^-24 (times the TF slope), so ``(1 - a)^r`` is ill-conditioned as ``a -> 1``.
    """
    w, h = settings.width, settings.height
    out = {k: np.full(w * h, np.inf) for k in ("face", "normal", "opacity")}
    vol = scene.volume
    values = np.asarray(vol.values, dtype=np.float64)
    axes = grid_axes(vol.grid, values.shape)
    m = np.asarray(vol.world_from_grid, dtype=np.float64)
    lin_inv = np.linalg.inv(m[:3, :3])
    lo = np.array([a[0] for a in axes])
    hi = np.array([a[-1] for a in axes])
    extent = float(np.max(hi - lo))
    mat = scene.material
    normals_used = (mat.shading and (mat.kd > 0 or mat.ks > 0)
                    and any(not isinstance(l, vr.AmbientLight) for l in scene.lights))
    grads = node_gradients(values, *axes) if normals_used else None
    gmax = max_gradient_norm(grads) if normals_used else 0.0
    g_eps = 1e-6 * gmax
    recon = nearest if settings.interpolation == "nearest" else trilinear
    tf = scene.transfer
    eye, _, _, fwd = camera_frame(scene.camera)
    dt = (settings.sampling_distance or unit_distance(tf, axes)) * world_scale(m)
    slabs = slab_planes(domain_corners(axes, m), eye, fwd, scene.camera.clipping_range, dt_world=dt,
                        samples_per_ray=settings.samples_per_ray)
    if slabs is not None:
        t_near, _, dt, n = slabs
        o, d = camera_rays(scene.camera, w, h)
        o, d = o.reshape(-1, 3), d.reshape(-1, 3)
        cos = d @ fwd
        base = (o - eye) @ fwd
        for k in range(n):
            s = (t_near + (k + 0.5) * dt - base) / cos
            p = (o + s[:, None] * d - m[:3, 3]) @ lin_inv.T
            box = np.max(np.maximum(lo - p, p - hi), axis=-1)
            out["face"] = np.minimum(out["face"], np.abs(box) / extent)
            idx = np.nonzero(box <= 0.0)[0]
            if idx.size == 0:
                continue
            v = recon(values, *axes, p[idx])
            a = tf_eval(tf.opacity_positions, tf.opacities, v, tf.interpolation)
            out["opacity"][idx] = np.minimum(out["opacity"][idx], np.where(a < 1.0, 1.0 - a, np.inf))
            if normals_used and gmax > 0:
                g = recon(grads, *axes, p[idx])
                gn = np.sqrt(np.sum(g * g, axis=-1))
                gw = world_gradient(g, m)
                nw = np.sqrt(np.sum(gw * gw, axis=-1))
                ndv = np.abs(np.sum(gw * -d[idx], axis=-1)) / np.where(nw > 0, nw, 1.0)
                ndv = np.where(gn > g_eps, ndv, np.inf)
                out["normal"][idx] = np.minimum(out["normal"][idx], np.minimum(ndv, np.abs(gn - g_eps) / gmax))
    return {k: v.reshape(h, w) for k, v in out.items()}


def assert_valid_image(img, settings, what=""):
    """SPEC 6 output contract: float32 (H, W, 4), finite, RGB >= 0, alpha in [0, 1]."""
    assert img.shape == (settings.height, settings.width, 4), f"{what}: shape {img.shape}"
    assert img.dtype == np.float32, f"{what}: dtype {img.dtype}"
    bad = ~np.isfinite(img)
    assert not bad.any(), f"{what}: {int(bad.sum())} non-finite values, first at {np.argwhere(bad)[0].tolist()}"
    assert np.all(img[..., :3] >= 0), f"{what}: negative colour {float(img[..., :3].min())}"
    assert np.all(img[..., 3] >= 0) and np.all(img[..., 3] <= 1), (
        f"{what}: alpha outside [0, 1]: {float(img[..., 3].min())} .. {float(img[..., 3].max())}")


OUTPUT_ROUNDING = 2.0 ** -24  # vr.render returns float32 even from the float64 path: half an ulp


def assert_close(got, want, tol, scale=1.0, skip=None, what=""):
    """|got - want| <= tol * scale (RGB) or tol (alpha), plus output rounding, outside the ``skip`` pixels."""
    got = np.asarray(got, dtype=np.float64)
    want = np.broadcast_to(np.asarray(want, dtype=np.float64), got.shape)
    rgba = got.ndim == 3 and got.shape[-1] == 4  # an image: alpha is not scaled by the radiance
    allowed = np.full(got.shape, tol * scale)
    if rgba:
        allowed[..., 3] = tol
    allowed += OUTPUT_ROUNDING * np.abs(want)
    err = np.abs(got - want) / allowed
    if skip is not None:
        err[skip] = 0.0
    worst = np.unravel_index(int(np.argmax(err)), err.shape) if err.ndim else ()
    where = (f"row {worst[0]}, col {worst[1]}, channel {'RGBA'[worst[2]]}: {got[worst[:2]].tolist()} vs "
             f"{want[worst[:2]].tolist()}" if rgba else f"index {worst}: {got[worst]!r} vs {want[worst]!r}")
    assert err[worst] <= 1.0, (
        f"{what}: |diff| {abs(got[worst] - want[worst]):.3g} > allowed {allowed[worst]:.3g} at {where} "
        f"({0 if skip is None else int(skip.sum())} fragile pixels skipped; radiance scale {scale:.3g})")
