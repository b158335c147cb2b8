"""The accuracy–time study: how much image error each rendering setting buys, and at what cost.

``vrwarp accuracy SCENE.usda`` (or ``--builtin marschner-lobb``) renders one scene at a
set of settings and, for each, measures

* **time**: the median of ``--frames`` warm frames (the first render of each setting,
  which may compile its kernel variant, is not timed), taken in rounds that each render every
  setting of the study once (in a shuffled order), so that a change of machine load between rounds hits all
  settings alike;
* **error** against a high-accuracy reference image of the same scene, on linear RGBA
  (all four channels, every pixel): RMSE, max abs error and PSNR with peak 1
  (``PSNR = 10 log10(1 / MSE)``; 1 is full alpha and nominal white).

The settings are not the full Cartesian product (too slow on a small machine). Around
the scene's own settings (the *baseline*) one knob at a time is changed, and every such
variant is rendered at the whole samples-per-ray ladder (default 18, 36, 72, 144, 288,
576), so each variant is a curve in the error–time plane:

=====================  =======================================================
knob                   values
=====================  =======================================================
early termination      eps_T 0, 1e-4, 1e-2
precision              float32, float64
interpolation          trilinear, nearest
gradient               paper, analytic, central
compositing            physical, paper
=====================  =======================================================

References. A USD scene's reference is the renderer itself at float64, ``8x`` the largest
samples per ray of the ladder (``--reference-factor``), no early termination, physical
compositing, with the baseline's interpolation and gradient mode: it is the converged
image of the renderer's model, so the interpolation and gradient variants measure how far
they move the image from the baseline model. The **Marschner–Lobb** signal (the standard
volume-reconstruction benchmark) has a closed form: its reference is a float64 NumPy ray
marcher here that samples the analytic function and its analytic gradient, with the same
camera, planes, transfer function, lights and compositing as docs/rendering-model.md, so its error measures
reconstruction and sampling together, and the gradient variants are judged against the
true gradient.

Outputs (``--out DIR``, default ``out/accuracy/``): ``NAME.csv``, ``NAME.md`` (a Markdown
table with a summary) and ``NAME.png`` (error vs time, log-log, Pareto front marked; needs
matplotlib, the ``plot`` extra: without it the plot is skipped with a message).
``--target-psnr X`` prints the fastest setting that reaches X dB.

Command: vrwarp accuracy [SCENE.usda | --builtin marschner-lobb] [--quick] ...
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
import platform
import statistics
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import scene as vs
from ..settings import COMPOSITING_MODES, GRADIENTS, INTERPOLATIONS, PRECISIONS, RenderSettings
from ..errors import InputError
from ..metrics import PSNR_PEAK, pair, psnr, rmse

__all__ = [
    "DEFAULT_SAMPLES", "QUICK_SAMPLES", "REFERENCE_FACTOR", "PSNR_PEAK", "ML_FM", "ML_ALPHA",
    "rmse", "max_abs_error", "psnr", "error_metrics", "pareto_front", "Variant", "default_variants",
    "Study", "run_study", "reference_image", "fastest_reaching", "marschner_lobb", "marschner_lobb_gradient",
    "marschner_lobb_scene", "marschner_lobb_settings", "marschner_lobb_reference", "analytic_reference",
    "write_csv", "write_markdown", "write_plot", "register", "run", "main",
]

DEFAULT_SAMPLES = (18, 36, 72, 144, 288, 576)
QUICK_SAMPLES = (8, 16)
EARLY_TERMINATIONS = (0.0, 1e-4, 1e-2)
REFERENCE_FACTOR = 8  # the reference takes >= 8x the largest samples per ray of the study
BUILTINS = ("marschner-lobb", "silicon", "steep-band")
DEFAULT_OUT = Path("out") / "accuracy"

# ----------------------------------------------------------------------------- error metrics


# rmse and psnr come from vrwarp.metrics: the per-frame error estimate means the same PSNR


def max_abs_error(image, reference) -> float:
    a, b = pair(image, reference)
    return float(np.max(np.abs(a - b)))


def error_metrics(image, reference, peak: float = PSNR_PEAK) -> dict:
    """``{"rmse", "max_abs", "psnr"}`` of an image against its reference."""
    return {"rmse": rmse(image, reference), "max_abs": max_abs_error(image, reference),
            "psnr": psnr(image, reference, peak)}


def pareto_front(times, errors) -> np.ndarray:
    """Boolean mask of the points no other point beats: none is at least as fast *and* at least
    as accurate while strictly better in one of the two. NaN points are never on the front."""
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    e = np.asarray(errors, dtype=np.float64).reshape(-1)
    if t.shape != e.shape:
        raise InputError(f"pareto_front: {t.size} times for {e.size} errors")
    ok = np.isfinite(t) & ~np.isnan(e)
    le_t = t[None, :] <= t[:, None]  # [i, j]: j at least as fast as i
    le_e = e[None, :] <= e[:, None]
    strict = (t[None, :] < t[:, None]) | (e[None, :] < e[:, None])
    dominated = np.any(le_t & le_e & strict & ok[None, :], axis=1)
    return ok & ~dominated


from .scenes import ML_ALPHA, ML_FM, marschner_lobb, marschner_lobb_gradient  # noqa: E402


def marschner_lobb_reference(scene: vs.Scene, settings: RenderSettings, planes: int, *,
                             fm: float = ML_FM, alpha: float = ML_ALPHA) -> np.ndarray:
    """Float64 reference image of a Marschner–Lobb scene from the analytic signal and gradient.

    Same camera, planes (``planes`` of them over the volume's depth), domain box, transfer
    function, lights, material and compositing as the renderer (rendering model §4-6); only the field
    and its gradient come from the closed form instead of the grid. ``settings`` gives the
    image size, compositing, early termination and background (use ``early_termination=0``
    for a reference). Returns linear RGBA, float64 ``(H, W, 4)``.
    """
    return analytic_reference(scene, settings, planes,
                              field=lambda p: marschner_lobb(p[:, 0], p[:, 1], p[:, 2], fm, alpha),
                              gradient=lambda p: marschner_lobb_gradient(p[:, 0], p[:, 1], p[:, 2], fm, alpha))


def analytic_reference(scene: vs.Scene, settings: RenderSettings, planes: int, *, field, gradient) -> np.ndarray:
    """The float64 plane-by-plane ray marcher behind :func:`marschner_lobb_reference`.

    ``field(p)`` maps grid-local points ``(M, 3)`` to values ``(M,)``; ``gradient(p)`` to
    grid-local gradients ``(M, 3)``. Vectorized per plane over all pixels.
    """
    planes = int(planes)
    if planes < 1:
        raise InputError(f"analytic_reference: planes must be >= 1, got {planes}")
    width, height = settings.width, settings.height
    cam, vol, tf, mat = scene.camera, scene.volume, scene.transfer, scene.material
    eye, right, up, fwd = cam.basis()
    hap, vap = cam.conformed_apertures(width, height)
    ndc_x = 2.0 * (np.arange(width) + 0.5) / width - 1.0
    ndc_y = 1.0 - 2.0 * (np.arange(height) + 0.5) / height
    fx = (ndc_x * hap / 2.0 + cam.horizontal_aperture_offset)[None, :, None]
    fy = (ndc_y * vap / 2.0 + cam.vertical_aperture_offset)[:, None, None]
    P = width * height
    if cam.projection == "perspective":
        d = fx / cam.focal_length * right + fy / cam.focal_length * up + fwd
        d = d / np.linalg.norm(d, axis=-1, keepdims=True)
        o = np.broadcast_to(eye, d.shape)
    else:
        o = eye + 0.1 * (fx * right + fy * up)
        d = np.broadcast_to(fwd, o.shape)
    orig = np.ascontiguousarray(o).reshape(P, 3)
    dirs = np.ascontiguousarray(d).reshape(P, 3)
    cos_df = dirs @ fwd
    base = (orig - eye) @ fwd

    background = np.asarray(settings.background, dtype=np.float64)
    C = np.zeros((P, 3))
    T = np.ones(P)
    depths = (vol.corners_world() - eye) @ fwd
    near, far = cam.clipping_range
    t_near, t_far = max(float(depths.min()), near), min(float(depths.max()), far)
    if t_far > t_near:
        dt = (t_far - t_near) / planes
        m = vol.world_from_grid
        lin, trans = m[:3, :3], m[:3, 3]
        lin_inv = np.linalg.inv(lin)
        s = vol.world_scale()
        l_ref = scene.unit_distance()
        lo, hi = vol.bounds()
        seg = dt / cos_df if cam.projection == "perspective" else np.full(P, dt)
        eps_t = settings.early_termination
        lights = list(scene.lights)
        ambient = sum((l.strength for l in lights if isinstance(l, vs.AmbientLight)), np.zeros(3))
        others = [l for l in lights if not isinstance(l, vs.AmbientLight)]
        normals = mat.shading and bool(others) and (mat.kd > 0 or mat.ks > 0)
        if normals:
            ax = vol.axes()
            nodes = np.stack(np.meshgrid(*ax, indexing="ij"), axis=-1).reshape(-1, 3)
            g_eps = 1e-6 * float(np.max(np.linalg.norm(gradient(nodes), axis=-1)))
        for k in range(planes):
            tk = t_near + (k + 0.5) * dt
            pw = orig + ((tk - base) / cos_df)[:, None] * dirs
            pl = (pw - trans) @ lin_inv.T
            live = np.all((pl >= lo) & (pl <= hi), axis=1) & (T >= eps_t)
            idx = np.nonzero(live)[0]
            if idx.size == 0:
                continue
            q = pl[idx]
            v = field(q)
            col = tf.color_at(v)
            a = tf.opacity_at(v)
            if not mat.shading:
                shaded = col
            else:
                shaded = mat.ka * col * ambient
                if normals:
                    view = -dirs[idx]
                    g = gradient(q)
                    has = np.linalg.norm(g, axis=-1) > g_eps
                    gw = g @ lin_inv  # inverse-transpose of the linear part, row-vector form
                    gn = np.linalg.norm(gw, axis=-1)
                    ok = has & (gn > 0)
                    nrm = np.where(ok[:, None], -gw / np.where(ok, gn, 1.0)[:, None], 0.0)
                    nrm = np.where((np.sum(nrm * view, axis=-1) < 0)[:, None], -nrm, nrm)
                    for light in others:
                        L, S = _light_vectors(light, pw[idx])
                        nl = np.sum(nrm * L, axis=-1)
                        refl = 2.0 * nl[:, None] * nrm - L
                        rv = np.maximum(np.sum(refl * view, axis=-1), 0.0)
                        spec = np.where(nl > 0, rv ** mat.shininess, 0.0)
                        diff = mat.kd * light.diffuse * col * np.maximum(nl, 0.0)[:, None]
                        shaded = shaded + S * light.strength * (diff + mat.ks * light.specular * spec[:, None])
            ratio = seg[idx] / (s * l_ref)
            t_old = T[idx]
            if settings.compositing == "physical":
                A = (1.0 - a) ** ratio
                C[idx] += shaded * ((1.0 - A) * t_old)[:, None]
                T[idx] = t_old * A
            else:  # "paper" (rendering model §6): A = 1 - a, T *= A * LEN / (s L_ref), never growing
                C[idx] += shaded * (a * t_old)[:, None]
                T[idx] = t_old * np.minimum((1.0 - a) * ratio, 1.0)
    rgb = cam.exposure_scale * (C + T[:, None] * background)
    return np.concatenate([rgb, (1.0 - T)[:, None]], axis=1).reshape(height, width, 4)


def _light_vectors(light, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(L, S) of a non-ambient light at world points p (rendering model §5): unit vectors to the light and the
    attenuation x shaping factor per channel, (M, 3) each."""
    m = p.shape[0]
    if isinstance(light, vs.DirectionalLight):
        return np.broadcast_to(-np.asarray(light.direction), (m, 3)), np.ones((m, 3))
    delta = np.asarray(light.position) - p
    r = np.linalg.norm(delta, axis=-1)
    L = np.where((r > 0)[:, None], delta / np.where(r > 0, r, 1.0)[:, None], 0.0)
    S = np.repeat((1.0 / np.maximum(r, max(light.radius, 1e-6)) ** 2)[:, None], 3, axis=1)
    if isinstance(light, vs.SpotLight):
        cos_t = np.sum(-L * np.asarray(light.axis), axis=-1)
        theta = np.arccos(np.clip(cos_t, -1.0, 1.0))
        tc = math.radians(light.cone_angle)
        e0 = tc * (1.0 - light.softness)
        if e0 == tc:
            smooth = np.where(theta > e0, 1.0, 0.0)
        else:
            t = np.clip((theta - e0) / (tc - e0), 0.0, 1.0)
            smooth = t * t * (3.0 - 2.0 * t)
        cone = np.where(theta > tc, 0.0, 1.0 - smooth)
        ft = np.asarray(light.focus_tint)
        focus = ft + (1.0 - ft) * (np.maximum(cos_t, 0.0) ** light.focus)[:, None]
        S = S * cone[:, None] * focus
    return L, S


# ----------------------------------------------------------------------------- the study


@dataclass(frozen=True)
class Variant:
    """One curve of the study: the baseline with ``changes`` applied (one knob, or none)."""

    name: str
    knob: str
    changes: dict = field(default_factory=dict)


def default_variants(baseline: RenderSettings) -> list[Variant]:
    """The baseline, then every other value of each knob, one knob at a time."""
    out = [Variant("baseline", "baseline")]
    for eps in EARLY_TERMINATIONS:
        if not math.isclose(eps, baseline.early_termination, rel_tol=1e-5, abs_tol=0.0):
            out.append(Variant(f"eps_T={eps:g}", "early_termination", {"early_termination": eps}))
    for knob, options in (("precision", PRECISIONS), ("interpolation", INTERPOLATIONS),
                          ("gradient", GRADIENTS), ("compositing", COMPOSITING_MODES)):
        for value in options:
            if value != getattr(baseline, knob):
                label = f"gradient {value}" if knob == "gradient" else (
                    f"{value} compositing" if knob == "compositing" else value)
                out.append(Variant(label, knob, {knob: value}))
    # rendering model §12: jitter alone, and with pre-integration (rings become noise, then go)
    if not baseline.jitter:
        out.append(Variant("jitter", "jitter", {"jitter": True}))
        if baseline.compositing != "preintegrated":
            out.append(Variant("preintegrated + jitter", "compositing", {"compositing": "preintegrated",
                                                                        "jitter": True}))
    if baseline.preintegration == "ends" and baseline.interpolation == "trilinear":
        out.append(Variant("preintegrated faces", "compositing", {"compositing": "preintegrated",
                                                                  "preintegration": "faces"}))
    return out + approximation_variants(baseline)


TRANSFER_TABLE_SIZES = (256, 4096)  # the study's transfer-table knob (RenderSettings.transfer_table)


def approximation_variants(baseline: RenderSettings) -> list[Variant]:
    """The opt-in approximations (RenderSettings.shading, transfer_table, gradient_storage), one at a time and
    all together; float32 baselines only (float64 renders refuse them)."""
    if baseline.precision != "float32":
        return []
    out = []
    if baseline.shading == "exact":
        out.append(Variant("shading=table", "shading", {"shading": "table"}))
    if baseline.compositing != "preintegrated" and baseline.transfer_table is None:
        out += [Variant(f"transfer_table={n}", "transfer_table", {"transfer_table": n}) for n in TRANSFER_TABLE_SIZES]
    if baseline.gradient_storage == "exact":
        out.append(Variant("gradient_storage=float16", "gradient_storage", {"gradient_storage": "float16"}))
    every = {"shading": "table", "gradient_storage": "float16"}
    if baseline.compositing != "preintegrated":
        every["transfer_table"] = max(TRANSFER_TABLE_SIZES)
    out.append(Variant("all approximations", "approximations", every))
    return out


@dataclass
class Study:
    name: str
    description: str
    baseline: RenderSettings
    reference: str  # how the reference was made, in words
    reference_planes: int
    reference_seconds: float
    frames: int
    rows: list = field(default_factory=list)
    load_before: tuple | None = None
    load_after: tuple | None = None
    machine: str = ""


CSV_FIELDS = ("scene", "variant", "knob", "samples_per_ray", "early_termination", "precision", "interpolation",
              "gradient", "compositing", "jitter", "approximations", "width", "height", "frames", "median_ms", "min_ms", "samples_taken",
              "rmse", "max_abs", "psnr", "pareto", "paper_clamped")


def _quiet_render(render, scene, settings, stats: dict) -> tuple[np.ndarray, bool]:
    """One render with the paper-mode clamp warning caught (reported as a flag), others passed on."""
    from ..errors import PaperClampWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", PaperClampWarning)
        image = render(scene, settings, stats=stats)
    for w in caught:
        if not issubclass(w.category, PaperClampWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return image, any(issubclass(w.category, PaperClampWarning) for w in caught)


REFERENCE_SHADOW_RESOLUTION = 4  # the reference's shadow volume: each cell cut into 4 parts per axis (64x nodes)
SHADOW_RESOLUTIONS = (2, 3)  # the study's shadow-volume knob (rendering model §13), besides the baseline's


def _shadowed(scene: vs.Scene) -> bool:
    return any(getattr(light, "shadows", False) for light in scene.lights)


def shadow_variants(scene: vs.Scene, baseline: RenderSettings) -> list[Variant]:
    """For a scene with shadowed lights: finer shadow volumes (``shadow_resolution``), and the other way
    of filling a directional light's (``shadow_method``), alone and with a finer volume."""
    if not _shadowed(scene):
        return []
    out = [Variant(f"shadow_resolution={m}", "shadow_resolution", {"shadow_resolution": m})
           for m in SHADOW_RESOLUTIONS if m != baseline.shadow_resolution]
    other = "sweep" if baseline.shadow_method == "march" else "march"
    out.append(Variant(f"shadow_method={other}", "shadow_method", {"shadow_method": other}))
    out.append(Variant(f"shadow_method={other}, shadow_resolution=2", "shadow_method",
                       {"shadow_method": other, "shadow_resolution": 2}))
    return out


def reference_image(scene: vs.Scene, baseline: RenderSettings, planes: int, *, analytic=None) -> np.ndarray:
    """The study's reference: ``analytic(scene, settings, planes)`` when given (e.g. Marschner–Lobb),
    else the renderer at float64, ``planes`` samples per ray, no early termination, physical."""
    settings = dataclasses.replace(baseline, precision="float64", samples_per_ray=int(planes),
                                   early_termination=0.0, compositing="physical")
    if _shadowed(scene):  # shadows: a transmittance volume far finer than any the study varies (§13)
        settings = dataclasses.replace(settings, shadow_resolution=REFERENCE_SHADOW_RESOLUTION, shadow_step=0.125)
    if analytic is not None:
        return np.asarray(analytic(scene, settings, int(planes)), dtype=np.float64)
    from ..renderer import render

    return np.asarray(render(scene, settings), dtype=np.float64)


def run_study(scene: vs.Scene, baseline: RenderSettings, *, name: str = "scene", description: str = "",
              samples=DEFAULT_SAMPLES, variants=None, frames: int = 5, reference_factor: int = REFERENCE_FACTOR,
              analytic=None, reference=None, progress=None) -> Study:
    """Render every (variant, samples per ray) pair, time it and compare it with the reference.

    ``analytic(scene, settings, planes)``: an analytic reference marcher (else the renderer's
    float64 reference); ``reference``: a precomputed reference image (skips both).
    """
    from ..renderer import render

    samples = tuple(sorted({int(n) for n in samples}))
    if not samples or samples[0] < 1:
        raise InputError(f"accuracy: samples per ray must be positive integers, got {samples}")
    if reference_factor < 1:
        raise InputError(f"accuracy: --reference-factor must be >= 1, got {reference_factor}")
    if frames < 1:
        raise InputError(f"accuracy: --frames must be >= 1, got {frames}")
    variants = list(variants) if variants is not None else default_variants(baseline) + shadow_variants(scene,
                                                                                                      baseline)
    planes = reference_factor * samples[-1]
    say = progress or (lambda text: None)
    load_before = _loadavg()
    t0 = time.perf_counter()
    if reference is None:
        say(f"reference: {planes} planes, float64, no early termination"
            f"{' (analytic signal)' if analytic is not None else ''} ...")
        reference = reference_image(scene, baseline, planes, analytic=analytic)
    ref_seconds = time.perf_counter() - t0
    if analytic is not None:
        ref_text = (f"analytic signal and gradient, float64 NumPy marcher, {planes} planes "
                    f"({reference_factor}x {samples[-1]}), no early termination, physical compositing")
    else:
        ref_text = (f"the renderer at float64, {planes} samples per ray ({reference_factor}x {samples[-1]}), "
                    f"no early termination, physical compositing, interpolation {baseline.interpolation}, "
                    f"gradient {baseline.gradient}")
    study = Study(name=name, description=description, baseline=baseline, reference=ref_text,
                  reference_planes=planes, reference_seconds=ref_seconds, frames=frames, load_before=load_before,
                  machine=_machine())
    # One untimed render of every setting (compiles its kernel variant; its image is the one measured:
    # renders are deterministic), then `frames` timed rounds, each over every setting in turn, so a
    # change of machine load between rounds hits all settings alike.
    todo = []
    for variant in variants:
        for n in samples:
            settings = dataclasses.replace(baseline, samples_per_ray=n, **variant.changes)
            stats: dict = {}
            image, clamped = _quiet_render(render, scene, settings, stats)
            todo.append((variant, n, settings, stats, clamped, error_metrics(image, reference), []))
            del image
    order = np.random.default_rng(12345)
    for i in range(frames):
        say(f"timing round {i + 1}/{frames} over {len(todo)} settings ...")
        for j in order.permutation(len(todo)):  # a fresh order per round: no setting always follows another
            variant, n, settings, stats, _c, _m, times = todo[j]
            t0 = time.perf_counter()
            _quiet_render(render, scene, settings, stats)
            times.append(time.perf_counter() - t0)
    results = {}
    for variant, n, settings, stats, clamped, metrics, times in todo:
        row = {"scene": name, "variant": variant.name, "knob": variant.knob, "samples_per_ray": n,
               "early_termination": settings.early_termination, "precision": settings.precision,
               "interpolation": settings.interpolation, "gradient": settings.gradient,
               "compositing": settings.compositing, "jitter": settings.jitter,
               "approximations": ", ".join(settings.approximations) or "none", "width": settings.width,
               "height": settings.height,
               "frames": frames, "median_ms": 1e3 * statistics.median(times), "min_ms": 1e3 * min(times),
               "samples_taken": int(stats.get("samples_taken", 0)), "paper_clamped": clamped, **metrics}
        results[(variant.name, n)] = row
        say(f"  {variant.name:<22} {n:>5} spr  {row['median_ms']:9.1f} ms  RMSE {row['rmse']:.3e}  "
            f"PSNR {row['psnr']:6.2f} dB")
    study.rows = [results[(v.name, n)] for v in variants for n in samples]
    front = pareto_front([r["median_ms"] for r in study.rows], [r["rmse"] for r in study.rows])
    for r, on in zip(study.rows, front):
        r["pareto"] = bool(on)
    study.load_after = _loadavg()
    return study


def fastest_reaching(rows, target_psnr: float):
    """The fastest row whose PSNR is at least ``target_psnr`` dB, or None."""
    ok = [r for r in rows if r["psnr"] >= target_psnr]
    return min(ok, key=lambda r: (r["median_ms"], -r["psnr"])) if ok else None


def _loadavg():
    try:
        return tuple(round(v, 2) for v in os.getloadavg())
    except (AttributeError, OSError):
        return None


def _machine() -> str:
    try:
        import warp

        wv = warp.config.version
    except Exception:  # noqa: BLE001 - only for the report
        wv = "?"
    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python "
            f"{platform.python_version()}, warp-lang {wv}, numpy {np.__version__}")


def describe_settings(row) -> str:
    return (f"samples_per_ray={row['samples_per_ray']} early_termination={row['early_termination']:g} "
            f"precision={row['precision']} interpolation={row['interpolation']} gradient={row['gradient']} "
            f"compositing={row['compositing']}")


# ----------------------------------------------------------------------------- outputs


def write_csv(study: Study, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(CSV_FIELDS), extrasaction="ignore")
        w.writeheader()
        for r in study.rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    return path


def _fmt_psnr(v: float) -> str:
    return "inf" if math.isinf(v) else f"{v:.1f}"


def summary_lines(study: Study) -> list[str]:
    """Headline facts read off the rows: settings per PSNR target, float64 cost, best gradient mode."""
    rows = study.rows
    out = []
    for target in (30.0, 40.0, 50.0):
        r = fastest_reaching(rows, target)
        out.append(f"- fastest to {target:.0f} dB: " + (
            f"**{r['variant']}, {r['samples_per_ray']} samples/ray** ({r['median_ms']:.1f} ms, "
            f"{_fmt_psnr(r['psnr'])} dB)" if r else "not reached by any setting of the study"))
    base = {r["samples_per_ray"]: r for r in rows if r["variant"] == "baseline"}
    ladder = sorted(base)
    if ladder:
        reach = [n for n in ladder if base[n]["psnr"] >= 40.0]
        out.append("- baseline samples per ray for 40 dB: " + (f"**{reach[0]}**" if reach else
                                                                 f"not reached up to {ladder[-1]}"))
    other_precision = [r for r in rows if r["knob"] == "precision"]
    ratios = [r["median_ms"] / base[r["samples_per_ray"]]["median_ms"] for r in other_precision
              if r["samples_per_ray"] in base]
    if ratios:
        p = other_precision[0]["precision"]
        out.append(f"- {p} / {study.baseline.precision} time: median **{statistics.median(ratios):.2f}x** "
                   f"(range {min(ratios):.2f}-{max(ratios):.2f}x over the ladder); PSNR change at "
                   f"{ladder[-1]} samples/ray: "
                   + ", ".join(f"{_fmt_psnr(base[r['samples_per_ray']]['psnr'])} -> {_fmt_psnr(r['psnr'])} dB"
                               for r in other_precision if r["samples_per_ray"] == ladder[-1]))
    top = max(r["samples_per_ray"] for r in rows)
    grad = sorted((r for r in rows if r["knob"] in ("gradient", "baseline") and r["samples_per_ray"] == top),
                  key=lambda r: r["rmse"])
    if len(grad) > 1:
        out.append(f"- gradient modes at {top} samples/ray (best first): " + ", ".join(
            f"{r['gradient']} {_fmt_psnr(r['psnr'])} dB" for r in grad))
    floors = {}
    for r in rows:
        if r["samples_per_ray"] == top:
            floors[r["variant"]] = r["psnr"]
    if floors:
        out.append(f"- PSNR at {top} samples/ray per variant: " + ", ".join(
            f"{k} {_fmt_psnr(v)}" for k, v in floors.items()))
    return out


def markdown_table(study: Study) -> str:
    head = ("| variant | samples/ray | eps_T | precision | interp. | gradient | compositing | time ms (median) "
            "| samples taken | RMSE | max abs | PSNR dB | Pareto |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in study.rows:
        lines.append(f"| {r['variant']} | {r['samples_per_ray']} | {r['early_termination']:g} | {r['precision']} | "
                     f"{r['interpolation']} | {r['gradient']} | {r['compositing']} | {r['median_ms']:.1f} | "
                     f"{r['samples_taken']:,} | {r['rmse']:.2e} | {r['max_abs']:.2e} | {_fmt_psnr(r['psnr'])} | "
                     f"{'**yes**' if r['pareto'] else ''} |")
    return "\n".join(lines)


def markdown_header(study: Study) -> list[str]:
    b = study.baseline
    load = ""
    if study.load_before is not None:
        load = (f"; load average (1, 5, 15 min) {study.load_before} before, {study.load_after} after "
                "(shared machine: timings are noisy)")
    return [
        f"- scene: {study.description or study.name}",
        f"- image {b.width}x{b.height}, device {b.device}, threads {b.threads or 'all cores'}; time = median of "
        f"{study.frames} warm frames, in rounds that each render every setting once, shuffled (the first "
        f"render of each setting, with any kernel compile, untimed)",
        f"- baseline: early_termination={b.early_termination:g} precision={b.precision} "
        f"interpolation={b.interpolation} gradient={b.gradient} compositing={b.compositing}",
        f"- reference: {study.reference} ({study.reference_seconds:.1f} s)",
        "- error on linear RGBA, all pixels and channels; PSNR = 10 log10(1 / MSE)",
        f"- machine: {study.machine}{load}",
    ]


def write_markdown(study: Study, path, plot_name: str | None = None) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    parts = [f"# Accuracy–time study: {study.name}", "", *markdown_header(study), ""]
    if plot_name:
        parts += [f"![error vs time]({plot_name})", ""]
    parts += ["## Summary", "", *summary_lines(study), "", "## All settings", "", markdown_table(study), ""]
    path.write_text("\n".join(parts))
    return path


def write_plot(study: Study, path, target_psnr: float | None = None) -> Path | None:
    """Error (RMSE) vs time, log-log, one curve per variant, the Pareto front marked.
    Returns None (after a message on stderr) when matplotlib is not installed."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("vrwarp accuracy: matplotlib is not installed, so no plot was made "
              "(pip install 'vrwarp[plot]'); the CSV and Markdown table are written", file=sys.stderr)
        return None
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = study.rows
    fig, ax = plt.subplots(figsize=(8.4, 5.6), dpi=100)
    names = list(dict.fromkeys(r["variant"] for r in rows))
    markers = "os^vD<>pPX*h"
    cmap = plt.get_cmap("tab10")
    floor = 1e-12
    labelled: list = []  # (x, y) of the points labelled so far, so labels do not pile up
    for i, name in enumerate(names):
        pts = sorted((r for r in rows if r["variant"] == name), key=lambda r: r["samples_per_ray"])
        x = [r["median_ms"] for r in pts]
        y = [max(r["rmse"], floor) for r in pts]
        style = dict(color="black", lw=2.2, zorder=4) if name == "baseline" else dict(color=cmap(i % 10), lw=1.3)
        ax.plot(x, y, marker=markers[i % len(markers)], ms=5, label=name, **style)
        if name == "baseline":
            for r, xx, yy in zip(pts, x, y):
                if _crowded(labelled, xx, yy):
                    continue
                labelled.append((xx, yy))
                ax.annotate(str(r["samples_per_ray"]), (xx, yy), textcoords="offset points", xytext=(5, 4),
                            fontsize=7.5, color="black")
    front = sorted((r for r in rows if r["pareto"]), key=lambda r: r["median_ms"])
    if front:
        fx = [r["median_ms"] for r in front]
        fy = [max(r["rmse"], floor) for r in front]
        ax.step(fx, fy, where="post", color="crimson", lw=1.0, ls="--", alpha=0.8, zorder=5)
        ax.scatter(fx, fy, s=110, facecolors="none", edgecolors="crimson", linewidths=1.6, zorder=6,
                   label="Pareto front")
        for r, xx, yy in zip(front, fx, fy):
            if r["variant"] != "baseline" and not _crowded(labelled, xx, yy):
                labelled.append((xx, yy))
                ax.annotate(str(r["samples_per_ray"]), (xx, yy), textcoords="offset points", xytext=(5, -10),
                            fontsize=7, color="crimson")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("time per frame, ms (median of warm frames)")
    ax.set_ylabel("RMSE vs reference (linear RGBA)")
    sec = ax.secondary_yaxis("right", functions=(lambda e: -20.0 * np.log10(np.maximum(e, floor)),
                                                 lambda p: 10.0 ** (-np.asarray(p) / 20.0)))
    sec.set_ylabel("PSNR, dB")
    from matplotlib.ticker import FixedLocator, FuncFormatter, LogLocator, NullFormatter

    lo_e, hi_e = ax.get_ylim()
    p_lo, p_hi = -20.0 * math.log10(hi_e), -20.0 * math.log10(lo_e)
    step = next(s for s in (1, 2, 5, 10, 20) if (p_hi - p_lo) / s <= 10)
    ticks = np.arange(math.ceil(p_lo / step) * step, p_hi + 1e-9, step)
    sec.yaxis.set_major_locator(FixedLocator(ticks))
    sec.yaxis.set_minor_locator(FixedLocator([]))
    sec.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    for axis, (lo, hi) in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
        dense = math.log10(hi / lo) < 1.2  # less than about a decade: more labelled ticks
        axis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 1.5, 2.0, 3.0, 5.0, 7.0) if dense else (1.0, 2.0, 5.0)))
        axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        axis.set_minor_formatter(NullFormatter())
    if target_psnr is not None:
        ax.axhline(10.0 ** (-target_psnr / 20.0), color="gray", lw=0.8, ls=":")
        ax.annotate(f"{target_psnr:g} dB", (ax.get_xlim()[0], 10.0 ** (-target_psnr / 20.0)),
                    textcoords="offset points", xytext=(3, 3), fontsize=8, color="gray")
    b = study.baseline
    ax.set_title(f"{study.name}: error vs time, {b.width}x{b.height} "
                 f"(numbers: samples per ray)", fontsize=11)
    ax.grid(True, which="both", alpha=0.25)
    ax.legend(fontsize=8, loc="best", framealpha=0.85)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    try:  # a line plot needs few colours: a palette PNG is about 4x smaller (Pillow comes with matplotlib)
        from PIL import Image

        with Image.open(path) as im:
            small = im.convert("RGB").quantize(colors=64, method=Image.Quantize.MEDIANCUT)
        small.save(path, optimize=True)
    except Exception:  # noqa: BLE001 - the full-colour PNG is already written
        pass
    return path


def _crowded(labelled, x: float, y: float, decades: float = 0.06) -> bool:
    return any(abs(math.log10(x / lx)) < decades and abs(math.log10(y / ly)) < decades for lx, ly in labelled)


# ----------------------------------------------------------------------------- command line
