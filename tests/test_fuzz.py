"""Property-based fuzzing (hypothesis) over random valid scenes, and over junk constructor arguments.

For every random valid scene (uniform and rectilinear grids, random placements,
transfer functions, lights of all kinds, cameras inside and outside, clipped or not;
strategies in ``tests/strategies.py``):

* the output is float32 (H, W, 4), finite, RGB >= 0, alpha in [0, 1], at both precisions;
* the float64 render equals the independent float64 reference (``tests/reference.py``)
  to F64_TOL, and the float32 render equals the float64 one to F32_TOL, both relative
  to the scene's radiance bound, except at pixels where a sample sits within rounding
  of one of the model's discontinuities (reported by the reference, plus samples near a
  face whether live or not, normals near the two-sided flip N.V = 0 and gradients near
  g_eps; for float32 also samples with 0 < 1 - a < NEAR_OPAQUE_F32);
* the image is bit-identical for every tiling, memory budget and thread count, and from
  one render to the next (so it cannot depend on the order of the atomically compacted
  live list; on CUDA, where that order changes from launch to launch, run with
  ``VRWARP_FUZZ_DEVICE=cuda:0``);
* reordering the lights changes the image only by the rounding of the light sum.

And for junk arguments to every public constructor: either a valid object or an
``InputError`` -- never another exception.

Two input ranges are left out of the float32-vs-float64 property on purpose (both
precisions still give valid images there): shininess and spot focus in (0, 1), where
``x^n`` is steep at ``x = 0`` (R.V or cos theta within rounding of 0), and opacities in
(0.999, 1) at the knots, where float32's ``1 - a`` carries a relative error of 2^-24 / (1 - a)
and ``(1 - a)^r`` with ``r < 1`` is steep (an xfail in ``test_hard_cases.py`` with the fix;
interpolated opacities just below a knot of 1 are skipped pixel by pixel, see above).
Magnitude extremes (1e30 lights, data, subnormals, huge exposure) are deterministic cases
in ``test_hard_cases.py``.

CI runs a fixed, derandomized set of examples (a few seconds once the kernels are
compiled). A long run: ``VRWARP_FUZZ_EXAMPLES=2000 .venv/bin/python -m pytest tests/test_fuzz.py``
(random seeds, examples saved in ``.hypothesis/``).
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from hypothesis.extra import numpy as hnp

import vrwarp as vr
from reference import fragile_pixels, render_reference
from strategies import (LONG_RUN, assert_close, assert_valid_image, examples, radiance_bound, render_settings,
                        sample_margins, scenes)
from vrwarp.driver.plan import bytes_per_pixel
from vrwarp.scene import check_precision

# ----------------------------------------------------------------------------- tolerances

# float64 kernels vs the float64 NumPy reference: only summation order and pow/acos rounding differ
# (~1e-15 relative per operation over <= 120 planes); 1e-9 of the radiance scale is a wide margin.
F64_TOL = 1e-9
# float32 vs float64: a sample's weight (1 - A) T carries ~planes * 2^-24 absolute error, and
# I ~1e-6 relative; <= 120 planes gives < 1e-5 of the radiance scale; 1e-4 leaves a 10x margin.
F32_TOL = 1e-4
# a pixel whose live sample is within this (relative) distance of a discontinuity may flip it
FRAGILE = {"float64": 1e-9, "float32": 1e-5}
# float32 forms 1 - a with ~1e-6 absolute error on a steep TF: below 1 - a = 1e-3, (1 - a)^r may be off by > F32_TOL
NEAR_OPAQUE_F32 = 1e-3
# reordering lights regroups the per-sample light sum: a few ulps of the radiance scale
LIGHT_ORDER_TOL = {"float64": 1e-12, "float32": 1e-5}


def _settings(n: int):
    return settings(max_examples=examples(n), deadline=None, derandomize=not LONG_RUN,
                    database=None if not LONG_RUN else settings.default.database,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much])


def _render(scene, st_):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the paper-mode clamp warning is tested elsewhere
        return vr.render(scene, st_)


def _scale(scene, st_):
    return max(1.0, radiance_bound(scene, st_))


# ----------------------------------------------------------------------------- properties


@st.composite
def scene_and_settings(draw, precision="float32"):
    sc = draw(scenes())
    return sc, draw(render_settings(sc, precision))


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # the reference's smoothstep on a 1e-300-wide edge
@_settings(80)
@given(case=scene_and_settings())
def test_random_scene_is_valid_and_matches_float64_and_reference(case):
    scene, st32 = case
    check_precision(scene, "float32")  # the check refuses no ordinary scene
    st64 = dataclasses.replace(st32, precision="float64")
    img32 = _render(scene, st32)
    img64 = _render(scene, st64)
    assert_valid_image(img32, st32, "float32")
    assert_valid_image(img64, st64, "float64")
    ref, info = render_reference(scene, st64, return_info=True)
    scale = _scale(scene, st64)
    margins = sample_margins(scene, st64)
    switch = np.minimum(margins["face"], margins["normal"])
    skip64 = fragile_pixels(info, FRAGILE["float64"]) | (switch < FRAGILE["float64"])
    assert_close(img64, ref, F64_TOL, scale, skip64, "float64 vs reference")
    skip32 = (fragile_pixels(info, FRAGILE["float32"]) | (switch < FRAGILE["float32"])
              | (margins["opacity"] < NEAR_OPAQUE_F32))
    assert_close(img32, img64.astype(np.float64), F32_TOL, scale, skip32, "float32 vs float64")


@st.composite
def splits(draw, width, height, precision):
    """Another tiling / memory budget / thread count for the same image."""
    kind = draw(st.sampled_from(["threads", "tiles", "memory"]))
    if kind == "threads":
        return dict(threads=draw(st.integers(1, 3)))
    if kind == "tiles":
        return dict(threads=draw(st.integers(1, 3)),
                    tile_size=(draw(st.integers(1, width + 1)), draw(st.integers(1, height + 1))))
    return dict(threads=draw(st.integers(1, 2)),
                max_memory=bytes_per_pixel(precision) * draw(st.integers(1, width * height + 1)))


@_settings(50)
@given(data=st.data())
def test_image_is_bit_identical_for_every_split(data):
    scene = data.draw(scenes())
    precision = data.draw(st.sampled_from(["float32", "float32", "float64"]))
    base_settings = data.draw(render_settings(scene, precision))
    base = _render(scene, dataclasses.replace(base_settings, threads=1))
    again = _render(scene, dataclasses.replace(base_settings, threads=1))  # on CUDA the list order differs
    assert again.tobytes() == base.tobytes(), "the same render twice gave different images"
    for _ in range(2):
        split = data.draw(splits(base_settings.width, base_settings.height, precision))
        img = _render(scene, dataclasses.replace(base_settings, **split))
        assert img.tobytes() == base.tobytes(), (
            f"image changed with {split}: max |diff| {float(np.max(np.abs(img - base))):.3g}")


@_settings(25)
@given(data=st.data())
def test_light_order_changes_only_rounding(data):
    scene = data.draw(scenes(shaded=True))
    st_ = data.draw(render_settings(scene, data.draw(st.sampled_from(["float32", "float64"]))))
    order = data.draw(st.permutations(range(len(scene.lights))))
    shuffled = scene.replace(lights=[scene.lights[i] for i in order])
    a = _render(scene, st_).astype(np.float64)
    b = _render(shuffled, st_).astype(np.float64)
    _, info = render_reference(scene, dataclasses.replace(st_, precision="float64"), return_info=True)
    skip = fragile_pixels(info, FRAGILE[st_.precision])  # an N.L switch may flip on a regrouped sum
    assert_close(b, a, LIGHT_ORDER_TOL[st_.precision], _scale(scene, st_), skip, "lights reordered")


# ----------------------------------------------------------------------------- junk arguments

junk = st.one_of(
    st.none(), st.booleans(), st.integers(-10**20, 10**20), st.floats(), st.text(max_size=4),
    st.sampled_from(["1e400", "nan", "inf", "-1", "1.5GB", "256MB", "cpu", "cuda:0", "float16", "paper", ""]),
    st.lists(st.sampled_from([0, 1, 2, -1, 1.5, float("inf"), float("nan"), 1e300]), min_size=1, max_size=4),
    st.lists(st.one_of(st.floats(), st.integers(-5, 5)), max_size=5),
    st.lists(st.lists(st.floats(-2, 2), min_size=0, max_size=4), max_size=4),
    st.tuples(st.floats(), st.floats(), st.floats()),
    hnp.arrays(dtype=st.sampled_from([np.float32, np.float64, np.int32, np.bool_, np.complex64, np.uint8]),
               shape=hnp.array_shapes(min_dims=0, max_dims=4, min_side=0, max_side=3)),
    st.builds(object),
)


def _valid_kwargs():
    """A valid keyword set per public constructor (junk replaces some of them)."""
    vol = vr.Volume(np.zeros((2, 2, 2)))
    tf = vr.TransferFunction([0.0], [[1.0, 1.0, 1.0]], [0.0], [0.5])
    cam = vr.Camera.look_at((0, 0, 5), (0, 0, 0))
    return {
        vr.UniformGrid: dict(origin=(0, 0, 0), spacing=(1, 1, 1)),
        vr.RectilinearGrid: dict(x=[0, 1], y=[0, 1], z=[0, 1]),
        vr.Volume: dict(values=np.zeros((2, 2, 2)), grid=vr.UniformGrid(), world_from_grid=np.eye(4), nonfinite=None),
        vr.TransferFunction: dict(color_positions=[0.0], colors=[[1, 1, 1]], opacity_positions=[0.0], opacities=[0.5],
                                  interpolation="linear", unit_distance=None),
        vr.Material: dict(ka=0.1, kd=0.7, ks=0.2, shininess=32.0, shading=True),
        vr.AmbientLight: dict(color=(1, 1, 1), intensity=1.0),
        vr.DirectionalLight: dict(direction=(0, 0, -1), color=(1, 1, 1), intensity=1.0, diffuse=1.0, specular=1.0),
        vr.PointLight: dict(position=(0, 0, 0), radius=0.0, color=(1, 1, 1), intensity=1.0, diffuse=1.0, specular=1.0),
        vr.SpotLight: dict(position=(0, 0, 0), axis=(0, 0, -1), cone_angle=90.0, softness=0.0, focus=0.0,
                           focus_tint=(0, 0, 0), radius=0.0, color=(1, 1, 1), intensity=1.0),
        vr.Camera: dict(world_from_camera=np.eye(4), projection="perspective", focal_length=50.0,
                        horizontal_aperture=20.955, vertical_aperture=15.2908, horizontal_aperture_offset=0.0,
                        vertical_aperture_offset=0.0, clipping_range=(1e-3, 1e6), exposure_scale=1.0),
        vr.Camera.look_at: dict(eye=(0, 0, 5), target=(0, 0, 0), up=(0, 1, 0), projection="perspective",
                                focal_length=50.0),
        vr.Scene: dict(volume=vol, transfer=tf, camera=cam, material=vr.Material(), lights=()),
        vr.RenderSettings: dict(width=4, height=3, samples_per_ray=None, sampling_distance=None,
                                early_termination=1e-4, compositing="physical", precision="float32",
                                interpolation="trilinear", background=(0, 0, 0), device="cpu", cell_lookup="table",
                                threads=None, tile_size=None, max_memory=None),
    }


VALID = _valid_kwargs()


@_settings(300)
@given(data=st.data())
def test_junk_arguments_give_a_valid_object_or_an_input_error(data):
    ctor = data.draw(st.sampled_from(list(VALID)), label="constructor")
    kwargs = dict(VALID[ctor])
    for name in data.draw(st.lists(st.sampled_from(sorted(kwargs)), min_size=1, max_size=2, unique=True),
                          label="replaced"):
        kwargs[name] = data.draw(junk, label=name)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # NumPy's overflow/cast warnings on junk values
            ctor(**kwargs)
    except vr.InputError as exc:
        assert str(exc), "an InputError must say what is wrong"
    # anything else propagates and fails the test: bad input must never crash with a stray exception type
