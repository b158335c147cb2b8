"""Colour encoding of frames for 8- and 16-bit files and movies (NumPy only)."""

from __future__ import annotations

import numpy as np



def srgb_encode(linear) -> np.ndarray:
    """Linear values -> sRGB-encoded values (IEC 61966-2-1), clipped to [0, 1], float64."""
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def srgb_decode(encoded) -> np.ndarray:
    """sRGB-encoded values in [0, 1] -> linear, float64 (the inverse of :func:`srgb_encode`)."""
    y = np.asarray(encoded, dtype=np.float64)
    return np.where(y <= 0.04045, y / 12.92, np.power((y + 0.055) / 1.055, 2.4))


def unpremultiply(rgba: np.ndarray) -> np.ndarray:
    """Premultiplied RGBA -> straight RGB + alpha (pixels with alpha 0 keep RGB 0)."""
    rgba = np.asarray(rgba, dtype=np.float64)
    a = rgba[..., 3:4]
    rgb = np.divide(rgba[..., :3], a, out=np.zeros_like(rgba[..., :3]), where=a > 0)
    return np.concatenate([rgb, np.clip(a, 0.0, 1.0)], axis=-1)


def quantize(x, bits: int) -> np.ndarray:
    """Values in [0, 1] -> unsigned integers with round-half-up."""
    scale = (1 << bits) - 1
    dtype = np.uint8 if bits == 8 else np.uint16
    return np.floor(np.clip(x, 0.0, 1.0) * scale + 0.5).astype(dtype)


def display_rgb8(rgba) -> np.ndarray:
    """An (H, W, 3) uint8 sRGB picture of a linear RGBA frame over black (for movies and previews)."""
    rgb = np.asarray(rgba, dtype=np.float64)[..., :3]
    return quantize(srgb_encode(rgb), 8)


def encode_8bit_or_16bit(rgba, fmt: str, premultiplied: bool = True, opaque: bool = False) -> np.ndarray:
    """The stored pixels of a PNG (uint8 RGBA), TIFF (uint16 RGBA) or JPEG (uint8 RGB) frame.

    ``opaque``: alpha 1 everywhere, RGB as rendered (the image over black, or over the render's
    background when one was set): what a viewer should show for a render over a background."""
    rgba = np.asarray(rgba, dtype=np.float64)
    if fmt == "jpeg":
        return quantize(srgb_encode(rgba[..., :3]), 8)
    if opaque:
        straight = np.concatenate([rgba[..., :3], np.ones(rgba.shape[:-1] + (1,))], axis=-1)
    else:
        straight = unpremultiply(rgba) if premultiplied else np.concatenate(
            [rgba[..., :3], np.clip(rgba[..., 3:4], 0, 1)], axis=-1)
    enc = np.concatenate([srgb_encode(straight[..., :3]), straight[..., 3:4]], axis=-1)
    return quantize(enc, 16 if fmt == "tiff" else 8)


# ----------------------------------------------------------------------------- names
