"""Compiled input checks of the hot paths (cheaper than the NumPy reductions at small sizes)."""

from __future__ import annotations

import math

from formation_env.kernels import jit

__all__ = ["all_finite", "min_int"]


@jit
def min_int(values):  # noqa: ANN001, ANN201
    """Smallest entry of a 1-D integer array (0 if it is empty)."""
    if values.shape[0] == 0:
        return 0
    low = values[0]
    for i in range(1, values.shape[0]):
        if values[i] < low:
            low = values[i]
    return low


@jit
def all_finite(values):  # noqa: ANN001, ANN201
    """Whether every entry of a 2-D float array is finite (no NaN, no inf)."""
    for i in range(values.shape[0]):
        for j in range(values.shape[1]):
            if not math.isfinite(values[i, j]):
                return False
    return True
