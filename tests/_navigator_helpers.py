"""Hand-made SensorPackets for the navigator tests (Pioneer-1 / Pioneer-2 layouts of Table I)."""

from __future__ import annotations

import numpy as np

from formation_env.types import SensorPacket

P1_DEG = np.array([90.0, 30.0, 15.0, 0.0, -15.0, -30.0, -90.0])
P2_DEG = np.array([90.0, 50.0, 30.0, 10.0, -10.0, -30.0, -50.0, -90.0])


def p1_positions() -> np.ndarray:
    left = [(0.10, 0.10), (0.12, 0.08), (0.13, 0.04), (0.13, 0.0)]
    right = [(x, -y) for x, y in reversed(left[:3])]
    return np.array(left + right)


def make_packet(
    *,
    agent: str = "follower_0",
    time: float = 0.0,
    ranges: np.ndarray | None = None,
    fired: np.ndarray | None = None,
    angles_deg: np.ndarray = P1_DEG,
    positions: np.ndarray | None = None,
    pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
    leader: str | None = "leader_0",
    d_ref: float = 0.6,
    gamma_ref_deg: float = 15.0,
    shape_code: int = 73,
    goal: tuple[float, float] | None = (6.0, 0.0),
    range_max: float = 3.5,
    v_max: float = 0.2,
    omega_max: float = 1.75,
) -> SensorPacket:
    n = angles_deg.size
    if positions is None:
        positions = p1_positions() if n == 7 else np.zeros((n, 2))
    ranges = np.full(n, range_max) if ranges is None else np.asarray(ranges, dtype=float)
    fired = np.ones(n, dtype=bool) if fired is None else np.asarray(fired, dtype=bool)
    g = np.radians(gamma_ref_deg)
    return SensorPacket(
        agent=agent,
        time=time,
        dt=0.1,
        model="pioneer1" if n == 7 else "pioneer2",
        sonar_ranges=ranges,
        sonar_fired=fired,
        sonar_angles=np.radians(angles_deg),
        sonar_positions=positions,
        range_min=0.1,
        range_max=range_max,
        cone_width=np.radians(30.0),
        pose_estimate=np.array(pose, dtype=float),
        velocity_estimate=np.zeros(2),
        last_command=np.zeros(2),
        v_max=v_max,
        omega_max=omega_max,
        leader=leader,
        reference_offset=-d_ref * np.array([np.cos(g), np.sin(g)]),
        reference_distance=d_ref,
        reference_bearing=g,
        shape_code=shape_code,
        goal=None if goal is None else np.array(goal, dtype=float),
        goal_tolerance=0.15,
        reference=None,
        leader_broadcast=None,
    )
