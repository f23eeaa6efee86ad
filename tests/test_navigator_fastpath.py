"""The navigator's compiled fast path equals its pure-NumPy reference (issue 14).

Function level: every fast function of ``sonar``, ``estimate``, ``echoes``, ``avoidance`` and ``smi``
against its reference (:mod:`formation_env.policies.navigator.reference`) on many random inputs.
Rollout level: whole episodes (packaged world, random family with and without static echoes, mirrored,
3 followers, noise x2) on the fast path and on the reference
(:func:`~formation_env.policies.navigator.fastpath.use_reference`) in one process give the same actions
(to 1e-9), the same per-step status (modes, events, estimates) and the same event lists.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from _navigator_helpers import P1_DEG, P2_DEG, p1_positions

from formation_env.episode import run_episode
from formation_env.errors import ConfigError
from formation_env.policies.navigator import avoidance, echoes, estimate, fastpath, reference, smi, sonar
from formation_env.policies.navigator.evaluation import scenario_variant

TOL = 1e-9


def _layouts() -> list[tuple[np.ndarray, np.ndarray]]:
    return [(np.radians(P1_DEG), p1_positions()), (np.radians(P2_DEG), np.full((8, 2), 0.05))]


def _both(fn_name: str, module: Any, *args: Any) -> tuple[Any, Any]:
    fast = getattr(module, fn_name)(*args)
    with fastpath.use_reference():
        ref = getattr(module, fn_name)(*args)
    assert fastpath.REFERENCE is False
    return fast, ref


def _close(a: float, b: float) -> bool:
    """Equal to 1e-12, or both NaN (0 weight x inf range gives NaN in both paths)."""
    return (math.isnan(a) and math.isnan(b)) or abs(a - b) <= 1e-12


def _ranges(rng: np.random.Generator, n: int) -> np.ndarray:
    r = rng.uniform(0.05, 3.5, n)
    r[rng.random(n) < 0.15] = np.inf
    return r


def test_reference_switch_reaches_the_reference(monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []
    monkeypatch.setattr(reference, "assign_sonars", lambda *a: calls.append(a) or (0, 0))
    angles = np.radians(P1_DEG)
    with fastpath.use_reference():
        assert sonar.assign_sonars(angles, 0.3, 0.2) == (0, 0)
    assert sonar.assign_sonars(angles, 0.3, 0.2) != (0, 0)  # the fast path does not call it
    assert len(calls) == 1


def test_env_variable_parsing() -> None:
    assert fastpath.reference_from_env(None) is False
    assert fastpath.reference_from_env("0") is False
    assert fastpath.reference_from_env("1") is True
    with pytest.raises(ConfigError, match=r"FORMATION_ENV_NAVIGATOR_REFERENCE = 'yes'.*'0'.*'1'"):
        fastpath.reference_from_env("yes")


def test_wrap_equals_kinematics_wrap_angle() -> None:
    from formation_env.kernels.navigator_sonar import wrap
    from formation_env.kinematics import wrap_angle

    x = np.random.default_rng(0).uniform(-20.0, 20.0, 2000)
    x[:4] = [math.pi, -math.pi, 0.0, 3 * math.pi]
    ref = wrap_angle(x)
    assert all(fastpath.wrap(float(a)) == r for a, r in zip(x, ref))
    assert all(wrap(float(a)) == r for a, r in zip(x, ref))


@pytest.mark.parametrize("seed", range(3))
def test_sonar_functions_equal_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for angles, positions in _layouts():
        n = angles.size
        for _ in range(150):
            ranges = _ranges(rng, n)
            fired = rng.random(n) < 0.7
            d, g = rng.uniform(0.1, 2.0), rng.uniform(-math.pi, math.pi)
            fast, ref = _both("centre_ranges", sonar, ranges, angles, positions, 0.12)
            np.testing.assert_array_equal(fast, ref)
            centre = fast
            n_l = int(rng.integers(0, n))
            n_u = int(rng.integers(n_l, n))
            for pred in (None, d):
                base = None if rng.random() < 0.5 else rng.uniform(0.5, 2.0, n)
                fast, ref = _both("eq3_weights", sonar, centre, fired, n_l, n_u, pred, 0.3, base)
                np.testing.assert_array_equal(fast, ref)
                mf, mr = _both("measure_leader", sonar, centre, angles, fast)
                assert (mf is None) == (mr is None)
                if mf is not None:
                    assert _close(mf.distance, mr.distance) and _close(mf.bearing, mr.bearing)
                    assert mf.count == mr.count
            hw = rng.uniform(0.0, 0.6)
            fast, ref = _both("assign_sonars", sonar, angles, g, hw)
            assert fast == ref
            cand = rng.random(n) < 0.6
            for clear_gate in (None, rng.uniform(0.0, 0.5)):
                fast, ref = _both("visibility_bearing", sonar, centre, angles, cand, d, rng.uniform(0.05, 1.5),
                                  rng.uniform(0.1, 0.5), g, clear_gate)
                assert (fast is None) == (ref is None)
                if fast is not None:
                    assert fast[0] == ref[0]
                    np.testing.assert_array_equal(fast[1], ref[1])
            fast, ref = _both("predicted_readings", sonar, d, g, angles, positions, rng.uniform(0.1, 0.3),
                              rng.uniform(0.1, 0.4))
            np.testing.assert_array_equal(fast, ref)


def test_bad_sonar_angles_still_refused() -> None:
    rising = np.radians(P1_DEG[::-1])
    for on in (False, True):
        with fastpath.use_reference(on):
            with pytest.raises(ConfigError, match="must strictly decrease"):
                sonar.assign_sonars(rising, 0.0, 0.2)
            with pytest.raises(ConfigError, match="must strictly decrease"):
                sonar.visibility_bearing(np.ones(7), rising, np.ones(7, bool), 1.0, 0.1, 0.2, 0.0)
            with pytest.raises(ConfigError, match="expected a non-empty 1-D array"):
                sonar.assign_sonars(np.zeros((0,)), 0.0, 0.2)


@pytest.mark.parametrize("seed", range(3))
def test_avoidance_and_smi_equal_reference(seed: int) -> None:
    rng = np.random.default_rng(10 + seed)
    for angles, _ in _layouts():
        n = angles.size
        groups = avoidance.sonar_groups(angles)
        for _ in range(200):
            ranges = _ranges(rng, n)
            thr = rng.uniform(0.2, 1.0, n)
            tracking = rng.random(n) < 0.4
            leader = rng.uniform(0.1, 2.0, n)
            for args in ((ranges, thr), (ranges, thr, tracking), (ranges, thr, tracking, leader, 0.05),
                         (ranges, 0.5, tracking, leader, 0.05)):
                fast, ref = _both("detect_obstacles", avoidance, *args)
                np.testing.assert_array_equal(fast, ref)
            detected = rng.random(n) < rng.uniform(0.0, 0.6)
            back = rng.uniform(0.0, 0.5)
            assert avoidance.classify(detected, groups, ranges, back) == \
                reference.classify(detected, groups, ranges, back)
        for _ in range(300):
            args = (rng.uniform(0.01, 2.0), rng.uniform(-math.pi, math.pi), 0.6, rng.uniform(-1.0, 1.0),
                    rng.uniform(0.0, 0.3), rng.uniform(-4.0, 4.0), rng.uniform(-4.0, 4.0), 0.5, 1.0)
            fast, ref = _both("smi_command", smi, *args)
            assert fast == ref


def test_echo_memory_equals_reference() -> None:
    rng = np.random.default_rng(4)
    angles, positions = _layouts()[0]
    fast_mem, ref_mem = echoes.StaticEchoMemory(2.0, 1.0, 0.1), echoes.StaticEchoMemory(2.0, 1.0, 0.1)
    wall = rng.uniform(0.5, 2.0, angles.size)
    for k in range(80):
        t = 0.1 * k
        pose = np.array([0.01 * k, 0.0, 0.002 * k])
        ranges = np.where(rng.random(angles.size) < 0.5, wall - 0.01 * k, _ranges(rng, angles.size))
        fired = rng.random(angles.size) < 0.8
        fast, ref = _both("echo_points", echoes, pose, ranges, fired, angles, positions, 3.0)
        np.testing.assert_array_equal(fast, ref)
        static_fast = fast_mem.update(t, fast)
        with fastpath.use_reference():
            static_ref = ref_mem.update(t, ref)
        np.testing.assert_array_equal(static_fast, static_ref)
    assert static_fast.dtype == bool


def test_leader_estimate_equals_reference() -> None:
    rng = np.random.default_rng(5)
    make = lambda: estimate.LeaderEstimate(5, 0.5, 0.3, 0.1, 0.1, max_turn_rate=0.4, v_cap=0.1)  # noqa: E731
    fast, ref = make(), make()
    for e in (fast, ref):
        e.reset(np.array([0.6, 0.1]), 0.2, 0.1)
    pos = np.array([0.6, 0.1])
    for k in range(300):
        pos = pos + 0.01 * np.array([math.cos(0.01 * k), math.sin(0.01 * k)])
        fix = None if rng.random() < 0.2 else pos + rng.normal(0.0, 0.01, 2)
        kind = rng.integers(0, 3)
        for e, ref_mode in ((fast, False), (ref, True)):
            with fastpath.use_reference(ref_mode):
                if kind == 0:
                    e.move_predict()
                else:
                    e.propagate()
                    e.correct(fix, 0.4)
        np.testing.assert_array_equal(fast.position, ref.position)
        assert (fast.theta, fast.speed, fast.rate) == (ref.theta, ref.speed, ref.rate)
        with fastpath.use_reference():
            lead_ref = ref.predicted_heading(1.5)
        assert fast.predicted_heading(1.5) == lead_ref


def test_policy_action_equals_normalise_command() -> None:
    from _navigator_helpers import make_packet

    from formation_env.policies.base import NonFiniteCommandError, normalise_command
    from formation_env.policies.navigator.policy import _action

    packet = make_packet()
    rng = np.random.default_rng(6)
    for v, w in zip(rng.uniform(-0.5, 0.5, 500), rng.uniform(-4.0, 4.0, 500)):
        fast, ref = _action(float(v), float(w), packet), normalise_command(float(v), float(w), packet)
        assert fast.dtype == ref.dtype == np.float32
        np.testing.assert_array_equal(fast, ref)
    with pytest.raises(NonFiniteCommandError, match="not finite"):
        _action(math.nan, 0.0, packet)


# ------------------------------------------------------------------------------------------ rollouts
ECHOES = {"navigator": {"static_echo_age": 1.5}}  # the static-echo memory (off by default; config's rule value)


def _variant(kind: str) -> tuple[Any, dict[str, Any]]:
    if kind == "packaged":
        return "fujimori2018_large_obstacle", {}
    if kind == "random_echoes":
        return "fujimori2018_large_obstacle_random", {"policy_params": ECHOES}
    if kind == "random":
        return "fujimori2018_large_obstacle_random", {}
    if kind == "mirrored":
        return scenario_variant("fujimori2018_large_obstacle", mirror=True), {}
    if kind == "followers3":
        return scenario_variant("fujimori2018_large_obstacle", n_followers=3), {}
    if kind == "noise2":
        return "fujimori2018_large_obstacle", {"noise_scale": 2.0}
    raise ValueError(kind)


def _rollout(kind: str, seed: int, ref: bool, **extra: Any) -> Any:
    scenario, overrides = _variant(kind)
    with fastpath.use_reference(ref):
        return run_episode(scenario, "navigator", leader_policy="navigator-leader", seed=seed, **overrides, **extra)


def _assert_same_rollout(kind: str, seed: int) -> None:
    fast, ref = _rollout(kind, seed, False), _rollout(kind, seed, True)
    assert fast.log.actions.shape == ref.log.actions.shape
    assert float(np.max(np.abs(fast.log.actions - ref.log.actions))) <= TOL
    assert len(fast.log.status) == len(ref.log.status) > 0
    modes = [{a: (s[a].get("mode"), s[a].get("event"), s[a].get("leader")) for a in s} for s in fast.log.status]
    modes_ref = [{a: (s[a].get("mode"), s[a].get("event"), s[a].get("leader")) for a in s} for s in ref.log.status]
    assert modes == modes_ref
    for step, (sf, sr) in enumerate(zip(fast.log.status, ref.log.status)):
        for agent in sf:
            for key, value in sf[agent].items():
                other = sr[agent][key]
                if isinstance(value, float) and isinstance(other, float) and math.isfinite(value):
                    assert abs(value - other) <= TOL, (step, agent, key)
                else:
                    assert value == other or (value != value and other != other), (step, agent, key)
    assert fast.log.events == ref.log.events
    np.testing.assert_allclose(fast.log.true_pose, ref.log.true_pose, rtol=0.0, atol=TOL)


KINDS = ["packaged", "random", "random_echoes", "mirrored", "followers3", "noise2"]
DEFAULT_KINDS = ["packaged", "random_echoes", "mirrored"]  # Form Change of F1 and of F2, N-r, static echoes


@pytest.mark.parametrize("kind", DEFAULT_KINDS)
def test_rollout_equals_reference(kind: str) -> None:
    _assert_same_rollout(kind, 0)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
@pytest.mark.parametrize("kind", KINDS)
def test_rollout_equals_reference_more_seeds(kind: str, seed: int) -> None:
    if seed == 0 and kind in DEFAULT_KINDS:
        pytest.skip("in the default tier")
    _assert_same_rollout(kind, seed)


def test_rollout_runs_the_compiled_kernels(monkeypatch: pytest.MonkeyPatch) -> None:
    """A rollout on the fast path calls every kernel (so the rollout equality above is not vacuous), and on
    the reference none."""
    from formation_env.kernels import navigator_sonar

    names = [n for n in navigator_sonar.__all__ if n.endswith("_kernel")]
    calls = dict.fromkeys(names, 0)
    for name in names:
        kernel = getattr(navigator_sonar, name)

        def counted(*args: Any, _k: Any = kernel, _n: str = name) -> Any:
            calls[_n] += 1
            return _k(*args)

        monkeypatch.setattr(navigator_sonar, name, counted)
    _rollout("random_echoes", 0, True, max_cycles=200)
    assert not any(calls.values())
    _rollout("random_echoes", 0, False, max_cycles=200)
    assert all(calls.values()), calls


def test_mismatched_shapes_behave_as_the_reference() -> None:
    """Arrays of different lengths are never indexed past their end by a kernel: the call goes to the
    reference, which broadcasts where NumPy can (a scalar threshold) and otherwise raises NumPy's error."""
    angles, positions = _layouts()[0]
    with pytest.raises(ValueError, match="broadcast"):
        sonar.centre_ranges(np.ones(5), angles, positions, 0.1)
    with pytest.raises(ValueError, match="broadcast"):
        sonar.eq3_weights(np.ones(7), np.ones(5, dtype=bool), 0, 6)
    with pytest.raises(ValueError, match="broadcast"):
        avoidance.detect_obstacles(np.ones(7), np.ones(7), np.ones(5, dtype=bool), np.ones(7), 0.0)
    with pytest.raises(ValueError, match="broadcast"):
        echoes.echo_points(np.zeros(3), np.ones(5), np.ones(7, dtype=bool), angles, positions, 3.0)
    ranges = np.linspace(0.2, 1.4, 7)
    np.testing.assert_array_equal(avoidance.detect_obstacles(ranges, 0.5), ranges < 0.5)
    fast, ref = _both("detect_obstacles", avoidance, ranges, [0.5] * 7)
    np.testing.assert_array_equal(fast, ref)
