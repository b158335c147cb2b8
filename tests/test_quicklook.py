"""``vrwarp render DATAFILE`` / ``vrwarp info DATAFILE``: a first picture of every format the readers
take, with no options: the object framed (inside the frame, filling a good part of it), neither empty
nor blown out (issue 16)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_cli import run
from test_readers import chgcar_text, cube_text, file_order, vtk_file

from vrwarp.io.frames import frame_complete, read_image

N = (20, 24, 28)
FILL_MIN = 0.15  # the object covers at least this much of the frame at the defaults (a blob in a box)


def blob(shape=N):
    axes = [np.linspace(-1, 1, n) for n in shape]
    x, y, z = np.meshgrid(*axes, indexing="ij")
    return np.exp(-3.0 * (x * x + 1.3 * y * y + 0.8 * z * z))


def _files(folder):
    v = blob()
    out = {}
    np.save(folder / "a.npy", v.astype(np.float32))
    out["npy"] = folder / "a.npy"
    np.savez(folder / "b.npz", density=v)
    out["npz"] = folder / "b.npz"
    (folder / "c.cube").write_text(cube_text(v))
    out["cube"] = folder / "c.cube"
    (folder / "d.vtk").write_bytes(vtk_file("STRUCTURED_POINTS", N, spacing=(0.5, 0.5, 0.5),
                                            point_arrays=[("SCALARS", "rho", "float", file_order(v), None)]))
    out["vtk"] = folder / "d.vtk"
    (folder / "e.raw").write_bytes(np.ascontiguousarray(v.astype("<f4")).tobytes())
    (folder / "e.json").write_text(json.dumps({"dims": list(N), "dtype": "float32", "spacing": [1, 1, 2]}))
    out["raw+json"] = folder / "e.json"
    (folder / "CHGCAR").write_text(chgcar_text([v], np.diag([4.0, 5.0, 6.0]), augmentation=False))
    out["chgcar"] = folder / "CHGCAR"
    return out


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    return _files(tmp_path_factory.mktemp("data"))


@pytest.mark.parametrize("kind", ["npy", "npz", "cube", "vtk", "raw+json", "chgcar"])
def test_quick_look_of_every_format(files, kind, tmp_path):
    out = tmp_path / f"{kind}.png"
    res = run(["render", str(files[kind]), "-o", str(out), "--width", "96"])
    assert res.returncode == 0, res.stderr
    assert frame_complete(out, 96, 96)
    px, _ = read_image(out)
    alpha = px[..., 3].astype(float) / 255
    assert alpha.mean() >= FILL_MIN, f"{kind}: the object fills {alpha.mean():.0%} of the frame"
    border = np.concatenate([alpha[0], alpha[-1], alpha[:, 0], alpha[:, -1]])
    assert border.max() < 0.05, f"{kind}: the object touches the border"
    rgb = px[..., :3]
    assert (rgb >= 250).any(axis=-1).mean() < 0.05, f"{kind}: blown out"
    assert rgb.max() > 60, f"{kind}: too dark"


def test_quick_look_defaults_to_a_png_named_after_the_file(files, tmp_path):
    res = run(["render", str(files["npy"]), "--width", "32", "--colormap", "inferno", "--opacity", "sigmoid",
               "--view", "z", "--projection", "orthographic", "--unshaded"], cwd=tmp_path)
    assert res.returncode == 0 and "inferno" in res.stdout, res.stderr
    assert frame_complete(tmp_path / "a.png", 32, 32)


def test_quick_look_bad_options_exit_2(files, tmp_path):
    res = run(["render", str(files["npy"]), "--colormap", "no-such-map", "-o", str(tmp_path / "x.png")])
    assert res.returncode == 2 and "no-such-map" in res.stderr
    res = run(["render", str(files["npy"]), "--range", "1", "-o", str(tmp_path / "x.png")])
    assert res.returncode == 2 and "--range" in res.stderr
    res = run(["render", str(files["npy"]), "--frames", "1-2"])
    assert res.returncode == 2 and "data file renders one still" in res.stderr


def test_info_of_a_data_file(files):
    res = run(["info", str(files["cube"])])
    assert res.returncode == 0, res.stderr
    assert "(nx, ny, nz) = (20, 24, 28)" in res.stdout and "percentiles" in res.stdout
    assert "samples per voxel spacing" in res.stdout and "vrwarp render" in res.stdout


def test_save_usd_is_the_way_into_usd(files, tmp_path):
    """The quick look's scene written as USD renders the same picture from the USD file."""
    import vrwarp as vr

    usd = tmp_path / "look.usda"
    res = run(["render", str(files["cube"]), "-o", str(tmp_path / "q.exr"), "--width", "48",
               "--save-usd", str(usd)])
    assert res.returncode == 0, res.stderr
    assert "look.usda" in res.stdout and (tmp_path / "look.npy").is_file()
    res = run(["render", str(usd), "-o", str(tmp_path / "u.####.exr")])
    assert res.returncode == 0 and "warning" not in res.stderr, res.stderr
    quick, _ = read_image(tmp_path / "q.exr")
    again, _ = read_image(tmp_path / "u.0001.exr")
    # the same scene up to USD's float32 attributes (knots, colours, apertures), then EXR half floats
    np.testing.assert_allclose(again.astype(np.float64), quick.astype(np.float64), atol=4e-3)
    scene, settings = vr.load_usd(usd)
    assert (settings.width, settings.height) == (48, 48) and len(scene.lights) == 2
