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
  policy (``trajectory-leader``, ``goal-seeker``, ``idle``: see :data:`VECTORISED_RULES`), else by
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

import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from formation_env.config import ScenarioConfig, load_scenario
from formation_env.episode import build_policy, scripted_policy_names
from formation_env.errors import ConfigError, ResetNeededError, UnknownAgentError
from formation_env.kinematics import wrap_angle
from formation_env.observations import build_observations, build_packets
from formation_env.policies import Policy
from formation_env.types import FormationChange
from formation_env.validation import as_real_array
from formation_env.world import WorldParams, WorldState, apply_formation_change, reference_states

ScenarioLike = str | Path | Mapping[str, Any] | ScenarioConfig
PolicySpec = str | Policy

__all__ = [
    "FollowerEnv",
    "ScriptedAgents",
    "VECTORISED_RULES",
    "episode_success",
    "make_follower_vec_env",
    "formation_policy_kwargs",
    "resolve_learning_agents",
    "scripted_policy_names",
    "supersuit_vec_env",
]  # plus FormationVecEnv and ConcatVecEnv, built on first access (they need SB3)


# --------------------------------------------------------------------------------------------
# shared helpers
# --------------------------------------------------------------------------------------------
def episode_success(summary: Mapping[str, Any], has_goal: bool) -> bool:
    """Success of one episode: no collision and, where the scenario has a goal, the leader reached it."""
    return int(summary["collisions"]) == 0 and (bool(summary["goal_reached"]) or not has_goal)


def resolve_learning_agents(agents: Sequence[str], learning_agents: str | Sequence[str]) -> list[str]:
    """Agent ids that learn: ``"followers"`` (every follower), ``"all"``, one id, or a list of ids."""
    agents = list(agents)
    if isinstance(learning_agents, str):
        if learning_agents == "followers":
            return agents[1:]
        if learning_agents == "all":
            return agents
        learning_agents = [learning_agents]
    chosen = list(learning_agents)
    unknown = [a for a in chosen if a not in agents]
    if unknown or not chosen or len(set(chosen)) != len(chosen):
        raise ConfigError(
            f"learning_agents must be 'followers', 'all' or distinct agent ids from {agents}, "
            f"got {learning_agents!r}"
        )
    return [a for a in agents if a in chosen]  # robot order


# --------------------------------------------------------------------------------------------
# vectorised scripted rules (exact array versions of stateless registered policies)
# --------------------------------------------------------------------------------------------
Rule = Callable[[WorldParams, WorldState, int], np.ndarray]


def _normalise(params: WorldParams, i: int, v: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Array version of ``normalise_command`` after the policies' clamp: (B,) v, omega -> (B, 2) float32."""
    vmax, wmax = float(params.v_max[i]), float(params.omega_max[i])
    v = np.clip(np.nan_to_num(v), -vmax, vmax)
    w = np.clip(np.nan_to_num(w), -wmax, wmax)
    action = np.stack([v / vmax, w / wmax], -1)
    action = np.nan_to_num(action, nan=0.0, posinf=1.0, neginf=-1.0)
    return np.clip(action, -1.0, 1.0).astype(np.float32)


def _trajectory_leader_rule(policy: Any) -> Rule:
    from formation_env.policies.cartesian import body_frame_error, kanayama_command

    gains, scaled = policy.gains, policy.scale_heading_gain

    def rule(params: WorldParams, state: WorldState, i: int) -> np.ndarray:
        batch = state.batch
        ref = reference_states(params, state.step * params.dt) if i == 0 else None
        if ref is None:  # only the formation leader gets a reference in its packet
            return np.zeros((batch, 2), dtype=np.float32)
        err = body_frame_error(state.estimator.estimate[:, i], ref["pose"])
        cmd = kanayama_command(err, ref["speed"], ref["omega"], gains, scaled)
        return _normalise(params, i, cmd[:, 0], cmd[:, 1])

    return rule


def _goal_seeker_rule(policy: Any) -> Rule:
    p = policy

    def rule(params: WorldParams, state: WorldState, i: int) -> np.ndarray:
        batch = state.batch
        model = params.models[i]
        has_goal = np.all(np.isfinite(state.goal), -1)
        goal = np.where(has_goal[:, None], state.goal, 0.0)
        est = state.estimator.estimate[:, i]
        dx, dy = goal[:, 0] - est[:, 0], goal[:, 1] - est[:, 1]
        dist = np.hypot(dx, dy)
        err = wrap_angle(np.arctan2(dy, dx) - est[:, 2])
        s = state.sonar_ranges[:, i, : model.n_sonars]
        phi = np.asarray(model.sonar_angles, dtype=np.float64)
        push = np.clip((p.avoid_distance - s) / p.avoid_distance, 0.0, 1.0)
        side = np.where(np.abs(phi) < 1e-6, 1.0, np.sign(phi))
        omega = p.k_heading * err + p.k_avoid * np.sum(-side * push, -1)
        front = np.abs(phi) <= p.front_half_angle
        closest = s[:, front].min(-1) if front.any() else np.full(batch, float(params.sonar.range_max[i]))
        v = min(p.cruise_speed, float(params.v_max[i])) * np.maximum(0.0, np.cos(err))
        v = v * np.clip((closest - 0.25) / max(p.avoid_distance - 0.25, 1e-6), 0.2, 1.0)
        v = v * np.clip(dist / p.slow_radius, 0.2, 1.0)
        stop = ~has_goal | (dist <= params.config.task.goal_tolerance)
        return _normalise(params, i, np.where(stop, 0.0, v), np.where(stop, 0.0, omega))

    return rule


def _idle_rule(policy: Any) -> Rule:
    def rule(params: WorldParams, state: WorldState, i: int) -> np.ndarray:
        return np.zeros((state.batch, 2), dtype=np.float32)

    return rule


#: policy name -> builder(policy instance) -> vectorised rule ``(params, state, robot index) -> (B, 2)``.
#: Each rule reproduces the registered (stateless) policy's ``act`` on the robot's sensor packet.
VECTORISED_RULES: dict[str, Callable[[Any], Rule]] = {
    "trajectory-leader": _trajectory_leader_rule,
    "goal-seeker": _goal_seeker_rule,
    "idle": _idle_rule,
}


class ScriptedAgents:
    """Drives the scripted (non-learning) robots of B worlds of one scenario.

    Args:
        params: the compiled scenario.
        specs: agent id -> registered policy name (or ``"idle"``: zero action).
        policy_params: keyword arguments per agent id or per policy name.
        mode: ``"auto"`` (vectorised rule where :data:`VECTORISED_RULES` has one, else per world),
            ``"vectorised"`` (raise if a policy has no rule) or ``"per_world"`` (always the loop).
        num_worlds: B.

    The per-world path keeps one policy object per (world, agent), builds the worlds' sensor
    packets every step and applies the policies' Form Change requests to their own world.
    """

    def __init__(
        self,
        params: WorldParams,
        specs: Mapping[str, str],
        policy_params: Mapping[str, Any] | None,
        mode: str,
        num_worlds: int,
    ) -> None:
        if mode not in ("auto", "vectorised", "per_world"):
            raise ConfigError(f"scripted must be 'auto', 'vectorised' or 'per_world', got {mode!r}")
        self.params = params
        self.num_worlds = num_worlds
        self.policy_params = dict(policy_params or {})
        self.agents = [a for a in params.agents if a in specs]
        self.index = np.array([params.agents.index(a) for a in self.agents], dtype=np.int64)
        self.rules: dict[str, Rule] = {}
        self.per_world: dict[str, list[Policy]] = {}
        for a in self.agents:
            name = specs[a]
            if not isinstance(name, str):
                raise ConfigError(
                    f"the vectorised env needs registered policy names for scripted agents; {a} got "
                    f"{type(name).__name__} (register the policy and pass its name)"
                )
            if name == "idle":
                self.rules[a] = _idle_rule(None)
                continue
            probe = build_policy(name, a, self.policy_params)  # validates name and parameters
            if mode != "per_world" and name in VECTORISED_RULES:
                self.rules[a] = VECTORISED_RULES[name](probe)
            elif mode == "vectorised":
                raise ConfigError(
                    f"policy {name!r} of {a} has no vectorised rule (have {sorted(VECTORISED_RULES)}); "
                    "use scripted='auto' or 'per_world'"
                )
            else:
                self.per_world[a] = [probe] + [
                    build_policy(name, a, self.policy_params) for _ in range(num_worlds - 1)
                ]

    @property
    def uses_loop(self) -> bool:
        """True if some agent is stepped by the per-world Python loop."""
        return bool(self.per_world)

    def describe(self) -> dict[str, str]:
        """agent -> ``"vectorised"`` or ``"per_world"``."""
        return {a: ("per_world" if a in self.per_world else "vectorised") for a in self.agents}

    def reset(self, state: WorldState, worlds: np.ndarray, rng: np.random.Generator) -> None:
        """Reset the per-world policies of ``worlds`` from their first packets.

        For each world in turn, one seed per robot is drawn from ``rng`` and the policy of robot
        ``i`` gets ``default_rng(seeds[i])``, as ``run_episode`` does from ``default_rng([seed, 1])``
        (so a one-world env seeded ``s`` matches ``run_episode(..., seed=s)`` in its first episode).
        """
        if not self.per_world:
            return
        agents = list(self.params.agents)
        for b in worlds:
            packets = build_packets(self.params, state, int(b))
            seeds = rng.integers(2**63, size=len(agents))
            for a, pols in self.per_world.items():
                pols[b].reset(packets[a], np.random.default_rng(int(seeds[agents.index(a)])))

    def act(self, state: WorldState) -> np.ndarray:
        """(B, K, 2) float32 actions of the K scripted agents."""
        out = np.zeros((state.batch, len(self.agents), 2), dtype=np.float32)
        for k, a in enumerate(self.agents):
            if a in self.rules:
                out[:, k] = self.rules[a](self.params, state, int(self.index[k]))
        if self.per_world:
            cols = [self.agents.index(a) for a in self.per_world]
            for b in range(state.batch):
                packets = build_packets(self.params, state, b)
                for k, (a, pols) in zip(cols, self.per_world.items()):
                    out[b, k] = pols[b].act(packets[a])
        return out

    def formation_requests(self, worlds: np.ndarray) -> list[tuple[int, FormationChange]]:
        """(world, change) requests of the per-world policies of ``worlds``, polled once per step."""
        out = []
        for pols in self.per_world.values():
            for b in worlds:
                change = pols[b].formation_request()
                if change is not None:
                    out.append((int(b), change))
        return out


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
            cannot compare).
        **overrides: validated scenario overrides (``max_cycles``, ``observation={...}``, ...).

    Spaces: observation ``Box(low, high, (D,), float32)`` of the env's layout; action
    ``Box(-1, 1, (2,), float32)`` (normalised v, omega).

    Reward: ``rewards[agent]`` of :class:`formation_env.pettingzoo_env.FormationParallelEnv` for the same
    joint action. ``info``: ``reward_terms`` (named terms summing to the reward),
    ``step_metrics`` (running MDE/MAX, m) and, at the last step, ``metrics`` (episode summary,
    ``mde`` RMS m, ``max`` m, ``collisions`` ...) and ``is_success`` (:func:`episode_success`).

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
        self.controllers: dict[str, Policy] = {a: build_policy(s, a, params) for a, s in specs.items()}
        self._policy_rng: np.random.Generator | None = None
        self._infos: dict[str, dict] | None = None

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
        seeds = self._policy_rng.integers(2**63, size=len(self.agents))  # one per agent, as run_episode
        for k, a in enumerate(self.agents):
            if a in self.controllers:
                self.controllers[a].reset(infos[a]["packet"], np.random.default_rng(int(seeds[k])))
        self._infos = infos
        return obs[self.agent], self._info(infos[self.agent])

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self._infos is None or not self.env.agents:
            raise ResetNeededError("step() called before reset() or after the episode ended; call reset()")
        actions = {a: self.controllers[a].act(self._infos[a]["packet"]) for a in self.scripted}
        actions[self.agent] = action
        obs, rew, term, trunc, infos = self.env.step(actions)
        if self.env.agents:
            changed = False
            for a in self.scripted:
                change = self.controllers[a].formation_request()
                if change is not None:
                    self.env.set_formation(change)
                    changed = True
            if changed:  # packets and the learner's observation show the new leader/reference
                infos = {a: {**infos[a], "packet": p} for a, p in self.env.packets().items()}
                i = self.agents.index(self.agent)
                obs = {self.agent: build_observations(self.params, self.env.world, self.env.layout)[0, i]}
        self._infos = infos
        info = self._info(infos[self.agent])
        done = term[self.agent] or trunc[self.agent]
        if done:
            info["is_success"] = episode_success(info["metrics"], self.params.config.task.goal is not None)
            self._infos = None
        return obs[self.agent], float(rew[self.agent]), bool(term[self.agent]), bool(trunc[self.agent]), info

    def _info(self, info: dict) -> dict:
        out = {k: v for k, v in info.items() if k not in ("packet", "privileged")}
        if self.info_packets:
            out["packet"] = info["packet"]
        return out

    def render(self) -> np.ndarray | None:
        return self.env.render()

    def close(self) -> None:
        self.env.close()


def make_follower_vec_env(n_envs: int = 1, seed: int | None = None, **kwargs: Any) -> Any:
    """SB3 ``DummyVecEnv`` of ``n_envs`` Monitor-wrapped :class:`FollowerEnv`; kwargs go to FollowerEnv."""
    from stable_baselines3.common.env_util import make_vec_env

    return make_vec_env(FollowerEnv, n_envs=n_envs, seed=seed, env_kwargs=kwargs)


# --------------------------------------------------------------------------------------------
# shared-policy SB3 VecEnv over the batched core
# --------------------------------------------------------------------------------------------
_VEC_CLASS: type | None = None


def _vec_env_class() -> type:
    """Build (once) the VecEnv subclass; SB3 is imported here, not at module import."""
    global _VEC_CLASS
    if _VEC_CLASS is not None:
        return _VEC_CLASS
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv

    class FormationVecEnv(VecEnv):
        """Parameter-sharing SB3 VecEnv: every learning agent of every world is one row.

        Args:
            scenario: packaged name, YAML path, mapping or ScenarioConfig.
            num_worlds: B, worlds stepped together in one batched array call.
            learning_agents: ``"followers"`` (default), ``"all"``, one agent id or a list of ids.
            policies: scripted non-learning followers' policy name, or mapping agent -> name.
            leader_policy: the leader's policy name when the leader does not learn.
            policy_params: keyword arguments per agent id or policy name.
            scripted: ``"auto"``, ``"vectorised"`` or ``"per_world"`` (see :class:`ScriptedAgents`).
            seed: seed of the first reset (``VecEnv.seed`` / SB3's ``seed=`` set it too).
            **overrides: validated scenario overrides.

        Rows are world-major: row ``b * n_learning + k`` is learning agent ``k`` of world ``b``
        (:attr:`row_agents`). Rewards are float32 copies of the batched env's (B, N) rewards.
        A world that ends resets at once; its rows report ``done`` with infos holding
        ``terminal_observation``, ``TimeLimit.truncated`` (time limit or end of trajectory, not a
        collision or goal termination), ``episode`` = {"r": the agent's return, "l": steps,
        "t": wall time}, ``metrics`` (the world's episode summary, shared by its rows; read only)
        and ``is_success``.
        """

        def __init__(
            self,
            scenario: ScenarioLike = "recker2020_lissajous6",
            num_worlds: int = 8,
            learning_agents: str | Sequence[str] = "followers",
            policies: str | Mapping[str, str] | None = None,
            leader_policy: str | None = None,
            policy_params: Mapping[str, Mapping[str, Any]] | None = None,
            scripted: str = "auto",
            seed: int | None = None,
            **overrides: Any,
        ) -> None:
            from formation_env.vector import BatchedFormationEnv

            self.benv = BatchedFormationEnv(scenario, num_worlds=num_worlds, auto_reset=True, **overrides)
            self.params = self.benv.params
            agents = list(self.params.agents)
            self.learning_agents = resolve_learning_agents(agents, learning_agents)
            self.learn_index = np.array([agents.index(a) for a in self.learning_agents], dtype=np.int64)
            scripted_names = [a for a in agents if a not in self.learning_agents]
            specs = scripted_policy_names(self.params.config, agents, scripted_names, policies, leader_policy)
            self.scripted = ScriptedAgents(self.params, specs, policy_params, scripted, num_worlds)
            self.num_worlds = num_worlds
            self.n_learning = len(self.learning_agents)
            self.row_agents = [a for _ in range(num_worlds) for a in self.learning_agents]
            self.render_mode = None
            self._has_goal = self.params.config.task.goal is not None
            obs_space = spaces.Box(self.benv.layout.low, self.benv.layout.high, dtype=np.float32)
            act_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
            super().__init__(num_worlds * self.n_learning, obs_space, act_space)
            self._pending_seed = seed
            self._actions: np.ndarray | None = None
            self._policy_rng = np.random.default_rng()
            self._started = False
            self._t_start = np.zeros(num_worlds)
            self.last_reward_terms: dict[str, np.ndarray] | None = None

        # -- VecEnv API ---------------------------------------------------------------------
        def seed(self, seed: int | None = None) -> list[int | None]:
            """Seed the next reset (one seed for the whole batch; rows are not seeded separately)."""
            self._pending_seed = seed
            return [seed] * self.num_envs

        def reset(self) -> np.ndarray:
            seed = self._pending_seed
            self._pending_seed = None
            if seed is not None:
                self._policy_rng = np.random.default_rng([int(seed), 1])
            obs = self.benv.reset(seed=seed)
            self.scripted.reset(self.benv.state, np.arange(self.num_worlds), self._policy_rng)
            self._started = True
            self._t_start[:] = time.perf_counter()
            self.reset_infos = [{} for _ in range(self.num_envs)]
            return self._rows(obs)

        def step_async(self, actions: np.ndarray) -> None:
            self._actions = np.asarray(actions)

        def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict]]:
            if not self._started or self._actions is None:
                raise ResetNeededError("reset() the FormationVecEnv before stepping it")
            state = self.benv.state
            full = np.zeros((self.num_worlds, self.params.n_robots, 2))
            full[:, self.learn_index] = as_real_array(self._actions, "actions").reshape(
                self.num_worlds, self.n_learning, 2
            )
            if self.scripted.agents:
                full[:, self.scripted.index] = self.scripted.act(state)
            self._actions = None
            obs, reward, terminated, truncated, info = self.benv.step(full)
            self.last_reward_terms = info["reward_terms"]
            done_worlds = info["done_worlds"]
            if self.scripted.uses_loop:
                live = np.setdiff1d(np.arange(self.num_worlds), done_worlds)
                requests = self.scripted.formation_requests(live)
                for b, change in requests:
                    self.benv.state = apply_formation_change(self.params, self.benv.state, change, world=b)
                if requests:
                    obs = self.benv.observe()
                self.scripted.reset(self.benv.state, done_worlds, self._policy_rng)
            dones = np.repeat(terminated | truncated, self.n_learning)
            rewards = reward[:, self.learn_index].reshape(-1).astype(np.float32)
            infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
            now = time.perf_counter()
            for summary, b in zip(info["episode_metrics"], done_worlds):
                success = episode_success(summary, self._has_goal)
                time_limit = bool(truncated[b] and not terminated[b])
                elapsed = round(float(now - self._t_start[b]), 6)
                for k, a in enumerate(self.learning_agents):
                    infos[b * self.n_learning + k] = {
                        "terminal_observation": info["final_observation"][b, self.learn_index[k]].copy(),
                        "TimeLimit.truncated": time_limit,
                        "episode": {
                            "r": float(summary["returns"][a]),
                            "l": int(summary["steps"]),
                            "t": elapsed,
                        },
                        "metrics": summary,
                        "is_success": success,
                    }
                self._t_start[b] = now
            return self._rows(obs), rewards, dones, infos

        def close(self) -> None:
            pass

        def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
            return [getattr(self, attr_name)] * len(self._indices(indices))

        def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
            setattr(self, attr_name, value)

        def env_method(
            self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any
        ) -> list:
            result = getattr(self, method_name)(*method_args, **method_kwargs)
            return [result] * len(self._indices(indices))

        def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
            return [False] * len(self._indices(indices))

        def get_images(self) -> list[None]:
            return [None] * self.num_envs

        # -- helpers -------------------------------------------------------------------------
        def _indices(self, indices: Any) -> list[int]:
            if indices is None:
                return list(range(self.num_envs))
            if isinstance(indices, (int, np.integer)):
                return [int(indices)]
            return list(indices)

        def _rows(self, obs: np.ndarray) -> np.ndarray:
            return obs[:, self.learn_index].reshape(self.num_envs, -1)

        def describe(self) -> dict[str, Any]:
            """Who learns and how the scripted agents are driven."""
            return {
                "num_worlds": self.num_worlds,
                "num_envs": self.num_envs,
                "learning_agents": list(self.learning_agents),
                "scripted": self.scripted.describe(),
            }

    FormationVecEnv.__module__ = __name__
    FormationVecEnv.__qualname__ = "FormationVecEnv"
    _VEC_CLASS = FormationVecEnv
    return FormationVecEnv


_CONCAT_CLASS: type | None = None


def _concat_vec_env_class() -> type:
    """Build (once) the concatenating VecEnv class (SB3 imported here)."""
    global _CONCAT_CLASS
    if _CONCAT_CLASS is not None:
        return _CONCAT_CLASS
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv

    class ConcatVecEnv(VecEnv):
        """Several SB3 VecEnvs with equal spaces side by side, stepped in turn in this process.

        Used to train one shared policy on several scenario variants at once (each a
        :class:`FormationVecEnv`). ``seed(s)`` seeds part ``k`` with ``s + 1000 * k``.
        """

        def __init__(self, parts: Sequence[Any]) -> None:
            if not parts:
                raise ConfigError("ConcatVecEnv needs at least one VecEnv")
            first = parts[0]
            for k, p in enumerate(parts):
                if p.observation_space != first.observation_space or p.action_space != first.action_space:
                    raise ConfigError(
                        f"ConcatVecEnv part {k} has spaces {p.observation_space}, {p.action_space}; "
                        f"part 0 has {first.observation_space}, {first.action_space} "
                        "(use the same observation options)"
                    )
            self.parts = list(parts)
            self.render_mode = None
            self._bounds = np.cumsum([0] + [p.num_envs for p in self.parts])
            super().__init__(int(self._bounds[-1]), first.observation_space, first.action_space)

        def seed(self, seed: int | None = None) -> list[int | None]:
            out: list[int | None] = []
            for k, p in enumerate(self.parts):
                out += list(p.seed(None if seed is None else seed + 1000 * k))
            return out

        def reset(self) -> np.ndarray:
            obs = [p.reset() for p in self.parts]
            self.reset_infos = [i for p in self.parts for i in p.reset_infos]
            return np.concatenate(obs, 0)

        def step_async(self, actions: np.ndarray) -> None:
            for k, p in enumerate(self.parts):
                p.step_async(actions[self._bounds[k] : self._bounds[k + 1]])

        def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict]]:
            results = [p.step_wait() for p in self.parts]
            obs = np.concatenate([r[0] for r in results], 0)
            rewards = np.concatenate([r[1] for r in results], 0)
            dones = np.concatenate([r[2] for r in results], 0)
            infos = [i for r in results for i in r[3]]
            return obs, rewards, dones, infos

        def close(self) -> None:
            for p in self.parts:
                p.close()

        def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
            n = self.num_envs if indices is None else len(np.atleast_1d(indices))
            return [getattr(self, attr_name)] * n

        def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
            setattr(self, attr_name, value)

        def env_method(
            self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any
        ) -> list:
            return [getattr(p, method_name)(*method_args, **method_kwargs) for p in self.parts]

        def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
            n = self.num_envs if indices is None else len(np.atleast_1d(indices))
            return [False] * n

        def get_images(self) -> list[None]:
            return [None] * self.num_envs

    ConcatVecEnv.__module__ = __name__
    ConcatVecEnv.__qualname__ = "ConcatVecEnv"
    _CONCAT_CLASS = ConcatVecEnv
    return ConcatVecEnv


def supersuit_vec_env(
    scenario: ScenarioLike = "recker2020_lissajous6", num_copies: int = 1, **overrides: Any
) -> Any:
    """The standard PettingZoo route: SuperSuit ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1``.

    Every agent of :func:`formation_env.parallel_env` (leader included) is one row of the SB3
    VecEnv; ``num_copies`` copies of the env are concatenated in this process (``num_cpus=0``).

    SuperSuit 3.11's SB3 wrapper has three gaps with SB3 2.x, patched in the returned object
    (a subclass of SuperSuit's ``SB3VecEnvWrapper``; nothing else changes):
    ``seed(s)`` is missing (SB3 calls it for ``PPO(..., seed=s)``; here it seeds the next reset,
    copy ``i`` with ``s + i`` as SuperSuit's own ``reset(seed)`` does), ``get_attr("render_mode")``
    fails (so every SB3 wrapper warns), and infos lack ``TimeLimit.truncated`` (so SB3 treats a
    time-limit end as a terminal state and does not bootstrap it).

    The same chain built by hand (``ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(env),
    n, base_class="stable_baselines3")``) also trains, but only without ``seed=`` on the model.
    """
    import supersuit as ss

    from formation_env import parallel_env

    vec = ss.pettingzoo_env_to_vec_env_v1(parallel_env(scenario, **overrides))
    inner = ss.concat_vec_envs_v1(vec, num_copies, num_cpus=0, base_class="stable_baselines3")
    return _supersuit_fix_class()(inner.venv)


_SS_CLASS: type | None = None


def _supersuit_fix_class() -> type:
    global _SS_CLASS
    if _SS_CLASS is not None:
        return _SS_CLASS
    from supersuit.vector.sb3_vector_wrapper import SB3VecEnvWrapper

    class SuperSuitSB3VecEnv(SB3VecEnvWrapper):
        """SuperSuit's SB3 wrapper with ``seed``, ``get_attr`` and ``TimeLimit.truncated`` (see above)."""

        _pending_seed: int | None = None

        def seed(self, seed: int | None = None) -> list[int | None]:
            self._pending_seed = seed
            return [None if seed is None else seed + i for i in range(self.num_envs)]

        def reset(self, seed: int | None = None, options: dict | None = None) -> np.ndarray:
            seed = self._pending_seed if seed is None else seed
            self._pending_seed = None
            observations, self.reset_infos = self.venv.reset(seed=seed, options=options)
            return observations

        def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict]]:
            observations, rewards, terminations, truncations, infos = self.venv.step_wait()
            terminations = np.asarray(terminations, dtype=bool)
            truncations = np.asarray(truncations, dtype=bool)
            dones = terminations | truncations
            for k in np.flatnonzero(dones):
                infos[k]["TimeLimit.truncated"] = bool(truncations[k] and not terminations[k])
            return observations, rewards, dones, infos

        def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
            n = self.num_envs if indices is None else len(np.atleast_1d(indices))
            return [getattr(self.venv, attr_name)] * n

    SuperSuitSB3VecEnv.__module__ = __name__
    _SS_CLASS = SuperSuitSB3VecEnv
    return SuperSuitSB3VecEnv


# --------------------------------------------------------------------------------------------
# a parameter-free geometric feature layer for policies (torch, optional)
# --------------------------------------------------------------------------------------------
_FEAT_CLASS: type | None = None
N_FORMATION_FEATURES = 10


def formation_policy_kwargs(
    scenario: ScenarioLike, error_scale: float = 0.05, **overrides: Any
) -> dict[str, Any]:
    """SB3 ``policy_kwargs`` entries that put :class:`FormationFeaturesExtractor` in front of the MLP.

    The observation layout of ``scenario`` (with ``overrides``) must include the leader block
    (``observation.include_leader_broadcast``); the slices and scales are read from it.
    """
    from formation_env.observations import observation_layout
    from formation_env.world import compile_world

    params = compile_world(load_scenario(scenario, **overrides))
    layout = observation_layout(params)
    if "leader" not in layout.slices:
        raise ConfigError(
            "formation features need observation.include_leader_broadcast: true (the leader block)"
        )
    lead = int(params.formation.leader[1]) if params.n_robots > 1 else 0
    lead = max(lead, 0)
    sl = layout.slices
    return {
        "features_extractor_class": _features_class(),
        "features_extractor_kwargs": {
            "reference_start": sl["reference"].start,
            "leader_start": sl["leader"].start,
            "position_scale": float(layout.position_scale),
            "v_scale": float(params.v_max[lead]),
            "omega_scale": float(params.omega_max[lead]),
            "error_scale": float(error_scale),
        },
    }


def _features_class() -> type:
    """Build (once) the SB3 features extractor (torch imported here)."""
    global _FEAT_CLASS
    if _FEAT_CLASS is not None:
        return _FEAT_CLASS
    import torch
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    class FormationFeaturesExtractor(BaseFeaturesExtractor):
        """The observation plus 10 formation features computed from it (no parameters, no new information).

        From the leader block (leader position in the own frame, relative heading, leader v and
        omega) and the reference block (offset in the leader frame) of the same observation it
        computes the own-frame target error e = leader_rel + R(dtheta) offset [m] and the target's
        feed-forward velocity u = R(dtheta) (v_l - omega_l b, omega_l a) [m/s] (Recker Eq. 9-14)
        and appends, each multiplied by the leader-block flag:
        ``tanh(e / error_scale)`` (2, fine), ``tanh(e / (10 error_scale))`` (2, coarse),
        ``u / speed_scale`` (2), the direction of u (2), ``|u| / speed_scale`` (1) and
        ``omega_l / omega_feature_scale`` (1). The Cartesian law is nearly linear in these; from the
        raw observation it needs products of inputs, which a small MLP learns poorly (docs/rl.md).

        Args:
            observation_space: the env's Box.
            reference_start, leader_start: start indices of the ``reference`` and ``leader`` blocks.
            position_scale: L [m] of the observation layout.
            v_scale, omega_scale: the leader's v_max [m/s] and omega_max [rad/s] (leader-block units).
            error_scale: error [m] mapped to tanh(1) by the fine error features (default 0.05 m).
            speed_scale: speed [m/s] mapped to 1 (default 0.3 m/s).
            omega_feature_scale: leader rate [rad/s] mapped to 1 (default 0.3 rad/s).
        """

        def __init__(
            self,
            observation_space: spaces.Box,
            reference_start: int,
            leader_start: int,
            position_scale: float,
            v_scale: float,
            omega_scale: float,
            error_scale: float = 0.05,
            speed_scale: float = 0.3,
            omega_feature_scale: float = 0.3,
        ) -> None:
            super().__init__(observation_space, int(observation_space.shape[0]) + N_FORMATION_FEATURES)
            self.ref0, self.lead0 = int(reference_start), int(leader_start)
            self.L, self.v_scale, self.w_scale = float(position_scale), float(v_scale), float(omega_scale)
            self.error_scale, self.speed_scale = float(error_scale), float(speed_scale)
            self.omega_feature_scale = float(omega_feature_scale)

        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            r, q, L = self.ref0, self.lead0, self.L
            ox, oy = obs[:, r] * L, obs[:, r + 1] * L
            dx, dy = obs[:, q] * L, obs[:, q + 1] * L
            c, s = obs[:, q + 2], obs[:, q + 3]
            vl, wl, flag = obs[:, q + 4] * self.v_scale, obs[:, q + 5] * self.w_scale, obs[:, q + 6]
            xe, ye = dx + c * ox - s * oy, dy + s * ox + c * oy
            ux, uy = vl - wl * oy, wl * ox
            fx, fy = c * ux - s * uy, s * ux + c * uy
            sp = torch.sqrt(fx * fx + fy * fy + 1e-8)
            es, vs = self.error_scale, self.speed_scale
            feats = torch.stack(
                [
                    torch.tanh(xe / es),
                    torch.tanh(ye / es),
                    torch.tanh(xe / (10.0 * es)),
                    torch.tanh(ye / (10.0 * es)),
                    fx / vs,
                    fy / vs,
                    fx / sp,
                    fy / sp,
                    sp / vs,
                    wl / self.omega_feature_scale,
                ],
                -1,
            )
            return torch.cat([obs, feats * flag[:, None]], -1)

    FormationFeaturesExtractor.__module__ = __name__
    FormationFeaturesExtractor.__qualname__ = "FormationFeaturesExtractor"
    _FEAT_CLASS = FormationFeaturesExtractor
    return FormationFeaturesExtractor


def __getattr__(name: str) -> Any:
    if name == "FormationVecEnv":
        return _vec_env_class()
    if name == "ConcatVecEnv":
        return _concat_vec_env_class()
    if name == "FormationFeaturesExtractor":
        return _features_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
