"""Frame file names: formats from extensions, frame-number patterns, temporary names (no I/O library)."""

from __future__ import annotations

import os
import re
import socket
from pathlib import Path

from ..errors import InputError

FORMATS = {"exr": "exr", "png": "png", "jpg": "jpeg", "jpeg": "jpeg", "tif": "tiff", "tiff": "tiff"}
EXTENSIONS = {"exr": ".exr", "png": ".png", "jpeg": ".jpg", "tiff": ".tif"}
TEMP_MARK = ".partial-"
SIDECAR_SUFFIX = ".vrwarp-check"  # a frame's size and SHA-256, beside it
_TEMP_OWNER = re.compile(r"(.+)-(\d+)(?:\.[^.]*)?$")  # host-pid[.ext] after TEMP_MARK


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


def _host() -> str:
    """This machine's name as it goes into temporary names (letters, digits, '-' and '_' only)."""
    return re.sub(r"[^A-Za-z0-9_-]", "_", socket.gethostname()) or "host"


def temp_name(path: Path, suffix: str | None = None) -> Path:
    """The temporary name a file is written under before it is renamed to ``path``: hidden, in the same
    folder, carrying the writer's host and pid (so another run in the folder can tell whose it is)."""
    path = Path(path)
    suffix = path.suffix if suffix is None else suffix
    return path.with_name(f".{path.name}{TEMP_MARK}{_host()}-{os.getpid()}{suffix}")


def sidecar_name(path: Path) -> Path:
    """The hidden file beside a frame that records its size and SHA-256 (what ``--resume`` checks)."""
    path = Path(path)
    return path.with_name(f".{path.name}{SIDECAR_SUFFIX}")


def _owner_gone(host: str, pid: int) -> bool:
    """True when the process that owns a temporary file has ended (on another host: unknown, False)."""
    if host != _host():
        return False
    if pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except (PermissionError, OSError):
        return False  # it exists (another user's process) or cannot be asked
    return False


def stale_temps(path) -> list[Path]:
    """Temporary files of ``path`` (and of its sidecar) whose writing process has ended on this host.

    Another live run's temporary files are never included, nor those of other hosts."""
    path = Path(path)
    if not path.parent.is_dir():
        return []
    out = []
    for prefix in (f".{path.name}{TEMP_MARK}", f".{sidecar_name(path).name}{TEMP_MARK}"):
        for p in path.parent.iterdir():
            if not p.name.startswith(prefix):
                continue
            m = _TEMP_OWNER.match(p.name[len(prefix):])
            if m is None or _owner_gone(m.group(1), int(m.group(2))):
                out.append(p)
    return sorted(set(out))


# ----------------------------------------------------------------------------- metadata
