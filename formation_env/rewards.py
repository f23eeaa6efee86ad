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
``infos[agent]["reward_<term>"]`` hold the terms (:data:`TERM_NAMES`); they sum to the step reward.
"""

from __future__ import annotations

import numpy as np

from formation_env.kernels import rewards as kernel
from formation_env.world import WorldParams, WorldState

TERM_NAMES = ("mde", "max", "collision", "shaping", "goal", "tracking", "formation")


def responsibility(params: WorldParams, state: WorldState) -> np.ndarray:
    """(B, N, N) weights W_ij of the pairs each robot is responsible for (rows sum to 1 or 0)."""
    out = np.empty(state.nominal.shape)
    kernel.responsibility(state.leader, params.config.reward.pairs == "all", out)
    return out


def compute_rewards(params: WorldParams, prev: WorldState, new: WorldState) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Rewards (B, N) of the step prev -> new and the named terms (each (B, N)) that sum to them.

    The terms are views into one (7, B, N) array, in the order of :data:`TERM_NAMES`.
    """
    terms, reward = compute_reward_array(params, prev, new)
    return reward, dict(zip(TERM_NAMES, terms))


def compute_reward_array(params: WorldParams, prev: WorldState, new: WorldState) -> tuple[np.ndarray, np.ndarray]:
    """The reward terms as one (7, B, N) array (order :data:`TERM_NAMES`) and their sum (B, N)."""
    shape = new.leader.shape
    terms = np.empty((len(TERM_NAMES),) + shape)
    reward = np.empty(shape)
    kernel.step_rewards(prev.leader, params.config.reward.pairs == "all", new.pair_error, new.max_error,
                        prev.max_error, new.new_collisions, prev.goal_distance, new.goal_distance,
                        new.goal_start_distance, new.goal, new.tracking_sq, params.trajectory is not None,
                        params.reward_weights, params.dt, params.horizon, np.empty(new.nominal.shape), terms, reward)
    return terms, reward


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
