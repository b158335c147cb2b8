"""Bad input to the Python API is refused with one exception family and a message naming what and where.

Every case checks the exact exception type (``vrwarp.InputError``, a ``VrwarpError``
and a ``ValueError``) and the message: the offending argument's qualified name
(``TransferFunction.opacities[2]``, ``RenderSettings.width``, ...), what was wrong
and, for arrays, the count and first index. USD-file errors (``SceneFileError``)
are tested with the reader.
"""

from __future__ import annotations


import pickle

import numpy as np
import pytest

import vrwarp as vr
from vrwarp.scene import check_precision, check_values_float32

CAM = vr.Camera.look_at((0.0, 0.0, 5.0), (0.0, 0.0, 0.0))
TF = vr.TransferFunction([0.0], [[1.0, 1.0, 1.0]], [0.0], [0.5])


def refused(fn, message, *args, **kwargs):
    """fn(*args, **kwargs) raises exactly InputError whose message contains ``message`` (literal text)."""
    with pytest.raises(vr.InputError) as info:
        fn(*args, **kwargs)
    assert type(info.value) is vr.InputError, f"expected exactly InputError, got {type(info.value).__name__}"
    assert message in str(info.value), f"message {str(info.value)!r} lacks {message!r}"
    return str(info.value)


def scene(values=None, grid=None, **kw):
    vol = vr.Volume(np.zeros((2, 2, 2)) if values is None else values, grid or vr.UniformGrid())
    return vr.Scene(volume=vol, transfer=kw.pop("transfer", TF), camera=kw.pop("camera", CAM), **kw)


# ----------------------------------------------------------------------------- the family


def test_one_exception_family():
    assert issubclass(vr.InputError, vr.VrwarpError) and issubclass(vr.InputError, ValueError)
    assert issubclass(vr.SceneFileError, vr.InputError)
    assert issubclass(vr.RenderError, vr.VrwarpError) and issubclass(vr.RenderError, RuntimeError)
    assert not issubclass(vr.RenderError, ValueError)


FIELD_CASES = [
    (lambda: vr.TransferFunction([0.0, 1.0], [[1, 1, 1]] * 2, [0.0, 1.0], [0.0, 1.5]), "TransferFunction.opacities"),
    (lambda: vr.TransferFunction([1.0, 0.0], [[1, 1, 1]] * 2, [0.0], [0.5]), "TransferFunction.color_positions"),
    (lambda: vr.Camera(np.eye(4), focal_length=-1.0), "Camera.focal_length"),
    (lambda: vr.RectilinearGrid([0, 2, 1], [0, 1], [0, 1]), "RectilinearGrid.x"),
    (lambda: vr.PointLight(radius=-1.0), "PointLight.radius"),
    (lambda: vr.SpotLight(cone_angle=200.0), "SpotLight.cone_angle"),
    (lambda: vr.Material(ka=float("nan")), "Material.ka"),
    (lambda: vr.Volume(np.zeros((2, 2))), "Volume.values"),
    (lambda: vr.Scene(vr.Volume(np.zeros((2, 2, 2))), TF, CAM, lights=[1]), "Scene.lights[0]"),
    (lambda: vr.RenderSettings(width=0), "RenderSettings.width"),
    (lambda: vr.RenderSettings(max_memory="lots"), "RenderSettings.max_memory"),
    (lambda: check_precision(scene(lights=[vr.SpotLight(focus=3e-204)]), "float32"), "Scene.lights[0].focus"),
]


@pytest.mark.parametrize("make, field", FIELD_CASES, ids=[f for _, f in FIELD_CASES])
def test_errors_carry_the_field_they_name(make, field):
    """``InputError.field`` is the argument path the message starts with (readers of other formats map it)."""
    with pytest.raises(vr.InputError) as info:
        make()
    assert info.value.field == field
    assert str(info.value).startswith(field.split("[")[0])


def test_input_errors_keep_their_field_through_pickle():
    """Dask ships errors from the workers to the client: type, message and field survive."""
    for exc in (vr.InputError("Camera.focal_length: must be > 0, got -1.0", field="Camera.focal_length"),
                vr.SceneFileError("s.usda: /Cam.focalLength: must be > 0", field="focalLength"),
                vr.InputError("no field")):
        back = pickle.loads(pickle.dumps(exc))
        assert type(back) is type(exc) and str(back) == str(exc) and back.field == exc.field
        assert isinstance(back, ValueError)
    with pytest.raises(vr.InputError) as info:
        vr.Material(kd=-1.0)
    back = pickle.loads(pickle.dumps(info.value))
    assert (str(back), back.field) == ("Material.kd: must be >= 0.0, got -1.0", "Material.kd")


# ----------------------------------------------------------------------------- volume data


def test_nonfinite_data_names_count_and_first_index():
    v = np.zeros((3, 4, 5))
    v[2, 0, 0] = np.inf  # later in C order than [0, 1, 1]
    v[0, 1, 1] = np.nan
    v[1, 3, 4] = -np.inf
    refused(vr.Volume, "Volume.values: 3 non-finite value(s) (NaN/Inf); first at index [0, 1, 1]", v)


@pytest.mark.parametrize("dtype", [np.float16, np.float32, np.float64])
def test_nonfinite_data_any_float_dtype(dtype):
    v = np.ones((2, 3, 2), dtype=dtype)
    v[1, 2, 1] = np.nan
    refused(vr.Volume, "1 non-finite value(s) (NaN/Inf); first at index [1, 2, 1]", v)


def test_nonfinite_policy_replaces_instead():
    v = np.ones((2, 2, 2))
    v[0, 0, 1] = np.nan
    vol = vr.Volume(v, nonfinite=0.25)
    assert vol.values[0, 0, 1] == 0.25 and np.isfinite(vol.values).all()
    refused(vr.Volume, "Volume.nonfinite: must be finite, got nan", v, nonfinite=float("nan"))


def test_nonfinite_data_in_a_warp_array_is_refused_at_render(wp):
    v = np.ones((3, 3, 3), dtype=np.float32)
    v[1, 2, 0] = np.inf
    v[2, 2, 2] = np.nan
    vol = vr.Volume(wp.array(v, dtype=wp.float32, device="cpu"))
    sc = vr.Scene(volume=vol, transfer=TF, camera=CAM)
    refused(vr.render, "Volume.values: 2 non-finite value(s) (NaN/Inf); first at index [1, 2, 0]", sc,
            vr.RenderSettings(width=2, height=2))


@pytest.mark.parametrize("shape", [(4,), (4, 4), (2, 2, 2, 2), ()])
def test_data_of_the_wrong_rank(shape):
    refused(vr.Volume, f"Volume.values: expected a 3-D array (nx, ny, nz), got shape {shape}", np.zeros(shape))


@pytest.mark.parametrize("shape", [(1, 3, 3), (3, 1, 3), (3, 3, 1), (0, 2, 2)])
def test_data_with_an_axis_of_fewer_than_two_nodes(shape):
    refused(vr.Volume, f"Volume.values: each axis needs at least 2 nodes, got shape {shape}", np.zeros(shape))


@pytest.mark.parametrize("values,message", [
    (np.array(["a"] * 8).reshape(2, 2, 2), "Volume.values: expected a numeric array, got dtype <U1"),
    (np.zeros((2, 2, 2), dtype=complex), "Volume.values: complex data is not supported (dtype complex128)"),
    (np.empty((2, 2, 2), dtype=object), "Volume.values: expected a numeric array, got dtype object"),
    ("not an array", "Volume.values: expected a numeric array"),
])
def test_data_that_is_not_numeric(values, message):
    refused(vr.Volume, message, values)


def test_rectilinear_coordinates_must_match_the_data():
    grid = vr.RectilinearGrid([0, 1], [0, 1, 2], [0, 1])
    refused(vr.Volume, "RectilinearGrid.y has 3 coordinates but the data has 4 nodes along y (data shape (2, 4, 2))",
            np.zeros((2, 4, 2)), grid)


def test_volume_grid_must_be_a_grid():
    refused(vr.Volume, "Volume.grid: expected UniformGrid or RectilinearGrid, got tuple", np.zeros((2, 2, 2)),
            (0, 0, 0))


@pytest.mark.parametrize("matrix,message", [
    (np.diag([1.0, 1.0, 0.0, 1.0]), "Volume.world_from_grid: linear part is singular (det = 0)"),
    (np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1.0]]),
     "Volume.world_from_grid: must be affine (last row 0, 0, 0, 1), got last row [0.0, 0.0, 1.0, 1.0]"),
    (np.full((4, 4), np.nan), "Volume.world_from_grid: matrix entries must be finite"),
    (np.eye(3), "Volume.world_from_grid: expected a 4x4 matrix, got shape (3, 3)"),
])
def test_bad_world_from_grid(matrix, message):
    refused(vr.Volume, message, np.zeros((2, 2, 2)), world_from_grid=matrix)


# ----------------------------------------------------------------------------- grids


@pytest.mark.parametrize("coords,message", [
    ([0.0, 1.0, 1.0], "RectilinearGrid.x: coordinates must be strictly increasing; RectilinearGrid.x[1] = 1.0 >= "
                      "RectilinearGrid.x[2] = 1.0"),
    ([0.0, 2.0, 1.0], "RectilinearGrid.x: coordinates must be strictly increasing; RectilinearGrid.x[1] = 2.0 >= "
                      "RectilinearGrid.x[2] = 1.0"),
    ([3.0, 2.0], "RectilinearGrid.x[0] = 3.0 >= RectilinearGrid.x[1] = 2.0"),
    ([0.0], "RectilinearGrid.x: needs at least 2 node coordinates, got 1"),
    ([0.0, np.nan], "RectilinearGrid.x: coordinates must be finite"),
    ("abc", "RectilinearGrid.x: expected a list of numbers"),
])
def test_non_increasing_grid_coordinates(coords, message):
    refused(vr.RectilinearGrid, message, coords, [0, 1], [0, 1])


def test_non_increasing_coordinates_name_the_axis():
    refused(vr.RectilinearGrid, "RectilinearGrid.z: coordinates must be strictly increasing; "
                                "RectilinearGrid.z[2] = 5.0 >= RectilinearGrid.z[3] = 4.0",
            [0, 1], [0, 1], [0, 1, 5, 4])


@pytest.mark.parametrize("kw,message", [
    (dict(spacing=(1, 0, 1)), "UniformGrid.spacing: must be > 0 on every axis, got (1.0, 0.0, 1.0)"),
    (dict(spacing=(1, 1, -2)), "UniformGrid.spacing: must be > 0 on every axis, got (1.0, 1.0, -2.0)"),
    (dict(spacing=(1, 1)), "UniformGrid.spacing: expected 3 numbers, got 2"),
    (dict(origin=(0, np.inf, 0)), "UniformGrid.origin: values must be finite"),
])
def test_bad_uniform_grid(kw, message):
    refused(vr.UniformGrid, message, **kw)


# ----------------------------------------------------------------------------- transfer function


def tf(cp=(0.0, 1.0), colors=((1, 1, 1), (1, 1, 1)), op=(0.0, 1.0), opacities=(0.0, 1.0), **kw):
    return vr.TransferFunction(list(cp), [list(c) for c in colors], list(op), list(opacities), **kw)


@pytest.mark.parametrize("kw,message", [
    (dict(cp=(0.0, 0.5, 0.3), colors=((1, 1, 1),) * 3),
     "TransferFunction.color_positions: knot positions must be strictly increasing (unsorted: "
     "TransferFunction.color_positions[1] = 0.5, TransferFunction.color_positions[2] = 0.3)"),
    (dict(cp=(0.0, 0.5, 0.5), colors=((1, 1, 1),) * 3),
     "TransferFunction.color_positions: knot positions must be strictly increasing (duplicate: "
     "TransferFunction.color_positions[1] = 0.5, TransferFunction.color_positions[2] = 0.5)"),
    (dict(op=(1.0, 0.0)), "TransferFunction.opacity_positions: knot positions must be strictly increasing "
                          "(unsorted: TransferFunction.opacity_positions[0] = 1.0"),
    (dict(op=(0.2, 0.2)), "TransferFunction.opacity_positions: knot positions must be strictly increasing "
                          "(duplicate: TransferFunction.opacity_positions[0] = 0.2"),
])
def test_unsorted_or_duplicate_knots(kw, message):
    refused(tf, message, **kw)


@pytest.mark.parametrize("kw,message", [
    (dict(colors=((1, 1, 1),)), "TransferFunction.colors: 1 colours for 2 color_positions"),
    (dict(colors=((1, 1, 1),) * 3), "TransferFunction.colors: 3 colours for 2 color_positions"),
    (dict(opacities=(0.5,)), "TransferFunction.opacities: 1 opacities for 2 opacity_positions"),
    (dict(opacities=(0.1, 0.2, 0.3)), "TransferFunction.opacities: 3 opacities for 2 opacity_positions"),
    (dict(colors=((1, 1, 1, 1), (1, 1, 1, 1))), "TransferFunction.colors: expected shape (n, 3), got (2, 4)"),
    (dict(cp=(), colors=()), "TransferFunction.color_positions: needs at least one knot"),
    (dict(op=(), opacities=()), "TransferFunction.opacity_positions: needs at least one knot"),
])
def test_mismatched_knot_lengths(kw, message):
    refused(tf, message, **kw)


@pytest.mark.parametrize("opacities,index,shown", [((0.0, 1.5), 1, "1.5"), ((-0.1, 0.5), 0, "-0.1"),
                                                   ((0.5, np.nan), 1, "nan"), ((np.inf, 0.5), 0, "inf")])
def test_opacity_outside_unit_interval(opacities, index, shown):
    refused(tf, f"TransferFunction.opacities[{index}] = {shown}: opacities must be in [0, 1]", opacities=opacities)


@pytest.mark.parametrize("colors,index", [(((1, 1, 1), (0.1, -0.2, 0.3)), 1), (((np.nan, 1, 1), (1, 1, 1)), 0)])
def test_negative_or_nonfinite_colours(colors, index):
    msg = refused(tf, f"TransferFunction.colors[{index}] = ", colors=colors)
    assert "colours must be finite and >= 0" in msg


def test_bad_tf_interpolation_and_unit_distance():
    refused(tf, "TransferFunction.interpolation: expected one of linear, constant; got 'cubic'", interpolation="cubic")
    refused(tf, "TransferFunction.unit_distance: must be > 0, got 0.0", unit_distance=0.0)
    refused(tf, "TransferFunction.unit_distance: must be > 0, got -1.0", unit_distance=-1.0)
    refused(tf, "TransferFunction.color_positions: knot positions must be finite", cp=(0.0, np.inf))


# ----------------------------------------------------------------------------- material and lights


@pytest.mark.parametrize("name", ["ka", "kd", "ks", "shininess"])
def test_negative_material_coefficients(name):
    refused(vr.Material, f"Material.{name}: must be >= 0.0, got -0.1", **{name: -0.1})
    refused(vr.Material, f"Material.{name}: must be finite, got inf", **{name: float("inf")})
    refused(vr.Material, f"Material.{name}: expected a number, got 'x'", **{name: "x"})


@pytest.mark.parametrize("value", ["no", None, 2, np.array([True, False])])
def test_material_shading_must_be_a_bool(value):
    refused(vr.Material, "Material.shading: expected True or False, got", shading=value)


LIGHTS = [vr.AmbientLight, vr.DirectionalLight, vr.PointLight, vr.SpotLight]


@pytest.mark.parametrize("cls", LIGHTS, ids=lambda c: c.__name__)
def test_negative_light_colour_and_intensity(cls):
    name = cls.__name__
    refused(cls, f"{name}.color: values must be >= 0, got (1.0, -1.0, 1.0)", color=(1, -1, 1))
    refused(cls, f"{name}.intensity: must be >= 0.0, got -2.0", intensity=-2.0)
    refused(cls, f"{name}.intensity: must be finite, got inf", intensity=float("inf"))
    refused(cls, f"{name}.color: expected 3 numbers, got 2", color=(1, 1))
    if cls is not vr.AmbientLight:
        refused(cls, f"{name}.diffuse: must be >= 0.0, got -1.0", diffuse=-1.0)
        refused(cls, f"{name}.specular: must be >= 0.0, got -1.0", specular=-1.0)


@pytest.mark.parametrize("kw,message", [
    (dict(cone_angle=181.0), "SpotLight.cone_angle: must be <= 180.0, got 181.0"),
    (dict(cone_angle=-1.0), "SpotLight.cone_angle: must be >= 0.0, got -1.0"),
    (dict(softness=1.5), "SpotLight.softness: must be <= 1.0, got 1.5"),
    (dict(softness=-0.5), "SpotLight.softness: must be >= 0.0, got -0.5"),
    (dict(focus=-1.0), "SpotLight.focus: must be >= 0.0, got -1.0"),
    (dict(focus_tint=(0, -1, 0)), "SpotLight.focus_tint: values must be >= 0, got (0.0, -1.0, 0.0)"),
    (dict(axis=(0, 0, 0)), "SpotLight.axis: must be a non-zero vector"),
    (dict(radius=-1.0), "SpotLight.radius: must be >= 0.0, got -1.0"),
    (dict(position=(0, np.nan, 0)), "SpotLight.position: values must be finite"),
])
def test_bad_spot_light(kw, message):
    refused(vr.SpotLight, message, **kw)


def test_bad_directional_and_point_light():
    refused(vr.DirectionalLight, "DirectionalLight.direction: must be a non-zero vector", direction=(0, 0, 0))
    refused(vr.PointLight, "PointLight.radius: must be >= 0.0, got -0.5", radius=-0.5)
    refused(vr.PointLight, "PointLight.position: expected 3 numbers, got 4", position=(1, 2, 3, 4))


# ----------------------------------------------------------------------------- camera


@pytest.mark.parametrize("name", ["focal_length", "horizontal_aperture", "vertical_aperture"])
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_zero_or_negative_focal_length_and_aperture(name, value):
    refused(vr.Camera, f"Camera.{name}: must be > 0, got {value}", np.eye(4), **{name: value})
    refused(vr.Camera.look_at, f"Camera.{name}: must be > 0, got {value}", (0, 0, 5), (0, 0, 0), **{name: value})


@pytest.mark.parametrize("kw,message", [
    (dict(projection="fisheye"), "Camera.projection: expected one of perspective, orthographic; got 'fisheye'"),
    (dict(clipping_range=(0.0, 10.0)), "Camera.clipping_range: a perspective camera needs near > 0, got 0.0"),
    (dict(clipping_range=(5.0, 1.0)), "Camera.clipping_range: far must exceed near, got (5.0, 1.0)"),
    (dict(clipping_range=(1.0,)), "Camera.clipping_range: expected 2 numbers, got 1"),
    (dict(exposure_scale=-1.0), "Camera.exposure_scale: must be >= 0.0, got -1.0"),
    (dict(horizontal_aperture_offset=np.nan), "Camera.horizontal_aperture_offset: must be finite, got nan"),
    (dict(world_from_camera=np.zeros((4, 4))), "Camera.world_from_camera: must be affine"),
])
def test_bad_camera(kw, message):
    refused(vr.Camera, message, **{"world_from_camera": np.eye(4), **kw})


def test_bad_look_at():
    refused(vr.Camera.look_at, "Camera.look_at: eye and target coincide", (1, 2, 3), (1, 2, 3))
    refused(vr.Camera.look_at, "Camera.look_at: up is parallel to the view direction", (0, 0, 5), (0, 0, 0),
            up=(0, 0, 1))
    refused(vr.Camera.look_at, "Camera.look_at eye: values must be finite", (0, np.inf, 5), (0, 0, 0))


# ----------------------------------------------------------------------------- scene


def test_bad_scene_members():
    vol = vr.Volume(np.zeros((2, 2, 2)))
    refused(vr.Scene, "Scene.volume: expected vrwarp.Volume, got ndarray", volume=np.zeros((2, 2, 2)), transfer=TF,
            camera=CAM)
    refused(vr.Scene, "Scene.transfer: expected vrwarp.TransferFunction, got dict", volume=vol, transfer={},
            camera=CAM)
    refused(vr.Scene, "Scene.camera: expected vrwarp.Camera, got NoneType", volume=vol, transfer=TF, camera=None)
    refused(vr.Scene, "Scene.material: expected vrwarp.Material, got str", volume=vol, transfer=TF, camera=CAM,
            material="phong")
    refused(vr.Scene, "Scene.lights[1]: expected a vrwarp light, got str", volume=vol, transfer=TF, camera=CAM,
            lights=[vr.AmbientLight(), "sun"])


@pytest.mark.parametrize("lights,message", [
    (vr.AmbientLight(), "Scene.lights: expected a list of lights, got a single AmbientLight"),
    (None, "Scene.lights: expected a list of vrwarp lights, got NoneType"),
    (5, "Scene.lights: expected a list of vrwarp lights, got int"),
])
def test_scene_lights_must_be_a_list(lights, message):
    refused(vr.Scene, message, volume=vr.Volume(np.zeros((2, 2, 2))), transfer=TF, camera=CAM, lights=lights)


# ----------------------------------------------------------------------------- render settings


@pytest.mark.parametrize("name", ["width", "height"])
@pytest.mark.parametrize("value", [0, -3, 2.5, True, "10", None])
def test_zero_or_negative_image_size(name, value):
    refused(vr.RenderSettings, f"RenderSettings.{name}: expected a positive integer, got {value!r}", **{name: value})


def test_image_too_large_for_32_bit_pixel_indices():
    refused(vr.RenderSettings, "RenderSettings.width x height: 65536 x 65536 pixels exceeds the limit of 2147483647",
            width=65536, height=65536)


@pytest.mark.parametrize("name,value,options", [
    ("precision", "float16", "float32, float64"),
    ("precision", "FLOAT32", "float32, float64"),
    ("compositing", "over", "physical, paper, preintegrated"),
    ("interpolation", "cubic", "trilinear, nearest"),
    ("cell_lookup", "hash", "table, search"),
    ("precision", None, "float32, float64"),
])
def test_unknown_names(name, value, options):
    refused(vr.RenderSettings, f"RenderSettings.{name}: expected one of {options}; got {value!r}", **{name: value})


@pytest.mark.parametrize("device", ["gpu", "CPU", "", 0, None])
def test_unknown_device_name(device):
    refused(vr.RenderSettings, f"RenderSettings.device: expected 'cpu' or 'cuda[:N]', got {device!r}", device=device)


def test_unavailable_device_is_refused_at_render():
    refused(vr.render, "RenderSettings.device: 'cuda:97' is not available here (devices: ", scene(),
            vr.RenderSettings(width=2, height=2, device="cuda:97"))


@pytest.mark.parametrize("kw,message", [
    (dict(samples_per_ray=0), "RenderSettings.samples_per_ray: expected a positive integer or None, got 0"),
    (dict(samples_per_ray=2.0), "RenderSettings.samples_per_ray: expected a positive integer or None, got 2.0"),
    (dict(samples_per_ray=10**7 + 1), "RenderSettings.samples_per_ray: 10000001 planes per ray exceeds the limit of "
                                      "10000000"),
    (dict(sampling_distance=0.0), "RenderSettings.sampling_distance: must be > 0, got 0.0"),
    (dict(sampling_distance=np.nan), "RenderSettings.sampling_distance: must be finite, got nan"),
    (dict(early_termination=-1e-4), "RenderSettings.early_termination: must be >= 0.0, got -0.0001"),
    (dict(early_termination=1.5), "RenderSettings.early_termination: must be <= 1.0, got 1.5"),
    (dict(background=(0, -1, 0)), "RenderSettings.background: values must be >= 0, got (0.0, -1.0, 0.0)"),
    (dict(threads=0), "RenderSettings.threads: expected a positive integer or None, got 0"),
    (dict(tile_size=(0, 4)), "RenderSettings.tile_size: must be >= 1 pixel, got (0, 4)"),
    (dict(tile_size=(1.5, 4)), "RenderSettings.tile_size: expected (width, height) in whole pixels, got (1.5, 4)"),
    (dict(tile_size=(np.inf, 4)), "RenderSettings.tile_size: expected (width, height) in whole pixels, got (inf, 4)"),
    (dict(tile_size=(1, 2, 3)), "RenderSettings.tile_size: expected (width, height) in whole pixels, got (1, 2, 3)"),
    (dict(tile_size=True), "RenderSettings.tile_size: expected (width, height) in whole pixels, got True"),
    (dict(max_memory=0), "RenderSettings.max_memory: must be positive, got 0"),
    (dict(max_memory="lots"), "RenderSettings.max_memory: expected bytes such as 268435456 or '256MB', got 'lots'"),
    (dict(max_memory="1e400"), "RenderSettings.max_memory: expected bytes such as 268435456 or '256MB', got '1e400'"),
    (dict(max_memory=1.5), "RenderSettings.max_memory: expected bytes such as 268435456 or '256MB', got 1.5"),
])
def test_bad_render_settings(kw, message):
    refused(vr.RenderSettings, message, **kw)


def test_too_fine_sampling_distance_is_refused_at_render():
    refused(vr.render, "RenderSettings.sampling_distance: 1e-08 (local units) gives", scene(),
            vr.RenderSettings(width=2, height=2, sampling_distance=1e-8))


def test_render_argument_types():
    refused(vr.render, "render: expected a vrwarp.Scene, got str", "scene.usda")
    refused(vr.render, "render: expected vrwarp.RenderSettings, got dict", scene(), {"width": 4})


# ----------------------------------------------------------------------------- what float32 cannot represent


VALS = np.linspace(0.0, 1.0, 27).reshape(3, 3, 3)
FLOAT32_CASES = {
    "data beyond float32": (
        lambda: scene(VALS * 1e39),
        "Volume.values: 18 value(s) beyond the float32 range (|x| > 3.402823e+38); first at index [1, 0, 0]"),
    "coordinates merged by float32": (
        lambda: scene(VALS, vr.RectilinearGrid([0, 1, 1 + 1e-12], [0, 1, 2], [0, 1, 2])),
        "RectilinearGrid.x: RectilinearGrid.x[1] = 1.0 and RectilinearGrid.x[2] = 1.000000000001 are the same "
        "float32 number"),
    "spacing below float32": (
        lambda: scene(VALS, vr.UniformGrid(spacing=(1, 1e-50, 1))),
        "UniformGrid axis y: UniformGrid axis y[0] = 0.0 and UniformGrid axis y[1] = 1e-50 are the same float32"),
    "knots merged by float32": (
        lambda: scene(transfer=vr.TransferFunction([0.0], [[1, 1, 1]], [0.0, 1e-310], [0.2, 0.4])),
        "TransferFunction.opacity_positions: TransferFunction.opacity_positions[0] = 0.0 and "
        "TransferFunction.opacity_positions[1] = 1e-310 are the same float32 number"),
    "shininess underflows": (
        lambda: scene(material=vr.Material(shininess=1e-50)),
        "Material.shininess: 1e-50 underflows to 0 in float32"),
    "spot focus underflows": (
        lambda: scene(lights=[vr.SpotLight(focus=3e-204)]),
        "Scene.lights[0] (SpotLight).focus: 3e-204 underflows to 0 in float32"),
    "light beyond float32": (
        lambda: scene(lights=[vr.AmbientLight(), vr.PointLight(intensity=1e39)]),
        "Scene.lights[1] (PointLight) color * intensity: 3 value(s) beyond the float32 range"),
}


@pytest.mark.parametrize("case", list(FLOAT32_CASES))
def test_check_precision_refuses_what_float32_cannot_represent(case):
    make, message = FLOAT32_CASES[case]
    sc = make()
    msg = refused(check_precision, message, sc, "float32")
    assert "render with precision='float64'" in msg or "use 0" in msg
    check_precision(sc, "float64")  # float64 holds every valid scene


def test_check_precision_accepts_ordinary_scenes():
    check_precision(scene(VALS * 1e30, transfer=vr.TransferFunction([0, 1e30], [[1, 1, 1]] * 2, [0, 1e30], [0, 1])),
                    "float32")
    check_precision(scene(VALS * 1e-40), "float32")  # subnormal data is representable (with fewer bits)
    refused(check_precision, "precision: expected one of float32, float64; got 'half'", scene(), "half")


def test_the_float32_value_scan_is_its_own_step_and_writes_nothing_on_the_volume():
    sc = scene(VALS * 1e39)
    before = set(vars(sc.volume))
    check_precision(sc, "float32", check_values=False)  # a caller that already scanned this volume and version
    refused(check_values_float32, "Volume.values: 18 value(s) beyond the float32 range", sc.volume)
    refused(check_precision, "Volume.values: 18 value(s) beyond the float32 range", sc, "float32")
    assert set(vars(sc.volume)) == before  # the frozen Volume is not marked
    check_values_float32(vr.Volume(np.full((2, 2, 2), 2**62, dtype=np.int64)))  # integers always fit


@pytest.mark.parametrize("case", list(FLOAT32_CASES))
def test_float32_render_refuses_what_float32_cannot_represent(case):
    """vr.render(precision='float32') refuses instead of casting silently (inf data, merged coordinates or knots)."""
    make, message = FLOAT32_CASES[case]
    sc = make()
    refused(vr.render, message, sc, vr.RenderSettings(width=3, height=2, samples_per_ray=4))
    img = vr.render(sc, vr.RenderSettings(width=3, height=2, samples_per_ray=4, precision="float64"))
    assert np.isfinite(img).all()
