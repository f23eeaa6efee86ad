"""Many seeds of one scripted episode as one batched core run: :func:`run_episodes`.

``run_episodes(scenario, policies, seeds)`` returns, for every seed, the
:class:`~formation_env.episode.EpisodeResult` that ``run_episode(scenario, policies, seed=seed)``
returns, but steps the B = len(seeds) worlds together through one
:func:`formation_env.world.step_world` per control step and the Recker laws (``cartesian``,
``l-psi``, ``trajectory-leader``) through one compiled kernel call
(:class:`~formation_env.policies.batched.BatchedReckerLaws`), and a ``navigator-leader`` on its default
path through another (:class:`~formation_env.policies.navigator.batched_leader.BatchedLeaderNavigator`).
Other scripted policies run per world from their sensor packets, as in ``run_episode``.

Exactness. A per-seed episode draws every random number from ``default_rng(seed)``. Here world b
gets its own ``default_rng(seeds[b])``: it is reset alone (``reset_world(params, rng_b, 1)``) and
every draw of a step (sonar noise, odometry slip, EKF noise: all of shape (B, ...)) is split by
:class:`WorldGenerators` into one draw of shape (1, ...) per world from that world's generator, in
the order the core makes them. So each world sees exactly its per-seed stream, and the worlds'
metrics, logs and returns equal the per-seed ``run_episode`` (tested). A world that has ended keeps
being stepped (its results are frozen at its end) until the last one ends.

Memory: ``log_fields`` picks the per-step arrays to keep (all by default; ``("pair_error",)`` is what
a bench record needs); the others are empty arrays. Units: m, rad, s.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Collection, Mapping, Sequence
from typing import Any

import numpy as np

from formation_env import metrics, rewards
from formation_env.config import load_scenario
from formation_env.episode import (
    EpisodeLog,
    EpisodeResult,
    PolicySpec,
    build_policy,
    scripted_policy_names,
)
from formation_env.errors import ConfigError
from formation_env.formation_change import change_events, request_formation_changes
from formation_env.observations import build_packets
from formation_env.policies.batched import BatchedReckerLaws, is_batchable
from formation_env.policies.navigator.batched_leader import BatchedLeaderNavigator, split_batchable
from formation_env.validation import validate_seed
from formation_env.world import WorldState, compile_world, reset_world, step_world

LOG_FIELDS = ("time", "true_pose", "est_pose", "sonar_ranges", "sonar_fired", "leader_index", "reference_offset",
              "shape_code", "pair_error", "actions", "commands", "rewards")
"""Per-step arrays of :class:`~formation_env.episode.EpisodeLog` that :func:`run_episodes` can keep."""


class WorldGenerators:
    """B generators seen by the core as one ``np.random.Generator`` over (B, ...) draws.

    A draw of shape (B, ...) is made as B draws of shape (1, ...), world b from generator b, so each
    world's numbers are those of a one-world run on its own generator. Only the methods the core's
    step uses exist here; a draw whose leading dimension is not B is refused.
    """

    def __init__(self, generators: Sequence[np.random.Generator]) -> None:
        self.generators = list(generators)
        self._bound: dict[str, list[Callable[..., Any]]] = {}

    def _methods(self, method: str, size: Any) -> tuple[list[Callable[..., Any]], tuple[int, ...]]:
        shape = tuple(size) if np.iterable(size) else (size,)
        if not shape or shape[0] != len(self.generators):
            raise ConfigError(f"WorldGenerators.{method}: size {size!r} must lead with the {len(self.generators)} "
                              "worlds")
        bound = self._bound.get(method)
        if bound is None:
            bound = self._bound[method] = [getattr(g, method) for g in self.generators]
        return bound, shape

    def _fill(self, method: str, size: Any) -> np.ndarray:
        """Draws written in place, world by world (``out=``: the same numbers as ``size=(1, ...)``)."""
        bound, shape = self._methods(method, size)
        out = np.empty(shape)
        for b, draw in enumerate(bound):
            draw(out=out[b])
        return out

    def _split(self, method: str, size: Any, *args: float) -> np.ndarray:
        bound, shape = self._methods(method, size)
        one = (1,) + shape[1:]
        return np.concatenate([draw(*args, size=one) for draw in bound])

    def standard_normal(self, size: Any) -> np.ndarray:
        """Standard normal draws of shape ``size`` = (B, ...)."""
        return self._fill("standard_normal", size)

    def random(self, size: Any) -> np.ndarray:
        """Uniform [0, 1) draws of shape ``size`` = (B, ...)."""
        return self._fill("random", size)

    def uniform(self, low: float = 0.0, high: float = 1.0, size: Any = None) -> np.ndarray:
        """Uniform [low, high) draws of shape ``size`` = (B, ...)."""
        return self._split("uniform", size, low, high)

    def normal(self, loc: float = 0.0, scale: float = 1.0, size: Any = None) -> np.ndarray:
        """Normal draws of shape ``size`` = (B, ...)."""
        return self._split("normal", size, loc, scale)


def stack_worlds(states: Sequence[WorldState]) -> WorldState:
    """One B-world state from B one-world states (every array concatenated along the world axis).

    Raises:
        ConfigError: the worlds' arrays differ in shape (e.g. different obstacle counts).
    """

    def cat(parts: Sequence[Any], where: str) -> Any:
        first = parts[0]
        if dataclasses.is_dataclass(first):
            return type(first)(**{f.name: cat([getattr(p, f.name) for p in parts], f"{where}.{f.name}")
                                  for f in dataclasses.fields(first) if f.init})
        try:
            return np.concatenate([np.asarray(p) for p in parts])
        except ValueError as exc:
            raise ConfigError(f"stack_worlds: {where} differs in shape between worlds ({exc})") from None

    return cat(list(states), "state")


def run_episodes(
    scenario: Any,
    policies: PolicySpec | Mapping[str, PolicySpec] | None,
    seeds: Sequence[int],
    *,
    leader_policy: PolicySpec | None = None,
    policy_params: Mapping[str, Mapping[str, Any]] | None = None,
    log_fields: Collection[str] | None = None,
    status: bool = False,
    on_step: Callable[[int], None] | None = None,
    batched: bool = True,
    **overrides: Any,
) -> list[EpisodeResult]:
    """Run ``run_episode(scenario, policies, seed=s, ...)`` for every ``s`` in ``seeds`` as one batch.

    Args:
        scenario, policies, leader_policy, policy_params, **overrides: as in
            :func:`formation_env.run_episode` (registered names only: policy objects are per world
            here, so a name is needed to build one per seed).
        seeds: B env seeds (>= 0); they may repeat.
        log_fields: the per-step log arrays to keep (:data:`LOG_FIELDS`; default all). The others
            are empty arrays.
        status: also log every robot's ``status()`` per step (``log.status``; default off, it is
            one dict per robot, world and step).
        on_step: called with the number of batch steps taken after each step.
        batched: as in ``run_episode``: the Recker laws and a default-path ``navigator-leader`` run through
            their compiled batched forms (one kernel call for all worlds); ``False`` steps every policy per
            world (the readable reference; the same results, tested).

    Returns:
        One :class:`~formation_env.episode.EpisodeResult` per seed (no frames), in ``seeds`` order.

    Raises:
        ConfigError: no seeds, a bad seed, a policy given as an object, an unknown log field.
    """
    seeds = [validate_seed(s) for s in seeds]
    if not seeds or any(s is None for s in seeds):
        raise ConfigError(f"run_episodes needs at least one integer seed, got {seeds!r}")
    keep = set(LOG_FIELDS if log_fields is None else log_fields)
    unknown = sorted(keep - set(LOG_FIELDS))
    if unknown:
        raise ConfigError(f"run_episodes log_fields: unknown {unknown}; known {list(LOG_FIELDS)}")
    cfg = load_scenario(scenario, **overrides)
    params = compile_world(cfg)
    agents = list(params.agents)
    chosen = scripted_policy_names(cfg, agents, agents, policies, leader_policy)
    for a, spec in chosen.items():
        if not isinstance(spec, str):
            raise ConfigError(f"run_episodes builds one policy per seed from registered names; {a} got "
                              f"{type(spec).__name__}")
    pp = dict(policy_params or {})
    n_worlds, n = len(seeds), len(agents)
    controllers = [{a: build_policy(chosen[a], a, pp, params) for a in agents} for _ in range(n_worlds)]
    fast = {i: controllers[0][a] for i, a in enumerate(agents) if batched and is_batchable(controllers[0][a])}
    laws = BatchedReckerLaws(params, fast, n_worlds) if fast else None
    leading = split_batchable(controllers[0], agents) if batched else {}
    navlead = BatchedLeaderNavigator(params, leading, n_worlds) if leading else None
    compiled = (laws.agents if laws is not None else []) + (navlead.agents if navlead is not None else [])
    looped = [a for a in agents if a not in compiled]
    looped_index = [agents.index(a) for a in looped]

    generators = [np.random.default_rng(s) for s in seeds]
    state = stack_worlds([reset_world(params, g, batch=1) for g in generators])
    draws = WorldGenerators(generators)
    for b, seed in enumerate(seeds):  # the policies' generators, exactly as run_episode draws them
        packets = build_packets(params, state, b)
        policy_rng = np.random.default_rng([seed, 1])
        for a in agents:
            controllers[b][a].reset(packets[a], np.random.default_rng(policy_rng.integers(2**63)))
            if hasattr(controllers[b][a], "set_team"):
                controllers[b][a].set_team(tuple(agents))

    dt = params.dt
    rec: dict[str, list[np.ndarray]] = {k: [] for k in LOG_FIELDS}

    def snapshot() -> None:
        w = state
        values = {"time": w.step * dt, "true_pose": w.pose, "est_pose": w.estimator.estimate,
                  "sonar_ranges": w.sonar_ranges, "sonar_fired": w.sonar_fired, "leader_index": w.leader,
                  "reference_offset": w.offset, "shape_code": w.shape_code, "pair_error": w.pair_error}
        for k, v in values.items():
            if k in keep:
                rec[k].append(np.array(v, copy=True))

    snapshot()
    returns = np.zeros((n_worlds, n))
    alive = np.ones(n_worlds, dtype=bool)
    steps = np.zeros(n_worlds, dtype=np.int64)
    summaries: list[dict[str, Any] | None] = [None] * n_worlds
    status_log: list[list[dict[str, dict[str, Any]]]] = [[] for _ in range(n_worlds)]
    events: list[list[tuple[float, str, str]]] = [[] for _ in range(n_worlds)]
    k = 0
    while alive.any():
        full = np.zeros((n_worlds, n, 2))
        live = np.flatnonzero(alive)
        if looped:
            for b in live:
                packets = build_packets(params, state, int(b))
                for a, i in zip(looped, looped_index):
                    full[b, i] = controllers[b][a].act(packets[a])
        if laws is not None:
            full[:, laws.robots] = laws.act(state)
        if navlead is not None:
            full[:, navlead.robots] = navlead.act(state)
        if status:
            for b in live:
                fast_status = laws.status(int(b)) if laws is not None else {}
                if navlead is not None:
                    fast_status = {**fast_status, **navlead.status(int(b))}
                status_log[b].append({a: fast_status[a] if a in fast_status else controllers[b][a].status()
                                      for a in agents})
        prev = state
        state = step_world(params, prev, full, draws)
        _, reward = rewards.compute_reward_array(params, prev, state)
        returns[live] += reward[live]
        k += 1
        steps[live] = k
        if "actions" in keep:
            rec["actions"].append(full.copy())
        if "commands" in keep:
            rec["commands"].append(state.command.copy())
        if "rewards" in keep:
            rec["rewards"].append(reward.copy())
        if state.new_collisions[live].any():
            for b in live:
                contact = state.contact[b]
                for i in np.flatnonzero(state.new_collisions[b]):
                    others = [agents[j] for j in range(n) if contact[i, j]] + (["an obstacle"] if contact[i, n] else [])
                    events[b].append((float(state.step[b] * dt), agents[i], "collision with " + ", ".join(others)))
        ended = live[(state.terminated[live] | state.truncated[live])]
        polled = np.setdiff1d(live, ended) if looped else ()
        for b in polled:
            requests = [c for c in (controllers[b][a].formation_request() for a in looped) if c is not None]
            if requests:  # a conflicting request is refused, not fatal (formation_change)
                state, granted, refused = request_formation_changes(params, state, requests, int(b))
                events[b].extend(change_events(float(state.step[b] * dt), granted, refused))
        for b in ended:
            summary = metrics.episode_summary(params, state, int(b))
            summary["returns"] = {a: float(returns[b, i]) for i, a in enumerate(agents)}
            summary["policies"] = {a: getattr(controllers[b][a], "name", type(controllers[b][a]).__name__)
                                   for a in agents}
            summary["seed"] = seeds[b]
            summary["scenario"] = cfg.name
            summaries[b] = summary
        alive[ended] = False
        snapshot()
        if on_step is not None:
            on_step(k)
    return [_result(rec, keep, b, int(steps[b]), agents, dt, summaries[b], status_log[b], events[b])
            for b in range(n_worlds)]


def _result(rec: Mapping[str, list[np.ndarray]], keep: Collection[str], b: int, t: int, agents: Sequence[str],
            dt: float, summary: dict[str, Any] | None, status_log: list, events: list) -> EpisodeResult:
    """World ``b``'s episode of ``t`` steps as an :class:`EpisodeResult`."""
    arrays: dict[str, np.ndarray] = {}
    n = len(agents)
    for key in LOG_FIELDS:
        rows = rec[key][: t + 1] if key not in ("actions", "commands", "rewards") else rec[key][:t]
        arrays[key] = np.stack([r[b] for r in rows]) if key in keep and rows else np.zeros((0,))
    for key, tail in (("actions", (n, 2)), ("commands", (n, 2)), ("rewards", (n,))):
        if key in keep:
            arrays[key] = arrays[key].reshape((-1,) + tail)
    log = EpisodeLog(agents=tuple(agents), dt=dt, status=status_log, events=events, **arrays)
    assert summary is not None  # every world ends (max_cycles)
    return EpisodeResult(metrics=summary, log=log, frames=None)
