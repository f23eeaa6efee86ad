"""A training-only terminal reward for finishing an episode in formation (the navigator's criterion).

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
