"""Unicycle motion (Fujimori et al. 2018, Eq. 1): command limits, exact arc integration, body boxes.

Scalar ``@jit`` functions hold the formulas once; the array kernels below apply them to flat
arrays and are what :mod:`formation_env.kinematics`, :func:`formation_env.geometry.body_boxes` and
the fused step kernel (:mod:`formation_env.kernels.step`) call. SI units: m, rad, s.
"""

from __future__ import annotations

import math

import numpy as np

from formation_env.kernels import jit

SMALL_DTHETA = 1e-9
"""|omega dt| [rad] below which the arc's chord factor uses its Taylor series."""

_TWO_PI = 2.0 * math.pi


@jit
def wrap(angle: float) -> float:
    """Angle [rad] wrapped to [-pi, pi) (same rounding as NumPy's ``(a + pi) % 2pi - pi``)."""
    return (angle + math.pi) % _TWO_PI - math.pi


@jit
def clip(value: float, low: float, high: float) -> float:
    """``value`` limited to [low, high] (NaN stays NaN, as with ``np.clip``)."""
    if value < low:
        return low
    if value > high:
        return high
    return value


@jit
def arc(x: float, y: float, theta: float, v: float, omega: float, dt: float) -> tuple[float, float, float]:
    """Pose after ``dt`` [s] along the arc of the constant command (v [m/s], omega [rad/s])."""
    dtheta = omega * dt
    half = 0.5 * dtheta
    if abs(dtheta) < SMALL_DTHETA:
        chord = 1.0 - half * half / 6.0
    else:
        chord = math.sin(half) / half
    distance = v * dt * chord
    mid = theta + half
    return x + distance * math.cos(mid), y + distance * math.sin(mid), wrap(theta + dtheta)


@jit
def integrate_arcs(pose: np.ndarray, v: np.ndarray, omega: np.ndarray, dt: float, out: np.ndarray) -> None:
    """Flat kernel of :func:`formation_env.kinematics.integrate_arc`: pose, out (M, 3); v, omega (M,)."""
    for m in range(pose.shape[0]):
        out[m, 0], out[m, 1], out[m, 2] = arc(pose[m, 0], pose[m, 1], pose[m, 2], v[m], omega[m], dt)


@jit
def limit_commands(command: np.ndarray, previous: np.ndarray, limits: np.ndarray, dt: float, out: np.ndarray) -> None:
    """Flat kernel of :func:`formation_env.kinematics.limit_command`.

    command, previous, out: (M, 2) (v, omega); limits: (M, 4) v_max, omega_max, accel_max,
    alpha_max (inf disables an acceleration limit).
    """
    for m in range(command.shape[0]):
        v = clip(command[m, 0], -limits[m, 0], limits[m, 0])
        w = clip(command[m, 1], -limits[m, 1], limits[m, 1])
        dv, dw = limits[m, 2] * dt, limits[m, 3] * dt
        out[m, 0] = clip(v, previous[m, 0] - dv, previous[m, 0] + dv)
        out[m, 1] = clip(w, previous[m, 1] - dw, previous[m, 1] + dw)


@jit
def box_of(x: float, y: float, theta: float, half_length: float, half_width: float, center_offset: float,
           out: np.ndarray) -> None:
    """Write the body box (cx, cy, theta, half_length, half_width) of a robot at pose (x, y, theta)."""
    out[0] = x + center_offset * math.cos(theta)
    out[1] = y + center_offset * math.sin(theta)
    out[2] = theta
    out[3] = half_length
    out[4] = half_width


@jit
def body_boxes(poses: np.ndarray, body: np.ndarray, out: np.ndarray) -> None:
    """poses (B, N, 3); body (N, 3) half_length, half_width, center_offset [m]; out (B, N, 5)."""
    for b in range(poses.shape[0]):
        for i in range(poses.shape[1]):
            box_of(poses[b, i, 0], poses[b, i, 1], poses[b, i, 2], body[i, 0], body[i, 1], body[i, 2], out[b, i])


@jit
def advance(actions: np.ndarray, previous: np.ndarray, pose: np.ndarray, limits: np.ndarray, body: np.ndarray,
            dt: float, command_out: np.ndarray, pose_out: np.ndarray, boxes_out: np.ndarray) -> None:
    """One control period of B x N robots from normalised actions.

    actions: (B, N, 2) in [-1, 1] (clipped here) times (v_max, omega_max); previous: (B, N, 2) the
    command executed last step; pose: (B, N, 3); limits: (N, 4) v_max [m/s], omega_max [rad/s],
    accel_max [m/s^2], alpha_max [rad/s^2]; body: (N, 3) as in :func:`body_boxes`. Writes the
    executed command (B, N, 2), the new pose (B, N, 3) and the body boxes (B, N, 5).
    """
    for b in range(actions.shape[0]):
        for i in range(actions.shape[1]):
            vmax, wmax = limits[i, 0], limits[i, 1]
            v = clip(clip(actions[b, i, 0], -1.0, 1.0) * vmax, -vmax, vmax)
            w = clip(clip(actions[b, i, 1], -1.0, 1.0) * wmax, -wmax, wmax)
            dv, dw = limits[i, 2] * dt, limits[i, 3] * dt
            v = clip(v, previous[b, i, 0] - dv, previous[b, i, 0] + dv)
            w = clip(w, previous[b, i, 1] - dw, previous[b, i, 1] + dw)
            command_out[b, i, 0], command_out[b, i, 1] = v, w
            x, y, th = arc(pose[b, i, 0], pose[b, i, 1], pose[b, i, 2], v, w, dt)
            pose_out[b, i, 0], pose_out[b, i, 1], pose_out[b, i, 2] = x, y, th
            box_of(x, y, th, body[i, 0], body[i, 1], body[i, 2], boxes_out[b, i])
