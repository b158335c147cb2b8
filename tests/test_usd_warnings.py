"""USD warnings that say why (issue 16 items 4, 6, 7): unknown or misplaced vrwarp: attributes, the cube /
CHGCAR cell attributes vrwarp:field:skewed and vrwarp:field:periodic, unauthored DistantLight intensity,
a light far brighter or dimmer than the scene's others."""

import glob
import math
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pxr")

import vrwarp as vr  # noqa: E402
from vrwarp.readers import read_chgcar, read_cube  # noqa: E402
from vrwarp.usd import UsdScene, UsdSceneWarning  # noqa: E402

from test_readers import chgcar_text, cube_text, indexed  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

SCENE = """#usda 1.0
(
    renderSettingsPrimPath = "/Render"
)
def RenderSettings "Render" (
    prepend apiSchemas = ["VrwarpRenderSettingsAPI"]
)
{{
    rel camera = </Cam>
    uniform int2 resolution = (12, 10)
    {settings}
}}
def Camera "Cam"
{{
    double3 xformOp:translate = (0.5, 0.5, 8)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}}
def Xform "Other"
{{
    {other}
}}
def Volume "Vol" (
    prepend apiSchemas = ["VrwarpVolumeRenderAPI"]
)
{{
    rel field:density = </Vol/density>
    float[] vrwarp:transfer:colorPositions = [0, 100]
    color3f[] vrwarp:transfer:colors = [(1, 1, 1), (1, 0, 0)]
    float[] vrwarp:transfer:opacityPositions = [0, 100]
    float[] vrwarp:transfer:opacities = [0, 0.8]
    {volume}
    def VrwarpArrayFieldAsset "density"
    {{
        asset filePath = @{path}@
        {field}
    }}
}}
{lights}
"""


def write(tmp_path, *, settings="", other="", volume="", field="", lights="", path="d.npy"):
    np.save(tmp_path / "d.npy", np.arange(60, dtype=np.float32).reshape(3, 4, 5))
    usda = tmp_path / "scene.usda"
    usda.write_text(SCENE.format(settings=settings, other=other, volume=volume, field=field, lights=lights,
                                 path=path))
    return usda


def messages(usda, frame=True) -> list[str]:
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        scene = UsdScene(usda)
        if frame:
            scene.frame()
    return [str(x.message) for x in w if issubclass(x.category, UsdSceneWarning)]


def test_a_clean_scene_warns_nothing(tmp_path):
    assert messages(write(tmp_path)) == []


@pytest.mark.parametrize("where, line, expected", [
    ("volume", "float vrwarp:shading:shinyness = 3", r"/Vol\.vrwarp:shading:shinyness is not a vrwarp attribute "
     r"and is ignored; did you mean vrwarp:shading:shininess\?"),
    ("settings", "int vrwarp:render:samplePerRay = 3", r"/Render\.vrwarp:render:samplePerRay .*did you mean "
     r"vrwarp:render:samplesPerRay\?"),
    ("field", "uniform token vrwarp:field:skew = \"affine\"", r"/Vol/density\.vrwarp:field:skew .*did you mean "
     r"vrwarp:field:skewed\?"),
    ("volume", "int vrwarp:render:samplesPerRay = 3", r"/Vol\.vrwarp:render:samplesPerRay is ignored: it belongs "
     r"on the RenderSettings prim \(VrwarpRenderSettingsAPI\), not on the Volume"),
    ("settings", "float vrwarp:shading:ka = 0.3", r"/Render\.vrwarp:shading:ka is ignored: it belongs on the "
     r"Volume \(VrwarpVolumeRenderAPI\)"),
    ("volume", "int3 vrwarp:dimensions = (3, 4, 5)", r"/Vol\.vrwarp:dimensions is ignored: it belongs on the "
     r"field asset"),
    ("other", "float vrwarp:shading:ks = 0.3", r"/Other\.vrwarp:shading:ks is ignored: it belongs on the Volume "
     r".*not on a Xform prim \(vrwarp reads no attributes there\)"),
    ("other", "float vrwarp:shading:kss = 0.3", r"/Other\.vrwarp:shading:kss is not a vrwarp attribute .*did you "
     r"mean vrwarp:shading:ks, on the Volume"),
    ("volume", "custom float vrwarp:zzzzzz", r"/Vol\.vrwarp:zzzzzz is not a vrwarp attribute and is ignored$"),
])
def test_unknown_and_misplaced_attributes_warn_once_with_the_nearest_name(tmp_path, where, line, expected):
    usda = write(tmp_path, **{where: line})
    got = messages(usda)
    assert len(got) == 1, got
    assert re.search(expected, got[0]), got[0]
    assert got[0].startswith(str(usda))


def test_the_name_check_runs_at_open_before_any_data_is_read(tmp_path):
    usda = write(tmp_path, volume="float vrwarp:shading:shinyness = 3", path="missing.npy")
    assert any("shinyness" in m for m in messages(usda, frame=False))


def test_repository_scenes_have_no_unknown_attributes():
    """silicon and the gallery (whose data is missing in a clone): the static checks at open warn nothing
    about names."""
    for f in [ROOT / "scenes" / "silicon.usda", *sorted(glob.glob(str(ROOT / "scenes" / "gallery" / "*.usda")))]:
        got = messages(f, frame=False)
        assert not [m for m in got if "vrwarp attribute" in m or "belongs on" in m], (f, got)


# ----------------------------------------------------------------------------- vrwarp:field:skewed / periodic

HEX = np.array([[0.2, 0.0, 0.0], [0.1, 0.2 * math.sqrt(3) / 2, 0.0], [0.0, 0.0, 0.4]])  # 60 degrees


def _hex(tmp_path, field=""):
    (tmp_path / "hex.cube").write_text(cube_text(indexed(), axes=HEX))
    return write(tmp_path, path="hex.cube", field=field)


def test_hexagonal_cube_is_refused_naming_the_usd_attribute(tmp_path):
    with pytest.raises(vr.SceneFileError) as info:
        vr.load_usd(_hex(tmp_path))
    msg = str(info.value)
    assert "/Vol/density.filePath" in msg and "not orthogonal" in msg
    assert 'vrwarp:field:skewed = "affine"' in msg and "skewed='affine'" not in msg


def test_hexagonal_cube_renders_with_skewed_affine(tmp_path):
    usda = _hex(tmp_path, field='uniform token vrwarp:field:skewed = "affine"')
    scene, _ = vr.load_usd(usda)
    direct = read_cube(tmp_path / "hex.cube", skewed="affine")
    np.testing.assert_array_equal(scene.volume.values, direct.values)
    np.testing.assert_allclose(scene.volume.world_from_grid, direct.world_from_grid, atol=1e-12)
    img = vr.render(scene, vr.RenderSettings(width=12, height=10))
    assert np.all(np.isfinite(img))


def test_periodic_cube_closes_the_cell(tmp_path):
    (tmp_path / "p.cube").write_text(cube_text(indexed()))
    usda = write(tmp_path, path="p.cube", field="uniform bool vrwarp:field:periodic = true")
    scene, _ = vr.load_usd(usda)
    assert scene.volume.shape == (4, 5, 6)
    np.testing.assert_array_equal(scene.volume.values, read_cube(tmp_path / "p.cube", periodic=True).values)
    usda = write(tmp_path, path="p.cube", field="uniform bool vrwarp:field:periodic = false")
    assert vr.load_usd(usda)[0].volume.shape == indexed().shape


def test_fcc_chgcar_with_skewed_affine_and_periodic(tmp_path):
    fcc = np.array([[0.0, 2.7, 2.7], [2.7, 0.0, 2.7], [2.7, 2.7, 0.0]])
    (tmp_path / "Si.CHGCAR").write_text(chgcar_text([indexed()], fcc))
    with pytest.raises(vr.SceneFileError, match=r'not orthogonal.*vrwarp:field:skewed = "affine"'):
        vr.load_usd(write(tmp_path, path="Si.CHGCAR"))
    usda = write(tmp_path, path="Si.CHGCAR",
                 field='uniform token vrwarp:field:skewed = "affine"\n        uniform bool vrwarp:field:periodic = 1')
    scene, _ = vr.load_usd(usda)
    direct = read_chgcar(tmp_path / "Si.CHGCAR", skewed="affine", periodic=True)
    np.testing.assert_array_equal(scene.volume.values, direct.values)
    assert scene.volume.shape == (4, 5, 6)


def test_cell_attributes_on_a_bare_array_warn(tmp_path):
    got = messages(write(tmp_path, field="uniform bool vrwarp:field:periodic = true"))
    assert got == [f"{tmp_path / 'scene.usda'}: /Vol/density.vrwarp:field:periodic is ignored: it applies to cube "
                   f"and CHGCAR files, not npy"]


# ----------------------------------------------------------------------------- lights

DOME = 'def DomeLight "Dome"\n{{\n    float inputs:intensity = {}\n}}\n'
SUN = 'def DistantLight "Sun{}"\n{{\n    {}\n    bool inputs:normalize = true\n}}\n'


def test_unauthored_distant_light_intensity_warns_with_the_value_used(tmp_path):
    got = messages(write(tmp_path, lights=SUN.format("", "")))
    assert len(got) == 1 and "/Sun.inputs:intensity is not authored: UsdLux's fallback for a DistantLight, " \
                              "50000, is used" in got[0] and "blown out" in got[0], got
    with pytest.warns(UsdSceneWarning):
        assert vr.load_usd(tmp_path / "scene.usda")[0].lights[0].intensity == 50000.0  # the image is unchanged


def test_a_light_far_outside_the_others_warns(tmp_path):
    lights = (DOME.format(0.3) + SUN.format("A", "float inputs:intensity = 1") +
              SUN.format("B", "float inputs:intensity = 0.5") + SUN.format("C", "float inputs:intensity = 500"))
    got = messages(write(tmp_path, lights=lights))
    assert len(got) == 1 and got[0].split(": ")[1] == "/SunC" and "times the median E" in got[0], got
    assert "E = color x intensity = 500" in got[0]


def test_balanced_lights_and_point_light_falloff_do_not_warn(tmp_path):
    point = ('def SphereLight "Bulb"\n{\n    float inputs:intensity = 100\n    bool inputs:normalize = true\n'
             '    double3 xformOp:translate = (1, 2, 10)\n    uniform token[] xformOpOrder = ["xformOp:translate"]\n}\n')
    lights = DOME.format(0.3) + SUN.format("A", "float inputs:intensity = 1") + point
    assert messages(write(tmp_path, lights=lights)) == []
