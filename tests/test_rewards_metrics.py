"""Reward == -metric (design_notes §4) and metric definitions on hand-built states."""

import dataclasses

import numpy as np
import pytest

import formation_env
from formation_env.config import load_scenario
from formation_env.metrics import episode_summary
from formation_env.rewards import TERM_NAMES
from formation_env.world import compile_world, reset_world, step_world


@pytest.mark.parametrize("pairs", ["leader", "all"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_return_equals_minus_metric_on_random_rollouts(pairs, seed):
    env = formation_env.parallel_env("random", max_cycles=150, collision="count",
                                     reward={"pairs": pairs, "w_mde": 3.0, "w_max": 0.5, "collision_penalty": 0.0})
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    total = dict.fromkeys(env.possible_agents, 0.0)
    while env.agents:
        _, rew, _, _, infos = env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
        for a, r in rew.items():
            total[a] += r
            assert sum(infos[a][f"reward_{t}"] for t in TERM_NAMES) == pytest.approx(r, abs=1e-12)
    for a in env.possible_agents[1:]:
        m = env.episode_metrics()[a]
        assert infos[a]["return"] == pytest.approx(total[a], rel=1e-12, abs=1e-15)
        assert total[a] == pytest.approx(m["return_metric"], rel=1e-9, abs=1e-12)
        assert m["return_metric"] < 0


def test_follower_return_is_exactly_minus_pair_mde_and_max():
    """pairs=leader: return of follower_0 = -(w_mde * sum dl^2 dt / T_h + w_max * MAX) of its own pair."""
    env = formation_env.parallel_env("random", max_cycles=80, collision="count",
                                     reward={"w_mde": 2.0, "w_max": 1.0, "collision_penalty": 0.0})
    env.reset(seed=3)
    dl = []
    ret = 0.0
    while env.agents:
        _, rew, _, _, infos = env.step({a: np.array([0.4, 0.3 if a == "follower_0" else 0.0]) for a in env.agents})
        dl.append(env.world.pair_error[0, 1, 0])
        ret += rew["follower_0"]
    dl = np.asarray(dl)
    dt, horizon = env.params.dt, env.params.horizon
    expected = -(2.0 * np.sum(dl**2) * dt / horizon + 1.0 * np.max(np.abs(dl)))
    assert ret == pytest.approx(expected, rel=1e-12)
    m = env.episode_metrics()["follower_0"]
    assert m["max_matrix"][0][1] == pytest.approx(np.max(np.abs(dl)))
    assert m["mde_sq_matrix"][0][1] == pytest.approx(np.mean(dl**2))
    assert m["mde_matrix"][0][1] == pytest.approx(np.sqrt(np.mean(dl**2)))


def test_perfect_formation_has_zero_error():
    # slip that moves the robot (on in the Recker scenarios) would make the motion non-rigid
    cfg = load_scenario("recker2020_lissajous6", max_cycles=20, odometry={"slip_moves_robot": False})
    params = compile_world(cfg)
    state = reset_world(params, np.random.default_rng(0))
    # drive every robot with the same straight command: a rigid translation keeps all distances
    for _ in range(20):
        state = step_world(params, state, np.tile([0.3, 0.0], (1, 6, 1)), np.random.default_rng(0))
    s = episode_summary(params, state)
    assert s["mde"] == pytest.approx(0.0, abs=1e-12) and s["max"] == pytest.approx(0.0, abs=1e-12)
    assert s["collisions"] == 0


def test_known_displacement_gives_known_error():
    params = compile_world(load_scenario("recker2020_path4"))
    state = reset_world(params, np.random.default_rng(0))
    pose = state.pose.copy()
    pose[0, 1, 1] -= 0.1  # follower_0 0.1 m further from the leader (offset (0, -2))
    from formation_env.world import pairwise_distances

    err = state.nominal - pairwise_distances(pose)
    assert err[0, 0, 1] == pytest.approx(-0.1)
    state = dataclasses.replace(state, pose=pose)
    nxt = step_world(params, state, np.zeros((1, 4, 2)), np.random.default_rng(0))
    assert nxt.max_error[0, 0, 1] == pytest.approx(0.1)
