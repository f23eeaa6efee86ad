"""The native TorchRL view: :class:`TorchRLFormationEnv`, an ``EnvBase`` over the batched core.

B worlds of one scenario step in one call of :class:`~formation_env.vector.BatchedFormationEnv`
(no per-world Python loop, no ``SerialEnv`` / ``ParallelEnv`` of copies), with TorchRL's
multi-agent layout:

=========================================  ===============  ============================================
key                                        shape            meaning
=========================================  ===============  ============================================
``("leader", "observation")``              (B, 1, D)        float32, the env's observation vector
``("followers", "observation")``           (B, N-1, D)      (layout of ``FormationParallelEnv``)
``("leader", "action")``                   (B, 1, 2)        normalised (v / v_max, omega / omega_max)
``("followers", "action")``                (B, N-1, 2)      in [-1, 1] (values outside are clipped)
``("next", group, "reward")``              (B, n, 1)        float32, formation_env's reward
``("next", "done" | "terminated" |``       (B, 1)           bool; one episode end for all robots of a
``"truncated")``                                            world (collision / goal / max_cycles)
``("next", group, "info", "mde" | "max"``  (B, n)           float32 running MDE (RMS, m), MAX (m) of
``| "collisions")``                                         the world, collision events so far
=========================================  ===============  ============================================

``group_map`` is ``{"leader": ["leader_0"], "followers": ["follower_0", ...]}``. Episode ends
follow TorchRL's convention: ``step`` returns the final observation of a finished world, and
the reset is partial — :meth:`~torchrl.envs.EnvBase.step_and_maybe_reset` (used by
``rollout(..., break_when_any_done=False)`` and the collectors) passes the root ``"_reset"``
mask and only those worlds are reset, with the next draws of the env's seeded generator
(:meth:`~formation_env.vector.BatchedFormationEnv.reset_worlds`). ``set_seed(s)`` seeds that
generator; a world's episode is then the same as ``BatchedFormationEnv`` with the same seed.

Works with TorchRL 0.14 (the ``torchrl`` extra) and 0.11 (the version BenchMARL 1.5 pins), and
passes :func:`torchrl.envs.utils.check_env_specs` with both.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from formation_env import metrics
from formation_env.errors import DependencyNotInstalled
from formation_env.overrides import check_override_keywords
from formation_env.vector import BatchedFormationEnv
from formation_env.wrappers.common import ScenarioLike

try:
    import torch
    from tensordict import TensorDict, TensorDictBase
    from torchrl.data import Bounded, Categorical, Composite, Unbounded
    from torchrl.envs import EnvBase
except ImportError as exc:  # pragma: no cover - exercised without the extra
    raise DependencyNotInstalled(
        f"formation_env's TorchRL view needs torchrl and tensordict ({exc}); "
        'install them with: pip install "formation-env[torchrl]"  (or pip install "torchrl>=0.14,<0.15")'
    ) from exc

__all__ = ["INFO_FIELDS", "TorchRLFormationEnv"]

INFO_FIELDS: tuple[str, ...] = ("mde", "max", "collisions")
"""Per-world running metrics in each group's ``info`` (RMS MDE m, MAX m, collision events)."""


class TorchRLFormationEnv(EnvBase):
    """B worlds of a formation_env scenario as one batched TorchRL environment (see the module doc).

    Args:
        scenario: packaged name, YAML path, mapping or ScenarioConfig.
        num_worlds: B, the batch size (worlds stepped together in one array call).
        device: torch device of the returned tensors (the simulation itself runs on the CPU).
        seed: seed of the env's generator (same as ``set_seed(seed)``); None draws fresh entropy.
        **overrides: validated scenario overrides (``max_cycles``, ``noise_scale``, ...); any other
            keyword raises :class:`~formation_env.errors.UnexpectedKeywordError` (a ``TypeError``).
    """

    _has_dynamic_specs = False

    def __init__(self, scenario: ScenarioLike = "recker2020_lissajous6", num_worlds: int = 1,
                 device: Any = "cpu", seed: int | None = None, **overrides: Any) -> None:
        check_override_keywords("TorchRLFormationEnv()", overrides)
        benv = BatchedFormationEnv(scenario, num_worlds=num_worlds, auto_reset=False, **overrides)
        super().__init__(device=device, batch_size=torch.Size([num_worlds]))
        self.benv = benv
        self.num_worlds = num_worlds
        agents = list(benv.agents)
        if not agents[0].startswith("leader"):  # pragma: no cover - the core always puts the leader first
            raise RuntimeError(f"expected the formation leader first, got agents {agents}")
        self.group_map: dict[str, list[str]] = {"leader": agents[:1]}
        self._slices: dict[str, slice] = {"leader": slice(0, 1)}
        if len(agents) > 1:
            self.group_map["followers"] = agents[1:]
            self._slices["followers"] = slice(1, len(agents))
        self._make_specs()
        if seed is not None:
            self.set_seed(seed)

    # -- specs --------------------------------------------------------------------------------
    def _make_specs(self) -> None:
        B, dev = self.num_worlds, self.device
        low = torch.as_tensor(self.benv.layout.low, dtype=torch.float32)
        high = torch.as_tensor(self.benv.layout.high, dtype=torch.float32)
        obs, act, rew = {}, {}, {}
        for group, agents in self.group_map.items():
            n = len(agents)
            shape = (B, n)
            obs[group] = Composite(
                observation=Bounded(low.expand(*shape, -1).clone(), high.expand(*shape, -1).clone(),
                                    shape=(*shape, low.numel()), dtype=torch.float32, device=dev),
                info=Composite({k: Unbounded(shape=shape, dtype=torch.float32, device=dev) for k in INFO_FIELDS},
                               shape=shape, device=dev),
                shape=shape, device=dev)
            act[group] = Composite(
                action=Bounded(-1.0, 1.0, shape=(*shape, 2), dtype=torch.float32, device=dev), shape=shape, device=dev)
            rew[group] = Composite(reward=Unbounded(shape=(*shape, 1), dtype=torch.float32, device=dev),
                                   shape=shape, device=dev)
        self.full_observation_spec = Composite(obs, shape=(B,), device=dev)
        self.full_action_spec = Composite(act, shape=(B,), device=dev)
        self.full_reward_spec = Composite(rew, shape=(B,), device=dev)
        self.full_done_spec = Composite(
            {k: Categorical(n=2, shape=(B, 1), dtype=torch.bool, device=dev)
             for k in ("done", "terminated", "truncated")},
            shape=(B,), device=dev)

    # -- EnvBase ------------------------------------------------------------------------------
    def _set_seed(self, seed: int | None) -> None:
        self.benv.seed(seed)

    def _observation_td(self, obs: np.ndarray) -> dict[str, Any]:
        state = self.benv.state
        current = metrics.step_metrics(self.benv.params, state)
        info = {k: torch.as_tensor(np.asarray(current[k], dtype=np.float32), device=self.device) for k in INFO_FIELDS}
        out: dict[str, Any] = {}
        obs_t = torch.as_tensor(obs, device=self.device)
        for group, sl in self._slices.items():
            n = sl.stop - sl.start
            shape = (self.num_worlds, n)
            out[group] = TensorDict(
                {"observation": obs_t[:, sl],
                 "info": TensorDict({k: v[:, None].expand(shape).clone() for k, v in info.items()}, batch_size=shape,
                                    device=self.device)},
                batch_size=shape, device=self.device)
        return out

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(self.num_worlds).cpu().numpy()
        if self.benv.state is None or mask is None or mask.all():
            obs = self.benv.reset()
        else:
            obs = self.benv.reset_worlds(np.flatnonzero(mask))
        out = self._observation_td(obs)
        false = torch.zeros((self.num_worlds, 1), dtype=torch.bool, device=self.device)
        out.update(done=false, terminated=false.clone(), truncated=false.clone())
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        actions = torch.cat([tensordict.get((g, "action")).reshape(self.num_worlds, -1, 2) for g in self._slices], 1)
        obs, reward, terminated, truncated, _ = self.benv.step(
            np.clip(actions.detach().cpu().numpy().astype(np.float64), -1.0, 1.0))
        out = self._observation_td(obs)
        rew_t = torch.as_tensor(reward, dtype=torch.float32, device=self.device)
        for group, sl in self._slices.items():
            out[group].set("reward", rew_t[:, sl, None])
        term = torch.as_tensor(terminated, device=self.device)[:, None]
        trunc = torch.as_tensor(truncated, device=self.device)[:, None]
        out.update(done=term | trunc, terminated=term, truncated=trunc)
        return TensorDict(out, batch_size=self.batch_size, device=self.device)
