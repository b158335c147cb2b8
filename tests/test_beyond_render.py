"""vr.render against the float64 reference for the effects beyond the paper (SPEC 11.3-11.7, rendering
model §13): every combination of blend, shadows, gradient opacity, clipping and a colour field, both
projections and both grid kinds, on a 10^3-node blob at 12x10 pixels (tests/beyond_scenes.py).

Shadows are compared with the reference's "nodes" method (tests/reference.py SHADOW_METHOD: vrwarp's
transmittance volume, the same march at the nodes, trilinear at the samples); what that method costs
against brute-force shadow rays is measured by tests/test_beyond_render.py::test_shadow_volume_error and
docs/accuracy.md. The host side and the reference are tested in tests/test_beyond_host.py.
"""

import dataclasses
import itertools
import os
import warnings

import numpy as np
import pytest

import vrwarp as vr

import beyond_scenes as bs
from reference import fragile_pixels, render_reference



# float64: the same shadow discretization as the kernels, everything else agrees to rounding
TOL_F64 = 1e-6
TOL_F32 = 1e-4  # float32 kernels: rounding accumulated over 24 planes and four lights
FRAGILE_F64 = 1e-9  # a pixel whose samples come this close to a discontinuity (reference margins) is skipped
FRAGILE_F32 = 1e-5
MAX_FRAGILE = 0.1  # ... and at most this fraction of the pixels may be

BLENDS = ("composite", "mip")
PROJECTIONS = ("orthographic", "perspective")
GRIDS = ("uniform", "rectilinear")
ON_OFF = (False, True)
FULL_MATRIX = os.environ.get("VRWARP_FULL_COMBINATIONS") == "1"
# Every combination of the effects, each with one (projection, grid) pair in turn, so the four pairs
# each meet every effect; VRWARP_FULL_COMBINATIONS=1 runs the whole product (128 variants to compile)
COMBOS = (list(itertools.product(BLENDS, ON_OFF, ON_OFF, ON_OFF, ON_OFF, PROJECTIONS, GRIDS)) if FULL_MATRIX else
          [(*fx, *list(itertools.product(PROJECTIONS, GRIDS))[i % 4])
           for i, fx in enumerate(itertools.product(BLENDS, ON_OFF, ON_OFF, ON_OFF, ON_OFF))])


def _id(combo) -> str:
    blend, shadows, go, clip, cf, projection, grid = combo
    on = [name for name, flag in (("sh", shadows), ("go", go), ("cl", clip), ("cf", cf)) if flag]
    return "-".join([blend, *on, projection[:5], grid[:4]])


def _scene(combo):
    blend, shadows, go, clip, cf, projection, grid = combo
    return bs.scene(grid, projection, shadows=shadows, gradient_opacity=go, clip=clip, color_field=cf)


def _render(scene, settings, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", vr.BlendLightsWarning)  # the blob's lights, unused by blend modes
        return vr.render(scene, settings, **kw)


def _compare(scene, settings, tol, rel, shows=0.3):
    got = _render(scene, settings)
    want, info = render_reference(scene, settings, return_info=True)
    fragile = fragile_pixels(info, rel)
    assert fragile.mean() <= MAX_FRAGILE, f"{fragile.mean():.0%} of the pixels are fragile"
    assert want[..., 3].max() > shows, "the scene shows the blob"
    np.testing.assert_allclose(got[~fragile], want[~fragile], atol=tol)
    return got


@pytest.mark.parametrize("combo", COMBOS, ids=_id)
def test_matches_reference_float64(combo):
    _compare(_scene(combo), bs.settings("float64", blend=combo[0]), TOL_F64, FRAGILE_F64)


F32_COMBOS = [
    ("composite", False, False, False, False, "perspective", "uniform"),
    ("composite", True, True, True, True, "perspective", "uniform"),
    ("composite", True, False, False, False, "orthographic", "rectilinear"),
    ("composite", False, True, False, False, "perspective", "rectilinear"),
    ("composite", False, False, True, False, "orthographic", "uniform"),
    ("composite", False, False, False, True, "perspective", "uniform"),
    ("mip", False, True, True, True, "perspective", "uniform"),
    ("mip", False, False, False, False, "orthographic", "rectilinear"),
]


@pytest.mark.parametrize("combo", F32_COMBOS, ids=_id)
def test_matches_reference_float32(combo):
    _compare(_scene(combo), bs.settings("float32", blend=combo[0]), TOL_F32, FRAGILE_F32)


@pytest.mark.parametrize("blend", ["mip", "minip", "average"])
@pytest.mark.parametrize("effects", [False, True], ids=["plain", "go-cl-cf"])
@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_blend_mode_matches_reference(blend, effects, precision):
    scene = bs.scene(gradient_opacity=effects, clip=effects, color_field=effects)
    tol, rel = (TOL_F64, FRAGILE_F64) if precision == "float64" else (TOL_F32, FRAGILE_F32)
    # a ray's minimum is mostly the thin rim of the blob: less opacity than its maximum
    _compare(scene, bs.settings(precision, blend=blend), tol, rel, shows=0.2 if blend == "minip" else 0.3)


def _inert(scene, effect):
    """``scene`` with ``effect`` present but changing nothing."""
    if effect == "shadows":  # a shadowed light of zero strength: it contributes nothing, shadowed or not
        return scene.replace(lights=list(scene.lights) + [vr.DirectionalLight((1, 0, 0), intensity=0.0, shadows=True)])
    if effect == "gradient_opacity":  # g = 1 everywhere (one knot: exactly 1)
        tf = scene.transfer
        return scene.replace(transfer=vr.TransferFunction(tf.color_positions, tf.colors, tf.opacity_positions,
                                                          tf.opacities, gradient_opacity_positions=[0.5],
                                                          gradient_opacities=[1.0]))
    if effect == "clipping":  # -z > 0 in front of the camera; the crop box is the closed domain box
        lo, hi = scene.volume.bounds()
        return scene.replace(camera=dataclasses.replace(scene.camera, clipping_planes=[(0.0, 0.0, -1.0, 0.0)]),
                             crop_box=(tuple(lo), tuple(hi)))
    assert effect == "color_field"
    return scene.replace(color_volume=scene.volume)


@pytest.mark.parametrize("effect", ["shadows", "gradient_opacity", "clipping", "color_field"])
@pytest.mark.parametrize("blend", BLENDS)
@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_an_effect_that_changes_nothing_is_bit_identical(effect, blend, precision):
    if effect == "shadows" and blend != "composite":
        pytest.skip("blend modes have no lights")
    for projection, grid in itertools.product(PROJECTIONS, GRIDS):
        plain = bs.scene(grid, projection)
        settings = bs.settings(precision, blend=blend)
        np.testing.assert_array_equal(_render(_inert(plain, effect), settings), _render(plain, settings),
                                      err_msg=f"{effect} {projection} {grid}")


def test_specialized_and_general_kernels_agree():
    scene = bs.scene(shadows=True, gradient_opacity=True, clip=True, color_field=True)
    settings = bs.settings("float64")
    np.testing.assert_allclose(_render(scene, settings, general=True), _render(scene, settings), atol=1e-12)


def test_a_blend_mode_with_lights_warns_once():
    with pytest.warns(vr.BlendLightsWarning) as rec:
        vr.render(bs.scene(), bs.settings(blend="mip"))
    assert len([w for w in rec if issubclass(w.category, vr.BlendLightsWarning)]) == 1
    with warnings.catch_warnings():
        warnings.simplefilter("error", vr.BlendLightsWarning)
        vr.render(bs.scene().replace(lights=[]), bs.settings(blend="mip"))
        vr.render(bs.scene(), bs.settings())


SHADOW_VOLUME_ERROR = 0.15  # the node volume against brute-force shadow rays on the 10^3-node blob (measured ~0.09)


def test_shadow_volume_error(monkeypatch):
    """The transmittance volume is an approximation (rendering model §13): on the blob its image stays within
    SHADOW_VOLUME_ERROR of brute-force shadow rays from every sample, and is not the unshadowed image."""
    import reference

    combo = ("composite", True, False, False, False, "orthographic", "uniform")
    scene = _scene(combo)
    settings = bs.settings("float64", blend="composite")
    got = vr.render(scene, settings)
    monkeypatch.setattr(reference, "SHADOW_METHOD", "rays")
    exact = render_reference(scene, settings)
    plain = render_reference(scene.replace(lights=tuple(dataclasses.replace(l, shadows=False)
                                                        if hasattr(l, "shadows") else l for l in scene.lights)),
                             settings)
    err = float(np.max(np.abs(got - exact)))
    assert err < SHADOW_VOLUME_ERROR
    assert err < float(np.max(np.abs(plain - exact))), "closer to the shadowed image than to the unshadowed one"


@pytest.mark.parametrize("resolution", [2, 3])
def test_finer_shadow_volume_matches_reference(resolution):
    """RenderSettings.shadow_resolution: each data cell cut into equal parts, the same in the reference."""
    combo = ("composite", True, False, True, False, "perspective", "rectilinear")
    settings = dataclasses.replace(bs.settings("float64", blend="composite"), shadow_resolution=resolution)
    _compare(_scene(combo), settings, TOL_F64, FRAGILE_F64)


# ----------------------------------------------------------------------------- the shadow volume's node values


def _shadow_volumes(monkeypatch, scene, settings, method):
    """Render ``scene`` with directional shadows filled by ``method`` (RenderSettings.shadow_method);
    the shadow volume it built, (lights, nx, ny, nz) as numpy."""
    import vrwarp.device.cache as cache

    built = []
    build = cache.build_shadows

    def capture(*args, **kwargs):
        out = build(*args, **kwargs)
        built.append(out.numpy().copy())
        return out

    monkeypatch.setattr(cache, "build_shadows", capture)
    _render(scene, dataclasses.replace(settings, shadow_method=method))
    assert len(built) == 1
    return built[0]


SLAB_A = 0.3  # the homogeneous slab's opacity per unit distance


def _slab_scene(direction):
    """A homogeneous 9 x 7 x 8 block (every value 0.5, opacity SLAB_A), placed with a rotation and a scale 2."""
    m = np.eye(4)
    m[:3, :3] = 2.0 * np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    m[:3, 3] = (1.0, -2.0, 3.0)
    volume = vr.Volume(np.full((9, 7, 8), 0.5), vr.UniformGrid(origin=(0.0, 0.0, 0.0), spacing=(0.5, 0.25, 0.4)),
                       world_from_grid=m)
    tf = vr.TransferFunction([0.0], [(1, 1, 1)], [0.0, 1.0], [SLAB_A, SLAB_A])
    light = vr.DirectionalLight(direction=tuple(m[:3, :3] @ np.asarray(direction, dtype=float)), shadows=True)
    camera = vr.Camera.look_at((8.0, 6.0, 12.0), (0.0, 0.0, 4.0))
    return vr.Scene(volume=volume, transfer=tf, camera=camera, lights=[vr.AmbientLight(intensity=0.2), light],
                    material=vr.Material(ka=0.3, kd=0.7, ks=0.0)), volume


@pytest.mark.parametrize("method", ["march", "sweep"])
@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_homogeneous_slab_lit_along_an_axis_is_analytic(monkeypatch, method, axis, sign):
    """A homogeneous block lit along a grid axis: at every node T = exp(-tau * depth) = (1 - a)^(depth / L_ref),
    depth the local distance to the face toward the light (L_ref the smallest spacing, 0.25), to rounding
    (the sweep: a product over the layers)."""
    direction = np.zeros(3)
    direction[axis] = -sign  # the light travels toward -sign along the axis: it sits on the +sign side
    scene, volume = _slab_scene(direction)
    for m in (1, 2):
        settings = vr.RenderSettings(width=8, height=6, samples_per_ray=16, precision="float64",
                                     shadow_resolution=m)
        got = _shadow_volumes(monkeypatch, scene.replace(volume=dataclasses.replace(volume)), settings, method)[0]
        from vrwarp.device.volume import shadow_axes

        x = shadow_axes(volume, m)[axis]
        depth = (x[-1] - x) if sign > 0 else (x - x[0])
        want = (1.0 - SLAB_A) ** (depth / 0.25)
        shape = [1, 1, 1]
        shape[axis] = x.size
        np.testing.assert_allclose(got, np.broadcast_to(want.reshape(shape), got.shape), rtol=1e-10, atol=1e-15)


def test_homogeneous_slab_lit_obliquely_march_is_analytic(monkeypatch):
    """The march at a tilted light: T = (1 - a)^(chord / L_ref), the chord to the boundary toward the light."""
    d = np.array([0.3, -0.5, -1.0])
    scene, volume = _slab_scene(d)
    got = _shadow_volumes(monkeypatch, scene, vr.RenderSettings(width=8, height=6, samples_per_ray=16,
                                                                precision="float64"), "march")[0]
    lo, hi = volume.bounds()
    x, y, z = volume.axes()
    p = np.stack(np.meshgrid(x, y, z, indexing="ij"), axis=-1)
    u = -d / np.linalg.norm(d)  # toward the light, local per local length
    with np.errstate(divide="ignore"):
        chord = np.min(np.where(u > 0, (np.asarray(hi) - p) / u, np.where(u < 0, (np.asarray(lo) - p) / u, np.inf)),
                       axis=-1)
    np.testing.assert_allclose(got, (1.0 - SLAB_A) ** (chord / 0.25), rtol=1e-12, atol=1e-15)


SWEEP_NODE_ERROR = {1: 0.13, 2: 0.075, 4: 0.04}  # max |T - T_rays| at the blob's shadow nodes (measured 0.11/0.06/0.03)


def test_shadow_sweep_converges_to_shadow_rays(monkeypatch):
    """The sheared sweep's node values against brute-force shadow rays from the same nodes (tests/reference.py):
    the error (one bilinear resampling between the light's rays, largest next to a face the light grazes)
    shrinks as shadow_resolution grows, while the march stays at its quadrature error."""
    method = "sweep"
    from reference import grid_axes, shadow_transmittance, unit_distance
    from vrwarp.device.volume import shadow_axes

    light = vr.DirectionalLight((-1.0, -0.6, -0.8), intensity=1.3, shadows=True)
    errors = {}
    for m in (1, 2, 4):
        scene = bs.scene("uniform", "orthographic").replace(lights=[vr.AmbientLight(intensity=0.4), light])
        settings = dataclasses.replace(bs.settings("float64"), shadow_resolution=m)
        vol = scene.volume
        got = _shadow_volumes(monkeypatch, scene, settings, method)[0]
        x, y, z = shadow_axes(vol, m)
        nodes = np.stack(np.meshgrid(x, y, z, indexing="ij"), axis=-1).reshape(-1, 3)
        w = np.asarray(vol.world_from_grid, dtype=np.float64)
        axes = grid_axes(vol.grid, vol.shape)
        exact = shadow_transmittance(np.asarray(vol.values, dtype=np.float64), axes, w, scene.transfer,
                                     unit_distance(scene.transfer, axes), light, nodes @ w[:3, :3].T + w[:3, 3],
                                     step_fraction=1.0 / 32.0).reshape(got.shape)
        errors[m] = float(np.max(np.abs(got - exact)))
        assert errors[m] < SWEEP_NODE_ERROR[m], errors
        if m == 1:
            march = _shadow_volumes(monkeypatch, bs.scene("uniform", "orthographic").replace(
                lights=[vr.AmbientLight(intensity=0.4), light]), settings, "march")[0]
            assert float(np.max(np.abs(march - exact))) < 2e-3
    assert errors[4] < errors[2] < errors[1], errors


@pytest.mark.parametrize("grid", GRIDS)
def test_shadow_sweep_is_only_for_directional_lights_and_precision_neutral(monkeypatch, grid):
    """The sweep changes only the directional light's layer (point and spot lights march), and its float32
    kernels agree with its float64 ones to float32 rounding."""
    scene = bs.scene(grid, "perspective", shadows=True)
    march = _shadow_volumes(monkeypatch, scene, bs.settings("float64"), "march")
    sweep = _shadow_volumes(monkeypatch, bs.scene(grid, "perspective", shadows=True), bs.settings("float64"), "sweep")
    np.testing.assert_array_equal(sweep[1:], march[1:])
    assert 0.0 < float(np.max(np.abs(sweep[0] - march[0]))) < 0.15
    single = _shadow_volumes(monkeypatch, bs.scene(grid, "perspective", shadows=True), bs.settings("float32"), "sweep")
    np.testing.assert_allclose(single[0], sweep[0], atol=TOL_F32)  # (the march at float32 may cut a segment into one
    # step more or fewer than at float64: a point light's layer differs by up to ~1e-4 there)
