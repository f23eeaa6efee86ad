"""The batched ``navigator-leader`` (policies/navigator/batched_leader.py, kernels/navigator_leader.py) equals
the per-world :class:`LeaderNavigator` on its default path.

Rollouts of B worlds (packaged Fujimori world, its random family, the mirrored world, 1-4 followers) are
driven by the per-world reference (``ScriptedAgents(..., "per_world")``: ``navigator`` followers behind
one :class:`NavigatorLeaderPolicy` per world, Form Change requests applied, worlds auto-reset at their own
times); at every step :class:`BatchedLeaderNavigator` is fed the same world state and must give the same
float32 action, the same command to 1e-9 and the same status (mode flag, mode, shape code exactly; goal
distance to 1e-9). The wiring (``run_episode``, ``run_episodes``, ``FormationVecEnv``, ``FollowerEnv``) is
checked against the per-world path, and every leader switch the batched version does not transcribe is
refused by name (explicit batched mode) or routed to the per-world path (``"auto"``).
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

import formation_env
from formation_env.episode_batch import run_episodes
from formation_env.errors import ConfigError
from formation_env.formation_change import request_formation_changes
from formation_env.kernels import navigator_leader
from formation_env.policies import make
from formation_env.policies.navigator import batched_leader
from formation_env.policies.navigator.batched_leader import (
    IMPLEMENTED_FIELDS,
    SWITCH_FIELDS,
    SWITCHES,
    BatchedLeaderNavigator,
    split_batchable,
    unsupported_fields,
)
from formation_env.policies.navigator.evaluation import scenario_variant
from formation_env.policies.navigator.policy import NavigatorLeaderPolicy
from formation_env.vector import BatchedFormationEnv
from formation_env.wrappers.rules import ScriptedAgents

PACKAGED, RANDOM = "fujimori2018_large_obstacle", "fujimori2018_large_obstacle_random"
SWITCH_VALUES = {"leader_corridor": 0.6, "leader_pass": True, "leader_no_back": True, "leader_open_speed": 0.2,
                 "leader_ramp_time": 2.0, "leader_track_heading": 0.1}


def lockstep(scenario, batch: int, seed: int, steps: int, leaders: tuple[str, ...] = ("leader_0",),
             policy_params: dict | None = None, **overrides) -> dict:
    """Drive ``batch`` worlds with per-world navigator followers and ``navigator-leader`` robots (``leaders``);
    compare the batched leader at every step. Returns counters (steps compared, resets, modes seen, worst
    command / distance error)."""
    benv = BatchedFormationEnv(scenario, num_worlds=batch, auto_reset=True, **overrides)
    benv.reset(seed=seed)
    p = benv.params
    pp = dict(policy_params or {})
    specs = {a: ("navigator-leader" if a in leaders else "navigator") for a in p.agents}
    ref = ScriptedAgents(p, specs, pp, "per_world", batch)
    rng = np.random.default_rng([seed, 1])
    ref.reset(benv.state, np.arange(batch), rng)
    fast = BatchedLeaderNavigator(p, {p.agents.index(a): make("navigator-leader", **pp.get(a, {}))
                                      for a in leaders}, batch)
    assert fast.agents == [a for a in p.agents if a in leaders]
    cols = [ref.agents.index(a) for a in fast.agents]
    worst, resets, modes, compared = 0.0, 0, set(), 0
    for k in range(steps):
        state = benv.state
        actions = ref.act(state)
        got = fast.act(state)
        np.testing.assert_array_equal(got, actions[:, cols], err_msg=f"step {k}")
        for b in range(batch):
            for lead in fast.agents:
                want = ref.per_world[lead][b].status()
                have = fast.status(b)[lead]
                assert want.keys() == have.keys()
                for key, value in want.items():
                    if isinstance(value, float):
                        assert (math.isnan(value) and math.isnan(have[key])) or abs(value - have[key]) <= 1e-9, \
                            (k, b, lead, key, value, have[key])
                        if math.isfinite(value):
                            worst = max(worst, abs(value - have[key]))
                    else:
                        assert value == have[key], (k, b, lead, key, value, have[key])
                modes.add(want["mode"])
            compared += 1
        full = np.zeros((batch, p.n_robots, 2))
        full[:, ref.index] = actions
        _, _, _, _, info = benv.step(full)
        done = info["done_worlds"]
        live = np.setdiff1d(np.arange(batch), done)
        requests = ref.formation_requests(live)
        for b in sorted({b for b, _ in requests}):
            changes = [c for w, c in requests if w == b]
            benv.state = request_formation_changes(p, benv.state, changes, b)[0]
        ref.reset(benv.state, done, rng)
        fast.reset(done)
        resets += len(done)
    return {"compared": compared, "resets": resets, "modes": modes, "worst": worst}


# ------------------------------------------------------------------------------------ equality, default tier
@pytest.mark.parametrize("scenario, batch, seed, steps", [
    (PACKAGED, 2, 0, 900),
    (RANDOM, 4, 0, 600),
    (scenario_variant(PACKAGED, mirror=True), 2, 5, 900),
    (scenario_variant(PACKAGED, n_followers=1), 1, 7, 900),
    (scenario_variant(PACKAGED, n_followers=4), 1, 11, 900),
])
def test_batched_leader_equals_reference(scenario, batch: int, seed: int, steps: int) -> None:
    out = lockstep(scenario, batch, seed, steps)
    assert out["compared"] == batch * steps
    assert "N-f" in out["modes"]
    assert len([m for m in out["modes"] if m.startswith("A-")]) >= 1, out["modes"]  # avoidance was exercised
    if scenario == PACKAGED:
        assert {"N-s", "F"} <= out["modes"]  # Keep Command and the final deceleration at the goal
    if scenario == RANDOM:
        assert out["resets"] >= 1  # a restarted world's memory is cleared while the others go on
        assert "A-Back" in out["modes"]


def test_without_a_goal() -> None:
    """No goal in the packets: N-f drives straight at v0, nothing is filtered by the goal distance."""
    out = lockstep(PACKAGED, 1, 4, 400, task={"goal": None})
    assert "F" not in out["modes"] and len([m for m in out["modes"] if m.startswith("A-")]) >= 1, out["modes"]


def test_two_leader_robots_with_their_own_settings() -> None:
    """K = 2 robots run the leader, each with other values of the transcribed fields (settings rows per robot,
    Keep Command off for one)."""
    pp = {"leader_0": {"leader_omega": 0.08, "leader_detect_front": 0.6, "back_distance": 0.2, "keep_time": 2.0,
                       "back_time": 1.0, "final_radius": 0.8, "leader_heading_gain": 1.5},
          "follower_0": {"use_keep_command": False, "leader_omega": 0.1, "leader_detect_side": 0.1, "k_side": 5.0,
                         "v_back": 0.08}}
    out = lockstep(PACKAGED, 2, 21, 400, leaders=("leader_0", "follower_0"), policy_params=pp)
    assert out["compared"] == 2 * 400
    assert len([m for m in out["modes"] if m.startswith("A-")]) >= 2, out["modes"]


def test_numpy_sum_order_is_numpys() -> None:
    rng = np.random.default_rng(0)
    for n in range(0, 40):
        a = rng.uniform(-2.0, 2.0, n)
        assert navigator_leader.numpy_sum(np.ascontiguousarray(a), n) == float(np.sum(a)), n


# ------------------------------------------------------------------------------------------------ wiring
def test_run_episode_batched_equals_per_world() -> None:
    kw = dict(leader_policy="navigator-leader", seed=2, max_cycles=400)
    fast = formation_env.run_episode(PACKAGED, "navigator", **kw)
    slow = formation_env.run_episode(PACKAGED, "navigator", batched=False, **kw)
    np.testing.assert_array_equal(fast.log.actions, slow.log.actions)
    np.testing.assert_array_equal(fast.log.true_pose, slow.log.true_pose)
    for a, b in zip(fast.log.status, slow.log.status):
        assert a["leader_0"].keys() == b["leader_0"].keys()
        assert a["leader_0"]["mode"] == b["leader_0"]["mode"]
        assert abs(a["leader_0"]["v_cmd"] - b["leader_0"]["v_cmd"]) <= 1e-9
    assert fast.metrics["returns"] == slow.metrics["returns"]


def test_run_episodes_batched_equals_per_world() -> None:
    kw = dict(leader_policy="navigator-leader", status=True, max_cycles=300)
    fast = run_episodes(RANDOM, "navigator", [4, 9, 4], **kw)
    slow = run_episodes(RANDOM, "navigator", [4, 9, 4], batched=False, **kw)
    for f, s in zip(fast, slow):
        np.testing.assert_array_equal(f.log.actions, s.log.actions)
        assert [st["leader_0"]["mode"] for st in f.log.status] == [st["leader_0"]["mode"] for st in s.log.status]
        assert f.metrics == s.metrics


def test_vec_env_navigator_leader_partner_has_no_loop() -> None:
    from formation_env.wrappers import FormationVecEnv

    kw = dict(num_worlds=4, learning_agents="followers", leader_policy="navigator-leader", seed=3)
    fast = FormationVecEnv(PACKAGED, **kw)
    slow = FormationVecEnv(PACKAGED, scripted="per_world", **kw)
    assert fast.describe()["scripted"] == {"leader_0": "vectorised"}
    assert not fast.scripted.uses_loop and slow.scripted.uses_loop
    rng = np.random.default_rng(0)
    o1, o2 = fast.reset(), slow.reset()
    dones = 0
    for _ in range(150):
        act = rng.uniform(-1.0, 1.0, size=(fast.num_envs, 2)).astype(np.float32)
        o1, r1, d1, _ = fast.step(act)
        o2, r2, d2, _ = slow.step(act)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(d1, d2)
        dones += int(d1.sum())
    assert dones > 0  # random learners collide: worlds restart and the leader's memory with them


class _PerWorldLeader(NavigatorLeaderPolicy):
    """A subclass: never batched (its act may differ), so it runs the per-world reference."""


def test_follower_env_navigator_leader_partner() -> None:
    from formation_env.wrappers import FollowerEnv

    fast = FollowerEnv(PACKAGED, agent="follower_0", policies="navigator", leader_policy="navigator-leader")
    slow = FollowerEnv(PACKAGED, agent="follower_0", policies="navigator", leader_policy=_PerWorldLeader())
    assert fast._leaders is not None and slow._leaders is None
    rng = np.random.default_rng(1)
    for episode in range(2):
        o1, _ = fast.reset(seed=episode)
        o2, _ = slow.reset(seed=episode)
        np.testing.assert_array_equal(o1, o2)
        for _ in range(150):
            act = rng.uniform(-0.3, 0.3, size=2).astype(np.float32)
            o1, r1, t1, u1, _ = fast.step(act)
            o2, r2, t2, u2, _ = slow.step(act)
            np.testing.assert_array_equal(o1, o2)
            assert (r1, t1, u1) == (r2, t2, u2)
            if t1 or u1:
                break


# ------------------------------------------------------------------------- switches that are not transcribed
@pytest.mark.parametrize("field", sorted(SWITCH_VALUES))
def test_untranscribed_switch_is_refused_by_name(field: str) -> None:
    from formation_env.world import compile_world

    params = compile_world(formation_env.load_scenario(PACKAGED))
    pp = {"navigator-leader": {field: SWITCH_VALUES[field]}}
    with pytest.raises(ConfigError, match=rf"{field}={SWITCH_VALUES[field]!r} is not in the batched"):
        ScriptedAgents(params, {"leader_0": "navigator-leader"}, pp, "vectorised", 2)
    with pytest.raises(ConfigError, match=rf"{field}="):
        BatchedLeaderNavigator(params, {0: make("navigator-leader", **{field: SWITCH_VALUES[field]})}, 2)
    auto = ScriptedAgents(params, {"leader_0": "navigator-leader"}, pp, "auto", 2)
    assert auto.describe() == {"leader_0": "per_world"}  # falls back to the readable reference
    policy = make("navigator-leader", **{field: SWITCH_VALUES[field]})
    assert unsupported_fields(policy.config) == [field]
    assert split_batchable({"leader_0": policy}, ["leader_0"]) == {}  # run_episode steps it per world


def test_run_episode_with_a_switch_on_steps_the_leader_per_world() -> None:
    kw = dict(leader_policy="navigator-leader", seed=1, max_cycles=300,
              policy_params={"navigator-leader": {"leader_no_back": True, "leader_open_speed": 0.2}})
    auto = formation_env.run_episode(RANDOM, "navigator", **kw)
    slow = formation_env.run_episode(RANDOM, "navigator", batched=False, **kw)
    np.testing.assert_array_equal(auto.log.actions, slow.log.actions)
    assert max(st["leader_0"]["v_cmd"] for st in auto.log.status) == pytest.approx(0.2)  # the switch acts


def test_switches_are_off_by_default() -> None:
    assert unsupported_fields(make("navigator-leader").config) == []
    assert set(SWITCH_VALUES) == set(SWITCHES)


def test_every_field_the_leader_reads_is_classified() -> None:
    """A field ``leader.py`` reads must be transcribed, be a refused switch or depend on one: a new switch
    added to the reference fails here instead of being ignored by the batched leader."""
    source = Path(batched_leader.__file__).with_name("leader.py").read_text()
    read = set(re.findall(r"cfg\.([a-z_0-9]+)", source))
    known = set(IMPLEMENTED_FIELDS) | set(SWITCHES) | set(SWITCH_FIELDS)
    assert read - known == set(), f"leader.py reads {sorted(read - known)}: transcribe them or list them as switches"
    assert set(SWITCH_FIELDS.values()) <= set(SWITCHES)


# ------------------------------------------------------------------------------------------------ slow tier
@pytest.mark.slow
@pytest.mark.parametrize("scenario, batch, seed, steps, overrides", [
    (PACKAGED, 8, 100, 900, {}),
    (PACKAGED, 4, 200, 900, {"noise_scale": 2.0}),
    (PACKAGED, 4, 300, 900, {"start_jitter": {"position": 0.05, "heading_deg": 5.0}}),
    (RANDOM, 16, 400, 2000, {}),
    (RANDOM, 8, 500, 1500, {"noise_scale": 0.0}),
    (scenario_variant(PACKAGED, mirror=True), 4, 600, 900, {}),
    (scenario_variant(PACKAGED, n_followers=1), 4, 700, 900, {}),
    (scenario_variant(PACKAGED, n_followers=3), 4, 800, 900, {}),
    (scenario_variant(PACKAGED, n_followers=4), 4, 900, 900, {}),
    (scenario_variant(PACKAGED, n_followers=3, mirror=True), 4, 1000, 900, {}),
])
def test_batched_leader_equals_reference_long(scenario, batch: int, seed: int, steps: int, overrides: dict) -> None:
    out = lockstep(scenario, batch, seed, steps, **overrides)
    assert out["compared"] == batch * steps
    assert len([m for m in out["modes"] if m.startswith("A-")]) >= 2, out["modes"]
