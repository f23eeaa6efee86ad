"""Static-echo memory of a follower: which sonar echoes stay put in the world frame [RECON].

A follower knows its own dead-reckoned pose, so it can place every echo in the world frame. The
leader moves at about v0; an obstacle does not. An echo that lies within ``radius`` of an echo seen
at least ``min_age`` earlier is *static*: an obstacle, not the leader (while the leader is known to be
moving). The navigator uses this to keep its Leader Estimate off obstacle echoes and to count such
readings in the leader's cones as obstacle detections. Units: m, rad, s.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from formation_env.kernels import navigator_sonar as _k
from formation_env.policies.navigator import fastpath


def _reference():  # noqa: ANN202 - the reference module, imported on first use
    from formation_env.policies.navigator import reference

    return reference


def echo_points(pose: np.ndarray, ranges: np.ndarray, fired: np.ndarray, angles: np.ndarray,
                positions: np.ndarray, range_max: float) -> np.ndarray:
    """(S, 2) world-frame echo points [m] on the sonar axes (NaN where a sonar saw nothing / did not fire).

    Args:
        pose: (x, y, theta) dead-reckoned [m, rad]; ranges: (S,) raw readings [m]; fired: (S,) bool;
        angles: (S,) mounting angles [rad]; positions: (S, 2) transducer positions [m];
        range_max: readings at or beyond this are "nothing seen" [m].
    """
    if fastpath.REFERENCE:
        return _reference().echo_points(pose, ranges, fired, angles, positions, range_max)
    angles = np.asarray(angles, dtype=np.float64)
    ranges_a = np.asarray(ranges, dtype=np.float64)
    fired_a = np.asarray(fired, dtype=bool)
    positions_a = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    if angles.ndim != 1 or ranges_a.shape != angles.shape or fired_a.shape != angles.shape \
            or positions_a.shape[0] != angles.size:
        return _reference().echo_points(pose, ranges, fired, angles, positions, range_max)  # NumPy's broadcasting
    out = np.empty((angles.size, 2))
    _k.echo_points_kernel(float(pose[0]), float(pose[1]), float(pose[2]), ranges_a, fired_a, angles, positions_a,
                          float(range_max), out)
    return out


class StaticEchoMemory:
    """Echo points of the last ``horizon`` seconds and the test "seen here ``min_age`` s ago".

    Args:
        horizon: how long echoes are kept [s] (> ``min_age``).
        min_age: an echo counts as static when a stored echo at least this old lies within ``radius`` [s].
        radius: match distance [m]. Rule (config): half the leader's travel in ``min_age`` at v0.
    """

    def __init__(self, horizon: float, min_age: float, radius: float) -> None:
        if not (horizon > min_age > 0.0) or radius <= 0.0:
            raise ValueError(
                f"StaticEchoMemory: need horizon > min_age > 0 and radius > 0, got horizon={horizon!r}, "
                f"min_age={min_age!r}, radius={radius!r}"
            )
        self.horizon = float(horizon)
        self.min_age = float(min_age)
        self.radius = float(radius)
        self._store: deque[tuple[float, np.ndarray]] = deque()

    def clear(self) -> None:
        self._store.clear()

    def update(self, t: float, points: np.ndarray) -> np.ndarray:
        """Store this step's echo points and return the (S,) bool mask of those that are static."""
        if fastpath.REFERENCE:
            return _reference().StaticEchoMemory.update(self, t, points)
        points = np.asarray(points, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 2:  # (stored points passed this check when they came in)
            return _reference().StaticEchoMemory.update(self, t, points)
        while self._store and t - self._store[0][0] > self.horizon:
            self._store.popleft()
        old = [p for (ts, p) in self._store if t - ts >= self.min_age]
        static = np.zeros(points.shape[0], dtype=bool)
        if old:
            ref = old[0] if len(old) == 1 else np.concatenate(old, axis=0)
            _k.static_match_kernel(points, ref, ref.shape[0], self.radius**2, static)
        self._store.append((float(t), points.copy()))
        return static
