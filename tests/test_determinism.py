"""Multi-step determinism across resets (PettingZoo <= 1.27's seed test checks one step only)."""

import pickle

import numpy as np
import pytest

import formation_env


def _rollout(env, seed, steps, action_seed=7, reseed_each_episode=False):
    rng = np.random.default_rng(action_seed)
    trace = []
    obs, _ = env.reset(seed=seed)
    trace.append(np.concatenate(list(obs.values())))
    for _ in range(steps):
        if not env.agents:
            obs, _ = env.reset(seed=seed if reseed_each_episode else None)
            trace.append(np.concatenate(list(obs.values())))
            continue
        actions = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        obs, rew, term, trunc, infos = env.step(actions)
        trace.append(np.concatenate([*obs.values(), list(rew.values()), list(term.values()), list(trunc.values())]))
    return trace


@pytest.mark.parametrize("scenario,kw", [("fujimori2018_large_obstacle", {"max_cycles": 200}),
                                         ("random", {"max_cycles": 120}),
                                         ("recker2020_path4", {"max_cycles": 150, "pose_source": "ekf"})])
def test_same_seed_same_500_steps_across_resets(scenario, kw):
    a = _rollout(formation_env.parallel_env(scenario, **kw), seed=11, steps=500)
    np.random.seed(123)  # noqa: NPY002 - global RNG state must not matter
    b = _rollout(formation_env.parallel_env(scenario, **kw), seed=11, steps=500)
    assert len(a) == len(b) == 501
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_env_does_not_touch_global_rng():
    state = np.random.get_state()  # noqa: NPY002 - checks the global RNG is untouched
    _rollout(formation_env.parallel_env("random", max_cycles=50), seed=1, steps=60)
    after = np.random.get_state()  # noqa: NPY002
    assert state[0] == after[0] and np.array_equal(state[1], after[1]) and state[2:] == after[2:]


def test_different_seeds_differ_and_reset_sequence_reproducible():
    env = formation_env.parallel_env("random")
    o1, _ = env.reset(seed=123)
    o2, _ = env.reset(seed=456)
    assert not np.array_equal(o1["leader_0"], o2["leader_0"])
    env.reset(seed=5)
    first = [env.reset()[0]["leader_0"] for _ in range(2)]
    fresh = formation_env.parallel_env("random")
    fresh.reset(seed=5)
    second = [fresh.reset()[0]["leader_0"] for _ in range(2)]
    for x, y in zip(first, second):
        np.testing.assert_array_equal(x, y)


def test_noiseless_readings_do_not_depend_on_seed():
    env = formation_env.parallel_env("fujimori2018_large_obstacle", noise_scale=0.0)
    env.reset(seed=1)
    r1 = env.packets()["follower_0"].sonar_ranges
    env.reset(seed=2)
    r2 = env.packets()["follower_0"].sonar_ranges
    np.testing.assert_array_equal(r1, r2)


def test_pickled_env_reproduces_steps():
    env = formation_env.parallel_env("random")
    env.reset(seed=9)
    clone = pickle.loads(pickle.dumps(env))
    acts = {a: np.array([0.5, 0.2]) for a in env.agents}
    o1 = env.step(acts)[0]
    o2 = clone.step(acts)[0]
    for a in o1:
        np.testing.assert_array_equal(o1[a], o2[a])


def _batched_rollout(steps: int) -> list[np.ndarray]:
    from formation_env.vector import BatchedFormationEnv

    venv = BatchedFormationEnv("random", num_worlds=48, max_cycles=40)
    obs = venv.reset(seed=5)
    rng = np.random.default_rng(2)
    trace = [np.asarray(obs)]
    for _ in range(steps):
        obs, rew, term, trunc, _ = venv.step(rng.uniform(-1, 1, (48, venv.n_robots, 2)))
        trace += [np.asarray(obs), np.asarray(rew), np.asarray(term), np.asarray(trunc)]
    return trace


def test_batched_env_does_not_depend_on_the_kernel_thread_count(kernel_threads):
    """48 random worlds, 90 steps with auto-resets: the 2-thread parallel kernels give the serial result."""
    from formation_env import kernels

    here = _batched_rollout(90)
    kernels.set_num_threads(1)
    try:
        serial = _batched_rollout(90)
    finally:
        kernels.set_num_threads(kernel_threads)
    assert kernels.num_threads() == kernel_threads
    for x, y in zip(here, serial):
        np.testing.assert_array_equal(x, y)
    ended = [np.logical_or(term, trunc) for term, trunc in zip(here[3::4], here[4::4])]
    assert sum(int(e.sum()) for e in ended) >= 96  # every world was auto-reset at least twice
