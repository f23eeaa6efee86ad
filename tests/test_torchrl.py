"""TorchRL: PettingZooWrapper / GymEnv on the standard views and the native batched EnvBase.

Runs when TorchRL is installed (the ``torchrl`` extra; CI installs it), skips otherwise.
"""

from __future__ import annotations

import numpy as np
import pytest

torchrl = pytest.importorskip("torchrl")
import torch  # noqa: E402
from torchrl.envs.libs.gym import GymEnv  # noqa: E402
from torchrl.envs.libs.pettingzoo import PettingZooWrapper  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402

import formation_env  # noqa: E402
from formation_env.errors import ConfigError, UnexpectedKeywordError  # noqa: E402
from formation_env.gym_registration import ENV_IDS  # noqa: E402
from formation_env.torchrl import TorchRLFormationEnv  # noqa: E402
from formation_env.vector import BatchedFormationEnv  # noqa: E402

SCENARIOS = formation_env.list_scenarios()


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_pettingzoo_wrapper_passes_check_env_specs(scenario):
    env = PettingZooWrapper(formation_env.parallel_env(scenario, max_cycles=20), use_mask=True)
    check_env_specs(env, seed=0)
    assert set(env.group_map) == {"leader", "follower"}
    td = env.rollout(25, break_when_any_done=False)  # crosses an episode end: the wrapper resets
    assert td["next", "follower", "info", "mde"].dtype == torch.float32
    assert td["next", "done"].any()


@pytest.mark.parametrize("env_id", list(ENV_IDS))
def test_gym_env_on_registered_ids_passes_check_env_specs(env_id):
    env = GymEnv(env_id, max_cycles=15)
    check_env_specs(env, seed=0)


def test_unexpected_keywords_are_type_errors_and_bad_values_stay_config_errors():
    for make in (lambda **kw: formation_env.wrappers.FollowerEnv("recker2020_lissajous6", **kw),
                 lambda **kw: formation_env.parallel_env("recker2020_lissajous6", **kw),
                 lambda **kw: TorchRLFormationEnv("recker2020_lissajous6", **kw)):
        with pytest.raises(TypeError, match="unexpected keyword argument 'frameskip'"):
            make(frameskip=4)
        with pytest.raises(UnexpectedKeywordError, match="did you mean 'max_cycles'"):
            make(max_cycle=4)
        with pytest.raises(ConfigError, match="max_cycles") as err:
            make(max_cycles=-3)
        assert not isinstance(err.value, TypeError)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_native_env_passes_check_env_specs(scenario):
    env = TorchRLFormationEnv(scenario, num_worlds=3, max_cycles=10)
    check_env_specs(env, seed=0)
    n = env.benv.n_robots
    assert env.group_map["leader"] == ["leader_0"] and len(env.group_map["followers"]) == n - 1
    assert env.full_done_spec["done"].shape == (3, 1)
    assert env.full_action_spec["followers", "action"].shape == (3, n - 1, 2)


def test_native_env_matches_the_batched_core_and_resets_only_finished_worlds():
    """Same seed and actions: rewards and observations equal BatchedFormationEnv's (auto-reset) bit
    for bit, across episode ends; the partial reset leaves unfinished worlds alone."""
    B, T, cycles = 3, 23, 10
    env = TorchRLFormationEnv("recker2020_lissajous6", num_worlds=B, max_cycles=cycles, seed=5)
    ref = BatchedFormationEnv("recker2020_lissajous6", num_worlds=B, max_cycles=cycles)
    ref_obs = ref.reset(seed=5)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (T, B, ref.n_robots, 2)).astype(np.float32)
    td = env.reset()
    np.testing.assert_array_equal(td["followers", "observation"].numpy(), ref_obs[:, 1:])
    dones = 0
    for t in range(T):
        td["leader", "action"] = torch.as_tensor(actions[t][:, :1])
        td["followers", "action"] = torch.as_tensor(actions[t][:, 1:])
        td, td_next = env.step_and_maybe_reset(td)
        ref_obs, ref_rew, ref_term, ref_trunc, _ = ref.step(actions[t].astype(np.float64))
        rew = td["next", "followers", "reward"].numpy()[..., 0]
        np.testing.assert_array_equal(rew, ref_rew[:, 1:].astype(np.float32))
        np.testing.assert_array_equal(td["next", "truncated"].numpy()[:, 0], ref_trunc)
        np.testing.assert_array_equal(td_next["leader", "observation"].numpy(), ref_obs[:, :1])  # after reset
        dones += int(ref_trunc.sum())
        td = td_next
    assert dones == 2 * B  # two episode ends per world in 23 steps of 10-step episodes


def test_native_env_partial_reset_redraws_only_the_masked_worlds():
    env = TorchRLFormationEnv("random", num_worlds=2, max_cycles=5, seed=1)
    td = env.reset()
    before = env.benv.state.pose.copy()
    env.reset(td.set("_reset", torch.tensor([[False], [True]])))
    after = env.benv.state.pose
    np.testing.assert_array_equal(after[0], before[0])  # world 0 untouched
    assert not np.array_equal(after[1], before[1])  # world 1 redrawn (random starts)
