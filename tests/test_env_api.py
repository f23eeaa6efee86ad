"""PettingZoo conformance and our own contract checks over every packaged scenario."""

import copy
import dataclasses
import functools
import pickle
import types
import warnings

import numpy as np
import pytest
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test, parallel_seed_test, render_test, seed_test
from pettingzoo.test.state_test import state_test

import formation_env
from formation_env import formation_v0
from formation_env.errors import InvalidActionError, ResetNeededError, UnknownAgentError
from formation_env.pettingzoo_env import INFO_KEYS

COMBOS = [
    ("fujimori2018_large_obstacle", {}),
    ("recker2020_lissajous6", {"max_cycles": 300}),
    ("recker2020_path4", {"max_cycles": 300}),
    ("random", {}),
    ("random", {"n_followers": 1}),
    ("random", {"n_followers": 5, "procedural": {"n_obstacles": 2}}),
]


@pytest.mark.parametrize("scenario,kw", COMBOS)
def test_parallel_api(scenario, kw):
    parallel_api_test(formation_env.parallel_env(scenario, **kw), num_cycles=300)


@pytest.mark.parametrize("scenario,kw", COMBOS[:4])
def test_aec_api(scenario, kw):
    api_test(formation_env.env(scenario, **kw), num_cycles=100)


SCENARIOS = formation_env.list_scenarios()


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_pettingzoo_seed_tests(scenario):
    """PettingZoo's own determinism checks (they compare infos with ==, so infos must be flat)."""
    parallel_seed_test(functools.partial(formation_env.parallel_env, scenario, max_cycles=60), num_cycles=150)
    seed_test(functools.partial(formation_env.env, scenario, max_cycles=40), num_cycles=150)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_max_cycles_and_render_tests_on_every_scenario(scenario):
    # max_cycles_test samples unseeded random actions for 4 steps; a collision can end an episode
    # early only where formation gaps are a few cm (Fujimori's Triangle): collisions are counted there
    kw = {"collision": "count"} if scenario.startswith("fujimori") else {}
    mod = types.SimpleNamespace(
        parallel_env=functools.partial(formation_v0.parallel_env, scenario, **kw),
        env=functools.partial(formation_v0.env, scenario, **kw),
    )
    max_cycles_test(mod)
    render_test(lambda render_mode=None: formation_env.env(scenario, render_mode=render_mode, max_cycles=20))


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_infos_are_flat_floats_with_fixed_keys(scenario):
    env = formation_env.parallel_env(scenario, max_cycles=30)
    _, infos = env.reset(seed=0)
    rng = np.random.default_rng(0)
    seen = [infos]
    while env.agents:
        seen.append(env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})[4])
    for infos in seen:
        assert set(infos) == set(env.possible_agents)
        for info in infos.values():
            assert tuple(info) == INFO_KEYS
            assert all(type(v) is float for v in info.values()), info
    assert seen[0]["follower_0"]["reward_mde"] == 0.0 and seen[0]["follower_0"]["return"] == 0.0
    assert "packet" in formation_env.parallel_env(scenario, info_packets=True).reset(seed=0)[1]["leader_0"]


def test_state_test():
    state_test(formation_env.env("random"), formation_env.parallel_env("random"))


@pytest.mark.parametrize("scenario,kw", COMBOS)
def test_every_observation_finite_float32_in_space(scenario, kw):
    env = formation_env.parallel_env(scenario, **kw)
    rng = np.random.default_rng(3)
    for episode in range(2):
        obs, infos = env.reset(seed=episode)
        steps = 0
        while env.agents and steps < 400:
            for a, o in obs.items():
                space = env.observation_space(a)
                assert o.dtype == np.float32 and o.shape == space.shape
                assert np.all(np.isfinite(o)), (a, o)
                assert space.contains(o), (a, o[(o < space.low) | (o > space.high)])
            actions = {a: rng.uniform(-1.2, 1.2, 2) for a in env.agents}
            obs, rew, term, trunc, infos = env.step(actions)
            assert set(obs) == set(rew) == set(term) == set(trunc) == set(infos) == set(env.possible_agents)
            assert all(isinstance(r, float) and np.isfinite(r) for r in rew.values())
            assert all(isinstance(t, bool) for t in (*term.values(), *trunc.values()))
            steps += 1


def test_spaces_are_cached_and_agents_fresh():
    env = formation_env.parallel_env("random")
    env.reset(seed=0)
    for a in env.possible_agents:
        assert env.observation_space(a) is env.observation_space(a)
        assert env.action_space(a) is env.action_space(a)
    assert env.agents is not env.possible_agents
    assert env.possible_agents == ["leader_0", "follower_0", "follower_1"]


def test_episode_end_and_reset_needed():
    env = formation_env.parallel_env("random", max_cycles=3)
    with pytest.raises(ResetNeededError, match="before reset"):
        env.step({})
    env.reset(seed=1)
    for _ in range(3):
        obs, rew, term, trunc, infos = env.step({a: np.zeros(2) for a in env.agents})
    assert all(trunc.values()) and not any(term.values())
    assert env.agents == []
    m = env.episode_metrics()["follower_0"]
    for key in ("mde", "mde_sq", "max", "collisions", "mde_matrix", "max_matrix", "episode_time"):
        assert key in m
    assert m["steps"] == 3
    assert infos["follower_0"]["mde"] == pytest.approx(m["mde"], rel=1e-12) and infos["follower_0"]["max"] == m["max"]
    with pytest.raises(ResetNeededError, match="after the episode ended"):
        env.step({a: np.zeros(2) for a in env.possible_agents})
    env.reset()
    assert env.agents == env.possible_agents


def test_truncation_exactly_at_max_cycles():
    env = formation_env.parallel_env("random", max_cycles=5)
    env.reset(seed=2)
    for k in range(1, 6):
        _, _, term, trunc, _ = env.step({a: np.zeros(2) for a in env.agents})
        assert all(trunc.values()) == (k == 5)


def test_collision_terminates_all_with_penalty():
    env = formation_env.parallel_env(
        "fujimori2018_large_obstacle",
        obstacles=[{"type": "wall", "start": [0.5, -2.0], "end": [0.5, 2.0]}],
        accel_limits=False,
    )
    env.reset(seed=0)
    term = {}
    for _ in range(100):
        _, rew, term, trunc, infos = env.step({a: np.array([1.0, 0.0]) for a in env.agents})
        if any(term.values()):
            break
    assert all(term.values())
    assert env.episode_metrics()["leader_0"]["obstacle_collisions"] >= 1
    assert infos["leader_0"]["collisions"] >= 1
    assert min(infos[a]["reward_collision"] for a in infos) == -1.0


def test_bad_actions_rejected_with_pinned_messages():
    env = formation_env.parallel_env("random")
    env.reset(seed=0)
    good = {a: np.zeros(2) for a in env.agents}
    with pytest.raises(InvalidActionError, match=r"action for follower_0 contains NaN"):
        env.step({**good, "follower_0": np.array([np.nan, 0.0])})
    with pytest.raises(InvalidActionError, match=r"action for leader_0 contains inf"):
        env.step({**good, "leader_0": [np.inf, 0.0]})
    with pytest.raises(InvalidActionError, match=r"expected shape \(2,\), got \(2, 1\)"):
        env.step({**good, "leader_0": np.zeros((2, 1))})
    with pytest.raises(InvalidActionError, match=r"expected shape \(2,\), got \(\)"):
        env.step({**good, "leader_0": 0.5})
    with pytest.raises(InvalidActionError, match=r"must be numeric"):
        env.step({**good, "leader_0": ["a", "b"]})
    with pytest.raises(UnknownAgentError, match=r"unknown agent 'folower_0'; live agents"):
        env.step({**good, "folower_0": np.zeros(2)})
    with pytest.raises(InvalidActionError, match=r"missing for live agent\(s\) \['follower_1'\]"):
        env.step({k: v for k, v in good.items() if k != "follower_1"})
    with pytest.raises(TypeError, match="actions must be a dict"):
        env.step([np.zeros(2)] * 3)
    with pytest.raises(UnknownAgentError, match="unknown agent 'nobody'"):
        env.observation_space("nobody")
    # none of the failed calls advanced the world
    assert env.world.step[0] == 0
    env.step({**good, "leader_0": [0.3, -0.2]})  # lists and float64 within bounds are accepted


def test_out_of_bounds_actions_are_clipped():
    a = formation_env.parallel_env("random", accel_limits=False)
    b = formation_env.parallel_env("random", accel_limits=False)
    a.reset(seed=4)
    b.reset(seed=4)
    a.step({ag: np.array([5.0, -7.0]) for ag in a.agents})
    b.step({ag: np.array([1.0, -1.0]) for ag in b.agents})
    np.testing.assert_array_equal(a.world.pose, b.world.pose)


@pytest.mark.parametrize("seed,exc,match", [(-1, ValueError, "non-negative"), (1.5, TypeError, "got float"),
                                            (True, TypeError, "got bool"), ("3", TypeError, "got str")])
def test_bad_seeds(seed, exc, match):
    env = formation_env.parallel_env("random")
    with pytest.raises(exc, match=match):
        env.reset(seed=seed)
    env.reset(seed=np.int64(3))  # numpy integers are fine


def test_bad_render_mode_and_options():
    with pytest.raises(ValueError, match=r"render_mode must be None or one of \['human', 'rgb_array'\]"):
        formation_env.parallel_env("random", render_mode="ansi")
    env = formation_env.parallel_env("random")
    with pytest.raises(TypeError, match="reset options must be a dict or None, got list"):
        env.reset(seed=0, options=[1])
    env.reset(seed=0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert env.render() is None
    assert any("render_mode=None" in str(w.message) for w in caught)
    env.close()
    env.close()


def test_rgb_array_render_headless():
    env = formation_env.parallel_env("fujimori2018_large_obstacle", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 20
    env.close()


def test_packet_in_infos_matches_observation():
    env = formation_env.parallel_env("fujimori2018_large_obstacle", info_packets=True)
    obs, infos = env.reset(seed=0)
    p = infos["follower_0"]["packet"]
    assert p.leader == "leader_0" and p.leader_broadcast is None  # Fujimori: no communication
    assert p.sonar_ranges.shape == (7,) and p.sonar_fired.all()  # initial full scan
    assert p.reference_distance == pytest.approx(0.6)
    assert np.rad2deg(p.reference_bearing) == pytest.approx(15.0)
    sl = env.layout.slices["sonar_ranges"]
    np.testing.assert_allclose(obs["follower_0"][sl][:7], p.sonar_ranges / p.range_max, rtol=1e-6)
    assert obs["follower_0"][sl][7] == 0.0  # padding
    assert infos["follower_0"]["true_x"] == env.world.pose[0, 1, 0]
    r = formation_env.parallel_env("recker2020_lissajous6", info_packets=True)
    _, infos = r.reset(seed=0)
    b = infos["follower_2"]["packet"].leader_broadcast
    assert b.agent == "leader_0" and b.reference is not None
    assert infos["leader_0"]["packet"].reference is not None


def _packet_values(packet: formation_env.SensorPacket) -> dict:
    return {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in dataclasses.asdict(packet).items()}


def test_deferred_packets_read_the_state_of_their_step():
    """Packets are filled in on first access: one read steps later equals one read at once, and
    copies, pickles, ==, repr and asdict all see the complete packet."""
    env = formation_env.parallel_env("recker2020_lissajous6", info_packets=True)
    _, infos = env.reset(seed=3)
    rng = np.random.default_rng(0)
    early = infos["follower_2"]["packet"]
    now = _packet_values(env.packets()["follower_2"])  # read at once
    for _ in range(5):
        _, _, _, _, infos = env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
    later = _packet_values(early)  # first read five steps later
    assert later.keys() == now.keys() and len(now) == len(dataclasses.fields(formation_env.SensorPacket))
    for key in now:
        if isinstance(now[key], np.ndarray):
            np.testing.assert_array_equal(later[key], now[key], err_msg=key)
        elif key != "leader_broadcast" and key != "reference":
            assert later[key] == now[key], key
    np.testing.assert_array_equal(early.leader_broadcast.pose, now["leader_broadcast"]["pose"])
    assert early.time == 0.0 and infos["follower_2"]["packet"].time == pytest.approx(5 * env.params.dt)
    # copies and pickles of a packet nobody has read yet are complete packets
    fresh = infos["follower_1"]["packet"]
    for clone in (copy.copy(fresh), copy.deepcopy(fresh), pickle.loads(pickle.dumps(fresh))):
        np.testing.assert_array_equal(clone.sonar_ranges, infos["follower_1"]["packet"].sonar_ranges)
        assert clone.leader == "follower_0" or clone.leader == "leader_0"
    assert "sonar_ranges=" in repr(infos["follower_0"]["packet"])
    with pytest.raises(AttributeError, match="no attribute 'not_a_field'"):
        infos["leader_0"]["packet"].not_a_field  # noqa: B018
    with pytest.raises(dataclasses.FrozenInstanceError):
        infos["leader_0"]["packet"].time = 1.0  # type: ignore[misc]
    # changing a packet's arrays does not change the world state
    p = env.packets()["leader_0"]
    p.pose_estimate[:] = 99.0
    assert not np.any(env.world.estimator.estimate[0, 0] == 99.0)


def test_formation_change_updates_nominal_distances():
    env = formation_env.parallel_env("fujimori2018_large_obstacle")
    env.reset(seed=0)
    before = env.world.nominal[0].copy()
    env.set_formation(formation_env.FormationChange("follower_0", "follower_1", distance=0.6, bearing=0.0,
                                                    shape_code=71))
    after = env.world.nominal[0]
    assert before[0, 1] == pytest.approx(0.6)
    assert after[1, 2] == pytest.approx(0.6)
    assert after[0, 1] == pytest.approx(np.hypot(-0.5196 - 0.6, 0.3), abs=1e-3)
    p = env.packets()["follower_0"]
    assert p.leader == "follower_1" and p.shape_code == 71
    with pytest.raises(UnknownAgentError):
        env.set_formation(formation_env.FormationChange("follower_9", "leader_0", offset=(-1.0, 0.0)))
