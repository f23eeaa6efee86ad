"""The flat observation vector of every robot (layout: :func:`formation_env.observations.observation_layout`)."""

from __future__ import annotations

import math

import numpy as np

from formation_env.kernels import jit
from formation_env.kernels.motion import wrap


@jit
def _put(out: np.ndarray, k: int, value: float, low: np.ndarray, high: np.ndarray) -> None:
    lo, hi = np.float64(low[k]), np.float64(high[k])
    out[k] = lo if value < lo else (hi if value > hi else value)


@jit
def fill_observations(sonar_ranges: np.ndarray, sonar_fired: np.ndarray, velocity: np.ndarray,
                      estimate: np.ndarray, offset: np.ndarray, leader: np.ndarray, goal: np.ndarray,
                      sonar_scale: np.ndarray, valid: np.ndarray, velocity_scale: np.ndarray, frame: np.ndarray,
                      starts: np.ndarray, low: np.ndarray, high: np.ndarray, out: np.ndarray) -> None:
    """Write the (B, N, D) float32 observations, each component clipped to [low, high].

    sonar_ranges (B, N, S) [m]; sonar_fired (B, N, S) bool; velocity (B, N, 2) measured (v, omega);
    estimate (B, N, 3) own pose estimates; offset (B, N, 2) formation offsets [m]; leader (B, N)
    int (-1: none); goal (B, 2) [m] (NaN: none); sonar_scale (N, S) [1/m]; valid (N, S) bool;
    velocity_scale (N, 2); frame (5,): position scale L [m], arena centre x, y and half sizes x, y
    [m]; starts (6,): first index of sonar_ranges, velocity, reference, and of the optional pose,
    goal and leader blocks (-1 when absent).
    """
    s_count = sonar_ranges.shape[2]
    scale = frame[0]
    n = sonar_ranges.shape[1]
    for b in range(sonar_ranges.shape[0]):
        has_goal = np.isfinite(goal[b, 0]) and np.isfinite(goal[b, 1])
        for i in range(n):
            o = out[b, i]
            o[:] = 0.0
            k0 = starts[0]
            for s in range(s_count):
                _put(o, k0 + s, sonar_ranges[b, i, s] * sonar_scale[i, s], low, high)
                _put(o, k0 + s_count + s, 1.0 if valid[i, s] else 0.0, low, high)
                _put(o, k0 + 2 * s_count + s, 1.0 if sonar_fired[b, i, s] else 0.0, low, high)
            kv = starts[1]
            _put(o, kv, velocity[b, i, 0] * velocity_scale[i, 0], low, high)
            _put(o, kv + 1, velocity[b, i, 1] * velocity_scale[i, 1], low, high)
            _put(o, kv + 2, 1.0 if i == 0 else 0.0, low, high)
            kr = starts[2]
            if i > 0:
                ox, oy = offset[b, i, 0], offset[b, i, 1]
                bearing = math.atan2(-oy, -ox)
                _put(o, kr, ox / scale, low, high)
                _put(o, kr + 1, oy / scale, low, high)
                _put(o, kr + 2, math.hypot(ox, oy) / scale, low, high)
                _put(o, kr + 3, math.cos(bearing), low, high)
                _put(o, kr + 4, math.sin(bearing), low, high)
            ex, ey, eth = estimate[b, i, 0], estimate[b, i, 1], estimate[b, i, 2]
            c, sn = math.cos(eth), math.sin(eth)
            kp = starts[3]
            if kp >= 0:
                _put(o, kp, (ex - frame[1]) / frame[3], low, high)
                _put(o, kp + 1, (ey - frame[2]) / frame[4], low, high)
                _put(o, kp + 2, c, low, high)
                _put(o, kp + 3, sn, low, high)
            kg = starts[4]
            if kg >= 0 and has_goal:
                gx, gy = goal[b, 0] - ex, goal[b, 1] - ey
                _put(o, kg, (c * gx + sn * gy) / scale, low, high)
                _put(o, kg + 1, (-sn * gx + c * gy) / scale, low, high)
                _put(o, kg + 2, 1.0, low, high)
            kl = starts[5]
            j = leader[b, i]
            if kl >= 0 and j >= 0:
                lx, ly = estimate[b, j, 0] - ex, estimate[b, j, 1] - ey
                dth = wrap(estimate[b, j, 2] - eth)
                _put(o, kl, (c * lx + sn * ly) / scale, low, high)
                _put(o, kl + 1, (-sn * lx + c * ly) / scale, low, high)
                _put(o, kl + 2, math.cos(dth), low, high)
                _put(o, kl + 3, math.sin(dth), low, high)
                _put(o, kl + 4, velocity[b, j, 0] * velocity_scale[j, 0], low, high)
                _put(o, kl + 5, velocity[b, j, 1] * velocity_scale[j, 1], low, high)
                _put(o, kl + 6, 1.0, low, high)
