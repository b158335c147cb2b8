"""Image output: frames to files. The only module of vrwarp that imports OpenImageIO.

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

import contextlib
import errno
import hashlib
import json
import os
from pathlib import Path

import numpy as np

import OpenImageIO as oiio

from ..errors import InputError, RenderError
from .colour import encode_8bit_or_16bit, srgb_decode
from .names import EXTENSIONS, format_of, sidecar_name, temp_name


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
    from .._version import __version__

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


def _spec_and_pixels(rgba, fmt: str, metadata, premultiplied: bool, exr_pixel_type: str, compression,
                     opaque) -> tuple:
    """The OpenImageIO spec and the stored pixels of a frame in ``fmt``."""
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
        # a render over an authored background is an opaque picture (None: opaque exactly then)
        pixels = encode_8bit_or_16bit(img, fmt, premultiplied, (not premultiplied) if opaque is None else opaque)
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
    return spec, pixels


def write_frame(path, rgba, metadata: dict | None = None, format: str | None = None, *,
                premultiplied: bool = True, exr_pixel_type: str = "half", compression: str | None = None,
                opaque: bool | None = None) -> Path:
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
    spec, pixels = _spec_and_pixels(rgba, fmt, metadata, premultiplied, exr_pixel_type, compression, opaque)

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RenderError(f"{path}: cannot create the folder: {exc.strerror or exc}") from None
    data = _encode(path, fmt, spec, pixels)
    _check_decodes(path, data, spec)
    _store_verified(path, data)
    return path


# ----------------------------------------------------------------------------- encode, verify, store
#
# A frame is encoded into memory first (a memfd on Linux: no encoder ever writes to the disk, so a
# full disk cannot make libjpeg call exit()), decoded back in memory to check it, then written by
# Python with checked writes, fsynced, read back and compared byte for byte (SHA-256), and only
# then renamed to its final name; a sidecar with its size and hash is what --resume checks.


def _encode(path: Path, fmt: str, spec, pixels) -> bytes:
    """The file's bytes, as OpenImageIO encodes them."""
    with _scratch(path) as name:
        out = oiio.ImageOutput.create(f"frame{EXTENSIONS[fmt]}")
        if out is None:
            raise RenderError(f"{path}: OpenImageIO has no writer for {fmt}: {oiio.geterror()}")
        if not out.open(name, spec):
            raise RenderError(f"{path}: cannot encode: {out.geterror()}")
        ok = out.write_image(pixels)
        err = out.geterror() if not ok else ""
        if not out.close() and ok:
            ok, err = False, out.geterror()
        if not ok:
            raise RenderError(f"{path}: encoding failed: {err}")
        with open(name, "rb") as f:
            return f.read()


class _scratch:
    """A file name for the encoder: an anonymous in-memory file where the OS has them, else a
    temporary file in the system's temporary folder (removed afterwards)."""

    def __init__(self, path: Path):
        self.path, self.fd, self.name = path, None, None

    def __enter__(self) -> str:
        if hasattr(os, "memfd_create") and os.path.isdir("/proc/self/fd"):
            self.fd = os.memfd_create("vrwarp-frame")
            self.name = f"/proc/self/fd/{self.fd}"
        else:
            import tempfile

            self.fd, self.name = tempfile.mkstemp(suffix=self.path.suffix)
        return self.name

    def __exit__(self, *exc) -> None:
        os.close(self.fd)
        if not self.name.startswith("/proc/"):
            try:
                os.unlink(self.name)
            except OSError:
                pass


def _check_decodes(path: Path, data: bytes, spec) -> None:
    """The encoded bytes decode to an image of the frame's size and channels, with no decoder error."""
    scratch = _scratch(path)
    with scratch as name:
        os.pwrite(scratch.fd, data, 0)
        problem = _decode_problem(name, spec.width, spec.height, spec.nchannels)
    if problem:
        raise RenderError(f"{path}: the encoded frame does not read back: {problem}")


def _decode_problem(name: str, width: int | None = None, height: int | None = None,
                    channels: int | None = None) -> str:
    """'' when ``name`` decodes whole (all pixels, no decoder error, the expected size), else why not."""
    inp = oiio.ImageInput.open(name)
    if inp is None:
        return oiio.geterror() or "not an image"
    try:
        s = inp.spec()
        if width is not None and (s.width, s.height) != (width, height):
            return f"size {s.width}x{s.height}, expected {width}x{height}"
        if channels is not None and s.nchannels != channels:
            return f"{s.nchannels} channels, expected {channels}"
        pixels = inp.read_image(0, 0, 0, s.nchannels, "unknown")
        err = inp.geterror()
        if pixels is None or err:
            return err or "pixels unreadable"
    finally:
        inp.close()
    return ""


def _write_all(fd: int, data: bytes) -> int:
    """os.write until every byte is out (a short write is retried; ENOSPC raises OSError)."""
    view = memoryview(data)
    done = 0
    while done < len(view):
        n = os.write(fd, view[done:])
        if n <= 0:
            break
        done += n
    return done


def _write_file(target: Path, data: bytes) -> None:
    """``data`` into ``target`` (created exclusively), fsynced, and read back identical."""
    fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)  # the name is this process's own
    try:
        written = _write_all(fd, data)
        if written != len(data):
            raise OSError(errno.ENOSPC, f"short write: {written} of {len(data)} bytes")
        os.fsync(fd)
    finally:
        os.close(fd)
    back = target.read_bytes()
    if len(back) != len(data) or hashlib.sha256(back).digest() != hashlib.sha256(data).digest():
        raise OSError(errno.EIO, f"read back {len(back)} bytes that differ from the {len(data)} written")


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def _folder_lock(folder: Path):
    """An exclusive lock on ``folder`` (flock on the folder itself: no file of its own) while a frame and its
    sidecar are renamed in. Two renders writing the same frame then leave one writer's pair, not one's frame
    beside the other's check (their bytes differ: metadata holds each render's time). Where flock is not
    available (not POSIX) the renames go unlocked."""
    try:
        import fcntl

        fd = os.open(folder, os.O_RDONLY)
    except (ImportError, OSError):
        yield
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # releases the lock


def _store_verified(path: Path, data: bytes) -> None:
    """Write the frame and its sidecar under temporary names, verify both, rename both into place."""
    tmp, side, side_tmp = temp_name(path), sidecar_name(path), temp_name(sidecar_name(path), "")
    check = json.dumps({"size": len(data), "sha256": hashlib.sha256(data).hexdigest()}).encode()
    try:
        _write_file(tmp, data)
        _write_file(side_tmp, check)
        with _folder_lock(path.parent):
            os.replace(tmp, path)
            os.replace(side_tmp, side)
        _fsync_dir(path.parent)
    except OSError as exc:
        raise RenderError(f"{path}: write failed: {exc.strerror or exc}; nothing was left under this name") \
            from None
    finally:
        for t in (tmp, side_tmp):
            try:
                t.unlink()
            except OSError:
                pass


def frame_complete(path, width: int | None = None, height: int | None = None) -> bool:
    """True when ``path`` is a frame this writer finished: its sidecar's size and SHA-256 match the
    file, and it decodes whole (at ``width`` x ``height`` when given). What ``--resume`` trusts."""
    path = Path(path)
    try:
        if not path.is_file():
            return False
        check = json.loads(sidecar_name(path).read_text())
        data = path.read_bytes()
    except (OSError, ValueError):
        return False
    if not isinstance(check, dict) or check.get("size") != len(data) or \
            check.get("sha256") != hashlib.sha256(data).hexdigest():
        return False
    return not _decode_problem(str(path), width, height)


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


def encode_image(rgba, fmt: str = "png", *, premultiplied: bool = True, opaque: bool | None = None) -> bytes:
    """A frame's file bytes in memory (for notebooks and previews), verified to decode."""
    fmt = format_of("", fmt)
    spec, pixels = _spec_and_pixels(rgba, fmt, {}, premultiplied, "half", None, opaque)
    where = Path(f"image{EXTENSIONS[fmt]}")
    data = _encode(where, fmt, spec, pixels)
    _check_decodes(where, data, spec)
    return data
