"""Formation metrics of Recker et al. (Eq. 25-26), from ground truth, and episode summaries.

    Delta l_ij(t) = l~_ij - l_ij(t)                 (nominal minus actual distance, m)
    MDE_sq_ij     = (1/T) sum_t Delta l_ij(t)^2 dt   (mean square, m^2; Recker Eq. 26)
    MDE_ij        = sqrt(MDE_sq_ij)                  (RMS, m; what the paper tabulates in mm, typo R8)
    MAX_ij        = max_t |Delta l_ij(t)|            (m)

``T`` is the elapsed episode time. The reward (see :mod:`formation_env.rewards`) normalises the
squared-error sum by the fixed horizon ``T_h = max_cycles * dt`` instead, so that an early end
does not change its scale; ``mde_sq_horizon`` reports that quantity, and for an episode that runs
its full length the two coincide. Summary scalars average MDE over all pairs i < j and take the
maximum of MAX over all pairs.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np

from formation_env.kernels import bookkeeping
from formation_env.world import WorldParams, WorldState


@lru_cache(maxsize=64)
def pair_mask(n: int) -> np.ndarray:
    """(N, N) bool mask of the unordered pairs i < j (cached; do not modify)."""
    mask = np.triu(np.ones((n, n), dtype=bool), 1)
    mask.flags.writeable = False
    return mask


@lru_cache(maxsize=64)
def pair_indices(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Row and column indices of the unordered pairs i < j (cached)."""
    return np.triu_indices(n, 1)


def mde_matrices(params: WorldParams, state: WorldState) -> dict[str, np.ndarray]:
    """Per-pair matrices (B, N, N): ``mde_sq`` [m^2], ``mde`` (RMS) [m], ``max`` [m], ``mde_sq_horizon`` [m^2]."""
    elapsed = np.maximum(state.step, 1)[:, None, None] * params.dt
    mde_sq = state.sq_error_sum / elapsed
    return {
        "mde_sq": mde_sq,
        "mde": np.sqrt(mde_sq),
        "max": state.max_error,
        "mde_sq_horizon": state.sq_error_sum / params.horizon,
    }


STEP_METRIC_NAMES: tuple[str, ...] = ("max_abs_pair_error", "mde", "max", "collisions", "min_clearance")
"""Keys of :func:`step_metrics` and :func:`world_step_metrics`, in order."""


def _running(params: WorldParams, state: WorldState) -> np.ndarray:
    running = np.empty((3, state.batch))
    bookkeeping.running_metrics(state.step, state.pair_error, state.sq_error_sum, state.max_error, params.dt, running)
    return running


def step_metrics(params: WorldParams, state: WorldState) -> dict[str, np.ndarray]:
    """Current values for ``infos`` (each (B,)): worst |Delta l| now [m], running MDE and MAX [m],
    collision events so far, smallest body-obstacle clearance so far [m] (keys :data:`STEP_METRIC_NAMES`)."""
    running = _running(params, state)
    values = (running[0], running[1], running[2], state.robot_collision_events + state.obstacle_collision_events,
              state.min_clearance)
    return dict(zip(STEP_METRIC_NAMES, values))


def world_step_metrics(params: WorldParams, state: WorldState, world: int = 0) -> dict[str, float]:
    """:func:`step_metrics` of one world as Python floats (keys of every agent's infos)."""
    worst, mde, mx = _running(params, state)[:, world].tolist()
    collisions = float(state.robot_collision_events.item(world) + state.obstacle_collision_events.item(world))
    return dict(zip(STEP_METRIC_NAMES, (worst, mde, mx, collisions, state.min_clearance.item(world))))


def episode_summary(params: WorldParams, state: WorldState, world: int = 0) -> dict[str, Any]:
    """The episode summary of one world as plain Python values (``env.episode_metrics()[agent]``).

    Keys: ``mde`` (mean over pairs of RMS, m), ``mde_sq`` (mean over pairs of mean square, m^2),
    ``mde_sq_horizon`` (m^2, normalised by the fixed horizon), ``max`` (m), the full (N, N) matrices
    ``mde_matrix`` / ``mde_sq_matrix`` / ``max_matrix`` (symmetric, lists), ``collisions``,
    ``robot_collisions``, ``obstacle_collisions``, ``min_clearance`` (m), ``goal_reached``,
    ``time_to_goal`` (s or None), ``episode_time`` (s), ``steps``, ``formation_refusals`` (formation-change
    requests the env refused: leader cycle or coinciding slots, see ``formation_change``),
    ``final_pair_error`` (largest |Delta l_ij| over the pairs at the last step, m).
    """
    n = params.n_robots
    mask = pair_mask(n)
    mats = {k: v[world] for k, v in mde_matrices(params, state).items()}

    def sym(m: np.ndarray) -> list[list[float]]:
        up = np.where(mask, m, 0.0)
        return (up + up.T).tolist()

    goal_time = state.goal_time[world]
    return {
        "mde": float(mats["mde"][mask].mean()),
        "mde_sq": float(mats["mde_sq"][mask].mean()),
        "mde_sq_horizon": float(mats["mde_sq_horizon"][mask].mean()),
        "max": float(mats["max"][mask].max()),
        "mde_matrix": sym(mats["mde"]),
        "mde_sq_matrix": sym(mats["mde_sq"]),
        "max_matrix": sym(mats["max"]),
        "collisions": int(state.robot_collision_events[world] + state.obstacle_collision_events[world]),
        "robot_collisions": int(state.robot_collision_events[world]),
        "obstacle_collisions": int(state.obstacle_collision_events[world]),
        "min_clearance": float(state.min_clearance[world]),
        "goal_reached": bool(state.goal_reached[world]),
        "time_to_goal": None if np.isnan(goal_time) else float(goal_time),
        "episode_time": float(state.step[world] * params.dt),
        "steps": int(state.step[world]),
        "formation_refusals": int(state.formation_refusals[world]),
        "final_pair_error": float(np.abs(state.pair_error[world][mask]).max()) if n > 1 else 0.0,
    }
