"""Example leader policy: drive to the goal and turn away from sonar returns, within what the formation can follow.

It steers towards the goal from the robot's own pose estimate, ``omega = k_heading * e_theta``,
and adds a repulsive turn from every transducer reading shorter than ``avoid_distance``:
``omega += k_avoid * sum_i -sign(phi_i) (D - s_i) / D`` (a return on the left turns the robot
right), slowing down in proportion to the closest frontal reading. Inside ``slow_radius`` of the
goal the speed falls linearly, and the robot stops within the goal tolerance.

Formation-aware limits (``slot_offsets`` given: the followers' reference offsets r_k = (a_k, b_k)
in the leader frame [m], privileged knowledge of the formation a real leader is configured with).
A slot moves with p~'_k = R(phi) (v - omega b_k, omega a_k) and accelerates with about
(dv - domega b_k, domega a_k) / dt, so the leader

* never turns tighter than R_min = max_k |b_k| + ``icr_margin`` while it drives (|omega| <= v / R_min):
  no slot comes near the leader's instantaneous centre of rotation, so every slot moves forwards
  and no follower has to reverse;
* turns in place (v = 0) only when the goal is behind it (|e_theta| > 90 deg, until < 45 deg), at
  |omega| <= v_slot / max_k |r_k|;
* scales (v, omega) so that every slot speed |p~'_k| <= v_slot = ``slot_speed_fraction`` x the
  followers' speed limit, and limits its changes per step so that every slot's acceleration stays
  below ``slot_speed_fraction`` x the followers' acceleration limit.

Rule for ``slot_speed_fraction`` (default 1/3): the slots may use a third of the followers' limits,
leaving two thirds for the feedback that corrects errors and for the heading changes of a
follower whose heading is internal dynamics (l-psi). With 0.7 the l-psi followers saturated at
v_max after in-place turns and fell into limit cycles (MAX up to 0.7 m on seeds 0-9); the default
was then checked on seeds 10-19, which it was not chosen on (docs/policies_recker.md).

The followers' limits default to the leader's own model (``follower_v_max``, ``follower_accel_max``
override them). Without ``slot_offsets`` the leader drives as a lone robot (the limits are off).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from formation_env.errors import ConfigError
from formation_env.kinematics import wrap_angle
from formation_env.policies.base import BasePolicy
from formation_env.policies.registry import register
from formation_env.robots import ROBOT_MODELS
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
        slot_offsets: (K, 2) followers' reference offsets in the leader frame [m], or ``None``
            (no formation-aware limits).
        follower_v_max: followers' speed limit [m/s] (default: the leader's model's).
        follower_accel_max: followers' acceleration limit [m/s^2] (default: the leader's model's).
        slot_speed_fraction: share of the followers' limits the slots may use (0, 1] (default 1/3).
        icr_margin: clearance between the outermost slot and the turn centre [m] (>= 0).
    """

    name = "goal-seeker"

    def __init__(
        self,
        cruise_speed: float = 0.1,
        k_heading: float = 1.0,
        avoid_distance: float = 0.6,
        k_avoid: float = 0.8,
        front_half_angle: float = np.deg2rad(35.0),
        slow_radius: float = 0.5,
        slot_offsets: Sequence[Sequence[float]] | np.ndarray | None = None,
        follower_v_max: float | None = None,
        follower_accel_max: float | None = None,
        slot_speed_fraction: float = 1.0 / 3.0,
        icr_margin: float = 0.3,
    ) -> None:
        self.cruise_speed = cruise_speed
        self.k_heading = k_heading
        self.avoid_distance = avoid_distance
        self.k_avoid = k_avoid
        self.front_half_angle = front_half_angle
        self.slow_radius = slow_radius
        self.slots: np.ndarray | None = None
        if slot_offsets is not None:
            slots = np.asarray(slot_offsets, dtype=np.float64)
            if slots.ndim != 2 or slots.shape[1] != 2 or slots.shape[0] == 0 or not np.all(np.isfinite(slots)):
                raise ConfigError(f"goal-seeker slot_offsets must be (K, 2) finite offsets [m], got {slot_offsets!r}")
            self.slots = slots
        for name, value in (("follower_v_max", follower_v_max), ("follower_accel_max", follower_accel_max)):
            if value is not None and not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise ConfigError(f"goal-seeker {name} must be a finite number > 0 or None, got {value!r}")
        if not (isinstance(slot_speed_fraction, (int, float)) and 0 < slot_speed_fraction <= 1):
            raise ConfigError(f"goal-seeker slot_speed_fraction must be in (0, 1], got {slot_speed_fraction!r}")
        if not (isinstance(icr_margin, (int, float)) and np.isfinite(icr_margin) and icr_margin >= 0):
            raise ConfigError(f"goal-seeker icr_margin must be a finite number >= 0, got {icr_margin!r}")
        self.follower_v_max = follower_v_max
        self.follower_accel_max = follower_accel_max
        self.slot_speed_fraction = float(slot_speed_fraction)
        self.icr_margin = float(icr_margin)
        self._turning = False
        self._status: dict[str, Any] = {}

    def reset(self, packet: SensorPacket, rng: np.random.Generator) -> None:
        super().reset(packet, rng)
        self._turning = False
        self._status = {}

    def _formation_limits(self, v: float, omega: float, err: float, packet: SensorPacket) -> tuple[float, float]:
        """Apply the formation-aware limits of the module docstring to a desired (v, omega)."""
        assert self.slots is not None
        model = ROBOT_MODELS.get(packet.model)
        vf = self.follower_v_max if self.follower_v_max is not None else packet.v_max
        af = self.follower_accel_max if self.follower_accel_max is not None else (model.accel_max if model else 0.3)
        v_slot, a_slot = self.slot_speed_fraction * vf, self.slot_speed_fraction * af
        a, b = self.slots[:, 0], self.slots[:, 1]
        r_max = float(np.max(np.hypot(a, b)))
        r_min = float(np.max(np.abs(b))) + self.icr_margin
        if self._turning and abs(err) < np.deg2rad(45.0):
            self._turning = False
        elif not self._turning and abs(err) > 0.5 * np.pi:
            self._turning = True
        if self._turning:
            v = 0.0
            omega = float(np.clip(omega, -v_slot / max(r_max, 1e-6), v_slot / max(r_max, 1e-6)))
        else:
            v = max(v, 0.0)
            omega = float(np.clip(omega, -v / r_min, v / r_min))
        speed = float(np.max(np.hypot(v - omega * b, omega * a)))
        speed = max(speed, abs(v))
        if speed > v_slot:
            v, omega = v * v_slot / speed, omega * v_slot / speed
        # slot accelerations: |(dv - domega b, domega a)| <= a_slot dt, scaling the change
        v0, w0 = float(packet.last_command[0]), float(packet.last_command[1])
        dv, dw = v - v0, omega - w0
        jump = max(float(np.max(np.hypot(dv - dw * b, dw * a))), abs(dv))
        limit = a_slot * packet.dt
        if jump > limit:
            v, omega = v0 + dv * limit / jump, w0 + dw * limit / jump
        return v, omega

    def act(self, packet: SensorPacket) -> np.ndarray:
        if packet.goal is None:
            self._status = {"mode": "idle"}
            return self.command(0.0, 0.0, packet)
        x, y, th = packet.pose_estimate
        dx, dy = packet.goal[0] - x, packet.goal[1] - y
        dist = float(np.hypot(dx, dy))
        if dist <= packet.goal_tolerance:
            self._status = {"mode": "arrived", "goal_distance": dist}
            if self.slots is not None:  # stop within the followers' acceleration limits
                v, omega = self._formation_limits(0.0, 0.0, 0.0, packet)
                return self.command(v, omega, packet)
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
        heading_scale = max(0.0, np.cos(err)) if self.slots is None else 1.0
        v = min(self.cruise_speed, packet.v_max) * heading_scale
        v *= float(np.clip((closest - 0.25) / max(self.avoid_distance - 0.25, 1e-6), 0.2, 1.0))
        v *= float(np.clip(dist / self.slow_radius, 0.2, 1.0))
        if self.slots is not None:
            v, omega = self._formation_limits(v, omega, err, packet)
        self._status = {"mode": "turn" if self._turning else "seek", "goal_distance": dist, "heading_error": err}
        return self.command(v, omega, packet)

    def status(self) -> dict[str, Any]:
        return dict(self._status)


register("goal-seeker", GoalSeeker, "leader: drive to the goal, turn away from sonar returns (example)")
