"""USD field assets in scientific file formats (read by vrwarp.readers), and the log10 TF scale."""

import numpy as np
import pytest

import vrwarp as vr
from vrwarp.readers import read_cube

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
