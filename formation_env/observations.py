"""Sensor packets and the flat observation vector, both built from the same world state.

A robot's :class:`~formation_env.types.SensorPacket` is what it senses and knows; the observation
vector is a fixed-layout, normalised view of the same packet data, identical in shape for every
agent (robots with fewer transducers are zero-padded and masked). See :func:`observation_layout`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property, partial

import numpy as np

from formation_env.kernels import observations as kernel
from formation_env.robots import MAX_SONARS
from formation_env.types import LeaderBroadcast, SensorPacket, TrajectoryState
from formation_env.world import WorldParams, WorldState, reference_states


@dataclass(frozen=True)
class ObservationLayout:
    """Named slices of the observation vector and its bounds.

    Attributes:
        slices: component name -> slice into the vector.
        low, high: (D,) float32 bounds of the Box space.
        position_scale: length [m] that maps to 1.0 for relative positions.
        sonar_scale: (N, S) 1 / range_max on real transducers, 0 on padding [1/m].
        velocity_scale: (N, 2) (1 / v_max, 1 / omega_max) [s/m, s/rad].
        arena_center, arena_half: (2,) centre and half size of the arena [m].
    """

    slices: dict[str, slice]
    low: np.ndarray
    high: np.ndarray
    position_scale: float
    sonar_scale: np.ndarray
    velocity_scale: np.ndarray
    arena_center: np.ndarray
    arena_half: np.ndarray

    @property
    def size(self) -> int:
        return int(self.low.shape[0])

    @cached_property
    def kernel_frame(self) -> np.ndarray:
        """(5,) position scale L [m], arena centre (x, y) [m], arena half size (x, y) [m]."""
        return np.array([self.position_scale, *self.arena_center, *self.arena_half], dtype=np.float64)

    @cached_property
    def kernel_starts(self) -> np.ndarray:
        """(6,) first index of sonar_ranges, velocity, reference, pose, goal, leader (-1: absent)."""
        sl = self.slices
        return np.array([sl[k].start if k in sl else -1
                         for k in ("sonar_ranges", "velocity", "reference", "pose", "goal", "leader")], dtype=np.int64)


def observation_layout(params: WorldParams) -> ObservationLayout:
    """The observation layout of a scenario.

    Components, in order (S = 8 sonar slots):

    =====================  ====  =============================================================
    name                   size  meaning (all normalised, see the env docstring for units)
    =====================  ====  =============================================================
    sonar_ranges           S     reading / range_max in [0, 1] (0 in padded slots)
    sonar_valid            S     1 for a real transducer, 0 for padding
    sonar_fired            S     1 if the transducer fired this step
    velocity               2     measured (v / v_max, omega / omega_max), clipped to [-1, 1]
    is_leader              1     1 for the formation leader
    reference              5     offset_x / L, offset_y / L, d_ref / L, cos gamma_ref, sin gamma_ref
    pose (optional)        4     own estimate: x, y relative to the arena centre / half size, cos, sin
    goal (optional)        3     goal in own body frame / L (clipped), flag 1 if there is a goal
    leader (optional)      7     leader broadcast in own frame: dx / L, dy / L, cos, sin of relative
                                 heading, v / v_max, omega / omega_max, flag
    =====================  ====  =============================================================

    L is ``observation.position_scale`` (default: the arena diagonal).
    """
    cfg = params.config.observation
    a = params.config.arena
    scale = cfg.position_scale or float(np.hypot(a.x_max - a.x_min, a.y_max - a.y_min))
    parts: list[tuple[str, int, float]] = [
        ("sonar_ranges", MAX_SONARS, 0.0), ("sonar_valid", MAX_SONARS, 0.0), ("sonar_fired", MAX_SONARS, 0.0),
        ("velocity", 2, -1.0), ("is_leader", 1, 0.0), ("reference", 5, -1.0),
    ]
    if cfg.include_pose:
        parts.append(("pose", 4, -1.0))
    if cfg.include_goal:
        parts.append(("goal", 3, -1.0))
    if cfg.include_leader_broadcast:
        parts.append(("leader", 7, -1.0))
    slices, lows, start = {}, [], 0
    for name, size, low in parts:
        slices[name] = slice(start, start + size)
        lows.append(np.full(size, low))
        start += size
    low = np.concatenate(lows).astype(np.float32)
    sonar_scale = np.where(params.sonar.valid, 1.0 / params.sonar.range_max[:, None], 0.0)
    return ObservationLayout(
        slices=slices, low=low, high=np.ones_like(low), position_scale=scale, sonar_scale=sonar_scale,
        velocity_scale=1.0 / np.stack([params.v_max, params.omega_max], -1),
        arena_center=np.array([0.5 * (a.x_min + a.x_max), 0.5 * (a.y_min + a.y_max)]),
        arena_half=np.array([0.5 * (a.x_max - a.x_min), 0.5 * (a.y_max - a.y_min)]),
    )


def build_observations(params: WorldParams, state: WorldState, layout: ObservationLayout) -> np.ndarray:
    """(B, N, D) float32 observations of every robot of every world (inside the layout's bounds)."""
    batch, n = state.leader.shape
    out = np.empty((batch, n, layout.size), dtype=np.float32)
    est = state.estimator
    kernel.fill_observations(state.sonar_ranges, state.sonar_fired, est.velocity_estimate, est.estimate,
                             state.offset, state.leader, state.goal, layout.sonar_scale, params.sonar.valid,
                             layout.velocity_scale, layout.kernel_frame, layout.kernel_starts, layout.low,
                             layout.high, out)
    return out


def _trajectory_state(ref: dict[str, np.ndarray], k: int) -> TrajectoryState:
    return TrajectoryState(
        pose=ref["pose"][k], velocity=ref["velocity"][k], acceleration=ref["acceleration"][k],
        speed=float(ref["speed"][k]), omega=float(ref["omega"][k]), accel=float(ref["accel"][k]),
        alpha=float(ref["alpha"][k]),
    )


def _packet_constants(params: WorldParams) -> tuple[tuple[dict[str, object], int], ...]:
    """Per robot, the packet fields that never change during an episode and the robot's number of
    transducers (cached on ``params``)."""
    cached = params.__dict__.get("_packet_constants")
    if cached is None:
        sp = params.sonar
        cached = tuple(
            (
                {
                    "agent": agent, "dt": params.dt, "model": model.name, "sonar_angles": model.sonar_angles,
                    "sonar_positions": model.sonar_positions, "range_min": float(sp.range_min[i]),
                    "range_max": float(sp.range_max[i]), "cone_width": float(sp.cone_width),
                    "v_max": float(params.v_max[i]), "omega_max": float(params.omega_max[i]),
                    "goal_tolerance": float(params.config.task.goal_tolerance),
                },
                model.n_sonars,
            )
            for i, (agent, model) in enumerate(zip(params.agents, params.models))
        )
        params.__dict__["_packet_constants"] = cached  # frozen dataclass: cache like functools.cached_property
    return cached


def build_packets(params: WorldParams, state: WorldState, world: int = 0) -> dict[str, SensorPacket]:
    """The sensor packet of every robot of one world (no ground truth inside).

    The packets are deferred (:meth:`SensorPacket.deferred`): their per-step fields are read from
    ``state`` when one of them is first accessed. World states are never modified in place (every
    step makes a new one), so a packet reads the values of ``state`` whenever it is looked at. The
    packets' arrays are copies: changing them does not change the world state.
    """
    source = _PacketSource(params, state, world)
    return {const["agent"]: SensorPacket.deferred(const, partial(source.fields, i, n_sonars))
            for i, (const, n_sonars) in enumerate(_packet_constants(params))}


class _PacketSource:
    """The per-step packet data of one world of a state, copied out of it on first use."""

    def __init__(self, params: WorldParams, state: WorldState, world: int) -> None:
        self.params, self.state, self.world = params, state, world

    @cached_property
    def rows(self) -> dict[str, object]:
        """Copies of the world's arrays, split into per-robot rows, and the values all packets share."""
        params, state, b = self.params, self.state, self.world
        time = state.step.item(b) * params.dt
        reference = None
        if params.trajectory is not None:
            reference = _trajectory_state(reference_states(params, np.array([time])), 0)
        offset = state.offset[b].copy()
        gx, gy = state.goal[b].tolist()
        return {
            # iterating an array yields its row views: one copy per field serves every robot
            "time": time, "reference": reference,
            "est": list(state.estimator.estimate[b].copy()), "vel": list(state.estimator.velocity_estimate[b].copy()),
            "cmd": list(state.command[b].copy()), "ranges": list(state.sonar_ranges[b].copy()),
            "fired": list(state.sonar_fired[b].copy()), "offset": list(offset), "offset_xy": offset.tolist(),
            "leaders": state.leader[b].tolist(), "codes": state.shape_code[b].tolist(),
            "goal": state.goal[b] if math.isfinite(gx) and math.isfinite(gy) else None,
            "width": state.sonar_ranges.shape[2],
        }

    def fields(self, i: int, n_sonars: int) -> dict[str, object]:
        """The per-step fields of robot ``i`` (with ``n_sonars`` transducers)."""
        r = self.rows
        agents = self.params.agents
        lead = r["leaders"][i]
        est, vel, cmd = r["est"], r["vel"], r["cmd"]
        broadcast = None
        if self.params.config.communication and lead >= 0:
            broadcast = LeaderBroadcast.trusted(
                agent=agents[lead], pose=est[lead].copy(), velocity=vel[lead].copy(),
                command=cmd[lead].copy(), reference=r["reference"] if lead == 0 else None,
            )
        ox, oy = r["offset_xy"][i]
        full = n_sonars == r["width"]
        goal = r["goal"]
        return {
            "time": r["time"],
            "sonar_ranges": r["ranges"][i] if full else r["ranges"][i][:n_sonars],
            "sonar_fired": r["fired"][i] if full else r["fired"][i][:n_sonars],
            "pose_estimate": est[i],
            "velocity_estimate": vel[i],
            "last_command": cmd[i],
            "leader": agents[lead] if lead >= 0 else None,
            "reference_offset": r["offset"][i],
            "reference_distance": math.hypot(ox, oy),
            "reference_bearing": math.atan2(-oy, -ox) if lead >= 0 else 0.0,
            "shape_code": r["codes"][i],
            "goal": goal.copy() if goal is not None else None,
            "reference": r["reference"] if i == 0 else None,
            "leader_broadcast": broadcast,
        }
