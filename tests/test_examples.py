"""Every example runs at a tiny size in its own process and writes what it says."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from vrwarp.io.frames import read_image

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def run_example(name, *args):
    env = dict(os.environ)
    env.pop("PXR_WORK_THREAD_LIMIT", None)
    res = subprocess.run([sys.executable, str(EXAMPLES / name), *args], capture_output=True, text=True,
                         cwd=ROOT, env=env, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    return res


def test_orbit_animation(tmp_path):
    run_example("orbit_animation.py", "--width", "32", "--height", "24", "--frames", "1-2", "--samples-per-ray", "16",
                "--out", str(tmp_path / "o.####.png"))
    a, _ = read_image(tmp_path / "o.0001.png")
    b, _ = read_image(tmp_path / "o.0002.png")
    assert a.shape == (24, 32, 4) and a[..., 3].max() > 0
    assert not np.array_equal(a, b)  # the camera moved


def test_author_usd_scene(tmp_path):
    run_example("author_usd_scene.py", "--width", "32", "--height", "24", "--frames", "1-2", "--out", str(tmp_path))
    assert (tmp_path / "torus.usda").is_file() and (tmp_path / "torus.npy").is_file()
    a, _ = read_image(tmp_path / "torus.0002.png")
    assert a.shape == (24, 32, 4) and a[..., 3].max() > 0
    # the authored file is a valid vrwarp scene for the command line too
    env = dict(os.environ)
    env.pop("PXR_WORK_THREAD_LIMIT", None)
    info = subprocess.run([sys.executable, "-m", "vrwarp", "info", str(tmp_path / "torus.usda")], capture_output=True,
                          text=True, env=env, timeout=120)
    assert info.returncode == 0 and info.stderr == "", info.stderr
    assert "(nx, ny, nz) = (48, 40, 32)" in info.stdout


def test_render_silicon_example(tmp_path):
    run_example("render_silicon.py", "--width", "32", "--height", "24", "--samples-per-ray", "16",
                "--out", str(tmp_path / "s.png"))
    assert read_image(tmp_path / "s.png")[0].shape == (24, 32, 4)


def test_sparse_plume(tmp_path):
    """A NanoVDB plume in a 128^3 domain (the example's 1024^3 at a test's size), rendered in place."""
    res = run_example("sparse_plume.py", "--domain", "128", "--frames", "1-2", "--width", "32", "--height", "32",
                      "--samples-per-ray", "48", "--out", str(tmp_path / "p.####.png"))
    assert "active voxels" in res.stdout
    a, _ = read_image(tmp_path / "p.0002.png")
    assert a.shape == (32, 32, 4) and a[..., 3].max() > 0
