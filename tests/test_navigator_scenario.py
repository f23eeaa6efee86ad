"""Scenario-level tests of the navigator on ``fujimori2018_large_obstacle`` (one ~70 s episode)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import formation_env
from formation_env.policies.navigator.config import FLAG_NR, FLAG_NS
from formation_env.types import FormationChange

SCENARIO = "fujimori2018_large_obstacle"


@pytest.fixture(scope="module")
def episode() -> object:
    return formation_env.run_episode(SCENARIO, "navigator", leader_policy="navigator-leader", seed=0)


def _event_times(log: object, agent: str = "follower_0") -> dict[str, list[float]]:
    out: dict[str, list[float]] = {"Form Change": [], "N-r start": [], "Reconstruction done": []}
    for k, st in enumerate(log.status):
        text = st[agent].get("event") or ""
        for name in out:
            if name in text:
                out[name].append(float(log.time[k]))
    return out


def test_mode_sequence_on_the_paper_scenario(episode: object) -> None:
    log = episode.log
    ev = _event_times(log)
    # each event happens exactly once, in the paper's order
    assert [len(v) for v in ev.values()] == [1, 1, 1], ev
    t_fc, t_nr, t_done = ev["Form Change"][0], ev["N-r start"][0], ev["Reconstruction done"][0]
    assert t_fc < t_nr < t_done
    # F2 never changes its formation
    assert all(not (st["follower_1"].get("event") or "") for st in log.status)
    flags = np.array([st["follower_0"]["mode_flag"] for st in log.status])
    shapes = np.array([st["follower_0"]["shape_code"] for st in log.status])
    k_fc, k_nr = round(t_fc / log.dt), round(t_nr / log.dt)
    assert 21 <= flags[k_fc] <= 28  # Form Change happens at A-mode entry
    assert np.all(shapes[:k_fc] == 73) and shapes[k_fc] == 71 and np.all(shapes[k_fc:k_nr] == 71)
    assert np.all(shapes[k_nr:] == 73)
    assert flags[k_nr] == FLAG_NR and FLAG_NS in flags[k_fc:k_nr]
    # the env's formation tree follows: F1 follows L, then F2, then L again
    lead = log.leader_index[:, 1]
    assert lead[0] == 0 and lead[k_fc + 1] == 2 and lead[k_nr + 1] == 0 and lead[-1] == 0
    # F1 tracks L again at the end (its sonar fixes agree with the true geometry)
    d_true = np.hypot(*(log.true_pose[-1, 0, :2] - log.true_pose[-1, 1, :2]))
    assert d_true == pytest.approx(0.6, abs=0.15)


def test_no_collision_and_leader_reaches_goal(episode: object) -> None:
    m = episode.metrics
    assert m["collisions"] == 0 and m["robot_collisions"] == 0 and m["obstacle_collisions"] == 0
    assert m["min_clearance"] > 0.0
    assert m["goal_reached"]


def test_nominal_distances_follow_the_form_change(episode: object) -> None:
    log = episode.log
    ev = _event_times(log)
    k_fc, k_nr = round(ev["Form Change"][0] / log.dt), round(ev["N-r start"][0] / log.dt)
    pose = log.true_pose[:, :, :2]
    actual = np.linalg.norm(pose[:, :, None, :] - pose[:, None, :, :], axis=-1)
    nominal = log.pair_error + actual
    tri_12 = 0.6 * math.hypot(math.cos(math.radians(15)) - math.cos(math.radians(-30)),
                              math.sin(math.radians(15)) - math.sin(math.radians(-30)))
    assert nominal[k_fc, 1, 2] == pytest.approx(tri_12, abs=1e-6)  # row k_fc = before the change
    # the logged pair_error is computed inside the step, so the new nominal shows from the next row
    assert nominal[k_fc + 2, 1, 2] == pytest.approx(0.6, abs=1e-6)  # Line: 0.6 m behind F2
    assert nominal[k_nr - 1, 1, 2] == pytest.approx(0.6, abs=1e-6)
    assert nominal[k_nr + 2, 1, 2] == pytest.approx(tri_12, abs=1e-6)


def test_env_set_formation_changes_nominal_distances() -> None:
    env = formation_env.parallel_env(SCENARIO)
    env.reset(seed=1)
    before = env.world.nominal[0].copy()
    env.set_formation(FormationChange(follower="follower_0", leader="follower_1", distance=0.6, bearing=0.0,
                                      shape_code=71))
    after = env.world.nominal[0]
    assert after[1, 2] == pytest.approx(0.6)
    assert after[0, 1] == pytest.approx(math.hypot(0.6 * math.cos(math.radians(30)) + 0.6, 0.3))
    assert after[0, 2] == pytest.approx(before[0, 2])
    packets = env.packets()
    assert packets["follower_0"].leader == "follower_1" and packets["follower_0"].shape_code == 71
    env.close()


def test_actions_finite_and_in_space(episode: object) -> None:
    a = episode.log.actions
    assert np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0)


@pytest.mark.slow
def test_previous_algorithm_runs_and_never_changes_formation() -> None:
    res = formation_env.run_episode(SCENARIO, "navigator-previous", leader_policy="navigator-leader", seed=0)
    assert np.all(res.log.leader_index[:, 1] == 0)
    assert all(st["follower_0"]["mode_flag"] not in (18, 19) for st in res.log.status)
