"""Input validation shared by the env shell and the batched env (no RL imports)."""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np

from formation_env.errors import InvalidActionError


def validate_seed(seed: Any) -> int | None:
    """Accept ``None`` or a non-negative integer (NumPy integers too); raise otherwise."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral):
        raise TypeError(f"seed must be a non-negative int or None, got {type(seed).__name__} {seed!r}")
    if int(seed) < 0:
        raise ValueError(f"seed must be a non-negative int or None, got {int(seed)}")
    return int(seed)


def validate_action(agent: str, action: Any) -> np.ndarray:
    """Check one normalised action: numeric, shape (2,), finite. Returns float64 (2,)."""
    try:
        arr = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidActionError(f"action for {agent} must be numeric (v, omega), got {action!r}") from exc
    if arr.shape != (2,):
        raise InvalidActionError(f"action for {agent}: expected shape (2,), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        kind = "NaN" if np.isnan(arr).any() else "inf"
        raise InvalidActionError(f"action for {agent} contains {kind}: {arr}")
    return arr
