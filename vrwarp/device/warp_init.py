"""Warp start-up: once per process, quietly (Warp's own state says whether it has started)."""

from __future__ import annotations

import os
import sys

import warp as wp


def ensure_warp() -> None:
    """Initialise Warp if it has not been, quietly unless VRWARP_VERBOSE is set.

    Warp's runtime is process-wide (``wp.init`` is idempotent); we keep no flag of our own.
    """
    if _started():
        return
    if os.environ.get("VRWARP_VERBOSE"):
        wp.init()
    else:
        wp.config.log_level = wp.LOG_WARNING
        _init_filtering_stderr()


def _started() -> bool:
    """Whether Warp's (process-wide) runtime exists already."""
    try:
        from warp._src import context
    except ImportError:  # another Warp layout: wp.init() is idempotent, the notice filter just runs again
        return False
    return context.runtime is not None


def _init_filtering_stderr() -> None:
    """wp.init(), dropping the native "no CUDA driver" notice a CPU-only machine prints on every run."""
    import tempfile

    sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:  # no usable fd 2 (embedded interpreters): nothing to filter
        wp.init()
        return
    with tempfile.TemporaryFile() as captured:
        os.dup2(captured.fileno(), 2)
        try:
            wp.init()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        captured.seek(0)
        text = captured.read().decode(errors="replace")
    kept = [line for line in text.splitlines(keepends=True) if "Could not find or load the NVIDIA CUDA driver" not in line]
    if kept:
        sys.stderr.write("".join(kept))


def get_device(name: str):
    """The Warp device called ``name``, or an InputError listing those that exist."""
    from ..errors import InputError

    try:
        return wp.get_device(name)
    except Exception as exc:  # noqa: BLE001 - Warp raises plain RuntimeError/ValueError here
        names = ", ".join(d.alias for d in wp.get_devices())
        raise InputError(f"RenderSettings.device: {name!r} is not available here (devices: {names})",
                         field="RenderSettings.device") from exc
