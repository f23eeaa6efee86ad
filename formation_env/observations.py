"""Sensor packets and the flat observation vector, both built from the same world state.

A robot's :class:`~formation_env.types.SensorPacket` is what it senses and knows; the observation
vector is a fixed-layout, normalised view of the same packet data, identical in shape for every
agent (robots with fewer transducers are zero-padded and masked). See :func:`observation_layout`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation_env.formation import polar_from_offset
from formation_env.kinematics import wrap_angle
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


def _rotate_into(frame_pose: np.ndarray, vec: np.ndarray) -> np.ndarray:
    """World vectors (..., 2) into the body frames of poses (..., 3)."""
    c, s = np.cos(frame_pose[..., 2]), np.sin(frame_pose[..., 2])
    return np.stack([c * vec[..., 0] + s * vec[..., 1], -s * vec[..., 0] + c * vec[..., 1]], -1)


def build_observations(params: WorldParams, state: WorldState, layout: ObservationLayout) -> np.ndarray:
    """(B, N, D) float32 observations of every robot of every world (inside the layout's bounds)."""
    batch, n = state.leader.shape
    out = np.zeros((batch, n, layout.size), dtype=np.float64)
    sl = layout.slices
    out[..., sl["sonar_ranges"]] = state.sonar_ranges * layout.sonar_scale
    out[..., sl["sonar_valid"]] = params.sonar.valid
    out[..., sl["sonar_fired"]] = state.sonar_fired
    vel = state.estimator.velocity_estimate
    out[..., sl["velocity"]] = vel * layout.velocity_scale
    out[:, 0, sl["is_leader"]] = 1.0
    L = layout.position_scale
    dist, bearing = polar_from_offset(state.offset)
    ref = np.concatenate(
        [state.offset / L, (dist / L)[..., None], np.cos(bearing)[..., None], np.sin(bearing)[..., None]], -1
    )
    ref[:, 0] = 0.0
    out[..., sl["reference"]] = ref
    est = state.estimator.estimate
    if "pose" in sl:
        p = sl["pose"].start
        out[..., p:p + 2] = (est[..., :2] - layout.arena_center) / layout.arena_half
        out[..., p + 2] = np.cos(est[..., 2])
        out[..., p + 3] = np.sin(est[..., 2])
    if "goal" in sl:
        has_goal = np.all(np.isfinite(state.goal), -1)
        g = np.where(has_goal[:, None], state.goal, 0.0)
        rel = _rotate_into(est, g[:, None, :] - est[..., :2]) / L
        out[..., sl["goal"]] = np.concatenate(
            [np.where(has_goal[:, None, None], rel, 0.0), np.broadcast_to(has_goal[:, None, None], (batch, n, 1))], -1
        )
    if "leader" in sl:
        rows = np.arange(batch)[:, None]
        lead = np.where(state.leader < 0, 0, state.leader)
        lest = est[rows, lead]
        rel = _rotate_into(est, lest[..., :2] - est[..., :2]) / L
        dth = wrap_angle(lest[..., 2] - est[..., 2])
        lvel = vel[rows, lead] * layout.velocity_scale[lead]
        flag = (state.leader >= 0).astype(np.float64)
        block = np.concatenate([rel, np.cos(dth)[..., None], np.sin(dth)[..., None], lvel, flag[..., None]], -1)
        out[..., sl["leader"]] = block * flag[..., None]
    np.clip(out, layout.low, layout.high, out=out)
    return out.astype(np.float32)


def _trajectory_state(ref: dict[str, np.ndarray], k: int) -> TrajectoryState:
    return TrajectoryState(
        pose=ref["pose"][k], velocity=ref["velocity"][k], acceleration=ref["acceleration"][k],
        speed=float(ref["speed"][k]), omega=float(ref["omega"][k]), accel=float(ref["accel"][k]),
        alpha=float(ref["alpha"][k]),
    )


def build_packets(params: WorldParams, state: WorldState, world: int = 0) -> dict[str, SensorPacket]:
    """The sensor packet of every robot of one world (no ground truth inside)."""
    b = world
    time = float(state.step[b] * params.dt)
    ref = reference_states(params, np.array([time]))
    own_reference = _trajectory_state(ref, 0) if ref is not None else None
    est = state.estimator.estimate[b]
    vel = state.estimator.velocity_estimate[b]
    cmd = state.command[b]
    goal = state.goal[b] if np.all(np.isfinite(state.goal[b])) else None
    dist, bearing = polar_from_offset(state.offset[b])
    sp = params.sonar
    communicate = params.config.communication
    packets = {}
    for i, agent in enumerate(params.agents):
        model = params.models[i]
        s = model.n_sonars
        lead = int(state.leader[b, i])
        broadcast = None
        if communicate and lead >= 0:
            broadcast = LeaderBroadcast(
                agent=params.agents[lead], pose=est[lead].copy(), velocity=vel[lead].copy(),
                command=cmd[lead].copy(), reference=own_reference if lead == 0 else None,
            )
        packets[agent] = SensorPacket(
            agent=agent,
            time=time,
            dt=params.dt,
            model=model.name,
            sonar_ranges=state.sonar_ranges[b, i, :s].copy(),
            sonar_fired=state.sonar_fired[b, i, :s].copy(),
            sonar_angles=model.sonar_angles,
            sonar_positions=model.sonar_positions,
            range_min=float(sp.range_min[i]),
            range_max=float(sp.range_max[i]),
            cone_width=float(sp.cone_width),
            pose_estimate=est[i].copy(),
            velocity_estimate=vel[i].copy(),
            last_command=cmd[i].copy(),
            v_max=float(params.v_max[i]),
            omega_max=float(params.omega_max[i]),
            leader=params.agents[lead] if lead >= 0 else None,
            reference_offset=state.offset[b, i].copy(),
            reference_distance=float(dist[i]),
            reference_bearing=float(bearing[i]) if lead >= 0 else 0.0,
            shape_code=int(state.shape_code[b, i]),
            goal=None if goal is None else goal.copy(),
            goal_tolerance=float(params.config.task.goal_tolerance),
            reference=own_reference if i == 0 else None,
            leader_broadcast=broadcast,
        )
    return packets
