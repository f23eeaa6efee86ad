"""Env-side gaps of issue 13: frozen finished worlds without auto-reset, real-number actions in every
env, the AEC env after the end, and run-time formation changes checked like scenario files."""

from __future__ import annotations

import numpy as np
import pytest

import formation_env
from formation_env.errors import ConfigError, InvalidActionError, ResetNeededError
from formation_env.types import FormationChange
from formation_env.vector import BatchedFormationEnv

FUJI = "fujimori2018_large_obstacle"
PATH4 = "recker2020_path4"


# ------------------------------------------------------------------------------------------------
# (1) auto_reset=False: finished worlds stay frozen and report once
# ------------------------------------------------------------------------------------------------
def test_finished_world_without_auto_reset_reports_once_and_stays_frozen():
    env = BatchedFormationEnv(PATH4, num_worlds=1, auto_reset=False, max_cycles=2)
    env.reset(seed=0)
    act = np.full((1, env.n_robots, 2), 0.5)
    reports, done_worlds = [], []
    for _ in range(2):
        obs, rew, term, trunc, info = env.step(act)
        reports.append(len(info["episode_metrics"]))
        done_worlds.append(info["done_worlds"].tolist())
    assert reports == [0, 1] and done_worlds == [[], [0]] and trunc[0]
    final_obs, final_pose, final_returns = obs.copy(), env.state.pose.copy(), env._returns.copy()
    for _ in range(3):
        obs, rew, term, trunc, info = env.step(act)
        assert info["episode_metrics"] == [] and info["done_worlds"].size == 0
        assert trunc[0] and not term[0]  # the flag stays set
        np.testing.assert_array_equal(rew, 0.0)
        np.testing.assert_array_equal(obs, final_obs)
        np.testing.assert_array_equal(env.state.pose, final_pose)
        assert int(env.state.step[0]) == 2
        assert all(np.all(v == 0) for v in info["reward_terms"].values() if isinstance(v, np.ndarray))
    np.testing.assert_array_equal(env._returns, final_returns)
    env.reset(seed=1)  # reset unfreezes
    obs, rew, term, trunc, info = env.step(act)
    assert int(env.state.step[0]) == 1 and not trunc[0] and np.any(rew != 0)


def test_only_the_finished_worlds_freeze():
    env = BatchedFormationEnv(FUJI, num_worlds=2, auto_reset=False, max_cycles=5)
    env.reset(seed=0)
    act = np.zeros((2, env.n_robots, 2))
    act[:, :, 0] = 0.5
    env.step(act)
    # world 0 runs into the arena's wall fast; world 1 idles: end world 0 by hand through its state
    import dataclasses

    env.state = dataclasses.replace(env.state, step=np.array([4, 0]))
    _, _, _, trunc, info = env.step(act)
    assert trunc.tolist() == [True, False] and info["done_worlds"].tolist() == [0]
    frozen_pose = env.state.pose[0].copy()
    moving_pose = env.state.pose[1].copy()
    _, rew, _, trunc, info = env.step(act)
    np.testing.assert_array_equal(env.state.pose[0], frozen_pose)
    assert not np.array_equal(env.state.pose[1], moving_pose)
    assert np.all(rew[0] == 0) and info["done_worlds"].size == 0 and trunc.tolist() == [True, False]


def test_auto_reset_still_resets_in_place():
    env = BatchedFormationEnv(PATH4, num_worlds=1, auto_reset=True, max_cycles=2)
    env.reset(seed=0)
    act = np.zeros((1, env.n_robots, 2))
    counts = [len(env.step(act)[4]["episode_metrics"]) for _ in range(6)]
    assert counts == [0, 1, 0, 1, 0, 1]


# ------------------------------------------------------------------------------------------------
# (10) complex, string and bool actions are refused, never coerced
# ------------------------------------------------------------------------------------------------
BAD_ACTIONS = [
    ([1 + 1j, 0.0], r"action for leader_0 must be numeric \(real numbers\), got complex \(1\+1j\)"),
    (np.array([1 + 0j, 0.0]), r"action for leader_0 must be numeric \(real numbers\), got an array of complex"),
    (["0.5", "0"], r"action for leader_0 must be numeric \(real numbers\), got str '0\.5'"),
    ([True, False], r"action for leader_0 must be numeric \(real numbers\), got bool True"),
    (np.array([True, False]), r"got an array of bool values"),
    (np.array(["1", "0"]), r"got an array of text values"),
    ([np.float64(0.5), 1j], r"got complex 1j"),
]


@pytest.mark.parametrize(("action", "pattern"), BAD_ACTIONS)
def test_parallel_env_refuses_non_real_actions(action, pattern):
    env = formation_env.parallel_env(FUJI)
    env.reset(seed=0)
    actions = {a: np.zeros(2) for a in env.agents}
    actions["leader_0"] = action
    with pytest.raises(InvalidActionError, match=pattern):
        env.step(actions)


@pytest.mark.parametrize("dtype", [complex, bool, str, object])
def test_batched_env_refuses_non_real_action_arrays(dtype):
    env = BatchedFormationEnv(FUJI, num_worlds=2)
    env.reset(seed=0)
    with pytest.raises(InvalidActionError, match=r"actions must be numeric \(real numbers\), got an array of"):
        env.step(np.zeros((2, env.n_robots, 2)).astype(dtype))


def test_batched_env_accepts_real_dtypes_and_names_nan_position():
    env = BatchedFormationEnv(FUJI, num_worlds=2)
    env.reset(seed=0)
    for dtype in (np.float32, np.float64, np.int64, np.int8):
        env.step(np.zeros((2, env.n_robots, 2), dtype=dtype))
    bad = np.zeros((2, env.n_robots, 2))
    bad[1, 2, 0] = np.nan
    with pytest.raises(InvalidActionError, match=r"NaN/inf at world 1, agent follower_1"):
        env.step(bad)


def test_follower_gym_env_and_vec_env_refuse_complex_actions():
    pytest.importorskip("stable_baselines3")
    from formation_env.wrappers import FollowerEnv, FormationVecEnv

    genv = FollowerEnv(FUJI)
    genv.reset(seed=0)
    with pytest.raises(InvalidActionError, match=r"must be numeric \(real numbers\)"):
        genv.step(np.array([0.1 + 0.5j, 0.0]))
    venv = FormationVecEnv(FUJI, num_worlds=1, seed=0)
    venv.reset()
    venv.step_async(np.zeros((venv.num_envs, 2), dtype=complex))
    with pytest.raises(InvalidActionError, match=r"actions must be numeric \(real numbers\), got an array of complex"):
        venv.step_wait()


# ------------------------------------------------------------------------------------------------
# (10) AEC env after the end
# ------------------------------------------------------------------------------------------------
def test_aec_env_names_the_rule_for_actions_after_the_end():
    env = formation_env.env(FUJI, max_cycles=2)
    env.reset(seed=0)
    for _ in range(2 * len(env.possible_agents)):
        env.step(np.zeros(2))
    agent = env.agent_selection
    assert env.truncations[agent]
    with pytest.raises(InvalidActionError, match=rf"{agent} is truncated: its only valid action is None"):
        env.step(np.zeros(2))
    # the refused call lost nothing: the dead steps still work and empty the env
    while env.agents:
        env.step(None)
    with pytest.raises(ResetNeededError, match=r"after every agent finished; call reset\(\)"):
        env.step(None)
    with pytest.raises(ResetNeededError, match=r"after every agent finished"):
        env.step(np.zeros(2))


def test_aec_env_agent_iter_loop_runs_to_the_end():
    env = formation_env.env(FUJI, max_cycles=3)
    env.reset(seed=0)
    steps = 0
    for _agent in env.agent_iter():
        _, _, term, trunc, _ = env.last()
        env.step(None if term or trunc else np.zeros(2))
        steps += 1
    assert steps == 3 * 3 + 3 and not env.agents


# ------------------------------------------------------------------------------------------------
# (10) set_formation checked like the scenario file
# ------------------------------------------------------------------------------------------------
def test_set_formation_refuses_zero_offset_and_bad_distance():
    env = formation_env.parallel_env(FUJI)
    env.reset(seed=0)
    before = env.world.offset.copy()
    with pytest.raises(ConfigError, match=r"formation change of follower_0: slots of leader_0 and follower_0 "
                                          r"coincide at \[0\.0, 0\.0\] m"):
        env.set_formation(FormationChange(follower="follower_0", leader="leader_0", offset=(0.0, 0.0)))
    with pytest.raises(ConfigError, match=r"formation change of follower_0: distance must be > 0 m, got -1\.0"):
        env.set_formation(FormationChange(follower="follower_0", leader="leader_0", distance=-1.0, bearing=0.0))
    np.testing.assert_array_equal(env.world.offset, before)  # a refused change changes nothing
    env.set_formation(FormationChange(follower="follower_0", leader="leader_0", offset=(-1.0, 0.5)))
    np.testing.assert_allclose(env.world.offset[0, 1], [-1.0, 0.5])
