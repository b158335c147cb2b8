"""USD field assets read by vrwarp.readers: scientific file formats, bare arrays (read_array), the log10 TF scale."""

import numpy as np
import pytest

import vrwarp as vr
from vrwarp.readers import read_array, read_cube

from test_readers import cube_text

pytest.importorskip("pxr")

SCENE = """#usda 1.0
(
    startTimeCode = 1
    endTimeCode = 1
)
def Camera "Cam"
{{
    double3 xformOp:translate = (0.3, 0.5, 6)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}}
def Volume "Vol" (
    prepend apiSchemas = ["VrwarpVolumeRenderAPI"]
)
{{
    rel field:density = </Vol/density>
    float[] vrwarp:transfer:colorPositions = [-3, 0]
    color3f[] vrwarp:transfer:colors = [(0, 0, 1), (1, 0, 0)]
    float[] vrwarp:transfer:opacityPositions = [-3, 0]
    float[] vrwarp:transfer:opacities = [0, 0.8]
    uniform token vrwarp:transfer:scale = "log10"
    def VrwarpArrayFieldAsset "density"
    {{
        asset filePath = @{path}@
        {extra}
    }}
}}
"""


def _write(tmp_path, values, extra=""):
    cube = tmp_path / "field.cube"
    cube.write_text(cube_text(values))
    usda = tmp_path / "scene.usda"
    usda.write_text(SCENE.format(path=cube.name, extra=extra))
    return cube, usda


def test_cube_field_asset_loads_with_its_own_grid(tmp_path):
    values = 10.0 ** np.random.default_rng(0).uniform(-4, 0, (3, 4, 5))
    cube, usda = _write(tmp_path, values)
    scene, settings = vr.load_usd(usda)
    direct = read_cube(cube)
    np.testing.assert_array_equal(scene.volume.values, direct.values)
    np.testing.assert_array_equal(scene.volume.axes()[2], direct.axes()[2])
    assert scene.transfer.scale == "log10"
    img = vr.render(scene, vr.RenderSettings(width=12, height=10))
    assert np.all(np.isfinite(img)) and img[..., 3].max() > 0


def test_authored_grid_is_ignored_with_a_warning(tmp_path):
    _, usda = _write(tmp_path, np.ones((3, 4, 5)), extra='double3 vrwarp:grid:spacing = (2, 2, 2)')
    with pytest.warns(UserWarning, match="the cube file defines the grid"):
        scene, _ = vr.load_usd(usda)
    assert scene.volume.grid.spacing != (2.0, 2.0, 2.0)


def test_broken_cube_names_prim_and_file(tmp_path):
    cube, usda = _write(tmp_path, np.ones((3, 4, 5)))
    cube.write_text(cube.read_text()[:200])  # truncated
    with pytest.raises(vr.SceneFileError, match=r"/Vol/density.*filePath.*field\.cube"):
        vr.load_usd(usda)


# ----------------------------------------------------------------------------- bare arrays: vrwarp.readers.read_array


def test_read_array_raw_npy_npz_with_layout_arguments(tmp_path):
    """The USD field asset's bare arrays go through vrwarp.readers (one raw reader, one dtype table)."""
    data = np.arange(2 * 3 * 4 * 5, dtype=np.float32).reshape(2, 3, 4, 5)  # (time, nx, ny, nz)
    zyx = np.ascontiguousarray(data.transpose(0, 3, 2, 1))  # (time, nz, ny, nx): x fastest
    (tmp_path / "v.raw").write_bytes(b"\0" * 8 + zyx.astype(">f4").tobytes())
    got = read_array(tmp_path / "v.raw", "raw", dims=(3, 4, 5), dtype="float", axis_order="zyx",
                     byte_order="big", byte_offset=8, time_index=1)
    assert got.dtype == np.float32 and got.dtype.isnative and got.flags.c_contiguous
    np.testing.assert_array_equal(got, data[1])
    np.save(tmp_path / "t.npy", data)
    np.testing.assert_array_equal(read_array(tmp_path / "t.npy", "npy", time_index=0), data[0])
    np.savez(tmp_path / "m.npz", a=data[0], b=data[1])
    np.testing.assert_array_equal(read_array(tmp_path / "m.npz", "npz", key="b"), data[1])


@pytest.mark.parametrize("call, field, message", [
    (lambda p: read_array(p / "v.raw", "raw", dims=(3, 4, 6), dtype="float"), "read_array.dims",
     "has 240 bytes after the offset; 3x4x6 float needs 288"),
    (lambda p: read_array(p / "v.raw", "raw", dims=(3, 4, 5), dtype="float", time_index=1), "read_array.time_index",
     "index 1 out of range; the file holds 1 time steps"),
    (lambda p: read_array(p / "m.npz", "npz"), "read_array.key", "holds 2 arrays (a, b); author key to pick one"),
    (lambda p: read_array(p / "m.npz", "npz", key="c", label="here"), "read_array.key",
     "here: has no array 'c' (it has: a, b)"),
    (lambda p: read_array(p / "v.raw", "npy"), "read_array.path", "cannot read as .npy"),
])
def test_read_array_errors_name_the_argument(tmp_path, call, field, message):
    (tmp_path / "v.raw").write_bytes(np.zeros(60, "<f4").tobytes())
    np.savez(tmp_path / "m.npz", a=np.zeros((2, 2, 2)), b=np.zeros((2, 2, 2)))
    with pytest.raises(vr.SceneFileError) as info:
        call(tmp_path)
    assert info.value.field == field and message in str(info.value)
