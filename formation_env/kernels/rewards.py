"""Reward terms of one step (definitions: :mod:`formation_env.rewards`)."""

from __future__ import annotations

import numpy as np

from formation_env.kernels import jit

N_TERMS = 7
"""Terms in the order of :data:`formation_env.rewards.TERM_NAMES`."""


@jit
def responsibility(leader: np.ndarray, pairs_all: bool, out: np.ndarray) -> None:
    """out (B, N, N): W_ij, 1/|P_i| on the pairs robot i answers for (its leader, or all pairs)."""
    n = leader.shape[1]
    for b in range(leader.shape[0]):
        for i in range(n):
            for j in range(n):
                out[b, i, j] = 0.0
            if pairs_all:
                if i > 0 and n > 1:
                    for j in range(n):
                        if j != i:
                            out[b, i, j] = 1.0 / (n - 1)
            elif leader[b, i] >= 0:
                out[b, i, leader[b, i]] = 1.0


@jit
def step_rewards(leader: np.ndarray, pairs_all: bool, pair_error: np.ndarray, max_error: np.ndarray,
                 prev_max_error: np.ndarray, new_collisions: np.ndarray, prev_goal_distance: np.ndarray,
                 goal_distance: np.ndarray, goal_start_distance: np.ndarray, goal: np.ndarray, tracking_sq: np.ndarray,
                 has_trajectory: bool, weights: np.ndarray, dt: float, horizon: float, weight_buffer: np.ndarray,
                 terms_out: np.ndarray, reward_out: np.ndarray) -> None:
    """Write the (N_TERMS, B, N) reward terms and their (B, N) sum.

    leader (B, N) int: each robot's leader before the step (-1: none); pairs_all: the ``pairs: all``
    responsibility; pair_error, max_error, prev_max_error (B, N, N) [m]; new_collisions (B, N);
    goal distances (B,) [m]; goal (B, 2) [m] (NaN: the world has no goal); tracking_sq (B,) [m^2];
    weights (7,): w_mde, w_max, collision_penalty, w_shaping, w_goal, w_tracking, w_leader_formation; dt, horizon [s];
    weight_buffer (B, N, N) scratch.
    """
    responsibility(leader, pairs_all, weight_buffer)
    n = leader.shape[1]
    for b in range(leader.shape[0]):
        for i in range(n):
            mde = 0.0
            mx = 0.0
            shaping = 0.0
            for j in range(n):
                w = weight_buffer[b, i, j]
                e = pair_error[b, i, j]
                mde += w * (e * e)
                mx += w * (max_error[b, i, j] - prev_max_error[b, i, j])
                shaping += w * abs(e)
            terms_out[0, b, i] = -weights[0] * mde * dt / horizon
            terms_out[1, b, i] = -weights[1] * mx
            terms_out[2, b, i] = -weights[2] * new_collisions[b, i]
            terms_out[3, b, i] = -weights[3] * shaping * dt
            terms_out[4, b, i] = 0.0
            terms_out[5, b, i] = 0.0
            terms_out[6, b, i] = 0.0
        if np.isfinite(goal[b, 0]) and np.isfinite(goal[b, 1]):
            progress = (prev_goal_distance[b] - goal_distance[b]) / max(goal_start_distance[b], 1e-9)
            terms_out[4, b, 0] = weights[4] * progress
        if has_trajectory:
            terms_out[5, b, 0] = -weights[5] * tracking_sq[b] * dt / horizon
        if n > 1:
            total = 0.0
            for i in range(1, n):
                total += terms_out[0, b, i] + terms_out[1, b, i]
            terms_out[6, b, 0] = weights[6] * (total / (n - 1))
        for i in range(n):
            r = 0.0
            for k in range(N_TERMS):
                r += terms_out[k, b, i]
            reward_out[b, i] = r
