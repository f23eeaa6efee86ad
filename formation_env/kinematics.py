"""Unicycle kinematics (Fujimori et al. 2018, Eq. 1) with speed and acceleration limits.

    x_dot = v cos(theta),  y_dot = v sin(theta),  theta_dot = omega

Integration is exact for a command held constant over the step (zero-order hold): the robot
moves along a circular arc of radius v / omega (a straight segment when omega = 0). All functions
are pure, batched over any leading dimensions, and use SI units (m, rad, s).
"""

from __future__ import annotations

import numpy as np

_SMALL_OMEGA = 1e-9


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """Wrap angles [rad] to [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def integrate_arc(pose: np.ndarray, v: np.ndarray, omega: np.ndarray, dt: float) -> np.ndarray:
    """Advance poses exactly along the arc of a constant (v, omega) command.

    Args:
        pose: (..., 3) array of (x [m], y [m], theta [rad]).
        v: (...) linear speed [m/s].
        omega: (...) angular speed [rad/s].
        dt: duration [s].

    Returns:
        (..., 3) new poses, heading wrapped to [-pi, pi).
    """
    theta = pose[..., 2]
    dtheta = omega * dt
    small = np.abs(dtheta) < _SMALL_OMEGA
    safe_dtheta = np.where(small, 1.0, dtheta)
    # chord factor sin(dtheta/2)/(dtheta/2) -> 1 for straight motion; exact for arcs
    half = 0.5 * dtheta
    chord = np.where(small, 1.0 - half * half / 6.0, np.sin(half) / (0.5 * safe_dtheta))
    distance = v * dt * chord
    mid = theta + half
    out = np.empty(np.broadcast_shapes(pose.shape, np.shape(v) + (3,)), dtype=np.float64)
    out[..., 0] = pose[..., 0] + distance * np.cos(mid)
    out[..., 1] = pose[..., 1] + distance * np.sin(mid)
    out[..., 2] = wrap_angle(theta + dtheta)
    return out


def limit_command(
    command: np.ndarray,
    previous: np.ndarray,
    v_max: np.ndarray,
    omega_max: np.ndarray,
    accel_max: np.ndarray,
    alpha_max: np.ndarray,
    dt: float,
) -> np.ndarray:
    """Apply |v| <= v_max, |omega| <= omega_max and optional acceleration limits.

    Args:
        command: (..., 2) requested (v [m/s], omega [rad/s]).
        previous: (..., 2) command executed in the previous step.
        v_max, omega_max: (...) speed limits [m/s], [rad/s] (broadcast against command[..., 0]).
        accel_max, alpha_max: (...) linear [m/s^2] and angular [rad/s^2] acceleration limits;
            ``np.inf`` disables a limit.
        dt: control period [s].

    Returns:
        (..., 2) executed command.
    """
    v = np.clip(command[..., 0], -v_max, v_max)
    w = np.clip(command[..., 1], -omega_max, omega_max)
    dv = accel_max * dt
    dw = alpha_max * dt
    v = np.clip(v, previous[..., 0] - dv, previous[..., 0] + dv)
    w = np.clip(w, previous[..., 1] - dw, previous[..., 1] + dw)
    return np.stack([v, w], axis=-1)


def wheel_speeds(v: np.ndarray, omega: np.ndarray, wheel_radius: np.ndarray, track: np.ndarray) -> np.ndarray:
    """Differential-drive wheel angular speeds (left, right) [rad/s] for a body command."""
    left = (v - 0.5 * track * omega) / wheel_radius
    right = (v + 0.5 * track * omega) / wheel_radius
    return np.stack([left, right], axis=-1)


def body_velocity(wheels: np.ndarray, wheel_radius: np.ndarray, track: np.ndarray) -> np.ndarray:
    """Inverse of :func:`wheel_speeds`: (v [m/s], omega [rad/s]) from (left, right) [rad/s]."""
    left = wheels[..., 0] * wheel_radius
    right = wheels[..., 1] * wheel_radius
    return np.stack([0.5 * (left + right), (right - left) / track], axis=-1)
