"""N-r-mode Position Approach of [S0] (Eqs. 7-8) and the approach command. Units: m, rad, s."""

from __future__ import annotations

import math

import numpy as np

from formation_env.kinematics import wrap_angle


def approach_target(pose: np.ndarray, d_f: float, side: float = -1.0) -> np.ndarray:
    """Eq. 7: P = p_f1 + sqrt(2) d_f1 (cos, sin)(theta_f1 - pi/4), at t_k3.

    With F1 in line a distance d_f1 behind F2, P lies d_f1 to the right of F2: the right angle of
    the isosceles triangle (F1, F2, P) is at F2. ``side`` = +1 mirrors it (P to the left, angle
    theta_f1 + pi/4) for a follower whose original slot is left of its Line leader.
    """
    r = math.sqrt(2.0) * d_f
    ang = float(pose[2]) + math.copysign(math.pi / 4.0, side)
    return np.array([pose[0] + r * math.cos(ang), pose[1] + r * math.sin(ang)])


def target_heading(target_k3: np.ndarray, goal: np.ndarray) -> float:
    """theta_p of Eq. 8: bearing from P(t_k3) to the leader's goal (atan2, seed_facts)."""
    return float(math.atan2(goal[1] - target_k3[1], goal[0] - target_k3[0]))


def drift_target(target: np.ndarray, theta_p: float, v0: float, ts: float) -> np.ndarray:
    """Eq. 8: P(k) = P(k-1) + v0 Ts (cos, sin)(theta_p)."""
    return np.array([target[0] + v0 * ts * math.cos(theta_p), target[1] + v0 * ts * math.sin(theta_p)])


def clamped_bearing(bearing: float, reference: float, side: float, max_cut: float) -> float:
    """``bearing`` [rad], turned back to at most ``max_cut`` [rad] from ``reference`` towards ``side``
    (+1 left, -1 right); unchanged on the other side [RECON]."""
    dev = float(wrap_angle(bearing - reference))
    if side * dev > max_cut:
        return float(wrap_angle(reference + side * max_cut))
    return bearing


def line_bearing(pose: np.ndarray, aim: np.ndarray, theta_p: float, lookahead: float, max_angle: float) -> float:
    """Course [rad] towards ``aim`` that joins the line through it along ``theta_p`` before arriving [RECON].

    In P's frame (x along ``theta_p``), with ``aim`` a [m] ahead and e [m] to the left of the robot, the
    course is theta_p + atan2(e, max(a, ``lookahead``)), at most ``max_angle`` [rad] off theta_p: far
    behind the aim point it is the straight bearing to it; within ``lookahead`` it steers onto the line
    through it, so the sideways offset is gone by the time the robot is abreast of the point (a unicycle
    cannot step sideways once it is there), and the course never turns across the formation's track.
    """
    u = np.array([math.cos(theta_p), math.sin(theta_p)])
    rel = np.asarray(aim, dtype=np.float64)[:2] - np.asarray(pose, dtype=np.float64)[:2]
    a = float(rel @ u)
    e = float(u[0] * rel[1] - u[1] * rel[0])
    dev = float(np.clip(math.atan2(e, max(a, lookahead)), -max_angle, max_angle))
    return float(wrap_angle(theta_p + dev))


def approach_command(
    pose: np.ndarray, target: np.ndarray, v_max: float, heading_gain: float, bearing: float | None = None
) -> tuple[float, float]:
    """Drive towards P at the maximum linear speed ([S0]), turning with ``heading_gain`` [1/s].

    The speed is scaled by max(0, cos(heading error)) so that the robot turns first when P is
    beside or behind it [RECON]. ``bearing`` [rad], when given, replaces the bearing to ``target``.
    """
    dx, dy = float(target[0] - pose[0]), float(target[1] - pose[1])
    if bearing is None:
        bearing = math.atan2(dy, dx)
    err = float(wrap_angle(bearing - float(pose[2])))
    v = v_max * max(0.0, math.cos(err))
    return v, heading_gain * err
