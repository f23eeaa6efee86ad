"""Rewards built from the same quantities as the MDE/MAX metrics (design_notes §4).

Follower i is responsible for the pairs P_i: the pair with its current leader (``pairs: leader``)
or every pair it is part of (``pairs: all``); W_ij = 1/|P_i| on those pairs. Per step:

    r_mde  = -w_mde * sum_j W_ij Delta l_ij^2 dt / T_h          (T_h = max_cycles * dt, fixed)
    r_max  = -w_max * sum_j W_ij (M_ij(t) - M_ij(t - dt))       (M = running max of |Delta l|)
    r_coll = -collision_penalty * (new collision events of i)
    r_shaping = -w_shaping * sum_j W_ij |Delta l_ij| dt          (dense shaping, default off)

Both formation terms telescope, so with shaping off and a fixed leader assignment the episode
return of follower i is exactly -(w_mde * MDE_sq^h_i + w_max * MAX_i) - penalties, where
MDE_sq^h_i = sum_j W_ij sum_t Delta l_ij^2 dt / T_h and MAX_i = sum_j W_ij MAX_ij
(:func:`metric_return` computes it; a test checks the equality on random rollouts).

The formation leader (robot 0) gets
    r_goal      = w_goal * (d_goal(t - dt) - d_goal(t)) / d_goal(0)   (fraction of the way covered)
    r_tracking  = -w_tracking * |p_0 - p_ref(t)|^2 dt / T_h            (trajectory leaders)
    r_formation = w_leader_formation * mean over followers of (r_mde + r_max)
    r_coll      as above.
``infos[agent]["reward_terms"]`` lists the terms; they sum to the step reward.
"""

from __future__ import annotations

import numpy as np

from formation_env.world import WorldParams, WorldState

TERM_NAMES = ("mde", "max", "collision", "shaping", "goal", "tracking", "formation")


def responsibility(params: WorldParams, state: WorldState) -> np.ndarray:
    """(B, N, N) weights W_ij of the pairs each robot is responsible for (rows sum to 1 or 0)."""
    batch, n = state.leader.shape
    if params.config.reward.pairs == "all":
        w = np.broadcast_to(1.0 - np.eye(n), (batch, n, n)).copy()
        w[:, 0, :] = 0.0
    else:
        w = np.zeros((batch, n, n))
        b, i = np.nonzero(state.leader >= 0)
        w[b, i, state.leader[b, i]] = 1.0
    total = w.sum(-1, keepdims=True)
    return np.divide(w, total, out=np.zeros_like(w), where=total > 0)


def compute_rewards(params: WorldParams, prev: WorldState, new: WorldState) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Rewards (B, N) of the step prev -> new and the named terms (each (B, N)) that sum to them."""
    cfg = params.config.reward
    dt, horizon = params.dt, params.horizon
    w = responsibility(params, prev)
    err = new.pair_error
    terms = dict.fromkeys(TERM_NAMES)
    terms["mde"] = -cfg.w_mde * np.einsum("bij,bij->bi", w, err * err) * dt / horizon
    terms["max"] = -cfg.w_max * np.einsum("bij,bij->bi", w, new.max_error - prev.max_error)
    terms["collision"] = -cfg.collision_penalty * new.new_collisions.astype(np.float64)
    terms["shaping"] = -cfg.w_shaping * np.einsum("bij,bij->bi", w, np.abs(err)) * dt
    batch, n = new.leader.shape
    goal = np.zeros((batch, n))
    if np.all(np.isfinite(new.goal)):
        progress = (prev.goal_distance - new.goal_distance) / np.maximum(new.goal_start_distance, 1e-9)
        goal[:, 0] = cfg.w_goal * progress
    terms["goal"] = goal
    tracking = np.zeros((batch, n))
    if params.trajectory is not None:
        tracking[:, 0] = -cfg.w_tracking * new.tracking_sq * dt / horizon
    terms["tracking"] = tracking
    formation = np.zeros((batch, n))
    if n > 1:
        formation[:, 0] = cfg.w_leader_formation * (terms["mde"][:, 1:] + terms["max"][:, 1:]).mean(-1)
    terms["formation"] = formation
    reward = sum(terms.values())
    return reward, terms


def metric_return(params: WorldParams, state: WorldState) -> np.ndarray:
    """(B, N) -(w_mde * MDE_sq^h_i + w_max * MAX_i) over each robot's pairs, from the accumulators.

    Equals a follower's episode return when shaping is off, there were no collisions and the
    leader assignment did not change during the episode.
    """
    cfg = params.config.reward
    w = responsibility(params, state)
    mde = np.einsum("bij,bij->bi", w, state.sq_error_sum) / params.horizon
    mx = np.einsum("bij,bij->bi", w, state.max_error)
    return -(cfg.w_mde * mde + cfg.w_max * mx)
