"""Opening a reader's file: whole-file reads (gzip detected from the content) and file-naming errors."""

from __future__ import annotations

import gzip
import zlib
from pathlib import Path

from ...errors import SceneFileError


def _err(path, msg: str, line: int | None = None) -> SceneFileError:
    """A SceneFileError naming the file and, where there is one, the line."""
    where = f"{path}, line {line}" if line else f"{path}"
    return SceneFileError(f"{where}: {msg}")


def _read_bytes(path) -> bytes:
    """The whole file, gunzipped when it starts with the gzip magic bytes."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except IsADirectoryError:
        raise _err(p, "cannot read: is a directory") from None
    except OSError as exc:
        raise _err(p, f"cannot read: {exc.strerror or exc}") from None
    if data[:2] == b"\x1f\x8b":
        try:
            data = gzip.decompress(data)
        except (OSError, EOFError, zlib.error) as exc:
            raise _err(p, f"gzip-compressed data is corrupt or truncated ({exc})") from None
    return data
