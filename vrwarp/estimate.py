"""The per-frame error estimate and ``--target-psnr`` (docs/accuracy.md, "The per-frame estimate").

A frame rendered with N samples per ray has a sampling error against its converged image (the
limit of more samples, same compositing, precision and early termination). It is estimated the
Richardson way, from the same scene rendered at a reduced resolution (:func:`reduced_size`) with
N/2, N and 2N samples per ray (exactly that many planes): with ``d1 = I_{N/2} - I_N`` and
``d2 = I_N - I_{2N}`` the order is ``p = log2(rms(d1) / rms(d2))`` (clamped to :data:`ORDER_RANGE`).
Plain Richardson (``rms(d2) / (1 - 2^-p)``) assumes the error of N samples is that of 2N scaled; it
is not (the planes of N and 2N samples do not nest, and the error is mostly a pattern that moves
with them), so the correlation of d1 and d2 gives the correlation rho of neighbouring levels' errors
and the N image's error is ``rms(d2) / sqrt(1 + 4^-p - 2 rho 2^-p)`` (rho = 1 is plain Richardson).
The reduced frames sample the same error field on a coarser lattice of rays, so their mean squared
error estimates the full frame's. Odd N, N = 1 and pre-integrated compositing take N, 2N, 4N instead.

Pure functions over a render callable ``render(scene, settings) -> image``: nothing here owns state
or imports the Renderer (which calls these).
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from . import settings as vsettings
from .metrics import PSNR_PEAK, psnr_of_rms, rms

__all__ = ["ORDER_RANGE", "REDUCTION", "MIN_SHORT_SIDE_PX", "MAX_TARGET_SAMPLES", "sample_levels", "reduced_size",
           "reduced_settings", "fit_order", "level_correlation", "richardson", "estimate_psnr", "predict_samples",
           "compositing_candidates", "choose_samples"]

ORDER_RANGE = (0.5, 4.0)  # the fitted order p is clamped to this (a noisy ratio must not promise miracles)
REDUCTION = 4  # the estimate's frames are about 1/4 of the width and of the height
MIN_SHORT_SIDE_PX = 32  # ... but at least this many pixels on the short side (capped at the full size)
MAX_TARGET_SAMPLES = 4096  # the most samples per ray --target-psnr picks
ADJUST_MARGIN_DB = 0.5  # --target-psnr's second aim goes this far past: neighbouring N's estimates scatter by tenths
DEFAULT_COMPOSITING = "physical"
NOT_CONVERGING = ("paper",)  # compositing modes without a converged image: no estimate
# modes whose error at usual N is not yet a power law (its correlation between levels still grows with N):
# estimated from N, 2N, 4N (twice the cost), which look above N only (docs/accuracy.md)
FINER_LEVELS = ("preintegrated",)
KEYS = ("psnr_estimate_db", "psnr_estimate_order", "psnr_estimate_correlation", "psnr_estimate_samples",
        "psnr_estimate_seconds", "psnr_estimate_note")


def sample_levels(n: int, finer: bool = False) -> tuple[tuple[int, int, int], int]:
    """(the three sample counts, the index of N among them): (N/2, N, 2N) for an even N; (N, 2N, 4N)
    for N = 1, any odd N (whose half is not a whole number of planes) and where ``finer``."""
    n = max(1, int(n))
    if n % 2 or finer:
        return (n, 2 * n, 4 * n), 0
    return (n // 2, n, 2 * n), 1


def reduced_size(width: int, height: int) -> tuple[int, int]:
    """About 1/REDUCTION of each side, the same aspect, at least MIN_SHORT_SIDE_PX on the short side
    and never more than the full frame."""
    short = min(width, height)
    scale = min(1.0, max(1.0 / REDUCTION, MIN_SHORT_SIDE_PX / short))
    return max(1, round(width * scale)), max(1, round(height * scale))


def reduced_settings(settings, samples: int):
    """The estimate's settings: ``settings`` at the reduced size with exactly ``samples`` planes."""
    w, h = reduced_size(settings.width, settings.height)
    return dataclasses.replace(settings, width=w, height=h, samples_per_ray=int(samples))


def fit_order(rms_d1: float, rms_d2: float) -> tuple[float, str]:
    """``p = log2(rms(d1) / rms(d2))`` clamped to ORDER_RANGE; (p, a note when clamped)."""
    lo, hi = ORDER_RANGE
    if rms_d2 == 0.0:
        return hi, f"the two finer levels agree exactly: order taken as {hi:g}"
    if rms_d1 == 0.0:
        return lo, f"the two coarser levels agree exactly: order taken as {lo:g}"
    p = math.log2(rms_d1 / rms_d2)
    if p < lo:
        return lo, f"the error does not shrink like a power of the step: order clamped from {p:.2f} to {lo:g}"
    if p > hi:
        return hi, f"order clamped from {p:.2f} to {hi:g}"
    return p, ""


def level_correlation(correlation_d: float, order: float) -> float:
    """The correlation rho of the errors of neighbouring levels (and rho^2 two levels apart) that gives the
    observed correlation ``c`` of d1 and d2 under the power law: ``c = (rho q - rho^2 - 1) / (q - 2 rho)``,
    ``q = 2^p + 2^-p``. rho = 1 is a smooth error (plain Richardson), rho = 0 an error pattern that changes
    with the planes (the planes of N and 2N samples do not nest). Clamped to [-1, 1]."""
    q = 2.0 ** order + 2.0 ** -order
    c = correlation_d
    rho = 0.5 * ((q + 2.0 * c) - math.sqrt(max(0.0, q * q + 4.0 * c * c - 4.0)))
    return min(1.0, max(-1.0, rho))


def richardson(images, at: int = 1, peak: float = PSNR_PEAK) -> dict:
    """The estimate from three images at samples per ray each twice the last (:func:`sample_levels`):
    ``{"rms", "psnr_db", "order", "correlation", "note"}`` for the image at index ``at``.

    With e_n the error field of level n (rms s 2^-p per doubling, neighbours correlated rho):
    ``rms(I_at - I_next) = s sqrt(1 + 4^-p - 2 rho 2^-p)``; rho = 1 gives Richardson's
    ``rms(d) / (1 - 2^-p)``. The ratio rms(d1) / rms(d2) is 2^p whatever rho is."""
    i0, i1, i2 = (np.asarray(im, dtype=np.float64) for im in images)
    d1, d2 = i0 - i1, i1 - i2
    r1, r2 = rms(d1), rms(d2)
    if not (math.isfinite(r1) and math.isfinite(r2)):
        return {"rms": None, "psnr_db": None, "order": None, "correlation": None, "note": "non-finite pixel values"}
    if r1 == 0.0 and r2 == 0.0:
        return {"rms": 0.0, "psnr_db": math.inf, "order": None, "correlation": None,
                "note": "the three images are identical"}
    p, note = fit_order(r1, r2)
    # an undefined correlation (one difference zero): 1, the plain Richardson estimate (the larger error)
    rho = level_correlation(float(np.mean(d1 * d2)) / (r1 * r2), p) if r1 > 0.0 and r2 > 0.0 else 1.0
    error = (r1, r2)[at] / math.sqrt(1.0 + 4.0 ** -p - 2.0 * rho * 2.0 ** -p)
    return {"rms": error, "psnr_db": psnr_of_rms(error, peak), "order": p, "correlation": rho, "note": note}


def _result(db, order, correlation, samples, seconds, note) -> dict:
    return dict(zip(KEYS, (db, order, correlation, tuple(samples), seconds, note)))


def estimate_psnr(render, scene, settings, planes: int) -> dict:
    """The estimated PSNR of ``scene`` rendered with ``settings`` at ``planes`` samples per ray, as
    the stats keys ``psnr_estimate_db`` (None where undefined), ``psnr_estimate_order``,
    ``psnr_estimate_samples``, ``psnr_estimate_seconds`` and ``psnr_estimate_note`` (why it is None,
    or what was special). ``planes`` 0: nothing of the volume is in view (the frame is exact)."""
    start = time.perf_counter()
    finer = settings.compositing in FINER_LEVELS
    levels, at = sample_levels(max(1, planes), finer)
    if settings.compositing in NOT_CONVERGING:
        return _result(None, None, None, levels, 0.0, f"{settings.compositing} compositing does not converge as "
                                                      f"the step shrinks: there is no converged image to compare with")
    if planes < 1:
        return _result(math.inf, None, None, levels, 0.0, "the volume is not in view: the frame is the background")
    images = [render(scene, reduced_settings(settings, n)) for n in levels]
    fit = richardson(images, at)
    note = fit["note"]
    if at == 0:
        why = (f"{settings.compositing} compositing" if finer else "N = 1" if planes <= 1
               else f"N = {planes} is odd")
        note = "; ".join(x for x in (f"{why}: levels N, 2N, 4N", note) if x)
    return _result(fit["psnr_db"], fit["order"], fit["correlation"], levels, time.perf_counter() - start, note)


def predict_samples(n: int, psnr_db: float, order: float | None, target_db: float,
                    cap: int = MAX_TARGET_SAMPLES) -> int:
    """``N * 2^((target - psnr) / (20 p log10 2))``, rounded up (to an even count above 1: its estimate
    then takes N/2, N, 2N rather than N, 2N, 4N samples), in [1, cap]: the samples per ray that the
    power law says reach ``target_db``."""
    if psnr_db is None or not math.isfinite(psnr_db) or not order:
        return max(1, min(int(n), cap))  # an exact (or undefined) estimate: nothing to extrapolate
    exponent = (target_db - psnr_db) / (20.0 * order * math.log10(2.0))
    wanted = math.ceil(n * 2.0 ** min(exponent, 64.0) * (1.0 - 1e-9))  # an exact 48.0000001 is 48
    if wanted > 1:
        wanted += wanted % 2
    return max(1, min(cap, wanted))


def compositing_candidates(settings, explicit: bool = False) -> tuple[str, ...]:
    """The compositing modes ``--target-psnr`` tries: the settings' own when the user chose one (or the
    scene sets another than the default), else the default and, where the renderer has it,
    "preintegrated" (which may reach the target with fewer samples)."""
    current = settings.compositing
    if explicit or current != DEFAULT_COMPOSITING:
        return (current,)
    return (current,) + tuple(m for m in ("preintegrated",) if m in vsettings.COMPOSITING_MODES)


def _planes(scene, settings) -> int:
    from .driver.plan import plan_slabs

    plan = plan_slabs(scene, settings)
    return 0 if plan is None else plan.plane_count


def _samples_for_mode(render, scene, settings, target_db: float, cap: int) -> dict:
    """Estimate at the scene's N, predict N' and estimate there, adjust once more if short; the fewest
    samples whose estimate reaches the target (else the last, most adjusted, try)."""
    tries = []

    def at(count):
        est = estimate_psnr(render, scene, dataclasses.replace(settings, samples_per_ray=count), count)
        tries.append((count, est))
        return est

    n = max(1, _planes(scene, settings))
    est = at(n)
    if est["psnr_estimate_db"] is None:
        return {"samples_per_ray": None, "estimate": est}
    for adjust in (False, True):
        db = est["psnr_estimate_db"]
        # short after the prediction: aim past the target by the shortfall and a margin
        aim_db = target_db + max(0.0, target_db - db) + ADJUST_MARGIN_DB if adjust else target_db
        nxt = predict_samples(n, db, est["psnr_estimate_order"], aim_db, cap)
        if adjust:  # at least one more sample, unless fewer already reached the target
            reached = [c for c, e in tries if e["psnr_estimate_db"] >= target_db]
            nxt = min(cap, max(nxt, n + 1))
            if db >= target_db or n >= cap or (reached and nxt >= min(reached)):
                break
        if nxt != n:
            n, est = nxt, at(nxt)
    reaching = [t for t in tries if t[1]["psnr_estimate_db"] >= target_db]
    n, est = min(reaching, key=lambda t: t[0]) if reaching else tries[-1]
    return {"samples_per_ray": n, "estimate": est}


def choose_samples(render, scene, settings, target_db: float, *, explicit_compositing: bool = False,
                   cap: int = MAX_TARGET_SAMPLES) -> dict:
    """Samples per ray (and compositing mode) whose estimated PSNR reaches ``target_db``.

    Per candidate mode (:func:`compositing_candidates`): the estimate at the scene's N, a prediction
    N' from its PSNR and order, the estimate at N', and once more if that is short. The mode needing
    the fewest samples wins (the first on a tie). Returns ``samples_per_ray``, ``compositing``,
    ``psnr_estimate_db``, ``psnr_estimate_order``, ``reached``, ``seconds`` (all estimates) and ``note``;
    ``samples_per_ray`` is None when no mode has an estimate (paper compositing)."""
    start = time.perf_counter()
    best, notes = None, []
    for mode in compositing_candidates(settings, explicit_compositing):
        found = _samples_for_mode(render, scene, dataclasses.replace(settings, compositing=mode), target_db, cap)
        if found["samples_per_ray"] is None:
            notes.append(f"{mode}: {found['estimate']['psnr_estimate_note']}")
            continue
        if best is None or found["samples_per_ray"] < best[1]["samples_per_ray"]:
            best = (mode, found)
    seconds = time.perf_counter() - start
    if best is None:
        return {"samples_per_ray": None, "compositing": settings.compositing, "psnr_estimate_db": None,
                "psnr_estimate_order": None, "reached": False, "seconds": seconds, "note": "; ".join(notes)}
    mode, found = best
    n, est = found["samples_per_ray"], found["estimate"]
    db = est["psnr_estimate_db"]
    note = ""
    if db < target_db:
        note = (f"the cap of {cap} samples per ray falls short of the target" if n >= cap
                else "still short of the target after two adjustments")
    return {"samples_per_ray": n, "compositing": mode, "psnr_estimate_db": db,
            "psnr_estimate_order": est["psnr_estimate_order"], "reached": db >= target_db, "seconds": seconds,
            "note": note}
