"""Property-based battery (Hypothesis) over generated scenario overrides, actions and CLI arguments.

The property, for every generated input: either the env builds and runs 20 steps with finite
observations inside their space and finite rewards, and every value the user gave is in the
resolved scenario unchanged; or a formation_env error (or a TypeError/ValueError whose message
names the field) is raised within a few seconds. Never another exception type, a hang or a
silently changed value.

The profile is fixed (``derandomize=True``, no example database, bounded ``max_examples``), so the
battery runs the same examples on every machine in well under a minute. The time bound is the
explicit ``TIME_LIMIT_S`` per example (Hypothesis' own deadline is off: it would also charge the
first-run kernel compile and the load of a shared CI machine to single examples).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import pytest
from _cli_helpers import run_main
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import formation_env
from formation_env.errors import FormationEnvError, InvalidActionError, UnknownAgentError
from formation_env.vector import BatchedFormationEnv

settings.register_profile(
    "formation_env_battery", derandomize=True, database=None, deadline=None, print_blob=False,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
)
BATTERY = settings.get_profile("formation_env_battery")
TIME_LIMIT_S = 10.0  # "within a few seconds", with headroom for a loaded 2-core CI machine
FUJI, LISS, RANDOM = "fujimori2018_large_obstacle", "recker2020_lissajous6", "random"

@pytest.fixture(scope="module", autouse=True)
def _compiled_kernels():
    """Build and step each scenario once so that a first-run Numba compile (tens of seconds without a
    kernel cache) is not charged to the first example's time bound."""
    for name in (FUJI, LISS, RANDOM):
        env = BatchedFormationEnv(name, num_worlds=2, max_cycles=5)
        env.reset(seed=0)
        env.step(np.zeros((2, env.n_robots, 2)))
    formation_env.parallel_env(FUJI).reset(seed=0)


# ------------------------------------------------------------------------------------------------
# value strategies
# ------------------------------------------------------------------------------------------------
weird_scalars = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**20), max_value=10**20),
    st.booleans(),
    st.none(),
    st.text(max_size=4),
    st.complex_numbers(max_magnitude=10, allow_nan=False),
    st.floats(-1e3, 1e3).map(np.float32),
    st.integers(-1000, 1000).map(np.int64),
    st.sampled_from([np.bool_(True), np.float64("nan"), np.float64("inf"), 1e160, -1e300, 10**9, 2**63]),
)
nested = st.recursive(weird_scalars, lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                              st.dictionaries(st.text(max_size=3), inner, max_size=2)),
                      max_leaves=6)


def plausible_float(lo: float, hi: float) -> st.SearchStrategy:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


edge_values = st.sampled_from([
    math.nan, math.inf, -math.inf, -1, 0, 0.0, -0.0, 1e-300, 1e160, -1e300, 1e300, 10**6, 10**12, 2**63,
    np.float32("nan"), np.float64(-1.0), np.int64(-1), np.int64(10**9), True, False, "1", "", None, [], {},
    1 + 0j,
])


def value_for(kind: st.SearchStrategy) -> st.SearchStrategy:
    """60 % values near the valid range (so that builds happen), 25 % edge values (signs, non-finite,
    huge, NumPy, wrong types), 15 % anything at all (scalars of every type, nested lists and mappings)."""
    return st.integers(0, 19).flatmap(
        lambda k: kind if k < 12 else edge_values if k < 17 else weird_scalars if k < 19 else nested)


LEAVES: dict[str, st.SearchStrategy] = {
    "dt": value_for(plausible_float(-0.02, 0.5)),
    "max_cycles": value_for(st.integers(-1, 60)),
    "noise_scale": value_for(plausible_float(-1.0, 30.0)),
    "collision": value_for(st.sampled_from(["terminate", "count", "explode"])),
    "accel_limits": value_for(st.booleans()),
    "arena.x_min": value_for(plausible_float(-30.0, 1.0)),
    "arena.x_max": value_for(plausible_float(-1.0, 30.0)),
    "arena.y_max": value_for(plausible_float(-1.0, 30.0)),
    "arena.walls": value_for(st.booleans()),
    "sonar.n_rays": value_for(st.integers(-2, 80)),
    "sonar.cone_width_deg": value_for(plausible_float(-10.0, 200.0)),
    "sonar.sigma_rel": value_for(plausible_float(-0.1, 2.0)),
    "sonar.dropout_probability": value_for(plausible_float(-0.5, 1.5)),
    "sonar.dropout_critical_angle_deg": value_for(plausible_float(-10.0, 120.0)),
    "sonar.noise_model": value_for(st.sampled_from(["none", "proportional", "cubic", "gauss"])),
    "task.goal": value_for(st.lists(plausible_float(-8.0, 8.0), min_size=2, max_size=2)),
    "task.goal_tolerance": value_for(plausible_float(-0.5, 3.0)),
    "formation.spacing": value_for(plausible_float(-1.0, 5.0)),
    "reward.w_mde": value_for(plausible_float(-1.0, 1e7)),
    "reward.collision_penalty": value_for(plausible_float(-1.0, 10.0)),
    "observation.position_scale": value_for(plausible_float(-1.0, 100.0)),
    "start_jitter.position": value_for(plausible_float(-0.1, 0.3)),
    "start_jitter.heading_deg": value_for(plausible_float(-5.0, 30.0)),
    "odometry.slip_std": value_for(plausible_float(-0.1, 0.8)),
    "odometry.wheel_noise_rel": value_for(plausible_float(-0.1, 0.8)),
    "robots.leader.v_max": value_for(plausible_float(-1.0, 3.0)),
    "n_followers": value_for(st.integers(-1, 12)),
}
PROCEDURAL_LEAVES: dict[str, st.SearchStrategy] = {
    "procedural.n_obstacles": value_for(st.integers(-1, 12)),
    "procedural.max_tries": value_for(st.integers(-1, 300)),
    "procedural.clearance": value_for(plausible_float(-0.5, 0.5)),
    "procedural.obstacle_radius": value_for(st.lists(plausible_float(-0.1, 0.8), min_size=2, max_size=2)),
    "procedural.goal_distance": value_for(st.lists(plausible_float(-0.5, 12.0), min_size=2, max_size=2)),
}
trajectory = st.one_of(
    st.fixed_dictionaries({"type": st.just("circle")}, optional={
        "radius": value_for(plausible_float(-5.0, 5.0)), "speed": value_for(plausible_float(-0.5, 1.0)),
        "laps": value_for(plausible_float(-1.0, 2.0))}),
    st.fixed_dictionaries({"type": st.just("lissajous")}, optional={
        "amplitude": value_for(st.lists(plausible_float(-15.0, 15.0), min_size=2, max_size=2)),
        "omega": value_for(plausible_float(-0.1, 0.3)), "ratio": value_for(plausible_float(-3.0, 3.0)),
        "phase": value_for(plausible_float(-7.0, 7.0)), "periods": value_for(plausible_float(-1.0, 2.0))}),
    st.fixed_dictionaries({"type": value_for(st.sampled_from(["spline", "planned", "teleport"]))}),
)
obstacle = st.fixed_dictionaries(
    {"type": value_for(st.sampled_from(["circle", "ellipse", "polygon", "wall"]))},
    optional={"center": value_for(st.lists(plausible_float(-20.0, 20.0), min_size=2, max_size=2)),
              "radius": value_for(plausible_float(-0.5, 3.0)),
              "semi_axes": value_for(st.lists(plausible_float(-0.5, 2.0), min_size=2, max_size=2)),
              "vertices": value_for(st.lists(st.lists(plausible_float(-8.0, 8.0), min_size=2, max_size=2),
                                             min_size=2, max_size=5)),
              "start": value_for(st.lists(plausible_float(-8.0, 8.0), min_size=2, max_size=2)),
              "end": value_for(st.lists(plausible_float(-8.0, 8.0), min_size=2, max_size=2))},
)


def _nest(flat: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for path, value in flat.items():
        node = out
        *parents, last = path.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[last] = value
    return out


@st.composite
def scenario_case(draw: st.DrawFn) -> tuple[str, dict[str, Any]]:
    scenario = draw(st.sampled_from([FUJI, LISS, RANDOM]))
    leaves = dict(LEAVES, **(PROCEDURAL_LEAVES if scenario == RANDOM else {}))
    keys = draw(st.lists(st.sampled_from(sorted(leaves)), min_size=1, max_size=3, unique=True))
    flat = {k: draw(leaves[k]) for k in keys}
    if scenario == LISS and draw(st.integers(0, 9)) < 7:
        flat["task.trajectory"] = draw(trajectory)
    if draw(st.integers(0, 4)) == 0:
        flat["obstacles"] = draw(st.lists(obstacle, max_size=2))
    return scenario, _nest(flat)


# ------------------------------------------------------------------------------------------------
# the property
# ------------------------------------------------------------------------------------------------
def _same(given_value: Any, resolved: Any, where: str) -> None:
    """Every value the user gave appears in the resolved scenario unchanged."""
    if isinstance(given_value, Mapping):
        assert isinstance(resolved, Mapping), where
        for k, v in given_value.items():
            assert k in resolved, f"{where}.{k} vanished"
            _same(v, resolved[k], f"{where}.{k}")
    elif isinstance(given_value, (list, tuple, np.ndarray)):
        assert isinstance(resolved, (list, tuple)) and len(resolved) == len(given_value), where
        for i, (a, b) in enumerate(zip(given_value, resolved)):
            _same(a, b, f"{where}[{i}]")
    elif isinstance(given_value, (bool, np.bool_, str)) or given_value is None:
        assert resolved == given_value and type(resolved) is type(given_value.item() if isinstance(
            given_value, np.generic) else given_value), f"{where}: {given_value!r} became {resolved!r}"
    else:
        assert float(resolved) == float(given_value), f"{where}: {given_value!r} became {resolved!r}"


def _names_a_field(exc: BaseException, overrides: Mapping[str, Any]) -> bool:
    text = str(exc)
    words = {"num_worlds", "auto_reset", "seed"}
    stack = [overrides]
    while stack:
        node = stack.pop()
        for k, v in node.items():
            words.add(str(k))
            if isinstance(v, Mapping):
                stack.append(v)
    return any(w and w in text for w in words)


def _run_20_steps(env: BatchedFormationEnv) -> None:
    low, high = env.layout.low, env.layout.high
    obs = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(20):
        assert obs.dtype == np.float32 and np.all(np.isfinite(obs)), "non-finite observation"
        assert np.all(obs >= low) and np.all(obs <= high), "observation outside its space"
        obs, rew, _, _, _ = env.step(rng.uniform(-1.0, 1.0, (env.num_worlds, env.n_robots, 2)))
        assert np.all(np.isfinite(rew)), "non-finite reward"
    assert np.all(np.isfinite(obs)) and np.all(obs >= low) and np.all(obs <= high)


def _check_scenario(scenario: str, overrides: dict[str, Any]) -> None:
    t0 = time.perf_counter()
    try:
        env = BatchedFormationEnv(scenario, num_worlds=2, **overrides)
        resolved = env.config.to_dict()
        n = overrides.get("n_followers")
        if n is not None:
            assert env.n_robots == int(n) + 1
        for key, value in overrides.items():
            if key == "n_followers":
                continue
            if key == "task" and "trajectory" in value and isinstance(value["trajectory"], Mapping):
                value = {**value, "trajectory": {k: v for k, v in value["trajectory"].items()}}
            _same(value, resolved[key], f"scenario.{key}")
        _run_20_steps(env)
    except FormationEnvError:
        pass
    except (TypeError, ValueError) as exc:
        assert _names_a_field(exc, overrides), f"{type(exc).__name__} names no field: {exc}"
    assert time.perf_counter() - t0 < TIME_LIMIT_S, f"took {time.perf_counter() - t0:.1f} s"


@settings(BATTERY, max_examples=500)
@given(scenario_case())
def test_generated_overrides_build_and_run_or_are_refused(case):
    scenario, overrides = case
    _check_scenario(scenario, overrides)


@settings(BATTERY, max_examples=60)
@given(st.sampled_from([FUJI, LISS, RANDOM]), st.dictionaries(st.text(max_size=8), nested, max_size=3))
def test_generated_top_level_mappings_are_refused_or_build(scenario, overrides):
    _check_scenario(scenario, overrides)


@settings(BATTERY, max_examples=20)
@given(st.sampled_from([FUJI, RANDOM]), st.one_of(st.integers(-3, 10**8), weird_scalars))
def test_generated_world_counts(scenario, num_worlds):
    t0 = time.perf_counter()
    try:
        env = BatchedFormationEnv(scenario, num_worlds=num_worlds, max_cycles=5)
        assert env.num_worlds == num_worlds <= 65_536  # the documented limit
        if num_worlds <= 64:
            _run_20_steps(env)
    except FormationEnvError:
        pass
    except (TypeError, ValueError) as exc:
        assert "num_worlds" in str(exc), str(exc)
    assert time.perf_counter() - t0 < TIME_LIMIT_S


# ------------------------------------------------------------------------------------------------
# actions
# ------------------------------------------------------------------------------------------------
DTYPES = [np.float16, np.float32, np.float64, np.int8, np.int64, np.uint8, np.bool_, np.complex64, np.complex128,
          np.dtype("U3"), np.dtype("O")]


def _array(shape: Any) -> st.SearchStrategy:
    return st.sampled_from(DTYPES).flatmap(lambda dt: hnp.arrays(dt, shape, elements=_elements(np.dtype(dt))))


def _elements(dt: np.dtype) -> st.SearchStrategy | None:
    if dt.kind == "f":
        return st.floats(width=16 if dt.itemsize == 2 else 32 if dt.itemsize == 4 else 64, allow_nan=True,
                         allow_infinity=True, min_value=None, max_value=None)
    if dt.kind == "O":
        return weird_scalars
    return None


single_action = st.one_of(
    _array(st.just((2,))),
    _array(st.sampled_from([(1,), (3,), (2, 1), (), (0,)])),
    st.lists(st.one_of(edge_values, weird_scalars, plausible_float(-2.0, 2.0)), min_size=2, max_size=2),
    st.lists(weird_scalars, min_size=0, max_size=3),
    weird_scalars,
    st.lists(plausible_float(-2.0, 2.0), min_size=2, max_size=2),
)
agent_names = st.integers(0, 9).flatmap(
    lambda k: st.sampled_from(["leader_0", "follower_0", "follower_1"]) if k < 8 else st.sampled_from(
        ["follower_9", "x", ""]))


def _valid_single(action: Any) -> bool:
    if isinstance(action, (list, tuple)):
        if any(isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, float, np.integer, np.floating))
               for x in action):
            return False
    elif not isinstance(action, np.ndarray):
        return False
    arr = np.asarray(action)
    return arr.dtype.kind in "iuf" and arr.shape == (2,) and bool(np.all(np.isfinite(arr.astype(np.float64))))


@pytest.fixture(scope="module")
def parallel_env():
    env = formation_env.parallel_env(FUJI)
    env.reset(seed=0)
    return env


@settings(BATTERY, max_examples=300)
@given(st.dictionaries(agent_names, single_action, min_size=1, max_size=3))
def test_generated_actions_for_the_parallel_env(parallel_env, actions):
    env = parallel_env
    if not env.agents:
        env.reset(seed=0)
    live = list(env.agents)
    full = {a: np.zeros(2) for a in live}
    full.update(actions)
    valid = set(full) == set(live) and all(_valid_single(v) for v in full.values())
    try:
        obs, rew, _, _, _ = env.step(full)
    except (InvalidActionError, UnknownAgentError):
        assert not valid, f"a valid action dict was refused: {full!r}"
        return
    assert valid, f"an invalid action was accepted (coerced): {full!r}"
    space = env.observation_space("leader_0")
    for a, o in obs.items():
        assert np.all(np.isfinite(o)) and space.contains(o), a
    assert all(math.isfinite(r) for r in rew.values())


@pytest.fixture(scope="module")
def batched_env():
    env = BatchedFormationEnv(FUJI, num_worlds=2)
    env.reset(seed=0)
    return env


@settings(BATTERY, max_examples=250)
@given(st.one_of(_array(st.sampled_from([(2, 3, 2), (1, 3, 2), (2, 3), (2, 3, 2, 1), (6, 2)])),
                 st.lists(st.lists(st.lists(weird_scalars, min_size=2, max_size=2), min_size=3, max_size=3),
                          min_size=2, max_size=2),
                 weird_scalars))
def test_generated_action_arrays_for_the_batched_env(batched_env, actions):
    env = batched_env
    arr = np.asarray(actions, dtype=object) if not isinstance(actions, np.ndarray) else actions
    kinds_ok = isinstance(actions, np.ndarray) and actions.dtype.kind in "iuf"
    if isinstance(actions, list):
        flat = [x for world in actions for agent in world for x in agent]
        kinds_ok = all(isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, (bool, np.bool_))
                       for x in flat)
    valid = kinds_ok and arr.shape == (2, 3, 2) and bool(np.all(np.isfinite(np.asarray(arr, dtype=np.float64))))
    try:
        obs, rew, _, _, _ = env.step(actions)
    except InvalidActionError:
        assert not valid, f"valid actions refused: {actions!r}"
        return
    assert valid, f"invalid actions accepted (coerced): {actions!r}"
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))


# ------------------------------------------------------------------------------------------------
# CLI argument strings
# ------------------------------------------------------------------------------------------------
cli_text = st.one_of(st.text(max_size=6), st.sampled_from(["0", "-1", "1e160", "nan", "inf", "3", "10", "99999999999",
                                                          "0x10", " ", ""]))
set_items = st.builds(
    lambda k, v: f"{k}={v}",
    st.sampled_from(["noise_scale", "dt", "sonar.n_rays", "task.goal", "arena.x_max", "procedural.max_tries",
                     "formation.spacing", "odometry.slip_std", "units", "nope", "task.trajectory.radius", ""]),
    st.one_of(cli_text, st.sampled_from(["[1, 2]", "{a: 1}", "[" * 40 + "]" * 40, "!!python/object:os.system",
                                         ".nan", "1.0e400", "[1e-3, 2]", "true"])),
)
option = st.one_of(
    st.tuples(st.just("--seed"), cli_text),
    st.tuples(st.just("--set"), set_items),
    st.tuples(st.just("--max-cycles"), st.sampled_from(["0", "-3", "2", "abc", "1e3", "99999999999"])),
    st.tuples(st.just("--fps"), cli_text),
    st.tuples(st.just("--frame-every"), cli_text),
    st.tuples(st.just("--format"), st.sampled_from(["csv", "xlsx", ""])),
    st.tuples(st.just("--policy"), st.sampled_from(["cartesian", "l-psi", "nobody", "../x.zip", ""])),
    st.tuples(st.just("--leader-policy"), st.sampled_from(["goal-seeker", "nobody", ""])),
)
bench_seeds = st.sampled_from(["1", "0-1", "0,1", "0-9999999999", "10000000000", "-1", "a", "2-1", "1,1", "", "0:1"])


@settings(BATTERY, max_examples=50)
@given(st.sampled_from(["run", "bench"]), st.lists(option, max_size=3), bench_seeds, st.sampled_from([FUJI, "nope",
                                                                                                     "", "x.yaml"]))
def test_generated_cli_arguments_exit_0_or_one_line_2(tmp_path_factory, command, options, seeds, scenario):
    out = tmp_path_factory.mktemp("cli")
    argv = [command]
    if command == "run":
        argv += [scenario, "--policy", "cartesian", "--video", "none"]
    else:
        argv += ["--scenarios", scenario, "--policies", "cartesian", "--seeds", seeds, "--backend", "serial",
                 "--no-figures", "--no-progress"]
    argv += ["--max-cycles", "3"]
    for flag, value in options:
        if command == "bench" and flag in ("--seed", "--fps", "--frame-every", "--policy"):
            continue
        argv += [flag, value]
    argv += ["--out", str(out / "o")]
    t0 = time.perf_counter()
    code, _, err = run_main(*argv)
    assert time.perf_counter() - t0 < 3 * TIME_LIMIT_S
    assert code in (0, 2), (argv, code, err)
    if code == 2:
        assert err.count("\n") == 1 and err.startswith("formation-env"), (argv, err)
