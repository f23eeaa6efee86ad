"""Run-time formation changes: a conflicting policy request is refused without ending the episode,
the direct API still raises (``formation_change``)."""

from __future__ import annotations

import numpy as np
import pytest

import formation_env
from formation_env.episode import run_episode
from formation_env.errors import ConfigError
from formation_env.formation_change import request_formation_changes
from formation_env.policies.base import BasePolicy
from formation_env.policies.navigator import NavigatorPolicy
from formation_env.types import FormationChange, SensorPacket
from formation_env.world import compile_world, reset_world

FUJI = "fujimori2018_large_obstacle"
BEHIND_F1 = FormationChange("follower_0", "follower_1", distance=0.6, bearing=0.0, shape_code=71)
BEHIND_F0 = FormationChange("follower_1", "follower_0", distance=0.6, bearing=0.0, shape_code=71)
LINE_F0 = FormationChange("follower_0", "leader_0", distance=0.6, bearing=0.0, shape_code=71)
LINE_F1 = FormationChange("follower_1", "leader_0", distance=0.6, bearing=0.0, shape_code=71)


def _env() -> formation_env.FormationParallelEnv:
    env = formation_env.parallel_env(FUJI)
    env.reset(seed=3)
    return env


def test_direct_set_formation_still_raises_on_a_leader_cycle_and_changes_nothing() -> None:
    env = _env()
    env.set_formation(BEHIND_F1)
    before = (env.world.leader.copy(), env.world.offset.copy())
    with pytest.raises(ConfigError, match=r"formation change of follower_1: formation leaders of follower_\d "
                                          r"form a cycle \(no path to leader_0\)"):
        env.set_formation(BEHIND_F0)
    np.testing.assert_array_equal(env.world.leader, before[0])
    np.testing.assert_array_equal(env.world.offset, before[1])
    env = _env()
    f0_slot = tuple(float(x) for x in env.world.offset[0, 1])  # follower_0's slot behind leader_0
    with pytest.raises(ConfigError, match=r"formation change of follower_1: slots of follower_0 and follower_1 "
                                          r"coincide at \[-?\d\.\d+, -?\d\.\d+\] m \(every robot needs its own slot"):
        env.set_formation(FormationChange("follower_1", "leader_0", offset=f0_slot))


@pytest.mark.parametrize("order", [(BEHIND_F0, BEHIND_F1), (BEHIND_F1, BEHIND_F0)])
def test_cycle_in_one_step_grants_the_lower_index_and_refuses_the_other(order) -> None:
    env = _env()
    granted, refused = env.request_formation(list(order))
    assert granted == [BEHIND_F1]  # follower_0 first, whatever order the runner collected them in
    assert [c for c, _ in refused] == [BEHIND_F0] and "form a cycle" in refused[0][1]
    packets = env.packets()
    assert packets["follower_0"].leader == "follower_1" and packets["follower_0"].shape_code == 71
    assert packets["follower_1"].leader == "leader_0" and packets["follower_1"].shape_code != 71  # unchanged
    assert int(env.world.formation_refusals[0]) == 1
    for _ in range(3):  # the episode goes on
        env.step({a: np.zeros(2) for a in env.agents})
    assert env.agents and env.episode_metrics()["leader_0"]["formation_refusals"] == 1


def test_cycle_across_steps_and_one_slot_for_two_are_refused() -> None:
    env = _env()
    assert env.request_formation([BEHIND_F1])[1] == []
    env.step({a: np.zeros(2) for a in env.agents})
    nominal = env.world.nominal.copy()
    granted, refused = env.request_formation([BEHIND_F0])  # a step later: still a cycle
    assert granted == [] and len(refused) == 1
    np.testing.assert_array_equal(env.world.nominal, nominal)  # the metrics' formation stays as it was

    env = _env()
    granted, refused = env.request_formation([LINE_F1, LINE_F0])  # both ask for the Line slot behind L
    assert granted == [LINE_F0] and refused[0][0] == LINE_F1 and "coincide" in refused[0][1]
    assert int(env.world.formation_refusals[0]) == 1


def test_malformed_request_still_raises() -> None:
    env = _env()
    with pytest.raises(ConfigError, match=r"formation change of follower_0: distance must be > 0 m, got -1\.0"):
        env.request_formation([FormationChange("follower_0", "leader_0", distance=-1.0, bearing=0.0)])
    with pytest.raises(ConfigError, match=r"follower_0 cannot follow itself"):
        env.request_formation([FormationChange("follower_0", "follower_0", distance=0.6, bearing=0.0)])


def test_batched_request_touches_only_its_world() -> None:
    params = compile_world(formation_env.load_scenario(FUJI))
    state = reset_world(params, np.random.default_rng(0), batch=3)
    state, granted, refused = request_formation_changes(params, state, [BEHIND_F0, BEHIND_F1], world=1)
    assert granted == [BEHIND_F1] and len(refused) == 1
    assert state.formation_refusals.tolist() == [0, 1, 0]
    assert state.leader[:, 1].tolist() == [0, 2, 0] and state.leader[:, 2].tolist() == [0, 0, 0]


class _Requester(BasePolicy):
    """Stands still and asks once, after its first step, for ``change``."""

    name = "requester"

    def __init__(self, change: FormationChange) -> None:
        self.change: FormationChange | None = change

    def act(self, packet: SensorPacket) -> np.ndarray:
        return np.zeros(2, dtype=np.float32)

    def formation_request(self) -> FormationChange | None:
        change, self.change = self.change, None
        return change


def test_run_episode_survives_two_followers_asking_for_a_cycle() -> None:
    res = run_episode(FUJI, {"follower_0": _Requester(BEHIND_F1), "follower_1": _Requester(BEHIND_F0)},
                      seed=0, max_cycles=20)
    assert res.metrics["steps"] == 20 and res.metrics["formation_refusals"] == 1
    texts = [e[2] for e in res.log.events]
    assert any(t.startswith("formation change: follows follower_1") for t in texts)
    assert any(t.startswith("formation change refused: follower_1 -> follower_0") for t in texts)


def _navigator_after_form_change(env: formation_env.FormationParallelEnv) -> NavigatorPolicy:
    """follower_0's navigator, forced into a Form Change (F1 blocked) at the first step."""
    nav = NavigatorPolicy()
    nav.set_team(tuple(env.possible_agents))
    packet = env.packets()["follower_0"]
    nav.reset(packet, np.random.default_rng(0))
    nav.act(packet)
    core = nav.core
    core._form_change(float(packet.time), np.asarray(packet.pose_estimate), 1)
    assert core.state.form_changed
    return nav


@pytest.mark.parametrize("granted", [False, True])
def test_navigator_undoes_a_refused_form_change(granted: bool) -> None:
    env = _env()
    nav = _navigator_after_form_change(env)
    request = nav.formation_request()
    assert request == LINE_F0  # nothing detected: Line behind its own leader
    if not granted:  # follower_1 took that slot first: the env refuses follower_0's request
        assert env.request_formation([LINE_F1])[1] == []
    assert (env.request_formation([request])[1] == []) == granted
    env.step({a: np.zeros(2) for a in env.agents})
    nav.act(env.packets()["follower_0"])
    st = nav.core.state
    if granted:
        assert st.form_changed and st.leader == request.leader and nav.core.refusals == 0
    else:  # the packet still shows the old leader: the follower keeps its role and its leader estimate
        assert not st.form_changed and st.leader == "leader_0" and st.shape_code == nav.core.original[3]
        assert nav.core.refusals == 1 and any("Form Change refused" in text for _, text in nav.events)
        assert nav.formation_request() is None  # no new request in the same A-mode episode


def test_navigators_blocked_in_turn_no_longer_crash_the_episode_on_either_runner() -> None:
    """The reported crash: random family world 8 with ``leader_detect_front=1.2`` -- F2 lines up behind
    F1, then F1 is blocked and asks for Line behind F2 (a cycle). It used to end with ConfigError."""
    from formation_env.episode_batch import run_episodes

    # the start calibration of before branch navmirror and the reactive leader (no formation pass,
    # branch navrand) pin the episode that triggers the cycle
    old = {"leader_detect_front": 1.2, "leader_pass": False}
    old_start = {"calibration_time": 1.0, "calibrate_design": False, "start_heading_goal": False,
                 "start_omega_max": 0.0}
    pp = {"navigator": {**old, **old_start}, "navigator-leader": old}
    scenario = "fujimori2018_large_obstacle_random"
    single = run_episode(scenario, "navigator", leader_policy="navigator-leader", seed=8, policy_params=pp)
    batch = run_episodes(scenario, "navigator", [8], leader_policy="navigator-leader", policy_params=pp)[0]
    for res in (single, batch):
        refused = [e for e in res.log.events if e[2].startswith("formation change refused: follower_0 -> follower_1")]
        assert refused and "form a cycle" in refused[0][2]
        assert res.metrics["formation_refusals"] == len(refused)
    assert [e[:3] for e in single.log.events] == [e[:3] for e in batch.log.events]  # one mechanism
    assert single.metrics["steps"] == batch.metrics["steps"]
