"""Scenario-level tests of the navigator on ``fujimori2018_large_obstacle`` and its variants (issue 10).

One module-scoped sweep of 20 seeds of the packaged world (about 30 s) feeds the rate and the
structural tests; a few more episodes cover the mirrored world, 1, 3 and 4 followers and the random
large-obstacle family.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

import formation_env
from formation_env.policies.navigator.config import FLAG_NR
from formation_env.policies.navigator.evaluation import judge, scenario_variant
from formation_env.types import FormationChange

SCENARIO = "fujimori2018_large_obstacle"
SEEDS = range(20)


def _run(scenario: Any, seed: int, follower: str = "navigator") -> Any:
    return formation_env.run_episode(scenario, follower, leader_policy="navigator-leader", seed=seed)


@pytest.fixture(scope="module")
def packaged() -> dict[int, Any]:
    return {s: _run(SCENARIO, s) for s in SEEDS}


def _event_steps(log: Any, agent: str) -> dict[str, list[int]]:
    out: dict[str, list[int]] = {"Form Change": [], "N-r start": [], "Reconstruction done": []}
    for k, st in enumerate(log.status):
        text = st[agent].get("event") or ""
        for name in out:
            if name in text:
                out[name].append(k)
    return out


def test_packaged_world_succeeds_on_19_of_20_seeds(packaged: dict[int, Any]) -> None:
    """Issue 10 target on the default tier (measured 99/100 over seeds 0-99; see docs/policies_navigator.md)."""
    wins = sum(judge(r).success for r in packaged.values())
    assert wins >= 19, [judge(r).cause for r in packaged.values()]


def test_form_change_sequence_and_formation_tree(packaged: dict[int, Any]) -> None:
    """On every seed that reaches N-r: F1 changes to Line behind F2 at A-mode entry, then back to L."""
    checked = 0
    for res in packaged.values():
        log = res.log
        ev = _event_steps(log, "follower_0")
        if not (ev["Form Change"] and ev["N-r start"]):
            continue
        checked += 1
        assert len(ev["Form Change"]) == 1 and len(ev["N-r start"]) == 1
        k_fc, k_nr = ev["Form Change"][0], ev["N-r start"][0]
        flags = np.array([st["follower_0"]["mode_flag"] for st in log.status])
        shapes = np.array([st["follower_0"]["shape_code"] for st in log.status])
        assert 21 <= flags[k_fc] <= 28 and flags[k_nr] == FLAG_NR
        assert np.all(shapes[:k_fc] == 73) and np.all(shapes[k_fc:k_nr] == 71) and shapes[k_nr] == 73
        lead = log.leader_index[:, 1]
        assert lead[0] == 0 and lead[k_fc + 1] == 2 and lead[k_nr + 1] == 0
        assert all(not (st["follower_1"].get("event") or "") for st in log.status)  # F2 keeps its shape
    assert checked >= 10


def test_nominal_distances_follow_the_form_change(packaged: dict[int, Any]) -> None:
    res = next(r for r in packaged.values() if _event_steps(r.log, "follower_0")["N-r start"])
    log = res.log
    ev = _event_steps(log, "follower_0")
    k_fc, k_nr = ev["Form Change"][0], ev["N-r start"][0]
    pose = log.true_pose[:, :, :2]
    nominal = log.pair_error + np.linalg.norm(pose[:, :, None, :] - pose[:, None, :, :], axis=-1)
    tri_12 = 0.6 * math.hypot(math.cos(math.radians(15)) - math.cos(math.radians(-30)),
                              math.sin(math.radians(15)) - math.sin(math.radians(-30)))
    assert nominal[k_fc, 1, 2] == pytest.approx(tri_12, abs=1e-6)
    assert nominal[k_fc + 2, 1, 2] == pytest.approx(0.6, abs=1e-6)  # Line: 0.6 m behind F2
    assert nominal[k_nr + 2, 1, 2] == pytest.approx(tri_12, abs=1e-6)


def test_actions_finite_and_in_space(packaged: dict[int, Any]) -> None:
    for res in packaged.values():
        a = res.log.actions
        assert np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0)


@pytest.fixture(scope="module")
def mirrored() -> dict[int, Any]:
    return {s: _run(scenario_variant(mirror=True), s) for s in range(6)}


def test_mirrored_world_form_change_role_is_decided_at_run_time(mirrored: dict[int, Any]) -> None:
    """Obstacle on F2's side: F2 (not F1) is blocked and lines up behind F1, on every seed."""
    for res in mirrored.values():
        changes = [e for e in res.log.events if "formation change: follows" in e[2]]
        assert changes and changes[0][1] == "follower_1" and "follower_0" in changes[0][2]
        assert not any(e[1] == "follower_0" for e in changes)


def test_mirrored_world_success_floor(mirrored: dict[int, Any]) -> None:
    """Floor on seeds 0-5: the merged defaults measure 48/50 over seeds 0-49 and 50/50 over 50-99 (branch
    navmirror alone 33/50, main before it 23/50); the failures left are F1-F2 contacts (docs/policies_navigator.md,
    Results)."""
    outcomes = [judge(r) for r in mirrored.values()]
    assert not any("obstacle" in o.cause for o in outcomes), [o.cause for o in outcomes]
    assert sum(o.success for o in outcomes) >= 3, [o.cause for o in outcomes]


JITTER = {"position": 0.05, "heading_deg": 5.0}


def test_jittered_starts_succeed() -> None:
    """Starts jittered by 0.05 m / 5 deg (as the PPO configs train and evaluate): the start calibration over
    ``calibration_time`` and the leader estimate laid out in the formation heading keep the navigator working
    (measured over seeds 0-49 in docs/policies_navigator.md; was 5/10 with a 1 s calibration)."""
    outcomes = [judge(formation_env.run_episode(SCENARIO, "navigator", leader_policy="navigator-leader", seed=s,
                                                start_jitter=JITTER)) for s in range(4)]
    assert sum(o.success for o in outcomes) >= 3, [o.cause for o in outcomes]
    # no Form Change in the first seconds: the formation's own robots are no obstacle while it settles
    assert all(o.events.get("Form Change", math.inf) > 10.0 for o in outcomes), [o.events for o in outcomes]


def test_one_follower_succeeds_and_lines_up_behind_its_leader() -> None:
    """A lone follower lines up behind L (measured 20/20 over seeds 0-19)."""
    for seed in range(3):
        res = _run(scenario_variant(n_followers=1), seed)
        fc = [e for e in res.log.events if "formation change: follows" in e[2]]
        assert fc and fc[0][1] == "follower_0" and "leader_0" in fc[0][2]
        assert judge(res).success, judge(res).cause


def _changes(res: Any) -> list[tuple[float, str, str]]:
    return [e for e in res.log.events if "formation change: follows" in e[2]]


@pytest.fixture(scope="module")
def three_followers() -> dict[int, Any]:
    return {s: _run(scenario_variant(n_followers=3), s) for s in range(10)}


def test_3_followers_line_up_in_a_chain_and_pass(three_followers: dict[int, Any]) -> None:
    """Wedge of 3 (issue 10): F1 lines up behind F2, F3 (blocked on the same side, behind F1) lines up
    behind its own leader F1; nothing is refused, commands stay finite. Measured (branch navmulti2,
    docs/policies_navigator.md "3-4 followers, round 2"): 20/20 over seeds 0-19 and 20/20 over the held-out
    seeds 20-39; the merged defaults before it had 11/20 and 10/20 (5/10 on these seeds 0-9)."""
    for res in three_followers.values():
        assert len(res.log.agents) == 4
        assert np.all(np.isfinite(res.log.actions))
        fc = _changes(res)
        assert fc and fc[0][1] == "follower_0" and "follower_1" in fc[0][2]
        assert any(e[1] == "follower_2" and "follower_0" in e[2] for e in fc), fc
        assert not any("refused" in e[2] for e in res.log.events)
    outcomes = [judge(r) for r in three_followers.values()]
    assert sum(o.success for o in outcomes) >= 9, [o.cause for o in outcomes]


def test_3_followers_chain_lines_up_while_its_leader_waits(three_followers: dict[int, Any]) -> None:
    """navmulti2: F3 makes its chain Form Change while F1 stands in its 5 s Wait (it is at standstill behind F1
    for ``chain_stall_time``), not 10 s later when it meets the obstacle F1 avoided (the merged defaults: 35.6 s
    against F1's 26 s in the seeds where F3 hit the obstacle), and its Line reference is ``line_distance`` +
    ``chain_line_extra`` (0.7 m): F1's corners sweep 0.30 m when it turns on the spot at its N-r start."""
    for seed, res in three_followers.items():
        log = res.log
        fc = {e[1]: e[0] for e in reversed(_changes(res))}  # first change of each follower
        assert fc["follower_2"] - fc["follower_0"] <= 6.0, (seed, fc)
        k = int(round(fc["follower_2"] / log.dt)) + 2
        i = log.agents.index("follower_2")
        assert float(np.hypot(*log.reference_offset[k, i])) == pytest.approx(0.7, abs=1e-6), seed


def test_4_followers_line_up_behind_the_tail_and_reconstruct() -> None:
    """Wedge of 4: the Line slot behind F2 is 0.31 m from F4's slot, so F1 lines up behind F4 (the tail of
    the free column) and F3 behind F1; the env refuses nothing and every command is finite. From the tail F1's
    N-r drives to P 0.25 m farther out (``nr_tail_margin``) via a point straight behind it (``nr_tail_via``)
    and reconstructs; measured (navmulti2) 18/20 over seeds 0-19 and 17/20 over the held-out 20-39 (0/20 before),
    so 2 of these 3 must succeed."""
    wins = 0
    for seed in range(3):
        res = _run(scenario_variant(n_followers=4), seed)
        assert len(res.log.agents) == 5
        assert np.all(np.isfinite(res.log.actions))
        fc = _changes(res)
        assert fc and fc[0][1] == "follower_0" and "follower_3" in fc[0][2], fc
        assert any(e[1] == "follower_2" and "follower_0" in e[2] for e in fc), fc
        assert not any("refused" in e[2] for e in res.log.events)
        out = judge(res)
        wins += out.success
        assert "N-r start" in out.events, (seed, out.cause)
    assert wins >= 2


def test_4_followers_tail_margin_is_given_back_beside_the_first_choice() -> None:
    """Wedge of 4, seeds 3 and 18 (final F1-F4 pair errors 0.21 / 0.22 m with the whole ``nr_tail_margin`` kept):
    with the margin re-laid from F1's side sonar beside F2 (``nr_tail_side_see``) F1 ends closer to its slot,
    the F1-F4 pair error shrinks by >= 0.02 m on each and both succeed (measured 20/20 over seeds 0-19, 39/40 over
    the held-out 20-59; 51/60 before)."""
    off = {"nr_tail_side_see": 0.0}
    for seed in (3, 18):
        errors = []
        for params in ({}, off):
            res = formation_env.run_episode(scenario_variant(n_followers=4), "navigator",
                                            leader_policy="navigator-leader", seed=seed,
                                            policy_params={"navigator": params} if params else None)
            i, j = res.log.agents.index("follower_0"), res.log.agents.index("follower_3")
            errors.append(abs(float(res.log.pair_error[-1, i, j])))
            if not params:
                assert judge(res).success, (seed, judge(res).cause)
        assert errors[0] <= errors[1] - 0.02, (seed, errors)


def test_random_large_obstacle_family_runs() -> None:
    seen = set()
    for seed in range(3):
        res = _run("fujimori2018_large_obstacle_random", seed)
        sc = formation_env.parallel_env("fujimori2018_large_obstacle_random")
        sc.reset(seed=seed)
        scene = sc.world.scene
        inside = [bool(np.any(np.abs(scene.ellipses[0, :, :2]) < 100)), bool(np.any(scene.circles[0, :, 2] > 0)),
                  bool(np.any(np.abs(scene.polygons[0, :, :, 0]) < 100))]
        assert sum(inside) == 1  # exactly one large obstacle in the arena
        seen.add(inside.index(True))
        sc.close()
        assert np.all(np.isfinite(res.log.actions))
    assert len(seen) >= 2


def test_previous_algorithm_fails_on_the_large_obstacle_as_the_paper_says(packaged: dict[int, Any]) -> None:
    """[S0] III.A / Fig. 4: without Form Change, F1 cannot pass the large obstacle -- it runs into the
    obstacle (or into F2 when it turns towards the free space); the proposed method passes on the same
    seeds. The previous algorithm never changes the formation."""
    for seed in range(5):
        res = _run(SCENARIO, seed, follower="navigator-previous")
        assert np.all(res.log.leader_index[:, 1] == 0)
        assert all(st["follower_0"]["mode_flag"] not in (18, 19) for st in res.log.status)
        out = judge(res)
        assert not out.success
        first = next(e for e in res.log.events if e[2].startswith("collision"))
        assert first[1] == "follower_0" and ("obstacle" in first[2] or "follower_1" in first[2]), first
        assert judge(packaged[seed]).success  # the proposed method on the same world and seed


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
