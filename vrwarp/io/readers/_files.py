"""Opening a reader's file: regular files only, whole-file reads and gzip inflation under a limit,
and file-naming errors.

Limits (docs/formats.md, "Bounded reads"): a whole-file read or an inflated gzip stream stops at
``min(READ_BYTES_MAX, memory budget / 4)``; text readers check, before gathering the values a header
promises, that their token lists fit the budget (:func:`check_promise`). The memory budget is half of
what this process may still allocate: the smaller of the free physical memory and the room left
under an address-space limit (``ulimit -v``).
"""

from __future__ import annotations

import os
import stat
import zlib
from pathlib import Path

from ...errors import SceneFileError

READ_BYTES_MAX = 2**31  # 2 GiB: a whole-file read (or a gzip stream inflated) never grows past this
GZIP_MAGIC = b"\x1f\x8b"
TOKEN_BYTES = 64  # memory of one number token of a text file while it is parsed (a str in a list)


def _err(path, msg: str, line: int | None = None) -> SceneFileError:
    """A SceneFileError naming the file and, where there is one, the line."""
    where = f"{path}, line {line}" if line else f"{path}"
    return SceneFileError(f"{where}: {msg}")


def regular_file(path) -> os.stat_result:
    """``path``'s status when it is a regular file; a FIFO, device or folder would block or never end."""
    p = Path(path)
    try:
        st = os.stat(p)
    except OSError as exc:
        raise _err(p, f"cannot read: {exc.strerror or exc}") from None
    if stat.S_ISDIR(st.st_mode):
        raise _err(p, "cannot read: is a directory")
    if not stat.S_ISREG(st.st_mode):
        raise _err(p, "not a regular file (a FIFO, socket or device); data files must be files")
    return st


def memory_budget() -> int:
    """Half of what this process can still allocate (free physical memory, address-space limit)."""
    room = []
    try:
        room.append(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        pass
    try:
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
        if soft != resource.RLIM_INFINITY:
            with open("/proc/self/statm") as f:
                used = int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
            room.append(max(soft - used, 0))
    except (ImportError, OSError, ValueError):
        pass
    return (min(room) if room else 8 * READ_BYTES_MAX) // 2


def read_limit() -> int:
    """Bytes a whole-file read or an inflated stream may hold."""
    return min(READ_BYTES_MAX, memory_budget() // 4)


def _gib(n: int) -> str:
    return f"{n / 2**30:.2f} GiB"


def check_promise(path, values: int, what: str, line: int | None = None) -> None:
    """Before gathering ``values`` numbers of a text file: their parsing fits the memory budget."""
    need = values * TOKEN_BYTES
    budget = memory_budget()
    if need > budget:
        raise _err(path, f"{what}: the header promises {values:,} values; parsing them needs about {_gib(need)}, "
                         f"more than the {_gib(budget)} this process can use (a binary format, .npy or "
                         f"raw + JSON, reads such data without parsing)", line)


def _read_bytes(path) -> bytes:
    """The whole file, gunzipped when it starts with the gzip magic bytes; both under read_limit()."""
    p = Path(path)
    st = regular_file(p)
    limit = read_limit()
    if st.st_size > limit:
        raise _err(p, f"is {st.st_size:,} bytes; the readers read at most {limit:,} bytes of a file here "
                      f"({_gib(limit)}: docs/formats.md, bounded reads)")
    try:
        with open(p, "rb") as f:
            data = f.read(limit + 1)
    except OSError as exc:
        raise _err(p, f"cannot read: {exc.strerror or exc}") from None
    if len(data) > limit:
        raise _err(p, f"grew past {limit:,} bytes while being read")
    if data[:2] == GZIP_MAGIC:
        data = _gunzip(p, data, limit)
    return data


def _gunzip(path: Path, data: bytes, limit: int) -> bytes:
    """Inflate every gzip member of ``data``, refusing to grow past ``limit`` (a decompression bomb)."""
    out = bytearray()
    d = zlib.decompressobj(wbits=31)
    pending = data
    try:
        while True:
            out += d.decompress(pending, limit + 1 - len(out))
            if len(out) > limit:
                raise _err(path, f"gzip data inflates to more than {limit:,} bytes ({_gib(limit)}); refused as a "
                                 f"decompression bomb (docs/formats.md, bounded reads)")
            if d.unconsumed_tail:
                pending = d.unconsumed_tail
                continue
            if not d.eof:
                raise _err(path, "gzip-compressed data is corrupt or truncated (the stream ends early)")
            rest = d.unused_data
            if rest[:2] != GZIP_MAGIC:
                return bytes(out)
            d, pending = zlib.decompressobj(wbits=31), rest  # the next member
    except zlib.error as exc:
        raise _err(path, f"gzip-compressed data is corrupt or truncated ({exc})") from None
    except MemoryError:
        raise _err(path, f"not enough memory to inflate the gzip data ({len(out):,} bytes so far)") from None
