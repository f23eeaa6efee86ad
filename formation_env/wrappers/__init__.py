"""Single-agent and vectorised RL views of formation_env (Gymnasium, Stable-Baselines3, SuperSuit).

Three ways to train on the same core, all with the reward of :mod:`formation_env.rewards`:

* :class:`FollowerEnv` — a ``gymnasium.Env`` with **one learning agent** (default ``follower_0``);
  the leader and the other followers are driven by scripted policies chosen by registered name
  (``formation_env.policies.list_policies()``). Its reward is the PettingZoo env's reward of that
  agent, bit for bit. Registered as ``formation_env/Follower-v0`` and friends
  (:mod:`formation_env.gym_registration`).
* :class:`FormationVecEnv` — a Stable-Baselines3 ``VecEnv`` over
  :class:`~formation_env.vector.BatchedFormationEnv` for **parameter sharing**: every learning
  agent of every one of B worlds is a row (``num_envs = B * n_learning``); no subprocesses;
  finished worlds reset on their own, with ``terminal_observation``, ``TimeLimit.truncated``,
  ``episode`` (return, length) and ``metrics`` (MDE/MAX summary) in the rows' infos.
  Non-learning agents are driven by a **vectorised scripted rule** when one exists for their
  policy (``trajectory-leader``, ``goal-seeker``, ``idle``: see :data:`VECTORISED_RULES`; the
  stateful ``cartesian`` and ``l-psi`` followers and the ``navigator-leader`` on its default path:
  :data:`STATEFUL_RULES`, one compiled kernel call for all of them with their memory per world), else by
  one scripted :class:`~formation_env.policies.Policy` per world and agent, stepped in a Python
  loop over worlds (``scripted="per_world"``). That loop builds the worlds' sensor packets every
  step (0.03-0.12 ms per world on one core) and runs the policies (``navigator-leader`` about
  0.1 ms, ``cartesian`` about 0.25 ms per agent, per world and step); the batched core itself
  takes about 1.6 ms per step for 16 worlds.
* :func:`supersuit_vec_env` — the standard PettingZoo route, SuperSuit's
  ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1`` over
  :func:`formation_env.parallel_env`: **every** agent, the leader included, is a learning row.

Also: :class:`ConcatVecEnv` (several VecEnvs, e.g. scenario variants, side by side) and
:class:`FormationFeaturesExtractor` / :func:`formation_policy_kwargs` (a parameter-free SB3
feature layer: own-frame target error and feed-forward velocity computed from the observation).

Stable-Baselines3 (and torch) are imported only when a VecEnv view is built; ``import
formation_env.wrappers`` needs gymnasium and numpy only.

Units: observations and actions are normalised as documented in
:class:`formation_env.pettingzoo_env.FormationParallelEnv`; metrics are in metres (SI).
"""

from __future__ import annotations

from typing import Any

from formation_env.episode import scripted_policy_names
from formation_env.wrappers.common import PolicySpec, ScenarioLike, episode_success, resolve_learning_agents
from formation_env.wrappers.features import N_FORMATION_FEATURES, formation_policy_kwargs
from formation_env.wrappers.follower import FollowerEnv, make_follower_vec_env
from formation_env.wrappers.rules import STATEFUL_RULES, VECTORISED_RULES, ScriptedAgents
from formation_env.wrappers.supersuit_vec import supersuit_vec_env

__all__ = [
    "FollowerEnv",
    "ScriptedAgents",
    "STATEFUL_RULES",
    "VECTORISED_RULES",
    "episode_success",
    "make_follower_vec_env",
    "formation_policy_kwargs",
    "resolve_learning_agents",
    "scripted_policy_names",
    "supersuit_vec_env",
    "N_FORMATION_FEATURES",
    "PolicySpec",
    "ScenarioLike",
]  # plus FormationVecEnv and ConcatVecEnv, built on first access (they need SB3)



def __getattr__(name: str) -> Any:
    """``FormationVecEnv``, ``ConcatVecEnv`` (SB3) and ``FormationFeaturesExtractor`` (torch), built on
    first access; ``TorchRLFormationEnv`` (TorchRL) from :mod:`formation_env.wrappers.torchrl`."""
    if name == "FormationVecEnv":
        from formation_env.wrappers.sb3 import _vec_env_class

        return _vec_env_class()
    if name == "ConcatVecEnv":
        from formation_env.wrappers.sb3 import _concat_vec_env_class

        return _concat_vec_env_class()
    if name == "FormationFeaturesExtractor":
        from formation_env.wrappers.features import _features_class

        return _features_class()
    if name in ("TorchRLFormationEnv", "torchrl_env"):
        from formation_env.wrappers import torchrl as _torchrl

        return getattr(_torchrl, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
