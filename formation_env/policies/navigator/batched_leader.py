"""``navigator-leader`` over B worlds at once: :class:`BatchedLeaderNavigator` (issue 14).

The per-world :class:`~formation_env.policies.navigator.leader.LeaderNavigator` (driven by
:class:`~formation_env.policies.navigator.policy.NavigatorLeaderPolicy`) is the readable reference.
:class:`BatchedLeaderNavigator` runs its **default** configuration path for K leader robots in each of B
worlds from the world state arrays, with the per-(world, robot) memory (mode flag, last command, last
A-mode command, Keep Command and Back deadlines, the side chosen on entering A-mode, the goal distance,
the arrived latch) in arrays, through one compiled kernel
(:func:`formation_env.kernels.navigator_leader.leader_step`). The commands equal the reference's on the
same packets to an ulp and its status / mode sequence is the same (tests/test_navigator_leader_batched.py).

What is transcribed: every field in :data:`IMPLEMENTED_FIELDS` (they mean the same here). What is not:
the off-by-default switches in :data:`SWITCHES` (the planned corridor, the formation pass with its sonar
map, no-back, open speed, A-mode ramp, heading tracking). A leader whose config turns one of them on is not
batchable: :func:`unsupported_fields` names them; ``scripted="auto"`` (and ``run_episode(batched=True)``)
then steps that leader per world, an explicit batched mode raises :class:`~formation_env.errors.ConfigError`
naming the field. The fields in :data:`SWITCH_FIELDS` are read by the reference only while their switch is
on, so with the switch off they change nothing there and nothing here. The leader reads only its own packet
(its pose estimate, sonar readings, the time, its shape code, the goal): no ground truth.

A :class:`NavigatorLeaderPolicy` *instance* handed to ``run_episode`` / ``FollowerEnv`` is batched as well (its
config is read; the object itself is not stepped, so its ``core`` keeps its reset state), as the Recker laws'
instances are; ``run_episode(..., batched=False)`` steps the object itself. A subclass is never batched.
Units: m, rad, s.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from formation_env.errors import ConfigError
from formation_env.kernels import navigator_leader as kernel
from formation_env.policies.batched import batched_robots
from formation_env.policies.navigator import avoidance
from formation_env.policies.navigator.config import MODE_NAMES, NavigatorConfig
from formation_env.policies.navigator.policy import NavigatorLeaderPolicy

BATCHED_LEADER_NAME = "navigator-leader"
"""The registered policy name :class:`BatchedLeaderNavigator` runs."""

IMPLEMENTED_FIELDS: tuple[str, ...] = (
    "v0", "v_max", "omega_max", "back_distance", "back_time", "keep_time", "use_keep_command", "final_radius",
    "final_stop", "leader_heading_gain", "leader_omega", "leader_detect_front", "leader_detect_diagonal",
    "leader_detect_side", "k_side", "k_centre", "omega_side_max", "v_back",
)
"""NavigatorConfig fields the leader's default path reads, all transcribed (any value)."""

SWITCHES: dict[str, Callable[[NavigatorConfig], bool]] = {
    "leader_corridor": lambda c: c.leader_corridor > 0.0,
    "leader_pass": lambda c: bool(c.leader_pass),
    "leader_no_back": lambda c: bool(c.leader_no_back),
    "leader_open_speed": lambda c: c.leader_open_speed > 0.0,
    "leader_ramp_time": lambda c: c.leader_ramp_time > 0.0,
    "leader_track_heading": lambda c: c.leader_track_heading > 0.0,
}
"""Off-by-default leader switches that are not transcribed: field -> "is it on" (the reference's own test)."""

SWITCH_FIELDS: dict[str, str] = {
    "leader_lookahead": "leader_corridor",
    "leader_pass_trigger": "leader_pass", "leader_pass_lookahead": "leader_pass", "leader_pass_margin": "leader_pass",
    "leader_pass_body": "leader_pass", "leader_pass_omega": "leader_pass", "leader_pass_delay": "leader_pass",
    "leader_pass_max_heading": "leader_pass", "leader_pass_pursuit": "leader_pass",
    "leader_pass_max_lane": "leader_pass", "leader_map_cell": "leader_pass", "leader_map_threshold": "leader_pass",
    "leader_pass_stop": "leader_pass", "leader_pass_slow": "leader_pass", "leader_settle_time": "leader_pass",
    "leader_settle_speed": "leader_pass", "leader_pass_side": "leader_pass", "leader_pass_confirm": "leader_pass",
    "leader_pass_own": "leader_pass", "open_distance": "leader_pass", "slots": "leader_pass",
    "leader_pass_replan": "leader_pass", "leader_pass_clear": "leader_pass", "leader_pass_cone": "leader_pass",
    "leader_pass_cone_tol": "leader_pass", "leader_pass_tight": "leader_pass",
    "leader_open_pass_only": "leader_open_speed",
    "leader_track_distance": "leader_track_heading", "heading_window": "leader_track_heading",
    "speed_gain": "leader_track_heading",
}
"""Fields (and the ``slots()`` design) the reference reads only while the named switch is on."""

_DEG = {d: float(np.radians(d)) for d in (5.0, 20.0, 70.0)}  # the reference's np.radians constants


def unsupported_fields(config: NavigatorConfig) -> list[str]:
    """The :data:`SWITCHES` that ``config`` turns on (empty: the batched leader runs it)."""
    return [name for name, on in SWITCHES.items() if on(config)]


def leader_batchable(policy: Any) -> bool:
    """True for an exact :class:`NavigatorLeaderPolicy` (not a subclass) whose config is on the default path."""
    return type(policy) is NavigatorLeaderPolicy and not unsupported_fields(policy.config)


def require_batchable(policy: Any, agent: str) -> None:
    """Raise :class:`ConfigError` unless :func:`leader_batchable` (the message names the field and its value)."""
    if type(policy) is not NavigatorLeaderPolicy:
        raise ConfigError(f"the batched navigator-leader runs NavigatorLeaderPolicy; {agent} has "
                          f"{type(policy).__name__}")
    bad = unsupported_fields(policy.config)
    if bad:
        values = ", ".join(f"{f}={getattr(policy.config, f)!r}" for f in bad)
        raise ConfigError(
            f"navigator-leader of {agent}: {values} is not in the batched navigator-leader (it transcribes the "
            "default path only; these switches must be off); use scripted='auto' or 'per_world' "
            "(run_episode: batched=False) to step this leader per world"
        )


def _config_row(cfg: NavigatorConfig) -> np.ndarray:
    """The kernel's settings row (:data:`~formation_env.kernels.navigator_leader.CFG_FIELDS`)."""
    values = {
        "v0": cfg.v0, "v_max": cfg.v_max, "omega_max": cfg.omega_max, "back_distance": cfg.back_distance,
        "back_time": cfg.back_time, "keep_time": cfg.keep_time, "use_keep_command": float(cfg.use_keep_command),
        "final_radius": cfg.final_radius, "final_stop": cfg.final_stop,
        "leader_heading_gain": cfg.leader_heading_gain, "leader_omega": cfg.leader_omega, "k_side": cfg.k_side,
        "k_centre": cfg.k_centre, "omega_side_max": cfg.omega_side_max, "v_back": cfg.v_back,
        "side_tie": _DEG[5.0],
    }
    return np.array([float(values[f]) for f in kernel.CFG_FIELDS])


class BatchedLeaderNavigator:
    """``navigator-leader`` robots of one scenario in B worlds, one kernel call per step.

    Args:
        params: the compiled scenario (:class:`formation_env.world.WorldParams`).
        policies: robot index -> a :class:`NavigatorLeaderPolicy` on the default path (only its config is
            read; it is not stepped).
        num_worlds: B.

    Memory per (world, robot): ``flag`` (Table II mode flag), ``command`` / ``a_command`` (v [m/s],
    omega [rad/s]), ``keep_until`` / ``back_until`` [s], ``side`` (+1 left / -1 right), ``goal_distance``
    [m] (NaN before the first N-f step), ``arrived``, ``shape`` (the packet's shape code); :meth:`reset`
    clears a world's (as ``LeaderNavigator.reset``).

    Raises:
        ConfigError: a policy that :func:`require_batchable` refuses, a robot index outside the scenario,
            or num_worlds < 1.
    """

    def __init__(self, params: Any, policies: Mapping[int, Any], num_worlds: int) -> None:
        self.robots, self.agents, self.num_worlds = batched_robots("BatchedLeaderNavigator", params, policies,
                                                                   num_worlds)
        for i in self.robots:
            require_batchable(policies[int(i)], params.agents[int(i)])
        self.params = params
        k = len(self.robots)
        width = max([params.models[i].n_sonars for i in self.robots] + [1])
        self.n_sonars = np.array([params.models[i].n_sonars for i in self.robots], dtype=np.int64)
        self.angles = np.zeros((k, width))
        self.groups = np.zeros((k, width), dtype=np.int64)
        self.side70 = np.zeros((k, width), dtype=np.bool_)
        self.thresholds = np.zeros((k, width))
        rows = []
        for q, i in enumerate(self.robots):
            cfg: NavigatorConfig = policies[int(i)].config
            angles = np.asarray(params.models[i].sonar_angles, dtype=np.float64)
            n = angles.size
            groups = avoidance.sonar_groups(angles)
            a = np.abs(angles)
            self.angles[q, :n] = angles
            self.groups[q, :n] = (kernel.GROUP_LEFT * groups.left + kernel.GROUP_FRONT * groups.front
                                  + kernel.GROUP_RIGHT * groups.right)
            self.side70[q, :n] = a >= _DEG[70.0]
            self.thresholds[q, :n] = np.where(a < _DEG[20.0], cfg.leader_detect_front,
                                              np.where(a < _DEG[70.0], cfg.leader_detect_diagonal,
                                                       cfg.leader_detect_side))
            rows.append(_config_row(cfg))
        self.cfg = np.ascontiguousarray(np.stack(rows) if rows else np.zeros((0, len(kernel.CFG_FIELDS))))
        self.v_max = np.ascontiguousarray(params.v_max, dtype=np.float64)
        self.omega_max = np.ascontiguousarray(params.omega_max, dtype=np.float64)
        b = self.num_worlds
        self.flag = np.zeros((b, k), dtype=np.int64)
        self.command = np.zeros((b, k, 2))
        self.a_command = np.zeros((b, k, 2))
        self.keep_until = np.zeros((b, k))
        self.back_until = np.zeros((b, k))
        self.side = np.zeros((b, k))
        self.goal_distance = np.zeros((b, k))
        self.arrived = np.zeros((b, k), dtype=np.bool_)
        self.shape = np.zeros((b, k), dtype=np.int64)
        self.acted = np.zeros(b, dtype=np.bool_)
        self.reset()

    def reset(self, worlds: np.ndarray | None = None) -> None:
        """Start a new episode in ``worlds`` (default all): the memory ``LeaderNavigator.reset`` sets."""
        idx = slice(None) if worlds is None else np.asarray(worlds, dtype=np.int64)
        self.flag[idx] = kernel.FLAG_NF
        self.command[idx] = 0.0
        self.a_command[idx] = 0.0
        self.keep_until[idx] = -math.inf
        self.back_until[idx] = -math.inf
        self.side[idx] = 0.0
        self.goal_distance[idx] = math.nan
        self.arrived[idx] = False
        self.acted[idx] = False

    def act(self, state: Any) -> np.ndarray:
        """One control step in every world: (B, K, 2) float32 normalised actions (robot order ``robots``).

        ``state`` is the batch's :class:`formation_env.world.WorldState`; each leader reads what its sensor
        packet holds (own pose estimate, own sonar readings, time, shape code, goal).
        """
        if state.batch != self.num_worlds:
            raise ConfigError(f"BatchedLeaderNavigator: state has {state.batch} worlds, built for {self.num_worlds}")
        out = np.empty((self.num_worlds, len(self.robots), 2), dtype=np.float32)
        kernel.leader_step(
            np.ascontiguousarray(state.estimator.estimate, dtype=np.float64),
            np.ascontiguousarray(state.sonar_ranges, dtype=np.float64),
            np.ascontiguousarray(state.step, dtype=np.int64), float(self.params.dt),
            np.ascontiguousarray(state.goal, dtype=np.float64), np.ascontiguousarray(state.shape_code, dtype=np.int64),
            self.robots, self.n_sonars, self.angles, self.groups, self.side70, self.thresholds, self.cfg, self.v_max,
            self.omega_max, self.flag, self.command, self.a_command, self.keep_until, self.back_until, self.side,
            self.goal_distance, self.arrived, self.shape, out,
        )
        self.acted[:] = True
        return out

    def status(self, world: int = 0) -> dict[str, dict[str, Any]]:
        """agent -> ``LeaderNavigator.status()`` after the last :meth:`act` in ``world`` (``{}`` before it)."""
        if not self.acted[world]:
            return {a: {} for a in self.agents}
        out: dict[str, dict[str, Any]] = {}
        for k, agent in enumerate(self.agents):
            flag = int(self.flag[world, k])
            out[agent] = {
                "mode_flag": flag,
                "mode": MODE_NAMES.get(flag, str(flag)),
                "shape_code": int(self.shape[world, k]),
                "leader": None,
                "goal_distance": float(self.goal_distance[world, k]),
                "v_cmd": float(self.command[world, k, 0]),
                "omega_cmd": float(self.command[world, k, 1]),
            }
        return out


def split_batchable(controllers: Mapping[str, Any], agents: list[str] | tuple[str, ...]) -> dict[int, Any]:
    """robot index -> controller for the agents whose controller :func:`leader_batchable` accepts and is
    used by that agent only (one policy object shared by several agents keeps its per-world path)."""
    out: dict[int, Any] = {}
    for i, a in enumerate(agents):
        c = controllers.get(a)
        if c is not None and leader_batchable(c) and sum(d is c for d in controllers.values()) == 1:
            out[i] = c
    return out
