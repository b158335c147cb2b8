"""Image error metrics shared by the per-frame error estimate (:mod:`vrwarp.estimate`) and the
accuracy study (:mod:`vrwarp.studies.accuracy`), so both mean the same thing by "PSNR":

linear RGBA, every pixel and all four channels, in float64; ``PSNR = 20 log10(peak / RMS)`` with
peak 1 (full alpha, nominal white). Pure NumPy; imports only :mod:`vrwarp.errors`.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import InputError

PSNR_PEAK = 1.0

__all__ = ["PSNR_PEAK", "pair", "rms", "rmse", "psnr", "psnr_of_rms"]


def pair(image, reference) -> tuple[np.ndarray, np.ndarray]:
    """Both images as float64 arrays of one shape (an error naming the shapes otherwise)."""
    a = np.asarray(image, dtype=np.float64)
    b = np.asarray(reference, dtype=np.float64)
    if a.shape != b.shape:
        raise InputError(f"error metrics: image shape {a.shape} differs from the reference's {b.shape}")
    if a.size == 0:
        raise InputError("error metrics: empty images")
    return a, b


def rms(values) -> float:
    """Root mean square of every element (a difference image: every pixel and channel)."""
    v = np.asarray(values, dtype=np.float64)
    return float(np.sqrt(np.mean(v * v)))


def rmse(image, reference) -> float:
    """Root mean square difference over every pixel and channel (linear RGBA)."""
    a, b = pair(image, reference)
    return rms(a - b)


def psnr_of_rms(rms_error: float, peak: float = PSNR_PEAK) -> float:
    """``20 log10(peak / rms_error)`` in dB; ``inf`` for a zero error."""
    rms_error = float(rms_error)
    return math.inf if rms_error == 0.0 else 20.0 * math.log10(peak / rms_error)


def psnr(image, reference, peak: float = PSNR_PEAK) -> float:
    """``10 log10(peak^2 / MSE)`` in dB; ``inf`` for identical images."""
    a, b = pair(image, reference)
    mse = float(np.mean((a - b) ** 2))
    return math.inf if mse == 0.0 else 10.0 * math.log10(peak * peak / mse)
