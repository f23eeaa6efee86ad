"""Run one scripted episode and log it: :func:`run_episode` and :class:`EpisodeLog`."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from formation_env.config import ScenarioConfig, load_scenario
from formation_env.errors import ConfigError
from formation_env.formation_change import change_events
from formation_env.policies import Policy, make
from formation_env.policies.batched import BatchedReckerLaws, is_batchable
from formation_env.policies.navigator.batched_leader import BatchedLeaderNavigator, split_batchable
from formation_env.types import FormationChange, SensorPacket

if TYPE_CHECKING:
    from formation_env.world import WorldParams

PolicySpec = Any  # a registered policy name, a Policy, or a ModelPolicy


@dataclass
class EpisodeLog:
    """Arrays over one episode. States have T + 1 rows (row 0 = after reset); per-step data T rows.

    Attributes:
        agents: agent ids (index = robot index). dt: control period [s].
        time: (T+1,) [s]. true_pose, est_pose: (T+1, N, 3) [m, m, rad].
        sonar_ranges: (T+1, N, S) [m]; sonar_fired: (T+1, N, S) bool.
        leader_index: (T+1, N) (-1 = formation leader); reference_offset: (T+1, N, 2) [m];
        shape_code: (T+1, N). pair_error: (T+1, N, N) Delta l_ij [m].
        actions: (T, N, 2) normalised; commands: (T, N, 2) executed (v [m/s], omega [rad/s]).
        rewards: (T, N). status: T dicts agent -> policy status. events: (time [s], agent, text).
    """

    agents: tuple[str, ...]
    dt: float
    time: np.ndarray
    true_pose: np.ndarray
    est_pose: np.ndarray
    sonar_ranges: np.ndarray
    sonar_fired: np.ndarray
    leader_index: np.ndarray
    reference_offset: np.ndarray
    shape_code: np.ndarray
    pair_error: np.ndarray
    actions: np.ndarray
    commands: np.ndarray
    rewards: np.ndarray
    status: list[dict[str, dict[str, Any]]] = field(default_factory=list)
    events: list[tuple[float, str, str]] = field(default_factory=list)

    def to_records(self) -> list[dict[str, Any]]:
        """Tidy rows: one per (step, agent) with time, poses, command, sonar and policy status."""
        rows = []
        for k in range(len(self.time)):
            for i, agent in enumerate(self.agents):
                row: dict[str, Any] = {
                    "step": k,
                    "time": float(self.time[k]),
                    "agent": agent,
                    "x": float(self.true_pose[k, i, 0]),
                    "y": float(self.true_pose[k, i, 1]),
                    "theta": float(self.true_pose[k, i, 2]),
                    "x_est": float(self.est_pose[k, i, 0]),
                    "y_est": float(self.est_pose[k, i, 1]),
                    "theta_est": float(self.est_pose[k, i, 2]),
                    "leader": int(self.leader_index[k, i]),
                    "shape_code": int(self.shape_code[k, i]),
                }
                if k > 0:
                    row.update(
                        v=float(self.commands[k - 1, i, 0]),
                        omega=float(self.commands[k - 1, i, 1]),
                        reward=float(self.rewards[k - 1, i]),
                    )
                    for key, value in self.status[k - 1].get(agent, {}).items():
                        if isinstance(value, (int, float, str, bool, np.integer, np.floating)):
                            row[f"status_{key}"] = value.item() if hasattr(value, "item") else value
                for s, r in enumerate(self.sonar_ranges[k, i]):
                    row[f"sonar_{s}"] = float(r)
                rows.append(row)
        return rows


@dataclass
class EpisodeResult:
    """What :func:`run_episode` returns: the episode summary, the log and optional frames."""

    metrics: dict[str, Any]
    log: EpisodeLog
    frames: list[np.ndarray] | None = None


class ModelPolicy:
    """Adapter that lets a learned model act in :func:`run_episode` from flat observations.

    ``model`` is anything with ``predict(observations, deterministic=...) -> (actions, state)``
    (a Stable-Baselines3 model, for instance); it acts from the env's observation vectors, batched
    over every agent it drives. No RL library is imported here.
    """

    def __init__(self, model: Any, deterministic: bool = True, name: str = "model") -> None:
        self.model = model
        self.deterministic = deterministic
        self.name = name

    def act_observations(self, observations: np.ndarray) -> np.ndarray:
        """(K, D) observations -> (K, 2) normalised actions."""
        actions, _ = self.model.predict(observations, deterministic=self.deterministic)
        return np.asarray(actions, dtype=np.float32).reshape(len(observations), 2)

    def reset(self, packet: SensorPacket, rng: np.random.Generator) -> None:
        """Learned models keep no episode state here."""

    def act(self, packet: SensorPacket) -> np.ndarray:
        raise TypeError("ModelPolicy acts from observations; use act_observations")

    def status(self) -> dict[str, Any]:
        return {"mode": "model"}

    def formation_request(self) -> FormationChange | None:
        return None


def scripted_policy_names(
    cfg: ScenarioConfig,
    agents: Sequence[str],
    scripted: Sequence[str],
    policies: PolicySpec | Mapping[str, PolicySpec] | None,
    leader_policy: PolicySpec | None,
) -> dict[str, PolicySpec]:
    """The policy of every scripted agent.

    ``policies`` is one name/Policy for every scripted follower or a mapping agent -> name/Policy
    (it may name ``leader_0``); ``leader_policy`` overrides the leader's. Defaults come from the
    scenario's ``task.leader_policy`` / ``task.follower_policy``.
    """
    chosen: dict[str, PolicySpec] = {}
    if isinstance(policies, Mapping):
        unknown = sorted(set(policies) - set(agents))
        if unknown:
            raise ConfigError(f"policies name unknown agent(s) {unknown}; agents: {list(agents)}")
        chosen.update(policies)
        follower_default: PolicySpec = cfg.task.follower_policy
    else:
        follower_default = policies if policies is not None else cfg.task.follower_policy
    out: dict[str, PolicySpec] = {}
    for a in scripted:
        if a == agents[0]:
            spec = leader_policy if leader_policy is not None else chosen.get(a, cfg.task.leader_policy)
        else:
            spec = chosen.get(a, follower_default)
        out[a] = spec
    return out


def formation_of(params: WorldParams) -> tuple[np.ndarray, float, float]:
    """The scenario's initial formation as a leader is configured with it.

    Returns:
        slots (K, 2): the followers' nominal positions in the formation leader's frame [m] (leader
        chains composed); the followers' smallest speed limit [m/s] and acceleration limit [m/s^2]
        (inf where acceleration limits are off). Without followers: (0, 2) and the leader's limits.
    """
    from formation_env.formation import formation_positions

    f = params.formation
    slots = formation_positions(f.leader[None], np.asarray(f.offset, dtype=np.float64)[None])[0, 1:]
    team = slice(1, None) if params.n_robots > 1 else slice(0, 1)
    return slots, float(np.min(params.v_max[team])), float(np.min(params.accel_max[team]))


def build_policy(
    spec: PolicySpec,
    agent: str,
    policy_params: Mapping[str, Mapping[str, Any]],
    params: WorldParams | None = None,
) -> Policy:
    """Build ``agent``'s policy: a registered name (kwargs by agent id, else by name) or an instance.

    With ``params`` (the compiled scenario), a policy that has a ``set_formation(slots, v_max,
    accel_max)`` hook (the formation-aware ``goal-seeker``) gets the scenario's formation
    (:func:`formation_of`): static configuration, not a measurement.
    """
    if isinstance(spec, str):
        policy = make(spec, **dict(policy_params.get(agent, policy_params.get(spec, {}))))
    elif isinstance(spec, (Policy, ModelPolicy)):
        policy = spec
    else:
        raise ConfigError(f"policy for {agent} must be a registered name or a Policy, got {type(spec).__name__}")
    if params is not None and hasattr(policy, "set_formation"):
        policy.set_formation(*formation_of(params))
    return policy


def run_episode(
    scenario: Any = "fujimori2018_large_obstacle",
    policies: str | Policy | Mapping[str, str | Policy] | None = None,
    *,
    leader_policy: str | Policy | None = None,
    seed: int = 0,
    policy_params: Mapping[str, Mapping[str, Any]] | None = None,
    record_frames: bool = False,
    frame_every: int = 1,
    on_step: Callable[[int], None] | None = None,
    batched: bool = True,
    **overrides: Any,
) -> EpisodeResult:
    """Run one episode with scripted policies and return its metrics and per-step log.

    Args:
        scenario: packaged name, YAML path, mapping or ScenarioConfig.
        policies: one name/Policy for every follower, or a mapping agent -> name/Policy (may also
            name ``leader_0``); ``None`` uses the scenario's ``task.follower_policy``. A
            :class:`ModelPolicy` (a learned model) acts from the agents' observation vectors.
        leader_policy: the leader's policy; ``None`` uses ``task.leader_policy``.
        seed: the env seed (every random draw, the policies' generators included, follows it).
        policy_params: keyword arguments per agent id or per policy name.
        record_frames: collect rgb frames every ``frame_every`` steps.
        on_step: called with the number of steps taken after each step (progress bars).
        batched: run the ``cartesian``, ``l-psi`` and ``trajectory-leader`` robots through the compiled laws
            (:class:`~formation_env.policies.batched.BatchedReckerLaws`, B = 1) and a ``navigator-leader`` on
            its default path through the compiled leader
            (:class:`~formation_env.policies.navigator.batched_leader.BatchedLeaderNavigator`; with an
            off-by-default leader switch on it stays per world); the same commands and status as the
            per-world policies, tested. ``False`` steps the per-world policy objects (the readable reference).
        **overrides: validated scenario overrides (``max_cycles``, ``pose_source``, ...).

    Returns:
        :class:`EpisodeResult` with ``metrics`` (the episode summary plus per-agent ``returns``),
        ``log`` (:class:`EpisodeLog`) and ``frames``.
    """
    from formation_env.pettingzoo_env import FormationParallelEnv

    cfg = load_scenario(scenario, **overrides)
    env = FormationParallelEnv(cfg, render_mode="rgb_array" if record_frames else None)
    params = dict(policy_params or {})
    agents = env.possible_agents
    chosen = scripted_policy_names(cfg, agents, agents, policies, leader_policy)
    controllers = {a: build_policy(chosen[a], a, params, env.params) for a in agents}

    obs, infos = env.reset(seed=seed)
    packets = env.packets()
    policy_rng = np.random.default_rng([seed, 1])
    for a in agents:
        controllers[a].reset(packets[a], np.random.default_rng(policy_rng.integers(2**63)))
        if hasattr(controllers[a], "set_team"):  # Form Change picks new leaders among the episode's agents
            controllers[a].set_team(tuple(agents))
    w = env.world
    rec = {
        k: []
        for k in (
            "time",
            "true_pose",
            "est_pose",
            "sonar_ranges",
            "sonar_fired",
            "leader_index",
            "reference_offset",
            "shape_code",
            "pair_error",
        )
    }

    def snapshot() -> None:
        w = env.world
        rec["time"].append(float(w.step[0] * env.params.dt))
        rec["true_pose"].append(w.pose[0].copy())
        rec["est_pose"].append(w.estimator.estimate[0].copy())
        rec["sonar_ranges"].append(w.sonar_ranges[0].copy())
        rec["sonar_fired"].append(w.sonar_fired[0].copy())
        rec["leader_index"].append(w.leader[0].copy())
        rec["reference_offset"].append(w.offset[0].copy())
        rec["shape_code"].append(w.shape_code[0].copy())
        rec["pair_error"].append(w.pair_error[0].copy())

    snapshot()
    actions_log, commands_log, rewards_log, status_log, events = [], [], [], [], []
    frames = [env.render()] if record_frames else None
    models: dict[int, tuple[ModelPolicy, list[str]]] = {}
    for a in agents:
        if isinstance(controllers[a], ModelPolicy):
            models.setdefault(id(controllers[a]), (controllers[a], []))[1].append(a)
    shared = {id(c) for c in controllers.values() if sum(d is c for d in controllers.values()) > 1}
    fast = {i: controllers[a] for i, a in enumerate(agents)
            if batched and is_batchable(controllers[a]) and id(controllers[a]) not in shared}
    recker = BatchedReckerLaws(env.params, fast, 1) if fast else None
    leading = split_batchable(controllers, agents) if batched else {}
    navlead = BatchedLeaderNavigator(env.params, leading, 1) if leading else None
    fast_agents = (recker.agents if recker is not None else []) + (navlead.agents if navlead is not None else [])
    scripted = [a for a in agents if not isinstance(controllers[a], ModelPolicy) and a not in fast_agents]
    polled = [a for a in agents if a not in fast_agents]  # the batched laws never request a Form Change
    fast_status: dict[str, dict[str, Any]] = {}
    while env.agents:
        actions = {a: controllers[a].act(packets[a]) for a in scripted}
        if recker is not None:
            actions.update(zip(recker.agents, recker.act(env.world)[0]))
            fast_status = recker.status(0)
        if navlead is not None:
            actions.update(zip(navlead.agents, navlead.act(env.world)[0]))
            fast_status = {**fast_status, **navlead.status(0)}
        for model, driven in models.values():
            acts = model.act_observations(np.stack([obs[a] for a in driven]))
            actions.update(zip(driven, acts))
        status_log.append({a: fast_status[a] if a in fast_agents else controllers[a].status() for a in agents})
        obs, rew, term, trunc, infos = env.step(actions)
        packets = env.packets()
        w = env.world
        actions_log.append(np.array([actions[a] for a in agents], dtype=np.float64))
        if on_step is not None:
            on_step(len(actions_log))
        commands_log.append(w.command[0].copy())
        rewards_log.append(np.array([rew[a] for a in agents]))
        if w.new_collisions[0].any():
            n = len(agents)
            contact = w.contact[0]
            for i in np.flatnonzero(w.new_collisions[0]):
                others = [agents[j] for j in range(n) if contact[i, j]] + (["an obstacle"] if contact[i, n] else [])
                events.append((float(w.step[0] * env.params.dt), agents[i], "collision with " + ", ".join(others)))
        if env.agents:
            requests = [c for c in (controllers[a].formation_request() for a in polled) if c is not None]
            if requests:  # a conflicting request is refused, not fatal (formation_change)
                granted, refused = env.request_formation(requests)
                events.extend(change_events(float(w.step[0] * env.params.dt), granted, refused))
                packets = env.packets()  # packets and observations must show the new leader/reference
                obs = env.observe()
        snapshot()
        if record_frames and (len(actions_log) % frame_every == 0 or not env.agents):
            frames.append(env.render())
    env.close()
    log = EpisodeLog(
        agents=tuple(agents),
        dt=env.params.dt,
        **{k: np.asarray(v) for k, v in rec.items()},
        actions=np.asarray(actions_log).reshape(-1, len(agents), 2),
        commands=np.asarray(commands_log).reshape(-1, len(agents), 2),
        rewards=np.asarray(rewards_log).reshape(-1, len(agents)),
        status=status_log,
        events=events,
    )
    final = env.episode_metrics()
    summary = dict(final[agents[0]])
    summary.pop("return", None)
    summary.pop("return_metric", None)
    summary["returns"] = {a: float(final[a]["return"]) for a in agents}
    summary["policies"] = {a: getattr(controllers[a], "name", type(controllers[a]).__name__) for a in agents}
    summary["seed"] = seed
    summary["scenario"] = cfg.name
    return EpisodeResult(metrics=summary, log=log, frames=frames)
