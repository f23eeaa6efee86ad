"""The training-only terminal formation bonus (baselines/formation_bonus.py), its config checks, the
``formation_success`` checkpoint selection and the episode summary's ``final_pair_error``."""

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
from formation_bonus import formation_bonus, formation_bonus_wrapper  # noqa: E402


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
