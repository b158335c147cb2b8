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
