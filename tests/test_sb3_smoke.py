"""Short PPO / SAC runs on every RL view of formation_env (the long ones are ``slow``)."""

from __future__ import annotations

import numpy as np
import pytest

LISSAJOUS = "recker2020_lissajous6"
OBS = {"include_pose": False, "include_goal": False, "include_leader_broadcast": True, "position_scale": 4.0}


def _native(num_worlds: int = 2, **kw):
    from formation_env.wrappers import FormationVecEnv

    return FormationVecEnv(
        LISSAJOUS, num_worlds=num_worlds, max_cycles=kw.pop("max_cycles", 60), observation=OBS, **kw
    )


def _ppo(env, seed: int = 0, **kw):
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    args = {"n_steps": 32, "batch_size": 64, "n_epochs": 2, "policy_kwargs": {"net_arch": [32, 32]}}
    args.update(kw)
    return PPO("MlpPolicy", env, seed=seed, device="cpu", **args)


def _probe_actions(model, env, n: int = 40) -> np.ndarray:
    rng = np.random.default_rng(123)
    lo, hi = env.observation_space.low, env.observation_space.high
    probe = (lo + (hi - lo) * rng.random((n, lo.shape[0]))).astype(np.float32)
    return model.predict(probe, deterministic=True)[0]


def test_tiny_ppo_smoke_on_the_native_vec_env():
    from stable_baselines3.common.vec_env import VecCheckNan

    env = VecCheckNan(_native(), raise_exception=True)
    model = _ppo(env)
    model.learn(500)
    assert model.num_timesteps >= 500
    assert len(model.ep_info_buffer) > 0  # episode infos reach SB3's logger
    assert np.all(np.isfinite(_probe_actions(model, env)))


def test_same_seed_gives_identical_actions_and_different_seed_does_not():
    def run(seed):
        env = _native()
        model = _ppo(env, seed=seed)
        model.learn(320)
        return _probe_actions(model, env)

    a, b, c = run(3), run(3), run(4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


@pytest.mark.slow
@pytest.mark.parametrize("view", ["native", "supersuit", "follower"])
def test_ppo_few_thousand_steps_on_each_view(view):
    from stable_baselines3.common.vec_env import VecCheckNan

    from formation_env.wrappers import make_follower_vec_env, supersuit_vec_env

    if view == "native":
        env = _native(num_worlds=4)
    elif view == "supersuit":
        env = supersuit_vec_env(LISSAJOUS, 3, max_cycles=60, observation=OBS)
    else:
        env = make_follower_vec_env(4, seed=0, scenario=LISSAJOUS, max_cycles=60, observation=OBS)
    env = VecCheckNan(env, raise_exception=True)
    model = _ppo(env)
    model.learn(4000)
    assert model.num_timesteps >= 4000
    assert np.all(np.isfinite(_probe_actions(model, env)))


@pytest.mark.slow
@pytest.mark.parametrize("view", ["native", "supersuit", "follower"])
def test_sac_few_thousand_steps_on_each_view(view):
    import torch
    from stable_baselines3 import SAC
    from stable_baselines3.common.vec_env import VecCheckNan

    from formation_env.wrappers import make_follower_vec_env, supersuit_vec_env

    torch.set_num_threads(1)
    if view == "native":
        env = _native(num_worlds=2)
    elif view == "supersuit":
        env = supersuit_vec_env(LISSAJOUS, 1, max_cycles=60, observation=OBS)
    else:
        env = make_follower_vec_env(2, seed=0, scenario=LISSAJOUS, max_cycles=60, observation=OBS)
    env = VecCheckNan(env, raise_exception=True)
    model = SAC(
        "MlpPolicy",
        env,
        seed=0,
        device="cpu",
        learning_starts=200,
        batch_size=64,
        train_freq=4,
        gradient_steps=1,
        buffer_size=10_000,
        policy_kwargs={"net_arch": [32, 32]},
    )
    model.learn(2000)
    assert model.num_timesteps >= 2000
    assert np.all(np.isfinite(_probe_actions(model, env)))


@pytest.mark.slow
def test_sac_same_seed_identical():
    import torch
    from stable_baselines3 import SAC

    torch.set_num_threads(1)

    def run():
        env = _native(num_worlds=1)
        model = SAC(
            "MlpPolicy",
            env,
            seed=1,
            device="cpu",
            learning_starts=100,
            batch_size=32,
            gradient_steps=1,
            buffer_size=5000,
            policy_kwargs={"net_arch": [16, 16]},
        )
        model.learn(600)
        return _probe_actions(model, env)

    np.testing.assert_array_equal(run(), run())
