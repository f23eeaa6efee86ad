"""The training-only formation rewards (baselines/formation_bonus.py: the terminal bonus and the dense
late-formation rate), their config checks, the ``formation_success`` checkpoint selection and the
episode summary's ``final_pair_error``."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import formation_env
from formation_env.errors import ConfigError

BASELINES = Path(__file__).resolve().parents[1] / "baselines"
if str(BASELINES) not in sys.path:
    sys.path.insert(0, str(BASELINES))

import rl_common  # noqa: E402
from formation_bonus import (  # noqa: E402
    formation_bonus,
    formation_bonus_wrapper,
    late_formation_reward,
    late_formation_wrapper,
    own_pair_error,
)


@pytest.mark.parametrize("final, success, expected", [
    (0.05, True, 500.0),         # inside the 0.2 m tolerance: the full weight
    (0.20, True, 500.0),
    (0.70, True, 250.0),         # 0.5 m beyond the tolerance of a 1.0 m span: half
    (1.20, True, 0.0),           # tolerance + span: nothing
    (3.00, True, 0.0),
    (0.05, False, 0.0),          # a collision or the leader short of its goal: nothing
])
def test_bonus_is_full_inside_the_tolerance_and_falls_linearly_over_the_span(final, success, expected):
    assert formation_bonus(final, success, 500.0, 0.2, 1.0) == pytest.approx(expected)


class _FakeVecEnv:
    """Four rows; row 0 ends in formation, row 1 ends 0.7 m off, row 2 ends with a collision, row 3 lives."""

    num_envs = 4

    def __init__(self) -> None:
        from gymnasium import spaces

        self.observation_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.render_mode = None

    def reset(self) -> np.ndarray:
        return np.zeros((4, 2), np.float32)

    def get_attr(self, name: str, indices=None) -> list:
        return [getattr(self, name)] * self.num_envs

    def step_async(self, actions: np.ndarray) -> None:
        pass

    def step_wait(self):
        infos = [{"metrics": {"final_pair_error": 0.1}, "is_success": True},
                 {"metrics": {"final_pair_error": 0.7}, "is_success": True},
                 {"metrics": {"final_pair_error": 0.1}, "is_success": False},
                 {}]
        return (np.zeros((4, 2), np.float32), np.full(4, -1.0, np.float32),
                np.array([True, True, True, False]), infos)


def test_wrapper_adds_the_bonus_to_the_ended_rows_only():
    wrapped = formation_bonus_wrapper(_FakeVecEnv(), 10.0, 0.2, 1.0)
    wrapped.step_async(np.zeros((4, 2)))
    _, rew, _, _ = wrapped.step_wait()
    assert rew.tolist() == pytest.approx([9.0, 4.0, -1.0, -1.0])


def test_wrapper_on_formation_vec_env_pays_at_the_episode_end():
    """Lissajous has no goal, so an episode without a collision is a success; the followers start on
    their slots, so three idle steps end inside the tolerance and earn the full weight."""
    from formation_env.wrappers import FormationVecEnv

    def make():
        env = FormationVecEnv("recker2020_lissajous6", num_worlds=2, max_cycles=3)
        env.seed(0)
        env.reset()
        return env

    plain, wrapped = make(), formation_bonus_wrapper(make(), 7.0, 0.2, 1.0)
    actions = np.zeros((plain.num_envs, 2), np.float32)
    for step in range(3):
        _, r0, d0, infos = plain.step(actions)
        _, r1, d1, _ = wrapped.step(actions)
        assert d0.tolist() == d1.tolist()
        if step < 2:
            assert not d0.any() and r1.tolist() == pytest.approx(r0.tolist())
    assert d0.all()
    finals = [info["metrics"]["final_pair_error"] for info in infos]
    assert max(finals) < 0.2 and all(info["is_success"] for info in infos)
    assert (r1 - r0).tolist() == pytest.approx([7.0] * plain.num_envs, abs=1e-4)


def test_episode_summary_final_pair_error_is_the_last_logged_step():
    res = formation_env.run_episode("recker2020_lissajous6", "cartesian", seed=1, max_cycles=40,
                                    start_jitter={"position": 0.3, "heading_deg": 10.0})
    assert res.metrics["final_pair_error"] == pytest.approx(float(np.abs(res.log.pair_error[-1]).max()))
    assert res.metrics["final_pair_error"] > 0.01  # a jittered start is not back in 2 s


@pytest.mark.parametrize("bonus, message", [
    ({"weight": -1.0}, r"config.formation_bonus.weight must be a finite number >= 0, got -1.0"),
    ({"span": 0.0}, r"config.formation_bonus.span must be a finite number > 0 \[m\], got 0.0"),
    ({"tolerance": float("nan")}, r"config.formation_bonus.tolerance must be a finite number >= 0 \[m\], got nan"),
    ({"weight": True}, r"config.formation_bonus.weight must be a finite number >= 0, got True"),
    ({"size": 1.0}, r"unknown config.formation_bonus key\(s\) \['size'\]"),
])
def test_formation_bonus_config_is_validated(bonus, message):
    with pytest.raises(ConfigError, match=message):
        rl_common.load_config({"formation_bonus": bonus})


def test_formation_bonus_needs_the_native_view():
    with pytest.raises(ConfigError, match=r"config.formation_bonus needs view 'native', got view 'supersuit'"):
        rl_common.load_config({"formation_bonus": {"weight": 1.0}, "view": "supersuit", "learning_agents": "all"})


def test_selection_key_ranks_the_navigator_criterion_first():
    survives_off = {"mde_mm": 500.0, "success": 1.0, "formation_success": 0.0}
    back = {"mde_mm": 900.0, "success": 0.5, "formation_success": 0.5}
    crash = {"mde_mm": 30.0, "success": 0.0, "formation_success": 0.0}
    key = rl_common.selection_key
    assert key(back, "formation_success") < key(survives_off, "formation_success") < key(crash, "formation_success")
    assert key(survives_off, "success") < key(back, "success")
    assert rl_common.load_config({"eval": {"select": "formation_success"}})["eval"]["select"] == "formation_success"


# --------------------------------------------------------------------------------------------
# the dense late-formation rate (config late_formation)
# --------------------------------------------------------------------------------------------
def test_late_rate_is_paid_only_after_the_goal_and_falls_over_the_span():
    err = np.array([[0.05, 0.6], [0.05, 2.0]])
    got = late_formation_reward(err, np.array([True, False]), 50.0, 0.1, 1.0, 0.1)
    # world 0: full rate inside 0.1 m, half at 0.5 m beyond it; world 1: leader not at its goal
    np.testing.assert_allclose(got, [[5.0, 2.5], [0.0, 0.0]])
    assert late_formation_reward(np.array([[1.1, 3.0]]), np.array([True]), 50.0, 0.1, 1.0, 0.1).tolist() == [[0, 0]]


def test_own_pair_error_takes_the_rows_own_pairs():
    pe = np.zeros((1, 3, 3))
    pe[0, 0, 1] = pe[0, 1, 0] = 0.3     # leader - follower_0
    pe[0, 1, 2] = pe[0, 2, 1] = -0.5    # follower_0 - follower_1 (too far apart)
    pe[0, 0, 2] = pe[0, 2, 0] = 0.1     # leader - follower_1
    np.testing.assert_allclose(own_pair_error(pe, np.array([1, 2])), [[0.5, 0.5]])
    pe[0, 1, 2] = pe[0, 2, 1] = 0.0
    np.testing.assert_allclose(own_pair_error(pe, np.array([1, 2])), [[0.3, 0.1]])
    np.testing.assert_allclose(own_pair_error(pe, np.array([0])), [[0.3]])


def _fujimori_env(goal: list[float], max_cycles: int):
    from formation_env.wrappers import FormationVecEnv

    env = FormationVecEnv("fujimori2018_large_obstacle", num_worlds=2, leader_policy="navigator-leader",
                          max_cycles=max_cycles, task={"goal": goal})
    env.seed(0)
    env.reset()
    return env


def test_late_wrapper_pays_each_row_on_its_own_error_once_the_leader_is_at_its_goal():
    """The goal moved onto the leader's start: the late phase starts at the first step. follower_1
    (the second row of each world) backs off at full speed, so its own error outgrows follower_0's and
    its rate falls; on the episode's last step the rate comes from the summary (auto-reset replaced the
    state)."""
    plain, wrapped = _fujimori_env([0.05, 0.0], 6), late_formation_wrapper(_fujimori_env([0.05, 0.0], 6), 50.0,
                                                                            0.0, 0.1)
    actions = np.tile(np.array([[0.0, 0.0], [-1.0, 0.0]], np.float32), (2, 1))
    for step in range(6):
        _, r0, d0, infos = plain.step(actions)
        _, r1, d1, _ = wrapped.step(actions)
        assert d0.tolist() == d1.tolist()
        if step < 5:
            state = plain.benv.state
            assert state.goal_reached.all()
            err = own_pair_error(state.pair_error, plain.learn_index).reshape(-1)
            expected = 50.0 * 0.1 * np.clip(1.0 - err / 0.1, 0.0, 1.0)
            assert (r1 - r0).tolist() == pytest.approx(expected.tolist(), abs=1e-4)
    assert err[1] > max(err[0], 0.02)  # follower_1 backed off: its own error is the larger, its rate the lower
    assert d0.all()
    final = infos[0]["metrics"]["final_pair_error"]
    assert (r1 - r0).tolist() == pytest.approx([5.0 * max(0.0, 1.0 - final / 0.1)] * 4, abs=1e-4)


def test_late_wrapper_pays_nothing_before_the_goal():
    plain, wrapped = _fujimori_env([6.0, 0.0], 20), late_formation_wrapper(_fujimori_env([6.0, 0.0], 20), 50.0,
                                                                             0.1, 1.0)
    actions = np.zeros((plain.num_envs, 2), np.float32)
    for _ in range(3):
        _, r0, _, _ = plain.step(actions)
        _, r1, _, _ = wrapped.step(actions)
        assert not plain.benv.state.goal_reached.any()
        assert r1.tolist() == r0.tolist()


@pytest.mark.parametrize("late, message", [
    ({"weight": -1.0}, r"config.late_formation.weight must be a finite number >= 0 \[1/s\], got -1.0"),
    ({"span": -0.5}, r"config.late_formation.span must be a finite number > 0 \[m\], got -0.5"),
    ({"tolerance": "0.1"}, r"config.late_formation.tolerance must be a finite number >= 0 \[m\], got '0.1'"),
    ({"rate": 1.0}, r"unknown config.late_formation key\(s\) \['rate'\]"),
    (50.0, r"config.late_formation must be a mapping \{weight, tolerance, span\}, got 50.0"),
])
def test_late_formation_config_is_validated(late, message):
    with pytest.raises(ConfigError, match=message):
        rl_common.load_config({"late_formation": late})


def test_late_formation_needs_the_native_view():
    with pytest.raises(ConfigError, match=r"config.late_formation needs view 'native', got view 'follower'"):
        rl_common.load_config({"late_formation": {"weight": 1.0}, "view": "follower"})
