"""Frames into an MP4 with PyAV (the optional ``movie`` extra)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..errors import InputError
from .colour import display_rgb8
from .names import temp_name



def movie_available() -> bool:
    try:
        import av  # noqa: F401
    except ImportError:
        return False
    return True


class MovieWriter:
    """Encode frames into an MP4 (H.264, yuv420p) with PyAV, the ``movie`` extra.

    Frames are linear RGBA; they are shown over black, sRGB-encoded. Odd sizes are
    padded by one pixel (H.264 in 4:2:0 needs even dimensions).
    """

    def __init__(self, path, fps: float, width: int, height: int, codec: str = "libx264"):
        try:
            import av
        except ImportError as exc:
            raise InputError("--movie needs PyAV: pip install 'vrwarp[movie]' (or pip install av)") from exc
        from fractions import Fraction

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = temp_name(self.path)
        self._av = av
        self.width, self.height = width + (width % 2), height + (height % 2)
        self._container = av.open(str(self._tmp), mode="w", format=self.path.suffix.lstrip(".") or "mp4")
        rate = Fraction(fps).limit_denominator(1001) if fps > 0 else Fraction(24)
        self._stream = self._container.add_stream(codec, rate=rate)
        self._stream.width, self._stream.height = self.width, self.height
        self._stream.pix_fmt = "yuv420p"
        self.frames = 0

    def add(self, rgba) -> None:
        rgb = display_rgb8(rgba)
        h, w = rgb.shape[:2]
        if (w, h) != (self.width, self.height):
            rgb = np.pad(rgb, ((0, self.height - h), (0, self.width - w), (0, 0)), mode="edge")
        frame = self._av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24")
        for packet in self._stream.encode(frame):
            self._container.mux(packet)
        self.frames += 1

    def close(self) -> Path:
        for packet in self._stream.encode():
            self._container.mux(packet)
        self._container.close()
        os.replace(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        try:
            self._container.close()
        except Exception:  # noqa: BLE001 - best effort on the error path
            pass
        try:
            self._tmp.unlink()
        except OSError:
            pass
