"""Process 5, image output: frames to files. The only module of vrwarp that imports OpenImageIO.

- EXR (default): half float, zip, linear RGB, premultiplied alpha, metadata typed.
- PNG / TIFF: sRGB-encoded by vrwarp (OpenImageIO applies no transfer curve),
  un-premultiplied first and stored as unassociated alpha, so the sRGB curve is
  applied exactly once and OpenImageIO does not divide by alpha again. PNG is
  8-bit, TIFF 16-bit.
- JPEG: no alpha channel; the premultiplied RGB (the image over black, or over
  the render's background) is sRGB-encoded, 8-bit.

Every file is written under a temporary name in the destination folder and
renamed into place (``os.replace``), so an interrupted render never leaves a
truncated frame under the final name.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import numpy as np

import OpenImageIO as oiio

from .errors import InputError, RenderError

FORMATS = {"exr": "exr", "png": "png", "jpg": "jpeg", "jpeg": "jpeg", "tif": "tiff", "tiff": "tiff"}
EXTENSIONS = {"exr": ".exr", "png": ".png", "jpeg": ".jpg", "tiff": ".tif"}
TEMP_MARK = ".partial-"


# ----------------------------------------------------------------------------- colour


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


def display_rgb8(rgba, premultiplied: bool = True) -> np.ndarray:
    """An (H, W, 3) uint8 sRGB picture of a linear RGBA frame over black (for movies and previews)."""
    rgb = np.asarray(rgba, dtype=np.float64)[..., :3]
    return quantize(srgb_encode(rgb), 8)


def encode_8bit_or_16bit(rgba, fmt: str, premultiplied: bool = True) -> np.ndarray:
    """The stored pixels of a PNG (uint8 RGBA), TIFF (uint16 RGBA) or JPEG (uint8 RGB) frame."""
    rgba = np.asarray(rgba, dtype=np.float64)
    if fmt == "jpeg":
        return quantize(srgb_encode(rgba[..., :3]), 8)
    straight = unpremultiply(rgba) if premultiplied else np.concatenate(
        [rgba[..., :3], np.clip(rgba[..., 3:4], 0, 1)], axis=-1)
    enc = np.concatenate([srgb_encode(straight[..., :3]), straight[..., 3:4]], axis=-1)
    return quantize(enc, 16 if fmt == "tiff" else 8)


# ----------------------------------------------------------------------------- names


def format_of(path, fmt: str | None = None) -> str:
    """The canonical format name (exr, png, jpeg, tiff) of a path or an explicit format."""
    if fmt is not None:
        key = str(fmt).lower().lstrip(".")
        if key not in FORMATS:
            raise InputError(f"format: expected one of exr, png, jpeg, tiff; got {fmt!r}")
        return FORMATS[key]
    ext = Path(path).suffix.lower().lstrip(".")
    if ext not in FORMATS:
        raise InputError(f"{path}: cannot tell the image format from the extension {Path(path).suffix!r} "
                         f"(expected .exr, .png, .jpg, .tif)")
    return FORMATS[ext]


_HASHES = re.compile(r"#+")
_PRINTF = re.compile(r"%(0?)(\d*)d")


def has_frame_token(pattern: str) -> bool:
    return bool(_HASHES.search(pattern) or _PRINTF.search(pattern))


def expand_pattern(pattern: str, frame: int) -> str:
    """File name of ``frame`` from a pattern.

    A run of ``#`` is the frame zero-padded to the run's length (``####`` -> 0007),
    ``%04d``/``%d`` work as in printf. A pattern without either gets
    ``.NNNN`` (4 digits) inserted before its extension: ``silicon.exr`` ->
    ``silicon.0007.exr``.
    """
    frame = int(frame)

    def pad(width: int) -> str:
        return f"-{abs(frame):0{width}d}" if frame < 0 else f"{frame:0{width}d}"

    if has_frame_token(pattern):
        out = _HASHES.sub(lambda m: pad(len(m.group(0))), pattern)
        return _PRINTF.sub(lambda m: pad(int(m.group(2) or 1)), out)
    p = Path(pattern)
    suffix = p.suffix
    stem = pattern[: len(pattern) - len(suffix)] if suffix else pattern
    return f"{stem}.{pad(4)}{suffix}"


def temp_name(path: Path) -> Path:
    """The temporary name a frame is written under before it is renamed to ``path``."""
    return path.with_name(f".{path.name}{TEMP_MARK}{os.getpid()}{path.suffix}")


def stale_temps(path) -> list[Path]:
    """Temporary files of ``path`` left behind by interrupted runs."""
    path = Path(path)
    if not path.parent.is_dir():
        return []
    prefix = f".{path.name}{TEMP_MARK}"
    return [p for p in path.parent.iterdir() if p.name.startswith(prefix)]


# ----------------------------------------------------------------------------- metadata


def _flatten(meta: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in meta.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + ":"))
        else:
            out[key] = v
    return out


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, (str, int, float, bool)) or v is None:
        return v
    return str(v)


def _set_attributes(spec, metadata: dict, fmt: str) -> None:
    from . import __version__

    spec.attribute("Software", f"vrwarp {__version__}")
    spec.attribute("ImageDescription", json.dumps(_jsonable(metadata), sort_keys=True))
    for key, value in _flatten(metadata).items():
        name = key if key.startswith("vrwarp:") else f"vrwarp:{key}"
        if fmt == "exr":  # typed
            if isinstance(value, (bool, np.bool_)):
                spec.attribute(name, int(value))
            elif isinstance(value, (int, np.integer)):
                spec.attribute(name, int(value))
            elif isinstance(value, (float, np.floating)):
                spec.attribute(name, float(value))
            elif isinstance(value, str):
                spec.attribute(name, value)
            elif value is None:
                spec.attribute(name, "none")
            else:
                spec.attribute(name, json.dumps(_jsonable(value)))
        elif fmt == "png":  # PNG keeps string attributes only (tEXt chunks)
            spec.attribute(name, value if isinstance(value, str) else json.dumps(_jsonable(value)))
    fps = metadata.get("fps")
    if fmt == "exr" and isinstance(fps, (int, float)) and fps > 0:
        num = int(round(fps * 1000))
        den = 1000
        if float(fps).is_integer():
            num, den = int(fps), 1
        spec.attribute("FramesPerSecond", oiio.TypeDesc("rational"), (num, den))


# ----------------------------------------------------------------------------- write / read


def write_frame(path, rgba, metadata: dict | None = None, format: str | None = None, *,
                premultiplied: bool = True, exr_pixel_type: str = "half", compression: str | None = None) -> Path:
    """Write a linear float RGBA frame ``(H, W, 4)`` atomically; returns the final path.

    ``format`` (exr, png, jpeg, tiff) defaults to the path's extension.
    ``premultiplied`` says whether RGB is premultiplied by alpha (true for the
    default black background; with another background RGB is already composited
    and 8/16-bit formats store it as is). ``metadata`` keys become
    ``vrwarp:<key>`` attributes (typed in EXR, strings in PNG) and the whole dict
    is mirrored as JSON in ``ImageDescription`` for every format.
    """
    path = Path(path)
    fmt = format_of(path, format)
    img = np.asarray(rgba)
    if img.ndim != 3 or img.shape[2] != 4:
        raise InputError(f"write_frame: expected an (H, W, 4) RGBA array, got shape {img.shape}")
    h, w = img.shape[:2]
    metadata = dict(metadata or {})
    if fmt == "exr":
        if exr_pixel_type not in ("half", "float"):
            raise InputError(f"exr_pixel_type: expected half or float, got {exr_pixel_type!r}")
        pixels = np.ascontiguousarray(img, dtype=np.float32)
        spec = oiio.ImageSpec(w, h, 4, exr_pixel_type)
        spec.attribute("compression", compression or "zip")
        spec.attribute("oiio:ColorSpace", "lin_rec709")
    else:
        pixels = encode_8bit_or_16bit(img, fmt, premultiplied)
        channels = 3 if fmt == "jpeg" else 4
        spec = oiio.ImageSpec(w, h, channels, "uint16" if fmt == "tiff" else "uint8")
        spec.attribute("oiio:ColorSpace", "sRGB")
        if fmt == "png":
            spec.attribute("png:compressionLevel", 6)
        elif fmt == "jpeg":
            spec.attribute("Compression", compression or "jpeg:92")
        elif fmt == "tiff":
            spec.attribute("compression", compression or "zip")
        if channels == 4:
            spec.attribute("oiio:UnassociatedAlpha", 1)
    if spec.nchannels == 4:
        spec.channelnames = ("R", "G", "B", "A")
        spec.alpha_channel = 3
    else:
        spec.channelnames = ("R", "G", "B")
    _set_attributes(spec, metadata, fmt)

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_name(path)
    try:
        out = oiio.ImageOutput.create(str(tmp))
        if out is None:
            raise RenderError(f"{path}: OpenImageIO has no writer for {fmt}: {oiio.geterror()}")
        if not out.open(str(tmp), spec):
            raise RenderError(f"{path}: cannot open for writing: {out.geterror()}")
        ok = out.write_image(pixels)
        err = out.geterror() if not ok else ""
        if not out.close() and ok:
            ok, err = False, out.geterror()
        if not ok:
            raise RenderError(f"{path}: write failed: {err}")
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise
    return path


def read_image(path, *, native: bool = True) -> tuple[np.ndarray, dict]:
    """Read an image back as stored: (pixels (H, W, C), attributes).

    With ``native`` the pixels keep the file's type (uint8 PNG/JPEG, uint16 TIFF,
    float16/float32 EXR) and 8/16-bit alpha stays unassociated, exactly as
    written; otherwise float32. Attributes are the file's metadata by name.
    """
    path = Path(path)
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)
    inp = oiio.ImageInput.open(str(path), config)
    if inp is None:
        raise InputError(f"{path}: cannot read image: {oiio.geterror()}")
    try:
        spec = inp.spec()
        pixels = inp.read_image(0, 0, 0, spec.nchannels, "unknown" if native else "float")
        if pixels is None:
            raise InputError(f"{path}: cannot read pixels: {inp.geterror()}")
        attrs = {a.name: a.value for a in spec.extra_attribs}
    finally:
        inp.close()
    pixels = np.asarray(pixels).reshape(spec.height, spec.width, spec.nchannels)
    return pixels, attrs


def image_size(path) -> tuple[int, int] | None:
    """(width, height) of a complete, readable image file, else None (missing or unreadable)."""
    path = Path(path)
    if not path.is_file():
        return None
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        oiio.geterror()
        return None
    try:
        spec = inp.spec()
        return (spec.width, spec.height)
    finally:
        inp.close()


def read_linear(path) -> np.ndarray:
    """A written frame back as linear premultiplied float32 RGBA (sRGB decoded for 8/16-bit files)."""
    pixels, _ = read_image(path, native=False)
    img = np.asarray(pixels, dtype=np.float64)
    if format_of(path) == "exr":
        out = img
    else:
        rgb = srgb_decode(img[..., :3])
        alpha = img[..., 3:4] if img.shape[2] == 4 else np.ones(img.shape[:2] + (1,))
        out = np.concatenate([rgb * alpha if img.shape[2] == 4 else rgb, alpha], axis=-1)
    if out.shape[2] == 3:
        out = np.concatenate([out, np.ones(out.shape[:2] + (1,))], axis=-1)
    return out.astype(np.float32)


# ----------------------------------------------------------------------------- movie (optional, PyAV)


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

    def add(self, rgba, premultiplied: bool = True) -> None:
        rgb = display_rgb8(rgba, premultiplied)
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


__all__ = ["FORMATS", "MovieWriter", "display_rgb8", "expand_pattern", "format_of", "has_frame_token",
           "image_size", "movie_available", "read_image", "srgb_decode", "srgb_encode", "stale_temps",
           "temp_name", "unpremultiply", "write_frame"]
