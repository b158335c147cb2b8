"""The per-frame error estimate (vrwarp/estimate.py, docs/accuracy.md "The per-frame estimate"):
its arithmetic on synthetic error fields with known answers, its honesty against converged renders
of six scenes, the stats it adds to a render, and the CLI's --error-estimate and --target-psnr."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import vrwarp as vr
from vrwarp import estimate as est
from vrwarp import scene as vs
from vrwarp import settings as vsettings
from vrwarp.errors import InputError
from vrwarp.metrics import psnr
from vrwarp.studies.scenes import effect_scenes, marschner_lobb_scene, silicon_scene

HONESTY_DB = 3.0  # the bound: estimated PSNR within +-3 dB of the true one
TRUTH_FACTOR = 16  # the truth: float64 at 16 x N samples per ray


# ----------------------------------------------------------------------------- (a) the arithmetic


def _orthonormal(count: int, shape=(6, 5, 4), seed: int = 0) -> list[np.ndarray]:
    """``count`` mutually orthogonal fields of unit RMS (QR of random columns)."""
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(int(np.prod(shape)), count)))
    return [q[:, i].reshape(shape) * math.sqrt(q.shape[0]) for i in range(count)]


def _levels_images(sigma_n: float, order: float, rho: float, at: int):
    """Three images whose errors have RMS sigma_n at level ``at`` (halving 2^-p per doubling) and
    correlation rho between neighbouring levels (rho^2 two apart): the estimate's model, exactly."""
    u0, u1, u2, base = _orthonormal(4)
    x0 = u0
    x1 = rho * x0 + math.sqrt(1 - rho * rho) * u1
    x2 = rho * x1 + math.sqrt(1 - rho * rho) * u2
    sigmas = [sigma_n * 2.0 ** (-order * (k - at)) for k in range(3)]
    return [0.5 + 0.1 * base + s * x for s, x in zip(sigmas, (x0, x1, x2))]


@pytest.mark.parametrize("order", [0.7, 1.0, 2.0, 3.5])
@pytest.mark.parametrize("rho", [1.0, 0.6, 0.0, -0.4])
@pytest.mark.parametrize("at", [0, 1])
def test_richardson_recovers_a_known_power_law(order, rho, at):
    fit = est.richardson(_levels_images(0.01, order, rho, at), at)
    assert fit["order"] == pytest.approx(order, rel=1e-9)
    assert fit["correlation"] == pytest.approx(rho, abs=1e-7)
    assert fit["rms"] == pytest.approx(0.01, rel=1e-7)
    assert fit["psnr_db"] == pytest.approx(40.0, abs=1e-6) and fit["note"] == ""


def test_plain_richardson_is_the_smooth_case():
    """rho = 1 (the error of N is that of 2N scaled): rms(d2) / (1 - 2^-p), the textbook formula."""
    c = _orthonormal(1)[0] * 0.3
    images = [0.2 + c * n ** -1.5 for n in (12, 24, 48)]
    fit = est.richardson(images, 1)
    d2 = np.sqrt(np.mean((images[1] - images[2]) ** 2))
    assert fit["rms"] == pytest.approx(d2 / (1 - 2 ** -1.5), rel=1e-9)
    assert fit["rms"] == pytest.approx(0.3 * 24 ** -1.5, rel=1e-9)


def test_zero_error_and_clamped_orders():
    a = np.full((4, 4, 4), 0.25)
    assert est.richardson([a, a, a], 1)["psnr_db"] == math.inf
    b = a + 0.01
    assert est.richardson([b, a, a], 1)["psnr_db"] == math.inf  # d2 == 0: N is converged
    assert est.richardson([b, a, a], 0)["order"] == est.ORDER_RANGE[1]  # N = 1: the error from d1
    steep = est.richardson([a + 1.0, a + 2 ** -10, a], 1)
    assert steep["order"] == est.ORDER_RANGE[1] and "clamped" in steep["note"]
    flat = est.richardson([a, a + 0.01, a + 0.02], 1)  # d1 == d2: not shrinking
    assert flat["order"] == est.ORDER_RANGE[0] and "clamped" in flat["note"]
    nan = est.richardson([a * np.nan, a, a], 1)
    assert nan["psnr_db"] is None and "non-finite" in nan["note"]


def test_levels_sizes_and_predictions():
    assert est.sample_levels(24) == ((12, 24, 48), 1)
    assert est.sample_levels(1) == ((1, 2, 4), 0)
    assert est.sample_levels(25) == ((25, 50, 100), 0)
    assert est.sample_levels(24, finer=True) == ((24, 48, 96), 0)
    assert est.reduced_size(48, 48) == (32, 32)
    assert est.reduced_size(1920, 1080) == (480, 270)
    assert est.reduced_size(400, 100) == (128, 32)
    assert est.reduced_size(20, 10) == (20, 10)
    # 8x the samples buy 3 doublings of 20 p log10 2 dB
    assert est.predict_samples(24, 30.0, 1.0, 30.0 + 3 * 20 * math.log10(2)) == 192
    assert est.predict_samples(24, 30.0, 2.0, 30.0 + 2 * 20 * math.log10(2)) == 48
    assert est.predict_samples(24, 50.0, 1.0, 50.0 - 2 * 20 * math.log10(2)) == 6  # above the target: fewer
    assert est.predict_samples(24, 30.0, 1.0, 29.0) == 22  # 21.4 rounded up to an even count
    assert est.predict_samples(24, 30.0, 0.5, 300.0) == est.MAX_TARGET_SAMPLES
    assert est.predict_samples(24, 200.0, 4.0, 10.0) == 1
    assert est.predict_samples(24, math.inf, None, 40.0) == 24


def test_compositing_candidates(monkeypatch):
    s = vr.RenderSettings()
    monkeypatch.setattr(vsettings, "COMPOSITING_MODES", ("physical", "paper"))
    assert est.compositing_candidates(s) == ("physical",)
    monkeypatch.setattr(vsettings, "COMPOSITING_MODES", ("physical", "paper", "preintegrated"))
    assert est.compositing_candidates(s) == ("physical", "preintegrated")
    assert est.compositing_candidates(s, explicit=True) == ("physical",)
    assert est.compositing_candidates(dataclasses.replace(s, compositing="paper")) == ("paper",)


def _fake_render(k_by_mode: dict):
    """A render whose image error against a fixed picture is k / n^p per mode, the same field each
    time (rho = 1): the estimate is exact, so the choice is known."""
    field = _orthonormal(1, shape=(32, 32, 4))[0]
    calls = []

    def render(scene, settings):
        k, p = k_by_mode[settings.compositing]
        calls.append((settings.compositing, settings.samples_per_ray))
        return 0.5 + field * k * settings.samples_per_ray ** -p

    return render, calls


def test_choose_samples_predicts_then_checks(monkeypatch):
    monkeypatch.setattr(vsettings, "COMPOSITING_MODES", ("physical", "paper"))  # one mode: the exact choice
    scene = silicon_scene()
    render, calls = _fake_render({"physical": (0.24, 1.0)})
    settings = vr.RenderSettings(width=40, height=40, samples_per_ray=6)
    choice = est.choose_samples(render, scene, settings, 39.9)
    # 0.24 / n reaches 39.9 dB at n = 23.7: 24 samples, 40 dB; tried at 6 (3, 6, 12) then at 24
    assert choice["samples_per_ray"] == 24 and choice["compositing"] == "physical" and choice["reached"]
    assert choice["psnr_estimate_db"] == pytest.approx(40.0, abs=1e-9)
    assert [n for _, n in calls] == [3, 6, 12, 12, 24, 48]
    monkeypatch.setattr(vsettings, "COMPOSITING_MODES", ("physical", "paper", "preintegrated"))
    render, _ = _fake_render({"physical": (0.24, 1.0), "preintegrated": (0.24, 2.0)})
    assert est.choose_samples(render, scene, settings, 39.9)["compositing"] == "preintegrated"
    assert est.choose_samples(render, scene, settings, 39.9, explicit_compositing=True)["compositing"] == "physical"


def test_choose_samples_caps_and_paper(monkeypatch):
    monkeypatch.setattr(vsettings, "COMPOSITING_MODES", ("physical", "paper"))
    scene = silicon_scene()
    render, _ = _fake_render({"physical": (0.24, 1.0)})
    settings = vr.RenderSettings(width=40, height=40, samples_per_ray=6)
    capped = est.choose_samples(render, scene, settings, 90.0, cap=64)
    assert capped["samples_per_ray"] == 64 and not capped["reached"] and "cap of 64" in capped["note"]
    paper = est.choose_samples(render, scene, dataclasses.replace(settings, compositing="paper"), 30.0)
    assert paper["samples_per_ray"] is None and "does not converge" in paper["note"]


# ----------------------------------------------------------------------------- (b) honesty


def _steep_scene() -> vs.Scene:
    """Silicon with a narrow opacity band: 0 except 1 over 5 % of the colour range."""
    base = silicon_scene()
    lo, hi = 0.0, 0.087
    centre, half = 0.05, 0.025 * (hi - lo)
    tf = vs.TransferFunction(color_positions=base.transfer.color_positions, colors=base.transfer.colors,
                             opacity_positions=[lo, centre - half - 1e-6, centre - half, centre + half,
                                                centre + half + 1e-6, hi],
                             opacities=[0, 0, 1, 1, 0, 0], unit_distance=1.0)
    return base.replace(transfer=tf)


def _rectilinear_scene() -> vs.Scene:
    """Silicon on a rectilinear grid (spacings 0.6-1.4, different per axis), seen in perspective."""
    base = silicon_scene()
    n = base.volume.shape[0]
    x = np.cumsum(np.r_[0.0, 0.6 + 0.8 * np.sin(np.linspace(0.0, 3.0, n - 1)) ** 2])
    x -= x.mean()
    volume = vs.Volume(np.asarray(base.volume.values), vs.RectilinearGrid(x, 0.9 * x, 1.1 * x))
    camera = vs.Camera.look_at((110.0, 80.0, 50.0), (0.0, 0.0, 0.0), projection="perspective", focal_length=35.0,
                               horizontal_aperture=20.955, vertical_aperture=20.955)
    return base.replace(volume=volume, camera=camera)


HONESTY_SCENES = {
    "silicon": silicon_scene,
    "marschner-lobb": marschner_lobb_scene,
    "all four lights": lambda: effect_scenes()["all four"],
    "unshaded": lambda: effect_scenes()["unshaded"],
    "steep band": _steep_scene,
    "rectilinear perspective": _rectilinear_scene,
}


@pytest.fixture(scope="module")
def honesty_scenes():
    return {name: make() for name, make in HONESTY_SCENES.items()}


# every scene in the default mode; pre-integrated (estimated from N, 2N, 4N) on two scenes that share a kernel
HONESTY_CASES = [(name, "physical") for name in sorted(HONESTY_SCENES)] + [
    ("silicon", "preintegrated"), ("steep band", "preintegrated")]


@pytest.mark.parametrize("planes", [24, 48])
@pytest.mark.parametrize("name, compositing", HONESTY_CASES)
def test_estimate_is_honest(honesty_scenes, name, compositing, planes):
    """Estimated PSNR at N within HONESTY_DB of the true PSNR against float64 at 16 N (48x48; float64
    throughout, one kernel variant per scene: float32 rounding is over 100 dB below these errors)."""
    if compositing not in vsettings.COMPOSITING_MODES:
        pytest.skip(f"this version has no {compositing} compositing")
    scene = honesty_scenes[name]
    settings = vr.RenderSettings(width=48, height=48, samples_per_ray=planes, precision="float64",
                                 compositing=compositing)
    stats: dict = {}
    image = vr.render(scene, settings, stats, error_estimate=True)
    truth = vr.render(scene, dataclasses.replace(settings, samples_per_ray=TRUTH_FACTOR * planes))
    true_db = psnr(image, truth)
    assert abs(stats["psnr_estimate_db"] - true_db) <= HONESTY_DB, (name, planes, stats, true_db)


# ----------------------------------------------------------------------------- (c) the render's stats


def test_render_stats_gain_the_estimate():
    scene = silicon_scene()
    stats: dict = {}
    vr.render(scene, vr.RenderSettings(width=40, height=40, samples_per_ray=24), stats, error_estimate=True)
    assert stats["psnr_estimate_samples"] == (12, 24, 48) and stats["planes"] == 24
    for key in ("psnr_estimate_db", "psnr_estimate_order", "psnr_estimate_seconds", "psnr_estimate_correlation"):
        assert math.isfinite(stats[key]), key
    assert 20.0 < stats["psnr_estimate_db"] < 60.0 and stats["psnr_estimate_seconds"] > 0
    assert stats["seconds"] > 0  # the frame's own time, apart from the estimate's
    odd = vr.estimate_error(scene, vr.RenderSettings(width=40, height=40, samples_per_ray=25))
    assert odd["psnr_estimate_samples"] == (25, 50, 100) and "odd" in odd["psnr_estimate_note"]
    with pytest.raises(InputError, match="needs a stats dict"):
        vr.render(scene, vr.RenderSettings(width=8, height=8), error_estimate=True)


def test_paper_compositing_has_no_estimate():
    out = vr.estimate_error(silicon_scene(), vr.RenderSettings(width=40, height=40, compositing="paper"))
    assert out["psnr_estimate_db"] is None and "does not converge" in out["psnr_estimate_note"]
    assert out["psnr_estimate_seconds"] == 0.0


# ----------------------------------------------------------------------------- (d) the command


@pytest.fixture
def usd_scene(tmp_path):
    from test_cli import write_scene  # tests/test_cli.py: a 32x24 USD scene, 3 frames, 24 samples per ray

    return write_scene(tmp_path / "scene")


def test_cli_error_estimate_writes_the_metadata(usd_scene, tmp_path, capsys):
    from vrwarp import cli
    from vrwarp.io.frames import read_image

    out = tmp_path / "out"
    assert cli.main(["render", str(usd_scene), "--frames", "1-2", "-o", f"{out}/f.####.exr", "--error-estimate"]) == 0
    text = capsys.readouterr().out
    assert "frame 1: estimated " in text and "frame 2: estimated " in text and "estimated PSNR" in text
    for f in (1, 2):
        _, attrs = read_image(out / f"f.{f:04d}.exr")
        assert 10.0 < attrs["vrwarp:psnr_estimate_db"] < 120.0
        assert attrs["vrwarp:psnr_estimate_seconds"] > 0 and attrs["vrwarp:render_time"] > 0
        assert attrs["vrwarp:psnr_estimate_samples"] == "[12, 24, 48]"


def test_cli_target_psnr_conflicts_with_samples(usd_scene, tmp_path, capsys):
    from vrwarp import cli

    for flag in (["--samples", "8"], ["--sampling-distance", "0.5"]):
        code = cli.main(["render", str(usd_scene), "-o", f"{tmp_path}/x.exr", "--target-psnr", "30", *flag])
        err = capsys.readouterr().err
        assert code == 2 and "--target-psnr picks the samples per ray itself" in err, err


def test_cli_target_psnr_prints_the_choice(usd_scene, tmp_path, capsys):
    from vrwarp import cli
    from vrwarp.io.frames import read_image

    out = tmp_path / "t.####.exr"
    # explicit physical: no pre-integrated variant to compile here (the default's candidates: tested above)
    assert cli.main(["render", str(usd_scene), "--frames", "1-2", "-o", str(out), "--target-psnr", "30",
                     "--compositing", "physical"]) == 0
    text = capsys.readouterr().out
    line = next(l for l in text.splitlines() if "target 30 dB: " in l)
    chosen = int(line.split("target 30 dB: ")[1].split()[0])
    assert "samples per ray, estimated " in line and "estimate took" in line
    for f in (1, 2):  # chosen once, on the first frame
        _, attrs = read_image(tmp_path / f"t.{f:04d}.exr")
        assert attrs["vrwarp:settings:samples_per_ray"] == chosen
    code = cli.main(["render", str(usd_scene), "-o", str(out), "--target-psnr", "30", "--compositing", "paper"])
    assert code == 2 and "no estimate to aim with" in capsys.readouterr().err


def test_cli_data_file_target_and_estimate(tmp_path, capsys):
    from test_cli import blob
    from vrwarp import cli

    np.save(tmp_path / "blob.npy", blob())
    assert cli.main(["render", str(tmp_path / "blob.npy"), "--width", "32", "-o", str(tmp_path / "b.png"),
                     "--target-psnr", "30", "--error-estimate"]) == 0
    text = capsys.readouterr().out
    assert "target 30 dB: " in text and "estimated " in text.splitlines()[-1], text
