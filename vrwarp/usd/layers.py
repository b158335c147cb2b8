"""Before a stage is opened: every layer it will read is a regular file, and text layers are UTF-8.

USD blocks forever reading a FIFO (as a root layer, sublayer, reference or payload), and a
non-UTF-8 byte anywhere in a ``.usda`` (a comment too) makes its error unprintable. Each layer is
opened on its own first (no composition; USD keeps it for the stage), its composition
dependencies are checked in turn, and a missing one is reported in our words.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from pxr import Sdf, Tf

from ..errors import SceneFileError
from .attrs import first_line

CRATE_MAGIC = b"PXR-USDC"  # binary .usdc / .usd layers
TEXT_LAYER_BYTES_MAX = 512 * 2**20  # a text layer bigger than this is not checked for UTF-8 (USD reads it)


def check_layers(root: Path) -> tuple[list[str], list]:
    """Check ``root`` and every layer it pulls in; returns (warnings for dependencies not found, the
    opened layers). Hold the layers while the stage opens: USD then reuses them instead of parsing
    each file a second time."""
    warnings, layers, seen, todo = [], [], set(), [(Path(root), None)]
    while todo:
        path, referrer = todo.pop()
        real = os.path.realpath(path)
        if real in seen:
            continue
        seen.add(real)
        what = f"{path}" if referrer is None else f"{path} (used by {referrer})"
        try:
            st = os.stat(path)
        except OSError as exc:
            if referrer is None:
                raise SceneFileError(f"{path}: scene file not readable ({exc.strerror})") from None
            warnings.append(f"layer {path} (used by {referrer}) not found ({exc.strerror}); the scene is read "
                            f"without it")
            continue
        if not stat.S_ISREG(st.st_mode):
            raise SceneFileError(f"{what}: not a regular file (a FIFO, device or folder); USD layers must be files")
        _check_text(path, st.st_size, what)
        cannot = "cannot open the USD stage" if referrer is None else "cannot read the USD layer"
        try:
            layer = Sdf.Layer.FindOrOpen(str(path))
        except Tf.ErrorException as exc:
            raise SceneFileError(f"{what}: {cannot}: {first_line(exc)}") from None
        if layer is None:
            raise SceneFileError(f"{what}: {cannot}")
        layers.append(layer)
        for dep in layer.GetCompositionAssetDependencies():
            if not dep or "://" in dep or dep.startswith("anon:"):
                continue
            todo.append((Path(layer.ComputeAbsolutePath(dep)), path))
    return warnings, layers


def _check_text(path: Path, size: int, what: str) -> None:
    """A text layer decodes as UTF-8 (else an error with the line and byte)."""
    with open(path, "rb") as f:
        if f.read(len(CRATE_MAGIC)) == CRATE_MAGIC or size > TEXT_LAYER_BYTES_MAX:
            return
        f.seek(0)
        data = f.read()
    try:
        data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise SceneFileError(f"{what}: line {line}: byte 0x{data[exc.start]:02x} is not UTF-8 text "
                             f"(USD text layers are UTF-8; re-save the file as UTF-8)") from None


class usd_stderr_dropped:
    """Drop USD's own stderr lines about layers already reported in our words (fd 2, for the block)."""

    PATTERNS = ("Could not load sublayer", "Could not open asset", "Could not resolve asset", "_ReportErrors")

    def __init__(self, active: bool):
        self.active, self.saved, self.captured = active, None, None

    def __enter__(self):
        if not self.active:
            return self
        import sys
        import tempfile

        sys.stderr.flush()
        try:
            self.saved = os.dup(2)
        except OSError:
            return self
        self.captured = tempfile.TemporaryFile()
        os.dup2(self.captured.fileno(), 2)
        return self

    def __exit__(self, *exc) -> None:
        if self.saved is None:
            return
        import sys

        os.dup2(self.saved, 2)
        os.close(self.saved)
        self.captured.seek(0)
        text = self.captured.read().decode(errors="replace")
        self.captured.close()
        kept = [line for line in text.splitlines(keepends=True) if not any(p in line for p in self.PATTERNS)]
        if kept:
            sys.stderr.write("".join(kept))
