"""SPEC 7: the effect set a scene calls for, and variants that compile once and never for a value change."""

import dataclasses

import numpy as np
import pytest

import vrwarp as vr
from vrwarp.kernels import empty_space, gradient, launches

FACTORIES = [launches.ray_setup_kernel, launches.entrant_kernels, launches.advance_kernel,
             empty_space.cell_visibility_kernel, empty_space.cell_range_kernel, gradient.node_gradient_kernel,
             launches.shade_composite_kernel, launches.resolve_kernel]


def _scene(**kw):
    rng = np.random.default_rng(0)
    vol = vr.Volume(rng.random((6, 7, 8)), vr.UniformGrid(spacing=(0.3, 0.25, 0.2)))
    tf = vr.TransferFunction([0.0, 1.0], [[1, 0.5, 0.2], [0.2, 0.5, 1.0]], [0.0, 1.0], [0.0, 0.6])
    cam = vr.Camera.look_at((4.0, 3.0, 5.0), (0.75, 0.75, 0.7))
    lights = [vr.AmbientLight(), vr.DirectionalLight((-1, -1, -1)), vr.PointLight((3, 3, 3), intensity=10),
              vr.SpotLight((0.75, 4.0, 0.7), axis=(0, -1, 0), cone_angle=30, intensity=20)]
    base = dict(volume=vol, transfer=tf, camera=cam, lights=lights, material=vr.Material())
    base.update(kw)
    return vr.Scene(**base)


def _misses():
    return sum(f.cache_info().misses for f in FACTORIES)


def test_value_changes_never_build_a_new_variant():
    """Light moved, TF edited, camera animated, image resized, material retuned: same kernels."""
    settings = vr.RenderSettings(width=12, height=10)
    scene = _scene()
    vr.render(scene, settings)
    before = _misses()
    changes = [
        scene.replace(lights=[vr.AmbientLight(color=(0.2, 0.3, 0.4)), vr.DirectionalLight((1, -2, 0.5)),
                              vr.PointLight((-3, 1, 2), intensity=3, radius=0.2),
                              vr.SpotLight((1, 5, 1), axis=(0.1, -1, 0), cone_angle=60, softness=0.5, intensity=9)]),
        scene.replace(transfer=vr.TransferFunction([0.0, 0.3, 1.0], [[1, 1, 1], [1, 0, 0], [0, 0, 1]],
                                                   [0.0, 0.5, 0.9], [0.0, 0.2, 0.9], unit_distance=0.5)),
        scene.replace(camera=vr.Camera.look_at((-4.0, 2.0, 6.0), (0.5, 0.5, 0.5), focal_length=35.0)),
        scene.replace(material=vr.Material(ka=0.3, kd=0.5, ks=0.6, shininess=5.0)),
        scene.replace(lights=list(scene.lights) + [vr.PointLight((0, 0, 4), intensity=2)]),  # a second point light
    ]
    for changed in changes:
        vr.render(changed, settings)
    vr.render(scene, dataclasses.replace(settings, width=31, height=7, samples_per_ray=50))
    vr.render(scene, dataclasses.replace(settings, threads=2, tile_size=(5, 3)))
    assert _misses() == before, "a value change built a new kernel variant"


def test_effect_sets():
    es = vr.effect_set(_scene(), vr.RenderSettings())
    assert (es.ambient, es.diffuse, es.specular, es.directional, es.point, es.spot, es.normals) == (True,) * 7

    ambient_only = vr.effect_set(_scene(lights=[vr.AmbientLight()]), vr.RenderSettings())
    assert ambient_only.ambient and not ambient_only.normals and not ambient_only.directional

    unshaded = vr.effect_set(_scene(material=vr.Material(shading=False)), vr.RenderSettings())
    assert not unshaded.shading and not unshaded.normals and not unshaded.ambient

    no_spot = vr.effect_set(_scene(lights=_scene().lights[:3]), vr.RenderSettings())
    assert not no_spot.spot and no_spot.point

    no_spec = vr.effect_set(_scene(material=vr.Material(ks=0.0)), vr.RenderSettings())
    assert not no_spec.specular and no_spec.diffuse

    zero_light = vr.effect_set(_scene(lights=[vr.AmbientLight(), vr.PointLight(intensity=0.0)]), vr.RenderSettings())
    assert not zero_light.point and not zero_light.normals


def test_unshaded_and_ambient_only_compute_no_gradient():
    import device_helpers as dev

    for scene in (_scene(material=vr.Material(shading=False)), _scene(lights=[vr.AmbientLight()])):
        vr.render(scene, vr.RenderSettings(width=8, height=6))
        dv = dev.device_volume(scene.volume, "float32", "cpu", need_gradients=False)
        assert dv.gradients is None, "no gradient volume was computed"


SCENES = {
    "unshaded": dict(material=vr.Material(shading=False)),
    "ambient": dict(lights=[vr.AmbientLight()]),
    "directional": dict(lights=[vr.AmbientLight(), vr.DirectionalLight((-1, -1, -1))]),
    "point, no specular": dict(lights=[vr.PointLight((3, 3, 3), intensity=10)], material=vr.Material(ks=0.0)),
    "all four": dict(),
}


@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("name", list(SCENES))
def test_specialized_variant_equals_the_general_kernel(name, precision):
    """The general kernel evaluates every term with zero-valued inputs; the image is the same."""
    scene = _scene(**SCENES[name])
    st = vr.RenderSettings(width=16, height=12, precision=precision)
    stats_s, stats_g = {}, {}
    specialized = vr.render(scene, st, stats=stats_s)
    general = vr.render(scene, st, stats=stats_g, general=True)
    assert stats_g["variant"].endswith("sadpPDS")
    # the same arithmetic plus exact zeros; float32 may fuse differently (one rounding)
    tol = 1e-12 if precision == "float64" else 1e-6
    assert np.max(np.abs(specialized - general)) <= tol, stats_s["variant"]


@pytest.mark.parametrize("mode", ["paper", "analytic", "central"])
def test_gradient_modes_render(mode):
    img = vr.render(_scene(), vr.RenderSettings(width=16, height=12, gradient=mode))
    assert np.all(np.isfinite(img)) and img[..., 3].max() > 0.05
    assert vr.effect_set(_scene(), vr.RenderSettings(gradient=mode)).gradient == mode


def _render_without(lever: str, scene, settings, **more_levers):
    """Render with one of the driver's benchmark levers switched off (and others set as given)."""
    with vr.Renderer(vr.Levers(**{lever: False, **more_levers})) as renderer:
        return renderer.render(scene, settings)


@pytest.mark.parametrize("grid", ["uniform", "table", "search"])
@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_empty_space_skipping_changes_nothing(precision, grid):
    """Samples in cells (rectilinear: in bucket boxes) the TF makes fully transparent are dropped:
    bit-identical image."""
    rng = np.random.default_rng(3)
    values = rng.random((17, 13, 19)) ** 4  # mostly small: much empty space below the first opaque knot
    uniform = vr.UniformGrid(spacing=(0.12, 0.15, 0.1))
    if grid == "uniform":
        g, lookup = uniform, "table"
    else:  # stretched axes: cells of different widths
        axes = [a[0] + (a - a[0]) * (1 + 0.5 * np.linspace(0, 1, a.size)) for a in uniform.axes(values.shape)]
        g, lookup = vr.RectilinearGrid(*axes), grid
    scene = _scene(volume=vr.Volume(values, g),
                   transfer=vr.TransferFunction([0.0, 1.0], [[1, 0.5, 0.2], [0.2, 0.5, 1.0]],
                                                [0.0, 0.3, 0.31, 1.0], [0.0, 0.0, 0.4, 0.9]))
    st = vr.RenderSettings(width=24, height=18, precision=precision, cell_lookup=lookup)
    assert np.array_equal(vr.render(scene, st), _render_without("empty_space_skipping", scene, st))


@pytest.mark.parametrize("lever", ["packed_nodes", "unrolled_search", "packed_list"])
@pytest.mark.parametrize("grid", ["uniform", "search"])
@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_code_path_levers_change_nothing(lever, grid, precision):
    """The kernels' code-path levers (CodePaths: packed vec4 trilinear, unrolled knot and cell search, the
    live list as records) keep the image bit for bit, on the CPU sweep and on the per-plane launches."""
    scene = _scene(transfer=vr.TransferFunction(np.linspace(0.0, 1.0, 7), np.random.default_rng(5).random((7, 3)),
                                                np.linspace(0.1, 0.95, 19), np.linspace(0.0, 0.8, 19) ** 2))
    lookup = "table"
    if grid == "search":
        axes = [a[0] + (a - a[0]) * (1 + 0.4 * np.linspace(0, 1, a.size)) for a in
                scene.volume.grid.axes(scene.volume.shape)]
        scene, lookup = scene.replace(volume=vr.Volume(scene.volume.values, vr.RectilinearGrid(*axes))), "search"
    st = vr.RenderSettings(width=21, height=15, precision=precision, cell_lookup=lookup)
    assert np.array_equal(vr.render(scene, st), _render_without(lever, scene, st))
    if lever == "packed_list":
        assert np.array_equal(vr.render(scene, st), _render_without(lever, scene, st, fused_sweep=False))


def _batched_scene(knots: int, lights, values=None):
    """An orthographic scene the batched list pass takes (kernels/batched.py), with its hard cases: opacity
    above 1/2 (1 - a from the knots) and below 1e-3 (faint media, float64 pow), a constant block (zero
    gradients: no normal, the generic body's), and ``knots`` merged knots (few: counted; many: searched)."""
    rng = np.random.default_rng(11)
    if values is None:
        values = rng.random((14, 12, 16)) ** 2
        values[2:7, 3:8, 4:9] = 0.55  # zero gradients inside
    x = np.linspace(0.0, 1.0, knots)
    opacity = np.clip(np.sin(np.linspace(0.0, 3.0, knots)) ** 2, 0.0, 0.97)
    opacity[knots // 3] = 5e-4
    tf = vr.TransferFunction(x, rng.random((knots, 3)), x, opacity, unit_distance=0.37)
    cam = vr.Camera.look_at((3.0, 2.2, 4.0), (0.7, 0.6, 0.8), projection="orthographic")
    return _scene(volume=vr.Volume(values, vr.UniformGrid(spacing=(0.1, 0.11, 0.09))), transfer=tf, camera=cam,
                  lights=lights, material=vr.Material(ka=0.3, kd=0.8, ks=0.5, shininess=12.0))


@pytest.mark.parametrize("lever", ["batched_shading", "batched_candidates"])
@pytest.mark.parametrize("knots", [5, 40])
@pytest.mark.parametrize("lights", ["ambient+two directional, orthographic", "every other kind, perspective"])
@pytest.mark.parametrize("threads", [1, 2])
def test_batched_levers_change_nothing(lever, knots, lights, threads):
    """CodePaths.batched_shading (the list work in batches, its lanes vectorized, the uncommon ones left to
    the generic body) and batched_candidates (process 2's candidates in batches, without a branch) give the
    generic loops' image bit for bit: every light kind, with and without ambient, either projection."""
    from vrwarp.kernels.batched import batched_eligible
    from vrwarp.kernels.keys import CodePaths

    kinds = {"ambient+two directional, orthographic": [vr.AmbientLight(intensity=0.7),
                                                       vr.DirectionalLight((-1, -1, -1)),
                                                       vr.DirectionalLight((0.3, -1, 0.2), intensity=0.6)],
             "every other kind, perspective": [  # a spot whose soft edge and focus cross the volume
                 vr.DirectionalLight((1, -0.5, -1), intensity=1.4), vr.PointLight((1.5, 1.8, 1.2), intensity=3),
                 vr.SpotLight((0.7, 2.5, 0.8), axis=(0, -1, 0), cone_angle=20, softness=0.5, focus=2.0,
                              intensity=9)]}
    scene = _batched_scene(knots, kinds[lights])
    if "perspective" in lights:
        scene = scene.replace(camera=vr.Camera.look_at((3.0, 2.2, 4.0), (0.7, 0.6, 0.8)))
    st = vr.RenderSettings(width=37, height=29, samples_per_ray=45, threads=threads)
    assert batched_eligible(vr.effect_set(scene, st), CodePaths())
    img = vr.render(scene, st)
    assert img[..., 3].max() > 0.5 and np.all(np.isfinite(img))
    assert np.array_equal(img, _render_without(lever, scene, st))


@pytest.mark.parametrize("camera", ["orthographic", "perspective"])
def test_avx512_vectors_change_nothing(camera):
    """CodePaths.avx512 (the batches' explicit AVX-512 vectors: the knots in registers, process 2's candidates
    16 at a time with compress and masked stores) gives the portable loops' image bit for bit. On a CPU without
    AVX-512 both renders take the portable loops."""
    scene = _batched_scene(5, [vr.AmbientLight(intensity=0.7), vr.DirectionalLight((-1, -1, -1)),
                               vr.PointLight((1.5, 1.8, 1.2), intensity=3)])
    if camera == "perspective":
        scene = scene.replace(camera=vr.Camera.look_at((3.0, 2.2, 4.0), (0.7, 0.6, 0.8)))
    st = vr.RenderSettings(width=37, height=29, samples_per_ray=45)  # 37 * 29 pixels: a short last lane group
    img = vr.render(scene, st)
    assert img[..., 3].max() > 0.5 and np.all(np.isfinite(img))
    assert np.array_equal(img, _render_without("avx512", scene, st))


@pytest.mark.parametrize("shading", ["unshaded", "ambient only"])
def test_batched_shading_without_normals(shading):
    """Without normals (emission-absorption, or ambient light only) the batched pass reads the values, not the
    node gradients: the generic body's image bit for bit."""
    from vrwarp.kernels.batched import batched_eligible
    from vrwarp.kernels.keys import CodePaths

    scene = _batched_scene(6, [vr.AmbientLight(intensity=0.8)])
    if shading == "unshaded":
        scene = scene.replace(material=vr.Material(shading=False), lights=())
    st = vr.RenderSettings(width=35, height=27, samples_per_ray=40)
    es = vr.effect_set(scene, st)
    assert not es.normals and batched_eligible(es, CodePaths())
    img = vr.render(scene, st)
    assert img[..., 3].max() > 0.5 and np.all(np.isfinite(img))
    assert np.array_equal(img, _render_without("batched_shading", scene, st))


@pytest.mark.parametrize("approximation", [dict(transfer_table=512), dict(shading="table"),
                                           dict(transfer_table=512, shading="table"),
                                           dict(gradient_storage="float16")])
def test_batched_shading_with_approximations(approximation):
    """The opt-in approximations (a baked transfer function, a shading table for the directional lights,
    float16 node gradients) take the batched pass too, with the generic body's image bit for bit (faint
    media included: exp in float64)."""
    scene = _batched_scene(9, [vr.AmbientLight(intensity=0.5), vr.DirectionalLight((-1, -1, -1)),
                               vr.DirectionalLight((0.4, -1, 0.3), intensity=0.5), vr.PointLight((1.5, 1.8, 1.2))])
    st = vr.RenderSettings(width=35, height=27, samples_per_ray=40, **approximation)
    img = vr.render(scene, st)
    assert img[..., 3].max() > 0.5 and np.all(np.isfinite(img))
    assert np.array_equal(img, _render_without("batched_shading", scene, st))


@pytest.mark.parametrize("shaded", [True, False])
def test_batched_candidates_in_perspective(shaded):
    """batched_candidates with each ray's own step (a perspective camera), shaded and unshaded: bit for bit."""
    scene = _batched_scene(7, [vr.AmbientLight(), vr.DirectionalLight((-1, -1, -1)), vr.PointLight((2, 2, 2))])
    scene = scene.replace(camera=vr.Camera.look_at((3.0, 2.2, 4.0), (0.7, 0.6, 0.8)))
    if not shaded:
        scene = scene.replace(material=vr.Material(shading=False), lights=())
    st = vr.RenderSettings(width=33, height=26, samples_per_ray=40)
    img = vr.render(scene, st)
    assert img[..., 3].max() > 0.5
    assert np.array_equal(img, _render_without("batched_candidates", scene, st))


def test_batched_shading_leaves_other_frames_to_the_generic_body():
    """A whole-number shininess, a linear TF and a scalar normal matrix are the frame's to have: a frame
    without them (a fractional shininess, a log-scale TF) renders through the generic body, the same image."""
    scene = _batched_scene(6, [vr.AmbientLight(), vr.DirectionalLight((-1, -1, -1))])
    st = vr.RenderSettings(width=19, height=17, samples_per_ray=30)
    fractional = scene.replace(material=vr.Material(ka=0.3, kd=0.8, ks=0.5, shininess=7.5))
    assert np.array_equal(vr.render(fractional, st), _render_without("batched_shading", fractional, st))
    tf = scene.transfer
    logscale = scene.replace(volume=vr.Volume(scene.volume.values + 0.01, scene.volume.grid), transfer=dataclasses.replace(
        tf, color_positions=np.linspace(-1.5, 0.0, len(tf.color_positions)),
        opacity_positions=np.linspace(-1.5, 0.0, len(tf.opacity_positions)),
        scale="log10"))
    assert np.array_equal(vr.render(logscale, st), _render_without("batched_shading", logscale, st))


@pytest.mark.parametrize("compositing", ["physical", "paper"])
def test_fused_cpu_sweep_equals_one_launch_per_plane(compositing):
    """The CPU's one-launch sweep and the per-plane launches (the GPU path) give the same image, bit for bit."""
    scene = _scene()
    st = vr.RenderSettings(width=23, height=17, compositing=compositing, tile_size=(8, 8))
    assert np.array_equal(vr.render(scene, st), _render_without("fused_sweep", scene, st))


@pytest.mark.parametrize("grid", ["uniform", "table"])
def test_gpu_style_launches_equal_the_cpu_sweep(grid):
    """One launch per plane and kernel with one worker per item (the GPU path's launch shapes) gives
    the CPU sweep's image, bit for bit: on the CPU the workers run in order, so even the lists agree."""
    scene = _scene()
    if grid == "table":
        axes = [a[0] + (a - a[0]) * (1 + 0.3 * np.linspace(0, 1, a.size)) for a in
                scene.volume.grid.axes(scene.volume.shape)]
        scene = scene.replace(volume=vr.Volume(scene.volume.values, vr.RectilinearGrid(*axes)))
    for compositing in ("physical", "paper"):
        st = vr.RenderSettings(width=21, height=15, compositing=compositing, threads=2)
        assert np.array_equal(vr.render(scene, st),
                              _render_without("fused_sweep", scene, st, gpu_style_launches=True)), compositing
