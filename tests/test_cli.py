"""The ``vrwarp`` command end to end at 32x24: files and names, --resume, exit codes and messages."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from files import killed_run_temp, listing  # tests/files.py

from vrwarp import cli, jobs
from vrwarp.errors import InputError
from vrwarp.io.frames import image_size, read_image

ROOT = Path(__file__).resolve().parents[1]

SCENE = """#usda 1.0
(
    startTimeCode = 1
    endTimeCode = 3
    timeCodesPerSecond = 24
    upAxis = "Y"
    renderSettingsPrimPath = "/Render/Settings"
)

def Xform "World"
{
    def Xform "Rig"
    {
        float xformOp:rotateY.timeSamples = { 1: 0, 3: 60 }
        uniform token[] xformOpOrder = ["xformOp:rotateY"]
        def Camera "Cam"
        {
            float focalLength = 50
            float horizontalAperture = 24
            float verticalAperture = 18
            float2 clippingRange = (1, 100)
            double3 xformOp:translate = (0, 0, 30)
            uniform token[] xformOpOrder = ["xformOp:translate"]
        }
    }
    def DomeLight "Ambient"
    {
        float inputs:intensity = 0.5
    }
    def DistantLight "Key"
    {
        float inputs:intensity = 1
        bool inputs:normalize = true
        float3 xformOp:rotateXYZ = (-30, 20, 0)
        uniform token[] xformOpOrder = ["xformOp:rotateXYZ"]
    }
    def Volume "Blob" (
        prepend apiSchemas = ["VrwarpVolumeRenderAPI"]
    )
    {
        rel field:density = </World/Blob/density>
        float[] vrwarp:transfer:colorPositions = [0, 0.5, 1]
        color3f[] vrwarp:transfer:colors = [(0.1, 0.2, 0.8), (0.9, 0.7, 0.2), (1, 0.2, 0.1)]
        float[] vrwarp:transfer:opacityPositions = [0, 1]
        float[] vrwarp:transfer:opacities.timeSamples = { 1: [0, 0.3], 3: [0, 0.6] }
        float vrwarp:shading:ks = 0.3
        def VrwarpArrayFieldAsset "density"
        {
            asset filePath = @blob.npy@
            int3 vrwarp:dimensions = (8, 9, 10)
            double3 vrwarp:grid:origin = (-3.5, -4, -4.5)
        }
    }
}

def Scope "Render"
{
    def RenderSettings "Settings" (
        prepend apiSchemas = ["VrwarpRenderSettingsAPI"]
    )
    {
        rel camera = </World/Rig/Cam>
        uniform int2 resolution = (32, 24)
        int vrwarp:render:samplesPerRay = 24
        rel products = </Render/Settings/Beauty>
        def RenderProduct "Beauty"
        {
            token productName = "blob.exr"
        }
    }
}
"""


def blob(shape=(8, 9, 10)):
    axes = [np.linspace(-1, 1, n) for n in shape]
    x, y, z = np.meshgrid(*axes, indexing="ij")
    return np.exp(-2.0 * (x * x + 1.5 * y * y + 0.7 * z * z)).astype(np.float32)


def write_scene(folder: Path, text: str = SCENE, data=None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    np.save(folder / "blob.npy", blob() if data is None else data)
    path = folder / "blob.usda"
    path.write_text(text)
    return path


def clean_env():
    env = dict(os.environ)
    env.pop("PXR_WORK_THREAD_LIMIT", None)  # USD prints a banner to stderr when it is set
    return env


def run(args, cwd=None):
    """The command as a user runs it: a new process."""
    return subprocess.run([sys.executable, "-m", "vrwarp", *args], capture_output=True, text=True,
                          cwd=cwd or ROOT, env=clean_env(), timeout=300)


@pytest.fixture
def scene(tmp_path):
    return write_scene(tmp_path / "scene")


# ----------------------------------------------------------------------------- helpers


@pytest.mark.parametrize("text, frames", [
    ("1-4", [1, 2, 3, 4]), ("5", [5]), ("1,3,7-9", [1, 3, 7, 8, 9]), ("1-9x4", [1, 5, 9]), ("2,2,1", [2, 1]),
])
def test_parse_frames(text, frames):
    assert jobs.parse_frames(text) == frames


@pytest.mark.parametrize("text", ["4-1", "a", "1-3x0", "", "1..3"])
def test_parse_frames_rejects(text):
    with pytest.raises(InputError, match="--frames"):
        jobs.parse_frames(text)


def test_importing_the_cli_is_cheap():
    code = ("import sys, vrwarp.cli; heavy = [m for m in ('pxr', 'warp', 'OpenImageIO', 'tqdm') if m in sys.modules];"
            "print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=clean_env(), timeout=60)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


# ----------------------------------------------------------------------------- render


def test_render_default_names_from_the_product(scene, tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main(["render", str(scene), "-o", f"{out}/"]) == 0
    names = listing(out)
    assert names == ["blob.0001.exr", "blob.0002.exr", "blob.0003.exr"]
    px, attrs = read_image(out / "blob.0002.exr")
    assert px.shape == (24, 32, 4) and px.dtype == np.float16
    assert attrs["vrwarp:frame"] == 2 and attrs["vrwarp:scene"] == str(scene.resolve())
    assert attrs["vrwarp:settings:samples_per_ray"] == 24 and attrs["vrwarp:render_time"] > 0
    assert float(px[..., 3].max()) > 0.1  # the blob is in view
    text = capsys.readouterr().out
    assert "3 frames rendered" in text and "ms/frame" in text and "samples/s" in text


def test_render_patterns_formats_and_frame_lists(scene, tmp_path, capsys):
    assert cli.main(["render", str(scene), "--frames", "1,3", "-o", str(tmp_path / "a" / "f_%04d.png"),
                     "--width", "16", "-q"]) == 0
    assert listing(tmp_path / "a") == ["f_0001.png", "f_0003.png"]
    px, _ = read_image(tmp_path / "a" / "f_0003.png")
    assert px.shape == (12, 16, 4) and px.dtype == np.uint8  # --width alone keeps the aspect
    assert cli.main(["render", str(scene), "--frames", "2", "-o", str(tmp_path / "b" / "g.####"),
                     "--format", "jpeg", "--height", "12", "--samples-per-ray", "8", "-q"]) == 0
    assert listing(tmp_path / "b") == ["g.0002.jpg"]
    assert cli.main(["render", str(scene), "--frames", "2", "-o", str(tmp_path / "c" / "still.tif"), "-q"]) == 0
    assert image_size(tmp_path / "c" / "still.tif") == (32, 24)  # one frame, no token: the name as given
    assert capsys.readouterr().out == ""  # --quiet


def test_render_matches_the_api(scene, tmp_path):
    import vrwarp as vr

    assert cli.main(["render", str(scene), "--frames", "2", "-o", str(tmp_path / "f.####.exr"), "-q",
                     "--precision", "float64"]) == 0
    s, settings = vr.load_usd(scene, 2)
    import dataclasses

    want = vr.render(s, dataclasses.replace(settings, precision="float64"))
    px, attrs = read_image(tmp_path / "f.0002.exr")
    np.testing.assert_array_equal(px, want.astype(np.float16))
    assert attrs["vrwarp:settings:precision"] == "float64"


def test_resume_renders_only_what_is_missing(scene, tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main(["render", str(scene), "-o", str(out / "f.####.exr"), "-q"]) == 0
    (out / "f.0002.exr").unlink()
    stale = killed_run_temp(out / "f.0002.exr")
    stale.write_bytes(b"half a frame from a killed run")
    first = (out / "f.0001.exr").stat().st_mtime_ns
    assert cli.main(["render", str(scene), "-o", str(out / "f.####.exr"), "--resume"]) == 0
    text = capsys.readouterr().out
    assert "1 frame rendered, 2 skipped" in text
    assert (out / "f.0001.exr").stat().st_mtime_ns == first
    assert image_size(out / "f.0002.exr") == (32, 24)
    assert not stale.exists()
    # a frame of another size is not "complete" for this render
    assert cli.main(["render", str(scene), "-o", str(out / "f.####.exr"), "--resume", "--width", "16"]) == 0
    assert "3 frames rendered" in capsys.readouterr().out


def test_resume_after_a_killed_run(tmp_path):
    scene = write_scene(tmp_path / "scene", SCENE.replace("(8, 9, 10)", "(32, 36, 40)"), data=np.tile(blob(), (4, 4, 4)))
    out = tmp_path / "out"
    args = ["render", str(scene), "--frames", "1-3", "-o", str(out / "f.####.exr"), "--width", "160",
            "--samples-per-ray", "400", "-q"]
    proc = subprocess.Popen([sys.executable, "-m", "vrwarp", *args], cwd=ROOT, env=clean_env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if out.is_dir() and any(p.name.startswith("f.") for p in out.iterdir()):
            break
        time.sleep(0.005)
    if proc.poll() is None:
        proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    done = sorted(p.name for p in out.iterdir() if p.name.startswith("f.")) if out.is_dir() else []
    for name in done:  # whatever was written under a final name is complete
        assert image_size(out / name) == (160, 120)
    res = run(args[:-1] + ["--resume"])
    assert res.returncode == 0, res.stderr
    missing = 3 - len(done)
    assert (f"{missing} frame{'s' if missing != 1 else ''} rendered" in res.stdout), res.stdout
    assert listing(out) == ["f.0001.exr", "f.0002.exr", "f.0003.exr"]


# ----------------------------------------------------------------------------- errors and exit codes


BREAKAGES = {
    "missing data file": (lambda t: t.replace("@blob.npy@", "@nothere.npy@"),
                          r"/World/Blob/density.filePath: data file 'nothere.npy' not found"),
    "wrong dimensions": (lambda t: t.replace("(8, 9, 10)", "(10, 9, 8)"),
                         r"/World/Blob/density.vrwarp:dimensions: is (10, 9, 8)"),
    "unsorted knots": (lambda t: t.replace("[0, 0.5, 1]", "[0, 1, 0.5]"),
                       r"/World/Blob.vrwarp:transfer:colorPositions: knot positions must be strictly increasing"),
    "no volume": (lambda t: t.replace('def Volume "Blob"', 'def Xform "Blob"'), "no volume"),
    "non-finite data": (None, r"/World/Blob/density.filePath: data file 'blob.npy': 1 non-finite value(s)"),
}


@pytest.mark.parametrize("name", list(BREAKAGES))
def test_bad_scenes_exit_2_with_one_line(tmp_path, capsys, name):
    edit, message = BREAKAGES[name]
    data = None
    if edit is None:
        data = blob()
        data[2, 3, 4] = np.nan
    scene = write_scene(tmp_path / "s", SCENE if edit is None else edit(SCENE), data)
    assert cli.main(["render", str(scene), "-o", str(tmp_path / "f.####.exr")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("vrwarp: error: ") and message in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not any(tmp_path.glob("f.*"))


def test_bad_scene_in_a_real_process_has_no_traceback(tmp_path):
    scene = write_scene(tmp_path / "s", BREAKAGES["unsorted knots"][0](SCENE))
    res = run(["render", str(scene)], cwd=tmp_path)
    assert res.returncode == 2
    assert "Traceback" not in res.stderr and "vrwarp: error:" in res.stderr
    res = run(["info", str(tmp_path / "nothere.usda")])
    assert res.returncode == 2 and "scene file not found" in res.stderr


@pytest.mark.parametrize("args, message", [
    (["--frames", "3-1"], "runs backwards"),
    (["--frames", "7"], "outside the scene's frame range 1-3"),
    (["-o", "x.bmp"], "cannot tell the image format"),
    (["-o", "x.png", "--format", "exr"], "names a .png file but --format is exr"),
])
def test_bad_arguments_exit_2(scene, tmp_path, capsys, args, message):
    args = [str(tmp_path / a) if a.startswith("x.") else a for a in args]
    assert cli.main(["render", str(scene), *args]) == 2
    assert message in capsys.readouterr().err


def test_argparse_errors_exit_2(scene, capsys):
    assert cli.main(["render", str(scene), "--format", "bmp"]) == 2
    assert cli.main(["render", str(scene), "--width", "0"]) == 2
    assert cli.main([]) == 2
    assert cli.main(["--version"]) == 0


def test_render_failure_exits_1(scene, tmp_path, capsys, monkeypatch):
    from vrwarp.renderer import Renderer

    def boom(*args, **kwargs):
        raise RuntimeError("device lost")

    monkeypatch.setattr(Renderer, "render", boom)
    assert cli.main(["render", str(scene), "-o", str(tmp_path / "f.####.exr")]) == 1
    err = capsys.readouterr().err
    assert "vrwarp: render failed: frame 1: RuntimeError: device lost" in err
    assert not any(tmp_path.glob("f.*"))


def test_movie_without_pyav_is_a_clear_error(scene, tmp_path, capsys, monkeypatch):
    import vrwarp.io.movie as movie_module

    monkeypatch.setattr(movie_module, "movie_available", lambda: False)
    assert cli.main(["render", str(scene), "-o", str(tmp_path / "f.####.exr"), "--movie",
                     str(tmp_path / "m.mp4")]) == 2
    assert "--movie needs PyAV" in capsys.readouterr().err


def test_movie_with_pyav(scene, tmp_path):
    pytest.importorskip("av")
    movie = tmp_path / "m.mp4"
    assert cli.main(["render", str(scene), "-o", str(tmp_path / "f.####.png"), "--movie", str(movie), "-q",
                     "--width", "33"]) == 0
    import av

    with av.open(str(movie)) as c:
        frames = [f for f in c.decode(video=0)]
    assert len(frames) == 3 and (frames[0].width, frames[0].height) == (34, 26)  # odd sizes padded


# ----------------------------------------------------------------------------- info


def test_info_describes_the_scene(scene, capsys):
    assert cli.main(["info", str(scene)]) == 0
    text = capsys.readouterr().out
    for needle in ("frames      1-3 (3 frames at 24 per second)", "/World/Rig/Cam: perspective",
                   "(nx, ny, nz) = (8, 9, 10)", "uniform: origin (-3.5, -4, -4.5)", "blob.npy",
                   "transfer    interpolation linear", "material    shading on", "/World/Ambient: ambient",
                   "/World/Key: directional", "animated    ", "/World/Rig.xformOp:rotateY",
                   "effects     ", "32x24", "24 samples per ray",
                   # float32 value 4 + (gradient, value) 16 + value range 8 + visibility 1
                   "memory      29 bytes a node on the device (0.0209 MB for 8 x 9 x 10 nodes"):
        assert needle in text, (needle, text)


def test_info_of_the_shipped_scene_prints_no_warnings():
    res = run(["info", str(ROOT / "scenes" / "silicon.usda")])
    assert res.returncode == 0 and res.stderr == "", res.stderr
    assert "frames      1-48" in res.stdout and "spot at" in res.stdout


def test_literal_output_name_gets_frame_numbers_for_several_frames(scene, tmp_path):
    assert cli.main(["render", str(scene), "--frames", "1-2", "-o", str(tmp_path / "clip.exr"), "-q"]) == 0
    assert sorted(p.name for p in tmp_path.glob("clip*")) == ["clip.0001.exr", "clip.0002.exr"]


def test_ignored_scene_content_warns_once_on_stderr(tmp_path, capsys):
    text = SCENE.replace('def DomeLight "Ambient"', 'def RectLight "Panel" { }\n    def DomeLight "Ambient"')
    scene = write_scene(tmp_path / "s", text)
    assert cli.main(["render", str(scene), "-o", str(tmp_path / "f.####.exr")]) == 0
    err = capsys.readouterr().err
    assert err.count("vrwarp: warning: ") == 1 and "/World/Panel: RectLight lights are not supported" in err


def test_flag_typos_get_the_nearest_flag(scene, capsys):
    assert cli.main(["render", str(scene), "--sampels-per-ray", "4"]) == 2
    assert "did you mean --samples-per-ray?" in capsys.readouterr().err
    assert cli.main(["info", str(scene), "--frmae", "2"]) == 2
    assert "did you mean --frame?" in capsys.readouterr().err


def test_opaque_pngs(scene, tmp_path):
    assert cli.main(["render", str(scene), "--frames", "1", "-o", str(tmp_path / "f.####.png"), "-q",
                     "--opaque"]) == 0
    px, _ = read_image(tmp_path / "f.0001.png")
    assert np.all(px[..., 3] == 255) and px[0, 0, :3].max() == 0  # over black, where nothing was in front


def test_a_stage_without_a_camera_gets_a_framed_default_and_a_warning(tmp_path):
    text = SCENE.replace('def Camera "Cam"', 'def Xform "Cam"').replace("rel camera = </World/Rig/Cam>", "")
    scene = write_scene(tmp_path / "s", text)
    res = run(["render", str(scene), "--frames", "1", "-o", str(tmp_path / "f.####.png")])
    assert res.returncode == 0, res.stderr
    assert "warning: " in res.stderr and "no camera" in res.stderr and "frames the volume" in res.stderr
    px, _ = read_image(tmp_path / "f.0001.png")
    alpha = px[..., 3]
    assert alpha.max() > 50 and max(alpha[0].max(), alpha[-1].max(), alpha[:, 0].max(), alpha[:, -1].max()) < 13


def test_info_says_how_many_samples_per_voxel(scene, capsys):
    assert cli.main(["info", str(scene)]) == 0
    line = [l for l in capsys.readouterr().out.splitlines() if l.startswith("sampling")][0]
    assert "24 planes" in line and "samples per voxel spacing" in line


def test_approximations_from_the_command_line_are_recorded_and_summarised(scene, tmp_path):
    """--transfer-table / --gradient-storage reach the settings, the summary says so, the frame records it."""
    out = tmp_path / "out"
    r = run(["render", str(scene), "--frames", "1", "--width", "24", "--height", "18", "--samples-per-ray", "12",
             "--transfer-table", "256", "--gradient-storage", "float16", "-o", f"{out}/"])
    assert r.returncode == 0, r.stderr
    assert "approximations: gradient_storage=float16, transfer_table=256" in r.stdout
    _px, attrs = read_image(next(out.glob("*.exr")))
    assert attrs["vrwarp:settings:approximations"] == "transfer_table=256, gradient_storage=float16"
    assert attrs["vrwarp:variant"].endswith("-tt-g16")
    bad = run(["render", str(scene), "--frames", "1", "--precision", "float64", "--transfer-table", "256",
               "-o", f"{out}/"])
    assert bad.returncode != 0 and "--transfer-table" in bad.stderr + bad.stdout
