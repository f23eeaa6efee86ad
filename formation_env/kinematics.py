"""Unicycle kinematics (Fujimori et al. 2018, Eq. 1) with speed and acceleration limits.

    x_dot = v cos(theta),  y_dot = v sin(theta),  theta_dot = omega

Integration is exact for a command held constant over the step (zero-order hold): the robot
moves along a circular arc of radius v / omega (a straight segment when omega = 0). All functions
are pure, batched over any leading dimensions, and use SI units (m, rad, s).
"""

from __future__ import annotations

import math

import numpy as np

from formation_env.kernels import motion

_TWO_PI = 2.0 * math.pi


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """Wrap angles [rad] to [-pi, pi)."""
    if isinstance(angle, float):  # Python or NumPy float scalar: the same operations in scalar form (the same
        # result: floor modulo as in NumPy), without the array round trip (the navigator calls this per step)
        return np.float64((float(angle) + math.pi) % _TWO_PI - math.pi)
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def integrate_arc(pose: np.ndarray, v: np.ndarray, omega: np.ndarray, dt: float) -> np.ndarray:
    """Advance poses exactly along the arc of a constant (v, omega) command.

    Args:
        pose: (..., 3) array of (x [m], y [m], theta [rad]).
        v: (...) linear speed [m/s].
        omega: (...) angular speed [rad/s].
        dt: duration [s].

    Returns:
        (..., 3) new poses, heading wrapped to [-pi, pi). The chord factor sin(h)/h, h = omega dt / 2,
        uses its Taylor series 1 - h^2/6 when |omega dt| < 1e-9.
    """
    pose = np.asarray(pose, dtype=np.float64)
    shape = np.broadcast_shapes(pose.shape[:-1], np.shape(v), np.shape(omega))
    flat_pose = np.ascontiguousarray(np.broadcast_to(pose, shape + (3,))).reshape(-1, 3)
    out = np.empty_like(flat_pose)
    motion.integrate_arcs(flat_pose, _flat(v, shape), _flat(omega, shape), float(dt), out)
    return out.reshape(shape + (3,))


def _flat(a: np.ndarray | float, shape: tuple[int, ...]) -> np.ndarray:
    return np.ascontiguousarray(np.broadcast_to(np.asarray(a, dtype=np.float64), shape)).reshape(-1)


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
        (..., 2) executed command: the speed limits first, then |v - v_prev| <= accel_max dt and
        |omega - omega_prev| <= alpha_max dt.
    """
    command = np.asarray(command, dtype=np.float64)
    previous = np.asarray(previous, dtype=np.float64)
    shape = np.broadcast_shapes(command.shape[:-1], previous.shape[:-1], np.shape(v_max), np.shape(omega_max),
                                np.shape(accel_max), np.shape(alpha_max))
    limits = np.stack([_flat(x, shape) for x in (v_max, omega_max, accel_max, alpha_max)], -1)
    out = np.empty((limits.shape[0], 2))
    motion.limit_commands(np.ascontiguousarray(np.broadcast_to(command, shape + (2,))).reshape(-1, 2),
                          np.ascontiguousarray(np.broadcast_to(previous, shape + (2,))).reshape(-1, 2),
                          limits, float(dt), out)
    return out.reshape(shape + (2,))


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
