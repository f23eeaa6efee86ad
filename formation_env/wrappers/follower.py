"""The single-agent Gymnasium view: :class:`FollowerEnv` (one learning agent, scripted others)."""


from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np

from formation_env.config import load_scenario
from formation_env.episode import build_policy, scripted_policy_names
from formation_env.errors import ResetNeededError, UnknownAgentError
from formation_env.observations import build_observations
from formation_env.overrides import check_override_keywords
from formation_env.pettingzoo_env import PRIVILEGED_INFO_KEYS
from formation_env.policies import Policy
from formation_env.policies.batched import BatchedReckerLaws, is_batchable
from formation_env.policies.navigator.batched_leader import BatchedLeaderNavigator, split_batchable
from formation_env.world import WorldParams
from formation_env.wrappers.common import PolicySpec, ScenarioLike, episode_success


# --------------------------------------------------------------------------------------------
# single-agent Gymnasium view
# --------------------------------------------------------------------------------------------
class FollowerEnv(gymnasium.Env):
    """One learning agent in a formation; everyone else follows scripted policies.

    Args:
        scenario: packaged name, YAML path, mapping or ScenarioConfig.
        agent: the learning agent (default ``follower_0``; any agent id is accepted).
        policies: the scripted followers' policy — one registered name or
            :class:`~formation_env.policies.Policy` for all of them, or a mapping agent -> name/Policy
            (which may include ``leader_0``). Default: the scenario's ``task.follower_policy``.
        leader_policy: the leader's policy (default the scenario's ``task.leader_policy``).
        policy_params: keyword arguments per agent id or per policy name.
        render_mode: None, ``"rgb_array"`` or ``"human"``.
        info_packets: put the learning agent's :class:`~formation_env.types.SensorPacket` in
            ``info["packet"]`` (off by default: packets hold arrays, which Gymnasium's checker
            cannot compare; :meth:`packets` returns them at any time).
        **overrides: validated scenario overrides (``max_cycles``, ``observation={...}``, ...).

    Spaces: observation ``Box(low, high, (D,), float32)`` of the env's layout; action
    ``Box(-1, 1, (2,), float32)`` (normalised v, omega).

    Reward: ``rewards[agent]`` of :class:`formation_env.pettingzoo_env.FormationParallelEnv` for the same
    joint action. ``info``: the parallel env's flat float infos of the learning agent less its
    true pose (``reward_<term>`` summing to the reward, running ``mde`` / ``max`` [m],
    ``collisions``, ``min_clearance`` [m], ``return``) and, at the last step, ``metrics`` (the
    episode summary of :meth:`~formation_env.pettingzoo_env.FormationParallelEnv.episode_metrics`)
    and ``is_success`` (:func:`episode_success`).

    Seeding: ``reset(seed=s)`` seeds the world exactly like ``formation_env.run_episode(...,
    seed=s)`` and the scripted policies' generators with the same ``[s, 1]`` stream, so replacing
    the learner by a scripted policy reproduces ``run_episode``. ``reset()`` without a seed
    continues both streams. Scripted policies' Form Change requests are applied after each step
    and the returned observation shows the new reference.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(
        self,
        scenario: ScenarioLike = "recker2020_lissajous6",
        agent: str = "follower_0",
        policies: PolicySpec | Mapping[str, PolicySpec] | None = None,
        leader_policy: PolicySpec | None = None,
        policy_params: Mapping[str, Mapping[str, Any]] | None = None,
        render_mode: str | None = None,
        info_packets: bool = False,
        **overrides: Any,
    ) -> None:
        from formation_env.pettingzoo_env import FormationParallelEnv

        check_override_keywords("FollowerEnv()", overrides)
        cfg = load_scenario(scenario, **overrides)
        self.env = FormationParallelEnv(cfg, render_mode=render_mode)
        self.agents = list(self.env.possible_agents)
        if agent not in self.agents:
            raise UnknownAgentError(f"unknown learning agent {agent!r}; agents: {self.agents}")
        self.agent = agent
        self.render_mode = render_mode
        self.info_packets = bool(info_packets)
        self.observation_space = self.env.observation_space(agent)
        self.action_space = self.env.action_space(agent)
        self.scripted = [a for a in self.agents if a != agent]
        params = dict(policy_params or {})
        specs = scripted_policy_names(cfg, self.agents, self.scripted, policies, leader_policy)
        self.controllers: dict[str, Policy] = {
            a: build_policy(s, a, params, self.env.params) for a, s in specs.items()
        }
        # cartesian / l-psi / trajectory-leader partners run through the compiled laws (B = 1; the
        # same commands as their per-world objects); one instance shared by several agents stays per world
        fast = {self.agents.index(a): c for a, c in self.controllers.items()
                if is_batchable(c) and sum(d is c for d in self.controllers.values()) == 1}
        self._batched = BatchedReckerLaws(self.env.params, fast, 1) if fast else None
        # a navigator-leader partner on its default path runs through the compiled leader (B = 1)
        leading = split_batchable(self.controllers, self.agents)
        self._leaders = BatchedLeaderNavigator(self.env.params, leading, 1) if leading else None
        compiled = (self._batched.agents if self._batched is not None else []) + (
            self._leaders.agents if self._leaders is not None else [])
        self._looped = [a for a in self.scripted if a not in compiled]
        self._policy_rng: np.random.Generator | None = None
        self._packets: dict[str, Any] | None = None

    @property
    def params(self) -> WorldParams:
        return self.env.params

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        if seed is None and self._policy_rng is None:  # first reset without a seed: draw one
            seed = int(self.np_random.integers(2**31 - 1))
        if seed is not None:
            self._policy_rng = np.random.default_rng([seed, 1])
        obs, infos = self.env.reset(seed=seed, options=options)
        packets = self.env.packets()
        seeds = self._policy_rng.integers(2**63, size=len(self.agents))  # one per agent, as run_episode
        for k, a in enumerate(self.agents):
            if a in self.controllers:
                self.controllers[a].reset(packets[a], np.random.default_rng(int(seeds[k])))
        if self._batched is not None:
            self._batched.reset()
        if self._leaders is not None:
            self._leaders.reset()
        self._packets = packets
        return obs[self.agent], self._info(infos[self.agent], packets)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self._packets is None or not self.env.agents:
            raise ResetNeededError("step() called before reset() or after the episode ended; call reset()")
        actions = {a: self.controllers[a].act(self._packets[a]) for a in self._looped}
        if self._batched is not None:
            actions.update(zip(self._batched.agents, self._batched.act(self.env.world)[0]))
        if self._leaders is not None:
            actions.update(zip(self._leaders.agents, self._leaders.act(self.env.world)[0]))
        actions[self.agent] = action
        obs, rew, term, trunc, infos = self.env.step(actions)
        if self.env.agents:
            requests = [c for c in (self.controllers[a].formation_request() for a in self._looped) if c is not None]
            if requests:  # a conflicting request is refused, not fatal (formation_change)
                self.env.request_formation(requests)
                # packets and the learner's observation show the new leader/reference
                i = self.agents.index(self.agent)
                obs = {self.agent: build_observations(self.params, self.env.world, self.env.layout)[0, i]}
        self._packets = packets = self.env.packets()
        info = self._info(infos[self.agent], packets)
        done = term[self.agent] or trunc[self.agent]
        if done:
            info["metrics"] = self.env.episode_metrics()[self.agent]
            info["is_success"] = episode_success(info["metrics"], self.params.config.task.goal is not None)
            self._packets = None
        return obs[self.agent], float(rew[self.agent]), bool(term[self.agent]), bool(trunc[self.agent]), info

    def _info(self, info: dict, packets: dict[str, Any]) -> dict:
        out = {k: v for k, v in info.items() if k not in PRIVILEGED_INFO_KEYS}
        if self.info_packets:
            out["packet"] = packets[self.agent]
        return out

    def packets(self) -> dict[str, Any]:
        """Current sensor packets of all robots (:meth:`FormationParallelEnv.packets`)."""
        return self.env.packets()

    def render(self) -> np.ndarray | None:
        return self.env.render()

    def close(self) -> None:
        self.env.close()


def make_follower_vec_env(n_envs: int = 1, seed: int | None = None, **kwargs: Any) -> Any:
    """SB3 ``DummyVecEnv`` of ``n_envs`` Monitor-wrapped :class:`FollowerEnv`; kwargs go to FollowerEnv."""
    from stable_baselines3.common.env_util import make_vec_env

    return make_vec_env(FollowerEnv, n_envs=n_envs, seed=seed, env_kwargs=kwargs)


