"""examples/insitu_smoke.py: the Warp smoke solver is plausible, and the example renders ONE Volume in place."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from files import listing  # tests/files.py

import vrwarp as vr
from vrwarp.io.frames import read_image

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def smoke():
    spec = importlib.util.spec_from_file_location("insitu_smoke", ROOT / "examples" / "insitu_smoke.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_main_tiny_renders_one_volume_in_place(smoke, tmp_path, monkeypatch, capsys):
    seen = []
    real = vr.render

    def spy(scene, settings=None, stats=None, **kw):
        seen.append((scene.volume, scene.volume.version, scene.volume.values, scene.camera.basis()[0]))
        return real(scene, settings, stats, **kw)

    monkeypatch.setattr(vr, "render", spy)
    rc = smoke.main(["--size", "16", "--steps", "4", "--every", "2", "--width", "24", "--height", "16",
                     "--out", str(tmp_path / "s.####.png")])
    assert rc == 0
    assert listing(tmp_path) == ["s.0001.png", "s.0002.png"]
    img, attrs = read_image(tmp_path / "s.0002.png")
    assert img.shape == (16, 24, 4) and img[..., 3].max() > 0  # the plume is visible
    assert attrs["vrwarp:step"] == "4"
    # one Volume object over one Warp array, declared updated before each render
    assert len(seen) == 2
    (v1, ver1, a1, eye1), (v2, ver2, a2, eye2) = seen
    assert v1 is v2 and a1 is a2 and type(a1).__module__.startswith("warp")
    assert ver2 == ver1 + 1 >= 2
    assert not np.allclose(eye1, eye2)  # the camera orbits
    out = capsys.readouterr().out
    lines = [ln.split() for ln in out.splitlines() if ln.strip()[:1].isdigit() and len(ln.split()) == 7]
    assert [(int(r[0]), int(r[1])) for r in lines] == [(1, 2), (2, 4)]
    assert all(float(r[3]) > 0 and float(r[4]) > 0 for r in lines)  # sim and render seconds
    assert "2 frames" in out and "simulation" in out and "rendering" in out


def test_smoke_rises_stays_bounded_and_nearly_divergence_free(smoke, wp):
    sim = smoke.SmokeSim(16, jacobi_iterations=30)
    ys = np.arange(16)
    heights, tops = [], []
    for _ in range(16):
        sim.step()
        d = sim.density.numpy()
        heights.append(float((d.sum(axis=(0, 2)) * ys).sum() / d.sum()))  # centre of mass
        tops.append(int(np.nonzero(d.max(axis=(0, 2)) > 0.05)[0].max()))  # top of the plume
    d = sim.density.numpy()
    assert np.isfinite(d).all() and d.min() >= 0.0 and d.max() <= 1.0 + 1e-6
    assert heights[-1] > heights[0] + 0.8 and tops[-1] >= tops[0] + 2  # the warm smoke rises
    assert all(b >= a for a, b in zip(tops, tops[1:]))
    v = sim.velocity.numpy()
    assert np.isfinite(v).all()
    assert np.abs(v[[0, -1]]).max() == 0 and np.abs(v[:, [0, -1]]).max() == 0  # closed walls
    # the projection removes most of the divergence the forces create
    def mean_divergence(iterations):
        sim = smoke.SmokeSim(16, jacobi_iterations=iterations)
        for _ in range(16):
            sim.step()
        div = wp.zeros((16, 16, 16), dtype=float, device="cpu")
        wp.launch(smoke.divergence, dim=(16, 16, 16), inputs=[sim.velocity, 0.5 / sim.h, div], device="cpu")
        return float(np.abs(div.numpy()[2:-2, 2:-2, 2:-2]).mean())

    assert mean_divergence(30) < 0.05 * mean_divergence(0)
