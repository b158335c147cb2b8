"""NumPy files: a .npy (memory-mapped) or one member of a .npz, for :func:`vrwarp.io.readers.read_array`."""

from __future__ import annotations

import math

import numpy as np

from ...errors import SceneFileError
from ._files import memory_budget, regular_file


def _load_npy(path, format: str, key: str, key_name: str, fail) -> np.ndarray:
    """The array of a .npy (memory-mapped) or one member of a .npz, unsliced."""
    try:
        regular_file(path)
    except SceneFileError as exc:
        raise fail("path", str(exc).split(": ", 1)[-1]) from None
    try:
        if format == "npy":
            raw = np.load(path, mmap_mode="r", allow_pickle=False)
        else:
            with np.load(path, allow_pickle=False) as z:
                keys = list(z.keys())
                if key:
                    if key not in keys:
                        raise fail("key", f"has no array {key!r} (it has: {', '.join(keys) or 'none'})")
                    name = key
                elif len(keys) == 1:
                    name = keys[0]
                else:
                    raise fail("key", f"holds {len(keys)} arrays ({', '.join(keys)}); author {key_name} to pick one")
                _check_member(z, name, fail)
                raw = z[name]
    except SceneFileError:
        raise
    except MemoryError:
        raise fail("path", "not enough memory to load the array") from None
    except (OSError, ValueError, EOFError) as exc:
        raise fail("path", f"cannot read as .{format}: {_first_line(exc)}") from None
    if not isinstance(raw, np.ndarray):
        raise fail("path", "does not hold an array")
    return raw


def _check_member(z, name: str, fail) -> None:
    """Before an .npz member is inflated: its .npy header and the zip's own size agree, and it fits
    the memory budget (a zip bomb or a lying header is refused, not allocated)."""
    info = z.zip.getinfo(name if name.endswith(".npy") else f"{name}.npy")
    with z.zip.open(info) as f:
        version = np.lib.format.read_magic(f)
        read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                       else np.lib.format.read_array_header_2_0)
        shape, _, dtype = read_header(f)
        header = f.tell() if f.seekable() else None
    if dtype.hasobject:
        raise fail("path", f"member {name!r} holds Python objects, not numbers")
    need = math.prod(shape) * dtype.itemsize
    if header is not None and info.file_size != header + need:
        raise fail("path", f"member {name!r}: its header says {shape} {dtype} ({need:,} bytes) but the zip holds "
                           f"{info.file_size - header:,} bytes of data")
    budget = memory_budget()
    if need > budget:
        raise fail("path", f"member {name!r} is {shape} {dtype}: {need / 2**30:.2f} GiB inflated, more than the "
                           f"{budget / 2**30:.2f} GiB this process can use (docs/formats.md, bounded reads)")


def _first_line(exc) -> str:
    for line in str(exc).strip().splitlines():
        if line.strip():
            return line.strip()
    return type(exc).__name__
