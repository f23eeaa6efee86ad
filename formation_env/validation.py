"""Input validation shared by the env shell and the batched env (no RL imports)."""

from __future__ import annotations

import numbers
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from formation_env.errors import InvalidActionError, UnknownAgentError
from formation_env.kernels import checks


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


def fill_actions(actions: Mapping[str, Any], index: Mapping[str, int], live: Sequence[str], out: np.ndarray) -> None:
    """Check a dict of per-agent actions and write them into ``out`` (N, 2) (rows of absent agents untouched).

    Raises :class:`UnknownAgentError` for a name that is not a live agent, and
    :class:`InvalidActionError` for an action that :func:`validate_action` rejects or for a live
    agent without an action.
    """
    everyone_live = len(live) == len(index)  # then every known agent is live: no list scan needed
    for agent, action in actions.items():
        row = index.get(agent)
        if row is None or not (everyone_live or agent in live):
            raise UnknownAgentError(f"unknown agent {agent!r}; live agents: {list(live)}")
        if type(action) is np.ndarray and action.shape == (2,) and action.dtype.kind == "f":
            out[row] = action  # fast path; finiteness is checked for all rows below
        else:
            out[row] = validate_action(agent, action)
    if len(actions) != len(live):
        missing = [a for a in live if a not in actions]
        if missing:
            raise InvalidActionError(f"actions are missing for live agent(s) {missing}")
    if not checks.all_finite(out):
        for agent, action in actions.items():
            validate_action(agent, action)
