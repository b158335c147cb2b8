"""NumPy files: a .npy (memory-mapped) or one member of a .npz, for :func:`vrwarp.io.readers.read_array`."""

from __future__ import annotations

import numpy as np

from ...errors import SceneFileError


def _load_npy(path, format: str, key: str, key_name: str, fail) -> np.ndarray:
    """The array of a .npy (memory-mapped) or one member of a .npz, unsliced."""
    try:
        if format == "npy":
            raw = np.load(path, mmap_mode="r", allow_pickle=False)
        else:
            with np.load(path, allow_pickle=False) as z:
                keys = list(z.keys())
                if key:
                    if key not in keys:
                        raise fail("key", f"has no array {key!r} (it has: {', '.join(keys) or 'none'})")
                    raw = z[key]
                elif len(keys) == 1:
                    raw = z[keys[0]]
                else:
                    raise fail("key", f"holds {len(keys)} arrays ({', '.join(keys)}); author {key_name} to pick one")
    except SceneFileError:
        raise
    except (OSError, ValueError, EOFError) as exc:
        raise fail("path", f"cannot read as .{format}: {_first_line(exc)}") from None
    if not isinstance(raw, np.ndarray):
        raise fail("path", "does not hold an array")
    return raw


def _first_line(exc) -> str:
    for line in str(exc).strip().splitlines():
        if line.strip():
            return line.strip()
    return type(exc).__name__
