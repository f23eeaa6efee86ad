"""The navigator's readable pure-NumPy reference implementations (issue 14).

These are the original implementations of the per-step functions of ``sonar``, ``estimate``,
``echoes``, ``avoidance`` and ``smi`` that the fast path replaces, kept verbatim (only renamed imports;
the docstrings point to the public functions, which keep the documentation) as the specification of
the compiled fast path in :mod:`formation_env.kernels.navigator_sonar`. The public functions of those
modules call these when :func:`formation_env.policies.navigator.fastpath.use_reference` is on; the
equality tests run both in one process. Do not call them in production code. Units: m, rad, s.
"""

from __future__ import annotations

import math

import numpy as np

from formation_env.errors import ConfigError
from formation_env.kinematics import wrap_angle
from formation_env.policies.navigator.avoidance import SonarGroups
from formation_env.policies.navigator.config import (
    FLAG_BACK,
    FLAG_FRONT,
    FLAG_FRONT_LEFT,
    FLAG_FRONT_RIGHT,
    FLAG_LEFT,
    FLAG_LEFT_FRONT_RIGHT,
    FLAG_LEFT_RIGHT,
    FLAG_RIGHT,
)
from formation_env.policies.navigator.sonar import LeaderMeasurement

# -------------------- from sonar.py

def _check_angles(angles: np.ndarray) -> np.ndarray:
    angles = np.asarray(angles, dtype=np.float64)
    if angles.ndim != 1 or angles.size == 0:
        raise ConfigError(f"sonar_angles: expected a non-empty 1-D array, got shape {angles.shape}")
    if angles.size > 1 and not np.all(np.diff(angles) < 0):
        raise ConfigError(
            f"sonar_angles = {np.degrees(angles).round(1).tolist()} deg: must strictly decrease "
            "with the index (index 0 = leftmost)"
        )
    return angles


def centre_ranges(
    ranges: np.ndarray, angles: np.ndarray, positions: np.ndarray, echo_depth: float
) -> np.ndarray:
    """Reference of ``sonar.centre_ranges`` (documented there)."""
    angles = np.asarray(angles, dtype=np.float64)
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    along = positions[:, 0] * np.cos(angles) + positions[:, 1] * np.sin(angles)
    return np.asarray(ranges, dtype=np.float64) + along + echo_depth


def eq3_weights(
    ranges: np.ndarray,
    fired: np.ndarray,
    n_l: int,
    n_u: int,
    predicted_distance: float | None = None,
    gate: float = np.inf,
    base_weights: np.ndarray | None = None,
) -> np.ndarray:
    """Reference of ``sonar.eq3_weights`` (documented there)."""
    ranges = np.asarray(ranges, dtype=np.float64)
    fired = np.asarray(fired, dtype=bool)
    index = np.arange(ranges.size)
    mask = (index >= n_l) & (index <= n_u) & fired & np.isfinite(ranges)
    if predicted_distance is not None:
        mask &= np.abs(ranges - predicted_distance) <= gate
    base = np.ones(ranges.size) if base_weights is None else np.asarray(base_weights, dtype=np.float64)
    return np.where(mask, base, 0.0)


def measure_leader(ranges: np.ndarray, angles: np.ndarray, weights: np.ndarray) -> LeaderMeasurement | None:
    """Reference of ``sonar.measure_leader`` (documented there)."""
    weights = np.asarray(weights, dtype=np.float64)
    total = float(weights.sum())
    if total <= 0.0:
        return None
    d = float(np.dot(weights, ranges) / total)
    g = float(np.dot(weights, angles) / total)
    return LeaderMeasurement(distance=d, bearing=g, weights=weights, count=int(np.count_nonzero(weights)))


def assign_sonars(angles: np.ndarray, bearing: float, half_width: float) -> tuple[int, int]:
    """Reference of ``sonar.assign_sonars`` (documented there)."""
    angles = _check_angles(angles)
    err = np.abs(np.angle(np.exp(1j * (angles - bearing))))
    inside = np.flatnonzero(err <= half_width)
    if inside.size == 0:
        nearest = int(np.argmin(err))
        return nearest, nearest
    return int(inside.min()), int(inside.max())


def visibility_bearing(
    centre: np.ndarray,
    angles: np.ndarray,
    candidates: np.ndarray,
    predicted_distance: float,
    gate: float,
    half_visibility: float,
    predicted_bearing: float,
    clear_gate: float | None = None,
) -> tuple[float, np.ndarray] | None:
    """Reference of ``sonar.visibility_bearing`` (documented there)."""
    angles = _check_angles(angles)
    centre = np.asarray(centre, dtype=np.float64)
    count = angles.size
    seen = np.asarray(candidates, dtype=bool) & (np.abs(centre - predicted_distance) <= gate)
    if not seen.any():
        return None
    idx = np.flatnonzero(seen)
    runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
    best = min(runs, key=lambda r: float(np.min(np.abs(angles[r] - predicted_bearing))))
    i_a, i_b = int(best[0]), int(best[-1])
    lower = angles[i_a] - half_visibility
    upper = angles[i_b] + half_visibility
    clear = centre > predicted_distance + (gate if clear_gate is None else clear_gate)
    if i_b + 1 < count and clear[i_b + 1]:
        lower = max(lower, angles[i_b + 1] + half_visibility)
    if i_a - 1 >= 0 and clear[i_a - 1]:
        upper = min(upper, angles[i_a - 1] - half_visibility)
    run = np.zeros(count, dtype=bool)
    run[i_a:i_b + 1] = True
    return 0.5 * (lower + upper), run


def predicted_readings(
    distance: float,
    bearing: float,
    angles: np.ndarray,
    positions: np.ndarray,
    half_cone: float,
    body_radius: float,
) -> np.ndarray:
    """Reference of ``sonar.predicted_readings`` (documented there)."""
    angles = np.asarray(angles, dtype=np.float64)
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    cx = distance * np.cos(bearing) - positions[:, 0]
    cy = distance * np.sin(bearing) - positions[:, 1]
    dist = np.hypot(cx, cy)
    off = np.abs(np.angle(np.exp(1j * (np.arctan2(cy, cx) - angles))))
    delta = np.maximum(off - half_cone, 0.0)
    lateral = dist * np.sin(np.minimum(delta, np.pi / 2))
    inside = (lateral < body_radius) & (delta < np.pi / 2)
    chord = np.sqrt(np.maximum(body_radius**2 - lateral**2, 0.0))
    return np.where(inside, np.maximum(dist * np.cos(np.minimum(delta, np.pi / 2)) - chord, 0.0), np.inf)


# -------------------- from estimate.py

class LeaderEstimate:
    """Reference of the methods of ``estimate.LeaderEstimate`` that the fast path replaces (called unbound
    on an ``estimate.LeaderEstimate``, whose ``__init__`` sets the state they use)."""

    def propagate(self) -> None:
        """N-f prediction between fixes: constant velocity (speed, theta) for one sample."""
        self.position = self.position + self.speed * self.ts * np.array(
            [np.cos(self.theta), np.sin(self.theta)]
        )

    def correct(self, fix: np.ndarray | None, gain: float) -> None:
        """Reference of ``estimate.LeaderEstimate.correct`` (documented there)."""
        if fix is not None:
            self.position = self.position + gain * (np.asarray(fix, dtype=np.float64) - self.position)
        self._history.append(self.position.copy())
        if len(self._history) <= self.window:
            return
        span = len(self._history) - 1
        disp = self.position - self._history[0]
        dist = float(np.hypot(disp[0], disp[1]))
        if dist >= self.min_travel * self.v0 * span * self.ts:
            heading = float(np.arctan2(disp[1], disp[0]))
            step = self.speed_gain * float(wrap_angle(heading - self.theta))
            limit = self.max_turn_rate * self.ts
            self.theta = float(wrap_angle(self.theta + float(np.clip(step, -limit, limit))))
        self._headings.append(self.theta)
        if len(self._headings) > self.window:
            self.rate = float(wrap_angle(self.theta - self._headings[0])) / ((len(self._headings) - 1) * self.ts)
        # speed along the estimated heading (the magnitude would be biased upwards by fix noise)
        along = float(disp[0] * np.cos(self.theta) + disp[1] * np.sin(self.theta))
        sample = min(max(0.0, along) / (span * self.ts), self.v_cap)
        self.speed += self.speed_gain * (sample - self.speed)

    def predicted_heading(self, lead: float) -> float:
        """Reference of ``estimate.LeaderEstimate.predicted_heading`` (documented there)."""
        rate = float(np.clip(self.rate, -self.max_turn_rate, self.max_turn_rate))
        return float(wrap_angle(self.theta + rate * lead))


# -------------------- from echoes.py

def echo_points(pose: np.ndarray, ranges: np.ndarray, fired: np.ndarray, angles: np.ndarray,
                positions: np.ndarray, range_max: float) -> np.ndarray:
    """Reference of ``echoes.echo_points`` (documented there)."""
    ranges = np.asarray(ranges, dtype=np.float64)
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    c, s = float(np.cos(pose[2])), float(np.sin(pose[2]))
    tx = pose[0] + c * positions[:, 0] - s * positions[:, 1]
    ty = pose[1] + s * positions[:, 0] + c * positions[:, 1]
    ang = pose[2] + np.asarray(angles, dtype=np.float64)
    ok = np.asarray(fired, dtype=bool) & np.isfinite(ranges) & (ranges < range_max)
    pts = np.stack([tx + ranges * np.cos(ang), ty + ranges * np.sin(ang)], axis=1)
    pts[~ok] = np.nan
    return pts


class StaticEchoMemory:
    """Reference of ``echoes.StaticEchoMemory.update`` (called unbound on an ``echoes.StaticEchoMemory``)."""

    def update(self, t: float, points: np.ndarray) -> np.ndarray:
        """Store this step's echo points and return the (S,) bool mask of those that are static."""
        points = np.asarray(points, dtype=np.float64)
        while self._store and t - self._store[0][0] > self.horizon:
            self._store.popleft()
        old = [p for (ts, p) in self._store if t - ts >= self.min_age]
        static = np.zeros(points.shape[0], dtype=bool)
        valid = np.isfinite(points[:, 0])
        if old and valid.any():
            ref = np.concatenate(old, axis=0)
            ref = ref[np.isfinite(ref[:, 0])]
            if ref.size:
                d2 = ((points[valid, None, :] - ref[None, :, :]) ** 2).sum(axis=2)
                static[valid] = d2.min(axis=1) <= self.radius**2
        self._store.append((float(t), points.copy()))
        return static


# -------------------- from avoidance.py

def detect_obstacles(
    ranges: np.ndarray,
    thresholds: np.ndarray,
    tracking: np.ndarray | None = None,
    leader_ranges: np.ndarray | None = None,
    gate: float = 0.0,
) -> np.ndarray:
    """Reference of ``avoidance.detect_obstacles`` (documented there)."""
    ranges = np.asarray(ranges, dtype=np.float64)
    hit = ranges < thresholds
    if tracking is not None:
        tracking = np.asarray(tracking, dtype=bool)
        closer = np.zeros_like(hit) if leader_ranges is None else ranges < (np.asarray(leader_ranges) - gate)
        hit = np.where(tracking, hit & closer, hit)
    return hit


def classify(
    detected: np.ndarray, groups: SonarGroups, ranges: np.ndarray, back_distance: float
) -> int | None:
    """Reference of ``avoidance.classify`` (documented there)."""
    detected = np.asarray(detected, dtype=bool)
    if not detected.any():
        return None
    ranges = np.asarray(ranges, dtype=np.float64)
    if np.any(detected & groups.front & (ranges < back_distance)):
        return FLAG_BACK
    left = bool(np.any(detected & groups.left))
    front = bool(np.any(detected & groups.front))
    right = bool(np.any(detected & groups.right))
    table = {
        (False, True, False): FLAG_FRONT,
        (True, False, False): FLAG_LEFT,
        (False, False, True): FLAG_RIGHT,
        (True, True, False): FLAG_FRONT_LEFT,
        (False, True, True): FLAG_FRONT_RIGHT,
        (True, True, True): FLAG_LEFT_FRONT_RIGHT,
        (True, False, True): FLAG_LEFT_RIGHT,
    }
    return table[(left, front, right)]


# -------------------- from smi.py

def smi_command(
    d: float,
    gamma: float,
    d_ref: float,
    gamma_ref: float,
    v_leader: float,
    theta_leader: float,
    theta_follower: float,
    k_d: float,
    k_gamma: float,
    min_cos: float = 0.3,
    d_min: float = 0.05,
) -> tuple[float, float]:
    """Reference of ``smi.smi_command`` (documented there)."""
    beta = float(wrap_angle(theta_leader - theta_follower - gamma))
    c = math.cos(gamma)
    if abs(c) < min_cos:
        c = math.copysign(min_cos, c if c != 0.0 else 1.0)
    v = (v_leader * math.cos(beta) - k_d * (d_ref - d)) / c
    e_gamma = float(wrap_angle(gamma_ref - gamma))
    omega = (v_leader * math.sin(beta) + v * math.sin(gamma)) / max(d, d_min) - k_gamma * e_gamma
    return v, omega

