"""Checks of the readers' keyword arguments (shared by the cube and CHGCAR readers)."""

from __future__ import annotations

import numpy as np

from ...errors import InputError


def _check_choice(value, name: str, options):
    if value not in options:
        raise InputError(f"{name}: expected one of {', '.join(map(repr, options))}; got {value!r}")
    return value


def _index(field, n: int, name: str, what: str) -> int:
    """``field`` (an int or a digit string) as an index 0..n-1; anything else is an InputError."""
    if isinstance(field, str) and field.strip().lstrip("-").isdigit():
        field = int(field)
    if isinstance(field, bool) or not isinstance(field, (int, np.integer)) or not 0 <= field < n:
        raise InputError(f"{name}={field!r}: expected an index 0..{n - 1} ({what})")
    return int(field)
