"""The accuracy–time study (vrwarp/accuracy.py): its arithmetic, its analytic reference, two
known answers of volume rendering, and a --quick run that writes the CSV, Markdown and plot."""

from __future__ import annotations

import argparse
import csv
import dataclasses
import math
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import vrwarp as vr
from vrwarp.cli import accuracy as accuracy_cli
from vrwarp.studies import accuracy as acc
from vrwarp.studies import scenes
from vrwarp.studies.scenes import silicon_scene
from vrwarp import PaperClampWarning

import reference as ref  # tests/reference.py: the independent float64 renderer's building blocks

ROOT = Path(__file__).resolve().parents[1]

# ----------------------------------------------------------------------------- metrics and Pareto front


def test_metrics_known_values():
    r = np.zeros((4, 5, 4))
    img = r + 0.1
    assert acc.rmse(img, r) == pytest.approx(0.1)
    assert acc.max_abs_error(img, r) == pytest.approx(0.1)
    assert acc.psnr(img, r) == pytest.approx(20.0)
    img2 = r.copy()
    img2[0, 0, 0] = 2.0  # one channel of one pixel off by 2: MSE = 4 / 80
    m = acc.error_metrics(img2, r)
    assert m["rmse"] == pytest.approx(math.sqrt(4 / 80))
    assert m["max_abs"] == pytest.approx(2.0)
    assert m["psnr"] == pytest.approx(10 * math.log10(80 / 4))
    assert acc.psnr(r, r) == math.inf
    assert acc.psnr(img, r, peak=10.0) == pytest.approx(40.0)


def test_metrics_refuse_mismatched_shapes():
    with pytest.raises(vr.InputError, match="shape"):
        acc.rmse(np.zeros((2, 2, 4)), np.zeros((2, 3, 4)))


def test_pareto_front_hand_example():
    t = [1.0, 2.0, 3.0, 2.0, 4.0, 1.0, 5.0]
    e = [5.0, 3.0, 1.0, 4.0, 1.0, 5.0, float("nan")]
    # (1,5) twice: neither beats the other; (2,4) loses to (2,3); (4,1) loses to (3,1); NaN never on it
    assert acc.pareto_front(t, e).tolist() == [True, True, True, False, False, True, False]


def test_pareto_front_brute_force():
    rng = np.random.default_rng(7)
    for _ in range(50):
        n = int(rng.integers(1, 30))
        t = rng.integers(0, 6, n).astype(float)  # many ties
        e = rng.integers(0, 6, n).astype(float)
        front = acc.pareto_front(t, e)
        for i in range(n):
            beaten = any(t[j] <= t[i] and e[j] <= e[i] and (t[j] < t[i] or e[j] < e[i]) for j in range(n))
            assert front[i] == (not beaten)
        assert front.any()


def test_fastest_reaching():
    rows = [{"median_ms": 5.0, "psnr": 41.0}, {"median_ms": 3.0, "psnr": 39.0}, {"median_ms": 4.0, "psnr": 45.0}]
    assert acc.fastest_reaching(rows, 40.0) is rows[2]
    assert acc.fastest_reaching(rows, 38.0) is rows[1]
    assert acc.fastest_reaching(rows, 50.0) is None


def test_default_variants_change_one_knob_each():
    base = vr.RenderSettings(samples_per_ray=72, early_termination=1e-4)
    variants = acc.default_variants(base)
    names = [v.name for v in variants]
    assert names == ["baseline", "eps_T=0", "eps_T=0.01", "float64", "nearest", "gradient analytic",
                     "gradient central", "paper compositing", "preintegrated compositing", "jitter",
                     "preintegrated + jitter", "preintegrated faces", "shading=table", "transfer_table=256", "transfer_table=4096",
                     "gradient_storage=float16", "all approximations"]
    for v in variants:
        # one knob each; "preintegrated + jitter" is the one pair (rendering model §12), and the last one
        # takes the three approximations together
        expected = (0 if v.name == "baseline" else 2 if "+" in v.name or v.name == "preintegrated faces"
                    else 3 if v.name.startswith("all") else 1)
        assert len(v.changes) == expected
        vr.RenderSettings(**{**dataclasses.asdict(base), **v.changes})  # each a valid setting
    # float64 renders stay exact: a float64 baseline's study has no approximations
    assert not acc.approximation_variants(dataclasses.replace(base, precision="float64"))
    # the USD reader stores eps_T as float32: 1e-4 is still recognised as the baseline's value
    assert "eps_T=0.0001" not in [v.name for v in acc.default_variants(dataclasses.replace(
        base, early_termination=float(np.float32(1e-4))))]


# ----------------------------------------------------------------------------- Marschner–Lobb


def test_marschner_lobb_signal_and_gradient():
    rng = np.random.default_rng(1)
    p = rng.uniform(-1, 1, (500, 3))
    p[0] = (0.0, 0.0, 0.3)  # r = 0: the radial term's gradient has a removable singularity
    v = scenes.marschner_lobb(*p.T)
    assert np.all((v >= 0) & (v <= 1))
    h = 1e-6
    num = np.stack([(scenes.marschner_lobb(*(p + h * e).T) - scenes.marschner_lobb(*(p - h * e).T)) / (2 * h)
                    for e in np.eye(3)], axis=-1)
    g = scenes.marschner_lobb_gradient(*p.T)
    assert np.all(np.isfinite(g))
    np.testing.assert_allclose(g, num, atol=1e-6)
    scene = scenes.marschner_lobb_scene()
    assert scene.volume.shape == (41, 41, 41)
    lo, hi = scene.volume.bounds()
    np.testing.assert_allclose(lo, -1.0)
    np.testing.assert_allclose(hi, 1.0)
    x = scene.volume.axes()[0]
    np.testing.assert_allclose(scene.volume.values[:, 7, 30], scenes.marschner_lobb(x, x[7], x[30]))


@pytest.mark.parametrize("interpolation", ["trilinear", "nearest"])
@pytest.mark.parametrize("compositing", ["physical", "paper"])
def test_analytic_marcher_matches_renderer_on_grid_data(interpolation, compositing):
    """Fed the grid's own reconstruction (and paper gradients) instead of the closed form, the
    analytic marcher is the renderer: same rays, planes, TF, lights and compositing."""
    scene = scenes.marschner_lobb_scene(11)
    vals = scene.volume.values
    x, y, z = scene.volume.axes()
    grads = ref.node_gradients(vals, x, y, z)
    recon = ref.trilinear if interpolation == "trilinear" else ref.nearest
    settings = vr.RenderSettings(width=24, height=20, samples_per_ray=40, precision="float64", early_termination=0.0,
                                 interpolation=interpolation, compositing=compositing)
    mine = acc.analytic_reference(scene, settings, 40, field=lambda p: recon(vals, x, y, z, p),
                                  gradient=lambda p: recon(grads, x, y, z, p))
    np.testing.assert_allclose(mine, ref.render_reference(scene, settings), atol=1e-12)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PaperClampWarning)
        img = vr.render(scene, settings)
    np.testing.assert_allclose(img, mine, atol=1e-6)


# ----------------------------------------------------------------------------- known answers


def test_trilinear_error_shrinks_four_times_per_halving():
    """Trilinear reconstruction is second order: on a smooth field, halving the node spacing cuts the
    image error about 4x (reference: the analytic field, same planes, so only reconstruction differs)."""
    fm, alpha = 1.0, 0.25  # a gentle Marschner–Lobb: one ripple
    planes = 48
    tf = vr.TransferFunction(color_positions=[0.0, 1.0], colors=[[0.1, 0.3, 1.0], [1.0, 0.6, 0.1]],
                             opacity_positions=[0.0, 1.0], opacities=[0.02, 0.35], unit_distance=0.05)
    settings = vr.RenderSettings(width=40, height=40, samples_per_ray=planes, precision="float64",
                                 early_termination=0.0)
    errors = []
    truth = None
    for n in (17, 33, 65):
        scene = scenes.marschner_lobb_scene(n, fm=fm, alpha=alpha, shading=False).replace(transfer=tf)
        if truth is None:
            truth = acc.marschner_lobb_reference(scene, settings, planes, fm=fm, alpha=alpha)
        errors.append(acc.rmse(vr.render(scene, settings), truth))
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert all(3.5 < r < 4.5 for r in ratios), (errors, ratios)  # measured: 3.73, 3.89


def test_paper_benchmark_float32_within_2e3_of_float64():
    """The paper's work unit (250 x 250, 72 samples per ray): the fast float32 path against the
    float64 path, the accuracy the benchmark's speed is measured at (issue 7: <= 2e-3 max abs)."""
    scene = silicon_scene()
    st = vr.RenderSettings(width=250, height=250, samples_per_ray=72)
    single = vr.render(scene, st).astype(np.float64)
    double = vr.render(scene, vr.RenderSettings(width=250, height=250, samples_per_ray=72,
                                                precision="float64")).astype(np.float64)
    assert double[..., 3].max() > 0.5, "the volume is in view"
    assert np.max(np.abs(single - double)) <= 2e-3


def test_paper_compositing_does_not_converge_physical_does():
    """As the step shrinks, 'physical' compositing converges to the reference; 'paper' does not."""
    scene = silicon_scene()
    baseline = vr.RenderSettings(width=40, height=40, samples_per_ray=72)
    variants = [acc.Variant("baseline", "baseline"), acc.Variant("paper", "compositing", {"compositing": "paper"})]
    study = acc.run_study(scene, baseline, samples=(18, 36, 72, 144), variants=variants, frames=1)
    assert study.reference_planes == 8 * 144
    phys = [r["rmse"] for r in study.rows if r["compositing"] == "physical"]
    paper = [r["rmse"] for r in study.rows if r["compositing"] == "paper"]
    assert all(b < a for a, b in zip(phys, phys[1:])), phys
    assert phys[-1] < phys[0] / 4
    assert paper[-1] > 0.5 * paper[0], paper  # 8x smaller steps, the error stays
    assert paper[-1] > 20 * phys[-1]
    assert all(r["paper_clamped"] is False for r in study.rows if r["compositing"] == "physical")


# ----------------------------------------------------------------------------- the command


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_quick_run_writes_csv_markdown_and_plot(tmp_path, capsys):
    assert accuracy_cli.main(["--builtin", "marschner-lobb", "--quick", "--out", str(tmp_path), "--target-psnr", "5",
                     "-q"]) == 0
    out = capsys.readouterr().out
    assert "target 5 dB: fastest is" in out
    rows = _rows(tmp_path / "marschner-lobb.csv")
    assert len(rows) == 17 * len(acc.QUICK_SAMPLES)  # baseline + 16 variants (default_variants)
    assert {r["variant"] for r in rows} >= {"baseline", "float64", "nearest", "gradient central", "paper compositing"}
    assert all(float(r["rmse"]) > 0 and float(r["median_ms"]) > 0 for r in rows)
    assert any(r["pareto"] == "True" for r in rows)
    md = (tmp_path / "marschner-lobb.md").read_text()
    assert "| variant | samples/ray |" in md and "analytic signal" in md and "load average" in md
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        assert not (tmp_path / "marschner-lobb.png").exists()
    else:
        png = tmp_path / "marschner-lobb.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert "![error vs time](marschner-lobb.png)" in md


def test_quick_run_on_a_usd_scene(tmp_path, capsys):
    code = accuracy_cli.main([str(ROOT / "scenes" / "silicon.usda"), "--frame", "1", "--quick", "--variants",
                     "baseline,float64", "--out", str(tmp_path), "--no-plot", "--target-psnr", "200", "-q"])
    assert code == 1  # nothing reaches 200 dB: said so, non-zero status
    assert "no setting of the study reaches it" in capsys.readouterr().out
    rows = _rows(tmp_path / "silicon.csv")
    assert [r["variant"] for r in rows] == ["baseline"] * 2 + ["float64"] * 2
    assert not (tmp_path / "silicon.png").exists()


def test_plot_skipped_without_matplotlib(tmp_path, monkeypatch, capsys):
    study = acc.Study(name="x", description="", baseline=vr.RenderSettings(), reference="", reference_planes=1,
                      reference_seconds=0.0, frames=1,
                      rows=[{"variant": "baseline", "samples_per_ray": 1, "median_ms": 1.0, "rmse": 0.1, "psnr": 20.0,
                             "pareto": True}])
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    assert acc.write_plot(study, tmp_path / "x.png") is None
    assert "matplotlib is not installed" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()


def test_register_and_bad_arguments(capsys):
    p = argparse.ArgumentParser(prog="vrwarp")
    sub = p.add_subparsers(dest="command")
    accuracy_cli.register(sub)
    args = p.parse_args(["accuracy", "--builtin", "marschner-lobb", "--quick", "--samples", "4,8"])
    assert args.func is not None and args.samples == (4, 8) and args.quick
    assert accuracy_cli.main(["scenes/silicon.usda", "--builtin", "marschner-lobb"]) == 2
    assert "either SCENE.usda or --builtin" in capsys.readouterr().err
    assert accuracy_cli.main(["--builtin", "marschner-lobb", "--variants", "nope", "--quick"]) == 2
    assert accuracy_cli.main(["--builtin", "marschner-lobb", "--samples", "0,4"]) == 2  # argparse usage error


def test_a_shadowed_scene_studies_the_shadow_volume():
    """Shadows (rendering model §13): the study varies the shadow volume's resolution, against a reference
    whose volume is finer than any variant's (same planes here, so the shadow volume is what differs)."""
    import beyond_scenes as bs

    plain = bs.scene()
    assert acc.shadow_variants(plain, vr.RenderSettings()) == []
    lit = bs.scene(shadows=True)
    names = [v.name for v in acc.shadow_variants(lit, vr.RenderSettings())]
    assert names == ["shadow_resolution=2", "shadow_resolution=3", "shadow_method=sweep",
                     "shadow_method=sweep, shadow_resolution=2"]
    baseline = vr.RenderSettings(width=12, height=10, precision="float64", early_termination=0.0)
    study = acc.run_study(lit, baseline, samples=(24,), frames=1, reference_factor=1,
                          variants=[acc.Variant("baseline", "baseline"), *acc.shadow_variants(lit, baseline)])
    errors = {r["variant"]: r["rmse"] for r in study.rows}
    assert errors["shadow_resolution=3"] < errors["shadow_resolution=2"] < errors["baseline"], errors
    # the sweep (directional light only; the point and spot lights march) refines with the volume as well
    assert errors["shadow_method=sweep, shadow_resolution=2"] < errors["shadow_method=sweep"], errors
