"""argparse value types of the ``vrwarp`` command."""

from __future__ import annotations

import argparse
import re

from ..errors import InputError


def _int_at_least(minimum: int, what: str):
    """An argparse type: an integer >= minimum, else an error saying ``expected <what>``."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if v < minimum:
            raise argparse.ArgumentTypeError(f"expected {what}, got {v}")
        return v

    return parse


_positive_int = _int_at_least(1, "a positive integer")
_nonnegative_int = _int_at_least(0, "an integer >= 0")


def _tile_size(text: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*(?:[xX*,]\s*(\d+)\s*)?", text)
    if not m:
        raise argparse.ArgumentTypeError(f"expected WxH in pixels (e.g. 64x32) or N, got {text!r}")
    w = int(m.group(1))
    h = int(m.group(2)) if m.group(2) is not None else w
    if w < 1 or h < 1:
        raise argparse.ArgumentTypeError(f"tiles must be at least 1x1 pixel, got {text!r}")
    return (w, h)


def _bytes(text: str) -> int:
    from ..settings import parse_bytes

    try:
        return parse_bytes(text, "--max-memory")
    except InputError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--max-memory: ")) from None


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}") from None
    if not v > 0 or v != v or v == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return v


def _finite_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if v != v or v in (float("inf"), float("-inf")):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return v


class SuggestingParser(argparse.ArgumentParser):
    """An ArgumentParser whose "unrecognized arguments" error names the nearest flag of the command."""

    def error(self, message: str):
        import difflib

        if "unrecognized arguments:" in message:
            flags = [o for a in self._actions for o in a.option_strings if o.startswith("--")]
            for sub in (a for a in self._actions if isinstance(a, argparse._SubParsersAction)):
                for parser in sub.choices.values():
                    flags += [o for a in parser._actions for o in a.option_strings if o.startswith("--")]
            hints = []
            for word in message.split("unrecognized arguments:", 1)[1].split():
                if word.startswith("--"):
                    near = difflib.get_close_matches(word.split("=", 1)[0], sorted(set(flags)), n=1, cutoff=0.6)
                    if near:
                        hints.append(f"{word}: did you mean {near[0]}?")
            if hints:
                message = f"{message} ({'; '.join(hints)})"
        super().error(message)
