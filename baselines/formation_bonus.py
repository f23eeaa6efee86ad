"""Training-only rewards for ending an episode in formation (the navigator's criterion): terminal and dense.

The navigator counts an episode as a success when nothing collided, the leader reached its goal and,
at the last step, every pair distance is within ``tolerance`` (0.2 m) of nominal
(:func:`formation_env.policies.navigator.evaluation.judge`; ``formation_success`` in the tables).
The per-step formation reward scores the error along the way; it does not single out the end. A
policy that leaves the formation to pass an obstacle may therefore never come back (the stage-2
Fujimori follower, docs/rl.md §7 (b)). :class:`FormationBonus` adds, to every learning row of a world
whose episode ends without a collision and with the leader at its goal (``is_success``),

    r_bonus = weight * clip(1 - max(0, e - tolerance) / span, 0, 1)

on that episode's last step, where e [m] is the episode summary's ``final_pair_error`` (largest
|distance - nominal| over the pairs at the last step, ground truth: a reward, never an
observation). The full weight is paid inside the tolerance and falls linearly to 0 at
``tolerance + span``, so an end 0.5 m off still earns part of it and the gradient points back.
Evaluations and the logged episode returns stay the environment's reward.

:func:`late_formation_wrapper` is the dense, time-gated version (config ``late_formation``): the same
shape of reward, as a rate ``weight`` [1/s] paid on every step after the leader has reached its goal,
with e the row's own largest pair error, so a follower is paid for closing in for as long as it stays
closed in, from the moment the leader stops, and a collision (which ends the episode) forfeits the rest.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np


def formation_bonus(final_pair_error: float, success: bool, weight: float, tolerance: float, span: float) -> float:
    """The bonus of one finished episode (see the module doc): 0 without ``success``.

    Args:
        final_pair_error: e [m], largest |distance - nominal| over the pairs at the last step.
        success: no collision and, with a goal, the leader reached it.
        weight: the bonus inside the tolerance (reward units, >= 0).
        tolerance: e [m] up to which the full weight is paid (the navigator's 0.2 m).
        span: [m] beyond the tolerance over which the bonus falls to 0 (> 0).
    """
    if not success:
        return 0.0
    return float(weight * np.clip(1.0 - max(0.0, float(final_pair_error) - tolerance) / span, 0.0, 1.0))


def formation_bonus_wrapper(venv: Any, weight: float, tolerance: float, span: float) -> Any:
    """Wrap an SB3 VecEnv of :class:`formation_env.wrappers.FormationVecEnv` rows so each row whose
    episode ends gets :func:`formation_bonus` added to its last reward (before ``VecNormalize``).

    The ended rows' infos must hold ``metrics`` (with ``final_pair_error``) and ``is_success``, as
    ``FormationVecEnv`` writes them.
    """
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class FormationBonus(VecEnvWrapper):
        """``venv``'s reward plus the terminal formation bonus (training only)."""

        def reset(self) -> Any:
            return self.venv.reset()

        def step_wait(self) -> Any:
            obs, rew, done, infos = self.venv.step_wait()
            rew = np.array(rew, copy=True)
            for i in np.flatnonzero(done):
                info: Mapping[str, Any] = infos[i]
                if "metrics" in info:
                    rew[i] += formation_bonus(float(info["metrics"]["final_pair_error"]),
                                              bool(info["is_success"]), weight, tolerance, span)
            return obs, rew, done, infos

    return FormationBonus(venv)


# --------------------------------------------------------------------------------------------
# the dense version: paid on every step after the leader reached its goal
# --------------------------------------------------------------------------------------------
def late_formation_reward(pair_error: np.ndarray, goal_reached: np.ndarray, weight: float, tolerance: float,
                          span: float, dt: float) -> np.ndarray:
    """(B, K) reward of K learning rows in B worlds for one step of the late phase (see :func:`late_formation_wrapper`).

    Args:
        pair_error: (B, K) e [m], each row's largest |pair distance - nominal| over the pairs it is part of.
        goal_reached: (B,) bool, the leader has reached its goal (the late phase); 0 reward elsewhere.
        weight: w [1/s] (>= 0), the reward per second inside the tolerance.
        tolerance: e [m] up to which the full rate is paid; span: [m] beyond it over which the rate falls to 0.
        dt: the control period [s].
    """
    share = np.clip(1.0 - np.maximum(0.0, np.asarray(pair_error, dtype=np.float64) - tolerance) / span, 0.0, 1.0)
    return weight * dt * share * np.asarray(goal_reached, dtype=bool)[:, None]


def own_pair_error(pair_error: np.ndarray, index: np.ndarray) -> np.ndarray:
    """(B, K) largest |Delta l_ij| [m] over the pairs of robots ``index`` (K,), from ``pair_error`` (B, N, N)."""
    return np.abs(np.asarray(pair_error)[:, np.asarray(index)]).max(axis=-1)


def late_formation_wrapper(part: Any, weight: float, tolerance: float, span: float) -> Any:
    """Wrap one :class:`formation_env.wrappers.FormationVecEnv` (before concatenation and ``VecNormalize``)
    so each learning row earns, on every step after its world's leader has reached the goal,

        r_late = weight * dt * clip(1 - max(0, e - tolerance) / span, 0, 1)

    with e [m] the row's own largest |pair distance - nominal| after the step (ground truth from the
    world state: a reward, never an observation). On a world's last step (auto-reset has replaced its
    state) e and the goal flag come from the episode summary (``final_pair_error``, the largest over all
    pairs, so never smaller than the row's own). Evaluations and logged returns stay the env's reward.
    """
    from stable_baselines3.common.vec_env import VecEnvWrapper

    dt = float(part.params.dt)

    class LateFormationReward(VecEnvWrapper):
        """``part``'s reward plus the dense late-formation reward (training only)."""

        def reset(self) -> Any:
            return self.venv.reset()

        def step_wait(self) -> Any:
            obs, rew, done, infos = self.venv.step_wait()
            state = part.benv.state  # after auto-reset: right for live worlds, replaced for the ended ones
            err = own_pair_error(state.pair_error, part.learn_index)
            reached = np.array(state.goal_reached, dtype=bool, copy=True)
            for b in range(part.num_worlds):
                info = infos[b * part.n_learning]
                if "metrics" in info:  # this world ended in this step
                    err[b] = float(info["metrics"]["final_pair_error"])
                    reached[b] = bool(info["metrics"]["goal_reached"])
            extra = late_formation_reward(err, reached, weight, tolerance, span, dt).reshape(-1)
            return obs, (np.asarray(rew, dtype=np.float64) + extra).astype(np.float32), done, infos

    return LateFormationReward(part)
