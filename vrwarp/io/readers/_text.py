"""Text scanning shared by the text formats: a line reader with 1-based line numbers, number
tokens to arrays (Fortran ``1.0D-03`` exponents included) and the messages naming the first bad
token, and one header line parsed as typed fields."""

from __future__ import annotations

import numpy as np

from ...errors import SceneFileError
from ._files import _err, check_promise


def _is_text(token: str) -> bool:
    """A token that starts a keyword/text line (not a number, not nan/inf)."""
    return token[:1].isalpha() and token.lower() not in ("nan", "inf", "infinity")


class _Reader:
    """Line-by-line reading of a byte buffer, with 1-based line numbers for messages.

    Text lines and raw binary blocks can be mixed (VTK legacy BINARY files); line
    numbers count newline bytes the way an editor would.
    """

    def __init__(self, path, buf: bytes):
        self.path, self.buf, self.pos, self.line = path, buf, 0, 1

    def err(self, msg: str, line: int | None = None) -> SceneFileError:
        return _err(self.path, msg, line)

    def state(self):
        return (self.pos, self.line)

    def restore(self, state) -> None:
        self.pos, self.line = state

    def raw_line(self):
        """The next line as (lineno, text), blank or not; None at the end of the file."""
        if self.pos >= len(self.buf):
            return None
        end = self.buf.find(b"\n", self.pos)
        if end < 0:
            end = len(self.buf)
        text = self.buf[self.pos:end].decode("latin-1").rstrip("\r")
        lineno = self.line
        self.pos, self.line = end + 1, self.line + 1
        return lineno, text

    def next_line(self):
        """The next non-blank line as (lineno, text); None at the end of the file."""
        while True:
            r = self.raw_line()
            if r is None or r[1].strip():
                return r

    def peek_line(self):
        s = self.state()
        r = self.next_line()
        self.restore(s)
        return r

    def skip_bytes(self, n: int) -> None:
        self.line += self.buf.count(b"\n", self.pos, self.pos + n)
        self.pos += n

    def gather(self, n: int, what: str, dtype=np.float64):
        """Read n whitespace-separated numbers from the following lines.

        The numbers must end at a line end; a line starting with text (a keyword) or the
        end of the file before n numbers is "truncated". dtype None: count only.
        """
        check_promise(self.path, n, what, self.line)
        tokens: list[str] = []
        spans: list[tuple[int, int]] = []  # (line number, index of its first token)
        while len(tokens) < n:
            before = self.state()
            r = self.next_line()
            if r is None:
                lines = f" (lines {spans[0][0]}-{spans[-1][0]})" if spans else ""
                raise self.err(f"truncated: {what} needs {n} values, the file ends after "
                               f"{len(tokens)}{lines}")
            lineno, text = r
            parts = text.split()
            if _is_text(parts[0]):
                self.restore(before)
                raise self.err(f"truncated: {what} needs {n} values, found {len(tokens)} before "
                               f"{parts[0]!r}", line=lineno)
            spans.append((lineno, len(tokens)))
            tokens.extend(parts)
        if len(tokens) > n:
            raise self.err(f"{len(tokens) - n} value(s) more than the {n} of {what} "
                           f"(wrong counts in the header?)", line=spans[-1][0])
        if dtype is None:
            return None

        def line_of(idx: int) -> int:
            line = spans[0][0]
            for ln, first in spans:
                if first > idx:
                    break
                line = ln
            return line

        return _to_array(tokens, np.dtype(dtype), lambda idx, tok: self.err(
            f"{what}: {tok!r} is not a number", line=line_of(idx)))


def _raise_first_unparsable(parsed: list[str], tokens: list[str], parse, bad) -> None:
    """Raise bad(index, token) for the first of ``parsed`` that ``parse`` rejects (none: return)."""
    for idx, t in enumerate(parsed):
        try:
            parse(t)
        except ValueError:
            raise bad(idx, tokens[idx]) from None


def _to_array(tokens: list[str], dtype: np.dtype, bad) -> np.ndarray:
    """Tokens -> array of dtype; bad(index, token) makes the error for the first bad token."""
    if dtype.kind == "f":
        try:
            return np.array(tokens, dtype=np.float64).astype(dtype, copy=False)
        except (ValueError, OverflowError):
            pass
        fixed = [t.replace("D", "E").replace("d", "e") for t in tokens]  # Fortran 1.0D-03
        try:
            return np.array(fixed, dtype=np.float64).astype(dtype, copy=False)
        except (ValueError, OverflowError):
            _raise_first_unparsable(fixed, tokens, float, bad)
            raise
    try:
        arr = np.array(tokens, dtype=np.int64)
    except (ValueError, OverflowError):
        _raise_first_unparsable(tokens, tokens, int, bad)
        raise
    info = np.iinfo(dtype)
    out = np.nonzero((arr < info.min) | (arr > info.max))[0]
    if out.size:
        raise bad(int(out[0]), f"{tokens[int(out[0])]} (out of range for {dtype.name})")
    return arr.astype(dtype)


def _fields(reader: _Reader, desc: str, kinds: str, optional: str = "", line=None):
    """Parse one header line as numbers: kinds 'i' (int) / 'f' (float) per field.

    desc names the fields for the message, e.g. "'NATOMS X0 Y0 Z0'". Returns the list
    and the line number.
    """
    r = line if line is not None else reader.raw_line()
    if r is None:
        raise reader.err(f"truncated: the file ends where {desc} was expected")
    lineno, text = r
    parts = text.split()
    if len(parts) < len(kinds):
        raise reader.err(f"expected {desc}, got {text.strip()!r}", line=lineno)
    out = []
    for k, tok in zip(kinds + optional, parts):
        try:
            out.append(int(tok) if k == "i" else float(tok.replace("D", "E").replace("d", "e")))
        except ValueError:
            raise reader.err(f"expected {desc}, got {text.strip()!r} ({tok!r} is not "
                             f"{'an integer' if k == 'i' else 'a number'})", line=lineno) from None
    return out, lineno
