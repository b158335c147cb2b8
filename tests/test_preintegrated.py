"""Pre-integrated compositing and jitter (rendering model §12) against the float64 reference's brute-force
segment integrator, closed forms and the properties the model promises."""

import numpy as np
import pytest

import vrwarp as vr

import reference
from reference import jitter_offsets, render_reference, segment_integral

# the reference integrates each segment with 512 midpoint sub-samples: for these smooth TFs its own
# error is ~1e-6 of a pixel; float64 renders agree to that, float32 ones to their accumulated rounding
REF_TOL_F64 = 2e-5
REF_TOL_F32 = 2e-4
REF_TOL_STEPS = 1e-4  # a constant TF's steps: the brute force at 40000 sub-samples, ~1/40000 a step
ROUNDING_F64 = 1e-12
FLOAT32_OUTPUT = 1.2e-7  # images are float32 whatever the precision: 2^-23 relative  # preintegrated == physical where every segment has one value (float64 rounding)


def _blob_scene(grid_kind="uniform", projection="perspective", shading=True, tf_interp="linear"):
    """A smooth blob with a narrow opacity band, lit, seen obliquely."""
    n = 12
    xs = np.linspace(-1.0, 1.0, n)
    if grid_kind == "rectilinear":
        xs = np.sign(xs) * np.abs(xs) ** 1.3
        grid = vr.RectilinearGrid(xs, xs * 0.9, xs * 1.1)
        x, y, z = np.meshgrid(xs, xs * 0.9, xs * 1.1, indexing="ij")
    else:
        grid = vr.UniformGrid(origin=(-1, -1, -1), spacing=(2 / (n - 1),) * 3)
        x, y, z = np.meshgrid(xs, xs, xs, indexing="ij")
    values = np.exp(-2.0 * (x * x + 1.3 * y * y + 0.8 * z * z)) + 0.2 * x
    tf = vr.TransferFunction([0.0, 0.5, 1.2], [(0.2, 0.3, 0.9), (0.9, 0.8, 0.2), (0.9, 0.2, 0.1)],
                             [0.0, 0.45, 0.55, 0.65, 1.2], [0.0, 0.0, 0.9, 0.1, 0.6], interpolation=tf_interp)
    cam = vr.Camera.look_at((2.2, 1.6, 3.1), (0, 0, 0), projection=projection)
    if projection == "orthographic":
        cam = vr.Camera.look_at((2.2, 1.6, 3.1), (0, 0, 0), projection=projection, horizontal_aperture=30.0,
                                vertical_aperture=30.0)
    lights = (vr.AmbientLight(intensity=0.4), vr.DirectionalLight(direction=(-1, -0.5, -1), intensity=1.2))
    material = vr.Material(ka=0.3, kd=0.7, ks=0.3, shininess=20) if shading else vr.Material(shading=False)
    return vr.Scene(volume=vr.Volume(values, grid), transfer=tf, camera=cam, lights=lights, material=material)


def _settings(**kw):
    base = dict(width=20, height=16, samples_per_ray=20, compositing="preintegrated", precision="float64")
    base.update(kw)
    return vr.RenderSettings(**base)


def test_segment_integral_brute_force_matches_closed_form():
    """The reference's brute force itself: a linear ramp of opacity has a closed-form -ln integral."""
    tf = vr.TransferFunction([0.0, 1.0], [(1, 1, 1), (1, 1, 1)], [0.0, 1.0], [0.0, 0.5])
    mean, _ = segment_integral(tf, np.array([0.0]), np.array([1.0]), subsamples=200000)
    u = 0.5  # mean of -ln(1 - a) for a from 0 to 1/2: 1 - (u ln u - 1 ln 1) / (u - 1), u = 1 - a
    exact = 1.0 - (u * np.log(u)) / (u - 1.0)
    assert mean[0] == pytest.approx(exact, rel=1e-9)


@pytest.mark.parametrize("grid_kind,projection,shading,precision", [
    ("uniform", "perspective", True, "float64"),
    ("uniform", "orthographic", False, "float64"),
    ("rectilinear", "perspective", False, "float64"),
    ("rectilinear", "orthographic", True, "float64"),
    ("uniform", "perspective", True, "float32"),
])
def test_matches_reference(grid_kind, projection, shading, precision):
    scene = _blob_scene(grid_kind, projection, shading)
    settings = _settings(precision=precision)
    got = vr.render(scene, settings)
    want = render_reference(scene, settings)
    assert want[..., 3].max() > 0.3, "the scene shows the band"
    tol = REF_TOL_F64 if precision == "float64" else REF_TOL_F32
    np.testing.assert_allclose(got, want, atol=tol)


def test_constant_tf_matches_reference(monkeypatch):
    # steps in the TF: the brute force's midpoint error is ~1/M per step crossed, so it takes more sub-samples
    monkeypatch.setattr(reference, "PREINT_SUBSAMPLES", 40000)
    scene = _blob_scene(tf_interp="constant", shading=False)
    settings = _settings(width=12, height=10)
    np.testing.assert_allclose(vr.render(scene, settings), render_reference(scene, settings), atol=REF_TOL_STEPS)


@pytest.mark.parametrize("planes", [1, 3, 8, 40])
def test_homogeneous_slab_equals_physical(planes):
    """Every segment has one value: the mode is the physical one (rendering model §12), at any step count."""
    values = np.full((4, 4, 9), 0.5)
    tf = vr.TransferFunction([0.0, 1.0], [(0.8, 0.4, 0.2)] * 2, [0.0, 1.0], [0.35, 0.35])
    cam = vr.Camera.look_at((0.3, 0.2, 9.0), (0.0, 0.0, 2.0))
    scene = vr.Scene(volume=vr.Volume(values, vr.UniformGrid(origin=(-1.5, -1.5, 0.0), spacing=(1, 1, 0.5))),
                     transfer=tf, camera=cam, material=vr.Material(shading=False))
    pre = vr.render(scene, _settings(samples_per_ray=planes, early_termination=0.0, width=6, height=6))
    phys = vr.render(scene, _settings(samples_per_ray=planes, early_termination=0.0, width=6, height=6,
                                      compositing="physical"))
    assert pre[..., 3].max() > 0.1
    np.testing.assert_allclose(pre, phys, atol=ROUNDING_F64)


def test_linear_ramp_through_knots_is_exact():
    """The value linear along every ray (v = z, a ray along -z): the segments are exact, so the ray's
    transmittance is exp(-integral of tau) over the segments' span, computed here by fine quadrature."""
    nz = 11
    zs = np.linspace(0.0, 1.0, nz)
    values = np.broadcast_to(zs, (3, 3, nz)).copy()
    grid = vr.UniformGrid(origin=(-1, -1, 0), spacing=(1.0, 1.0, 0.1))
    # opacity 0 near both ends: the constant half segments there add nothing
    tf = vr.TransferFunction([0.0, 1.0], [(1, 1, 1)] * 2, [0.0, 0.2, 0.37, 0.5, 0.81, 1.0],
                             [0.0, 0.0, 0.8, 0.3, 0.0, 0.0], unit_distance=0.25)
    cam = vr.Camera.look_at((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), projection="orthographic", horizontal_aperture=10.0,
                            vertical_aperture=10.0)
    scene = vr.Scene(volume=vr.Volume(values, grid), transfer=tf, camera=cam, material=vr.Material(shading=False))
    v = (np.arange(2_000_000) + 0.5) / 2_000_000
    tau = -np.log1p(-np.interp(v, tf.opacity_positions, tf.opacities))
    exact_alpha = 1.0 - np.exp(-tau.mean() * 1.0 / 0.25)  # the ramp spans one unit of depth, L_ref = 0.25
    for planes in (3, 7, 16):
        img = vr.render(scene, _settings(samples_per_ray=planes, early_termination=0.0, width=4, height=4))
        np.testing.assert_allclose(img[..., 3], exact_alpha, rtol=FLOAT32_OUTPUT, err_msg=f"{planes} planes")


def test_converges_to_physical():
    scene = _blob_scene(shading=False)
    truth = vr.render(scene, _settings(samples_per_ray=1600, compositing="physical"))
    errors = [float(np.sqrt(np.mean((vr.render(scene, _settings(samples_per_ray=n)) - truth) ** 2)))
              for n in (10, 20, 40, 80)]
    assert all(b < a for a, b in zip(errors, errors[1:])), errors
    assert errors[-1] < errors[0] / 8, errors


def test_beats_point_sampling_on_a_narrow_band():
    scene = _blob_scene(shading=False)
    scene = scene.replace(transfer=vr.TransferFunction([0.0, 1.2], [(0.9, 0.8, 0.2)] * 2, [0.0, 0.58, 0.6, 0.62, 1.2],
                                                       [0.0, 0.0, 0.9, 0.0, 0.0]))
    truth = vr.render(scene, _settings(samples_per_ray=1600, compositing="physical"))

    def rms(mode):
        return float(np.sqrt(np.mean((vr.render(scene, _settings(samples_per_ray=20, compositing=mode)) - truth) ** 2)))
    assert rms("preintegrated") < 0.5 * rms("physical")


def test_bit_identical_across_tiles_threads_and_skipping():
    scene = _blob_scene()
    settings = _settings(precision="float32", jitter=True)
    one = vr.render(scene, settings)
    for kw in (dict(tile_size=(7, 5)), dict(threads=2), dict(threads=1, tile_size=(3, 16)), dict(max_memory=20000)):
        np.testing.assert_array_equal(vr.render(scene, _settings(precision="float32", jitter=True, **kw)), one,
                                      err_msg=str(kw))
    with vr.Renderer(vr.Levers(empty_space_skipping=False)) as walker:
        np.testing.assert_array_equal(walker.render(scene, settings), one, err_msg="skipping empty space")
    with vr.Renderer(vr.Levers(fused_sweep=False)) as per_process:
        np.testing.assert_array_equal(per_process.render(scene, settings), one, err_msg="GPU-style launches")


def test_kept_rays_do_not_leak_segment_fronts():
    """A second frame of the same view with another TF (kept rays) equals a fresh render of it."""
    scene = _blob_scene()
    other = scene.replace(transfer=vr.TransferFunction([0.0, 1.2], [(1, 1, 1)] * 2, [0.0, 0.3, 0.6, 1.2],
                                                       [0.0, 0.5, 0.0, 0.0]))
    with vr.Renderer() as r:
        r.render(scene, _settings())
        second = r.render(other, _settings())
    with vr.Renderer() as fresh:
        np.testing.assert_array_equal(second, fresh.render(other, _settings()))


def test_opaque_run_in_the_tf_is_finite_and_opaque():
    scene = _blob_scene(shading=False)
    tf = vr.TransferFunction([0.0, 1.2], [(0.2, 0.9, 0.3)] * 2, [0.0, 0.5, 0.52, 0.7, 1.2],
                             [0.0, 0.0, 1.0, 1.0, 1.0])
    scene = scene.replace(transfer=tf)
    img = vr.render(scene, _settings(early_termination=0.0))
    assert np.isfinite(img).all()
    want = render_reference(scene, _settings(early_termination=0.0))
    np.testing.assert_allclose(img, want, atol=REF_TOL_F64 * 10)
    assert img[..., 3].max() == pytest.approx(1.0, abs=1e-12)


def test_jitter_is_the_documented_hash_and_deterministic():
    scene = _blob_scene(shading=False)
    settings = _settings(compositing="physical", jitter=True)
    a = vr.render(scene, settings)
    np.testing.assert_array_equal(a, vr.render(scene, settings))
    np.testing.assert_allclose(a, render_reference(scene, settings), atol=REF_TOL_F64)
    assert not np.array_equal(a, vr.render(scene, _settings(compositing="physical")))
    offsets = jitter_offsets(64, 64)
    assert offsets.min() >= -0.5 and offsets.max() < 0.5 and abs(offsets.mean()) < 0.02


def test_jitter_with_preintegration_matches_reference():
    scene = _blob_scene()
    settings = _settings(jitter=True)
    np.testing.assert_allclose(vr.render(scene, settings), render_reference(scene, settings), atol=REF_TOL_F64)


def test_effect_set_names_the_mode():
    scene = _blob_scene()
    effects = vr.effect_set(scene, _settings())
    assert effects.compositing == "preintegrated" and "-pr-" in effects.variant_name()


def test_bad_jitter_is_a_clear_error():
    with pytest.raises(vr.InputError, match="RenderSettings.jitter"):
        vr.RenderSettings(jitter="yes")


# ----------------------------------------------------------------------------- preintegration="faces"


def _faces(**kw):
    return _settings(preintegration="faces", **kw)


def test_faces_on_a_linear_ramp_is_exact_too():
    """A field linear along every ray is linear through the faces: the split changes nothing but rounding,
    and the ray's alpha is the exact exp(-integral of tau), including the pieces at the domain's faces."""
    nz = 11
    zs = np.linspace(0.0, 1.0, nz)
    values = np.broadcast_to(zs, (3, 3, nz)).copy()
    grid = vr.UniformGrid(origin=(-1, -1, 0), spacing=(1.0, 1.0, 0.1))
    # opacity up to both ends this time: the boundary pieces take the ray from face to face exactly
    tf = vr.TransferFunction([0.0, 1.0], [(1, 1, 1)] * 2, [0.0, 0.37, 0.5, 1.0], [0.3, 0.8, 0.3, 0.2],
                             unit_distance=0.25)
    cam = vr.Camera.look_at((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), projection="orthographic", horizontal_aperture=10.0,
                            vertical_aperture=10.0)
    scene = vr.Scene(volume=vr.Volume(values, grid), transfer=tf, camera=cam, material=vr.Material(shading=False))
    v = (np.arange(2_000_000) + 0.5) / 2_000_000
    tau = -np.log1p(-np.interp(v, tf.opacity_positions, tf.opacities))
    exact_alpha = 1.0 - np.exp(-tau.mean() * 1.0 / 0.25)
    for planes in (3, 7, 16):
        img = vr.render(scene, _faces(samples_per_ray=planes, early_termination=0.0, width=4, height=4))
        # FACES_RAMP: the pieces' float32 crossing fractions (~1e-7) on top of the output rounding
        np.testing.assert_allclose(img[..., 3], exact_alpha, rtol=FACES_RAMP, err_msg=f"{planes} planes")


FACES_RAMP = 2e-6  # float32 crossing fractions and depths enter the pieces' lengths


@pytest.mark.parametrize("shading", [False, True])
def test_faces_converge_and_beat_the_ends_at_few_samples(shading):
    """The blob's rays cross several cells a segment at 10-20 samples: following the field through the faces
    gets far closer to the converged image than the value linear between the ends, and still converges;
    lit, each piece takes the light at its middle, and the same holds against the ends lit once a segment."""
    scene = _blob_scene(shading=shading)
    truth = vr.render(scene, _settings(samples_per_ray=1600, compositing="physical"))

    def rms(settings):
        return float(np.sqrt(np.mean((vr.render(scene, settings) - truth) ** 2)))
    faces = [rms(_faces(samples_per_ray=n)) for n in (10, 20, 40, 80)]
    assert all(b < a for a, b in zip(faces, faces[1:])), faces
    for n, err in zip((10, 20), faces):
        assert err < 0.5 * rms(_settings(samples_per_ray=n)), (n, err)


def test_faces_lit_ramp_is_the_unshaded_image_times_its_light():
    """A field linear along z has one gradient everywhere: every piece's normal is the same, so with ambient
    and a diffuse directional light (no specular) the lit image is the unshaded one times
    ka * ambient + kd * max(N.L, 0), the same factor physical compositing gives, at 4 and at 9 planes."""
    nz = 11
    zs = np.linspace(0.0, 1.0, nz)
    values = np.broadcast_to(zs, (3, 3, nz)).copy()
    grid = vr.UniformGrid(origin=(-1, -1, 0), spacing=(1.0, 1.0, 0.1))
    tf = vr.TransferFunction([0.0, 0.5, 1.0], [(0.9, 0.3, 0.2), (0.2, 0.8, 0.4), (0.3, 0.3, 0.9)],
                             [0.0, 0.4, 0.6, 1.0], [0.1, 0.7, 0.2, 0.5], unit_distance=0.5)
    cam = vr.Camera.look_at((0.2, 0.1, 5.0), (0.0, 0.0, 0.5), projection="perspective")
    lights = (vr.AmbientLight(intensity=0.5), vr.DirectionalLight(direction=(0.3, -0.2, -1.0), intensity=0.8))
    lit = vr.Material(ka=0.4, kd=0.6, ks=0.0)
    scene = vr.Scene(volume=vr.Volume(values, grid), transfer=tf, camera=cam, lights=lights, material=lit)
    flat = scene.replace(material=vr.Material(shading=False))
    d = np.array([0.3, -0.2, -1.0]) / np.linalg.norm([0.3, -0.2, -1.0])
    n = np.array([0.0, 0.0, 1.0])  # -grad v / |grad v| is -z; flipped to face the viewer at +z
    factor = 0.4 * 0.5 + 0.6 * 0.8 * max(float(n @ -d), 0.0)
    for planes in (4, 9):
        s = _faces(samples_per_ray=planes, width=6, height=6, early_termination=0.0)
        shaded, unshaded = vr.render(scene, s), vr.render(flat, s)
        seen = unshaded[..., 3] > 0.01
        assert seen.sum() >= 4
        # FACES_RAMP: the pieces' float32 crossings; the factor multiplies C exactly otherwise
        np.testing.assert_allclose(shaded[..., :3][seen], factor * unshaded[..., :3][seen], rtol=FACES_RAMP,
                                   atol=1e-6)
        np.testing.assert_array_equal(shaded[..., 3], unshaded[..., 3])


@pytest.mark.parametrize("grid_kind", ["uniform", "rectilinear"])
def test_faces_bit_identical_across_tiles_and_threads(grid_kind):
    scene = _blob_scene(grid_kind=grid_kind)
    one = vr.Renderer().render(scene, _faces(precision="float32", threads=1))
    split = vr.Renderer().render(scene, _faces(precision="float32", threads=2, tile_size=(7, 5)))
    assert np.array_equal(one, split)
    assert one[..., 3].max() > 0.05


def test_faces_is_keyed_and_refused_where_it_means_nothing():
    from vrwarp.effects import effect_set

    scene = _blob_scene()
    assert effect_set(scene, _faces()).variant_name().endswith("-pf")
    assert not effect_set(scene, _settings()).face_split
    for bad in (dict(compositing="physical"), dict(interpolation="nearest"), dict(blend="mip")):
        with pytest.raises(vr.InputError, match="preintegration"):
            vr.render(scene, _faces(**bad))
    with pytest.raises(vr.InputError, match="RenderSettings.preintegration"):
        _settings(preintegration="cells")


def test_faces_with_a_crop_box_keep_the_cut_ends():
    """With a crop box the ray's ends are the crop's, not the domain's: no piece reaches outside the crop, so
    a crop that leaves only empty space shows nothing, and cropping nothing changes nothing."""
    scene = _blob_scene(shading=False)
    full = vr.render(scene, _faces(precision="float32"))
    lo, hi = (-1.0, -1.0, -1.0), (1.0, 1.0, 1.0)
    same = vr.render(scene.replace(crop_box=(lo, hi)), _faces(precision="float32"))
    np.testing.assert_allclose(same, full, atol=1e-6)  # clipping compiled in, nothing cut
    # the blob's band sits near the centre; a thin slab at the far corner holds none of it
    corner = vr.render(scene.replace(crop_box=((0.9, 0.9, 0.9), hi)), _faces(precision="float32"))
    assert corner[..., 3].max() < 0.5 * full[..., 3].max()


@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
def test_faces_skip_empty_space_exactly(projection):
    """Skipping a sample whose segment runs between two empty cells is exact only where every face the pieces
    cross is one of those two cells' (at most two axes apart): on and off give the same image."""
    from vrwarp.driver.levers import Levers

    shape = (20, 18, 13)
    x, y, z = np.meshgrid(*[np.linspace(-1, 1, m) for m in shape], indexing="ij")
    a = np.maximum(0, 1 - (x ** 2 + y ** 2 + z ** 2) * 1.5)
    a[a < 0.05] = 0.0  # an empty shell around a sphere: segments run diagonally between empty cells
    vol = vr.Volume(a)
    scene = vr.Scene(vol, vr.TransferFunction.from_colormap("viridis", value_range=(0.0, 1.0)),
                     vr.Camera.frame(vol, projection=projection), vr.Material(),
                     (vr.AmbientLight(intensity=0.3), vr.DirectionalLight(direction=(-1, -1, -1))))
    s = vr.RenderSettings(width=24, height=20, compositing="preintegrated", preintegration="faces")
    on = vr.Renderer().render(scene, s)
    off = vr.Renderer(Levers(empty_space_skipping=False)).render(scene, s)
    assert np.array_equal(on, off)
