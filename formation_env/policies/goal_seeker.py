"""Example leader policy: drive to the goal and turn away from sonar returns.

It steers towards the goal from the robot's own pose estimate, ``omega = k_heading * e_theta``,
and adds a repulsive turn from every transducer reading shorter than ``avoid_distance``:
``omega += k_avoid * sum_i -sign(phi_i) (D - s_i) / D`` (a return on the left turns the robot
right), slowing down in proportion to the closest frontal reading. Inside ``slow_radius`` of the
goal the speed falls linearly, and the robot stops within the goal tolerance.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from formation_env.kinematics import wrap_angle
from formation_env.policies.base import BasePolicy
from formation_env.policies.registry import register
from formation_env.types import SensorPacket


class GoalSeeker(BasePolicy):
    """Goal seeking with reactive sonar avoidance (for leaders).

    Args:
        cruise_speed: forward speed away from obstacles [m/s] (capped by the robot's v_max).
        k_heading: heading gain [1/s].
        avoid_distance: readings below this distance repel [m].
        k_avoid: repulsive turn rate gain [rad/s].
        front_half_angle: transducers within this angle of forward slow the robot [rad].
        slow_radius: distance from the goal where the robot starts to slow down [m].
    """

    name = "goal-seeker"

    def __init__(self, cruise_speed: float = 0.1, k_heading: float = 1.0, avoid_distance: float = 0.6,
                 k_avoid: float = 0.8, front_half_angle: float = np.deg2rad(35.0), slow_radius: float = 0.5) -> None:
        self.cruise_speed = cruise_speed
        self.k_heading = k_heading
        self.avoid_distance = avoid_distance
        self.k_avoid = k_avoid
        self.front_half_angle = front_half_angle
        self.slow_radius = slow_radius
        self._status: dict[str, Any] = {}

    def act(self, packet: SensorPacket) -> np.ndarray:
        if packet.goal is None:
            self._status = {"mode": "idle"}
            return self.command(0.0, 0.0, packet)
        x, y, th = packet.pose_estimate
        dx, dy = packet.goal[0] - x, packet.goal[1] - y
        dist = float(np.hypot(dx, dy))
        if dist <= packet.goal_tolerance:
            self._status = {"mode": "arrived", "goal_distance": dist}
            return self.command(0.0, 0.0, packet)
        err = float(wrap_angle(np.arctan2(dy, dx) - th))
        omega = self.k_heading * err
        s = packet.sonar_ranges
        phi = packet.sonar_angles
        push = np.clip((self.avoid_distance - s) / self.avoid_distance, 0.0, 1.0)
        side = np.where(np.abs(phi) < 1e-6, 1.0, np.sign(phi))
        omega += self.k_avoid * float(np.sum(-side * push))
        front = np.abs(phi) <= self.front_half_angle
        closest = float(s[front].min()) if front.any() else packet.range_max
        v = min(self.cruise_speed, packet.v_max) * max(0.0, np.cos(err))
        v *= float(np.clip((closest - 0.25) / max(self.avoid_distance - 0.25, 1e-6), 0.2, 1.0))
        v *= float(np.clip(dist / self.slow_radius, 0.2, 1.0))
        self._status = {"mode": "seek", "goal_distance": dist, "heading_error": err}
        return self.command(v, omega, packet)

    def status(self) -> dict[str, Any]:
        return dict(self._status)


register("goal-seeker", GoalSeeker, "leader: drive to the goal, turn away from sonar returns (example)")
