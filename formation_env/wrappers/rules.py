"""Vectorised scripted rules and :class:`ScriptedAgents`, the non-learning agents of the batched views."""


from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from formation_env.episode import build_policy
from formation_env.errors import ConfigError
from formation_env.observations import build_packets
from formation_env.policies import Policy
from formation_env.policies.batched import BatchedReckerLaws
from formation_env.policies.navigator.batched_leader import (
    BATCHED_LEADER_NAME,
    BatchedLeaderNavigator,
    leader_batchable,
    require_batchable,
)
from formation_env.types import FormationChange
from formation_env.world import WorldParams, WorldState, reference_states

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
    """B-world version of ``GoalSeeker.act`` (same array functions); its in-place-turn flag is kept
    per world here and cleared where a world has just been reset (``state.step == 0``)."""
    from formation_env.policies.goal_seeker import formation_limits, seek_command

    p = policy
    if not p.configured:
        raise ConfigError("goal-seeker slot_offsets='formation' needs the scenario's formation: build the policy "
                          "with build_policy(..., params=...) before making its vectorised rule")
    turning = np.zeros(0, dtype=bool)

    def rule(params: WorldParams, state: WorldState, i: int) -> np.ndarray:
        nonlocal turning
        batch = state.batch
        model = params.models[i]
        has_goal = np.all(np.isfinite(state.goal), -1)
        goal = np.where(has_goal[:, None], state.goal, 0.0)
        s = state.sonar_ranges[:, i, : model.n_sonars]
        phi = np.asarray(model.sonar_angles, dtype=np.float64)
        vmax = float(params.v_max[i])
        v, omega, err, dist = seek_command(p, state.estimator.estimate[:, i], goal, s, phi, vmax,
                                           float(params.sonar.range_max[i]))
        arrived = dist <= params.config.task.goal_tolerance
        if p.slots is None:
            stop = ~has_goal | arrived
            return _normalise(params, i, np.where(stop, 0.0, v), np.where(stop, 0.0, omega))
        if turning.shape != (batch,):
            turning = np.zeros(batch, dtype=bool)
        turning = turning & (state.step != 0)
        v_slot, a_slot = p.slot_limits(vmax, model.name)
        v, omega, err = (np.where(arrived, 0.0, x) for x in (v, omega, err))
        v, omega, new_turning = formation_limits(v, omega, err, turning, state.command[:, i], p.slots,
                                                 v_slot, a_slot, float(params.dt), p.icr_margin)
        turning = np.where(has_goal, new_turning, turning)  # no goal: idle, the flag is left as it is
        return _normalise(params, i, np.where(has_goal, v, 0.0), np.where(has_goal, omega, 0.0))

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

#: Stateful policies with a batched form: every agent with one of these names is stepped by one
#: :class:`~formation_env.policies.batched.BatchedReckerLaws` (``cartesian``, ``l-psi``) or one
#: :class:`~formation_env.policies.navigator.batched_leader.BatchedLeaderNavigator` (``navigator-leader``
#: on its default path: with an off-by-default leader switch on, ``"auto"`` steps it per world and
#: ``"vectorised"`` refuses it by name), one compiled kernel call for all of them, memory per world, reset
#: with the world.
STATEFUL_RULES: tuple[str, ...] = ("cartesian", "l-psi", BATCHED_LEADER_NAME)


class ScriptedAgents:
    """Drives the scripted (non-learning) robots of B worlds of one scenario.

    Args:
        params: the compiled scenario.
        specs: agent id -> registered policy name (or ``"idle"``: zero action).
        policy_params: keyword arguments per agent id or per policy name.
        mode: ``"auto"`` (vectorised rule where :data:`VECTORISED_RULES` or :data:`STATEFUL_RULES`
            has one, else per world; a ``navigator-leader`` with an off-by-default switch on, see
            :func:`~formation_env.policies.navigator.batched_leader.unsupported_fields`, runs per world),
            ``"vectorised"`` (raise if a policy has no rule, naming such a leader switch) or
            ``"per_world"`` (always the loop).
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
        stateful: dict[int, Policy] = {}
        leaders: dict[int, Policy] = {}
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
            probe = build_policy(name, a, self.policy_params, params)  # validates name and parameters
            if mode == "vectorised" and name == BATCHED_LEADER_NAME:
                require_batchable(probe, a)  # an off-by-default leader switch on: refused, named
            if mode != "per_world" and name in VECTORISED_RULES:
                self.rules[a] = VECTORISED_RULES[name](probe)
            elif mode != "per_world" and name == BATCHED_LEADER_NAME and leader_batchable(probe):
                leaders[params.agents.index(a)] = probe
            elif mode != "per_world" and name in STATEFUL_RULES and name != BATCHED_LEADER_NAME:
                stateful[params.agents.index(a)] = probe
            elif mode == "vectorised":
                raise ConfigError(
                    f"policy {name!r} of {a} has no vectorised rule "
                    f"(have {sorted(VECTORISED_RULES) + sorted(STATEFUL_RULES)}); "
                    "use scripted='auto' or 'per_world'"
                )
            else:
                self.per_world[a] = [probe] + [
                    build_policy(name, a, self.policy_params, params) for _ in range(num_worlds - 1)
                ]
        self.stateful = BatchedReckerLaws(params, stateful, num_worlds) if stateful else None
        self._stateful_cols = [self.agents.index(a) for a in self.stateful.agents] if self.stateful else []
        self.leaders = BatchedLeaderNavigator(params, leaders, num_worlds) if leaders else None
        self._leader_cols = [self.agents.index(a) for a in self.leaders.agents] if self.leaders else []

    @property
    def uses_loop(self) -> bool:
        """True if some agent is stepped by the per-world Python loop."""
        return bool(self.per_world)

    def describe(self) -> dict[str, str]:
        """agent -> ``"vectorised"`` or ``"per_world"``."""
        return {a: ("per_world" if a in self.per_world else "vectorised") for a in self.agents}

    def reset(self, state: WorldState, worlds: np.ndarray, rng: np.random.Generator) -> None:
        """Reset the batched memory and the per-world policies of ``worlds`` from their first packets.

        For each world in turn, one seed per robot is drawn from ``rng`` and the policy of robot
        ``i`` gets ``default_rng(seeds[i])``, as ``run_episode`` does from ``default_rng([seed, 1])``
        (so a one-world env seeded ``s`` matches ``run_episode(..., seed=s)`` in its first episode).
        The batched laws draw nothing: without per-world policies ``rng`` is not used.
        """
        if self.stateful is not None:
            self.stateful.reset(worlds)
        if self.leaders is not None:
            self.leaders.reset(worlds)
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
        if self.stateful is not None:
            out[:, self._stateful_cols] = self.stateful.act(state)
        if self.leaders is not None:
            out[:, self._leader_cols] = self.leaders.act(state)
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


