"""One object per precision: the Warp scalar, the NumPy dtype and the kernel types, converted once."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ..kernels.types import DTYPES, types_for


@dataclass(frozen=True)
class Precision:
    """``name`` is "float32" or "float64" (RenderSettings.precision)."""

    name: str

    @property
    def dtype(self):
        """The Warp scalar type."""
        return DTYPES[self.name]

    @property
    def np(self):
        """The NumPy scalar type."""
        return np.float32 if self.name == "float32" else np.float64

    @property
    def T(self):
        """The kernel types of this precision (vec3, mat33, the argument structs)."""
        return types_for(self.dtype)

    @property
    def size(self) -> int:
        return 4 if self.name == "float32" else 8


@functools.cache
def precision_of(name: str) -> Precision:
    return Precision(name)
