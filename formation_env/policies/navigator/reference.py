"""The navigator's readable pure-NumPy reference implementations (issue 14).

These are the original implementations of the per-step functions of ``sonar``, ``estimate``,
``echoes``, ``avoidance`` and ``smi``, kept verbatim (only renamed imports) as the specification of
the compiled fast path in :mod:`formation_env.kernels.navigator_sonar`. The public functions of those
modules call these when :func:`formation_env.policies.navigator.fastpath.use_reference` is on; the
equality tests run both in one process. Do not call them in production code. Units: m, rad, s.
"""

from __future__ import annotations

import math
from collections import deque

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
    NavigatorConfig,
)
from formation_env.policies.navigator.estimate import move_prediction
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
    """Centre-to-centre range to an echoing robot per sonar [m].

    A reading s_i is measured from the transducer to the echo point on the target's surface. The
    follower's formation references are centre-to-centre, so Eq. 3 is fed with
    s_i + (transducer position projected on the beam) + ``echo_depth`` (echo point to target centre).

    Args:
        ranges: (S,) raw readings [m].
        angles: (S,) mounting angles phi_i [rad].
        positions: (S, 2) transducer positions in the body frame [m].
        echo_depth: echo point to target centre [m].
    """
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
    """Weights w_i of Eq. 3 [RECON, seed_facts 2.3].

    w_i = base_i if sonar i is in n_l..n_u, fired this step, and (when a prediction is given) its
    range is within ``gate`` of ``predicted_distance``; otherwise 0.
    """
    ranges = np.asarray(ranges, dtype=np.float64)
    fired = np.asarray(fired, dtype=bool)
    index = np.arange(ranges.size)
    mask = (index >= n_l) & (index <= n_u) & fired & np.isfinite(ranges)
    if predicted_distance is not None:
        mask &= np.abs(ranges - predicted_distance) <= gate
    base = np.ones(ranges.size) if base_weights is None else np.asarray(base_weights, dtype=np.float64)
    return np.where(mask, base, 0.0)



def measure_leader(ranges: np.ndarray, angles: np.ndarray, weights: np.ndarray) -> LeaderMeasurement | None:
    """Eq. 3 of [S0]: d_f = sum(w s)/sum(w), gamma_f = sum(w phi)/sum(w).

    Args:
        ranges: (S,) ranges s_i [m] (centre-to-centre ones from :func:`centre_ranges` in the navigator).
        angles: (S,) mounting angles phi_i [rad].
        weights: (S,) w_i (zero for sonars outside the set, not fired, or gated out).

    Returns:
        The measurement, or ``None`` when every weight is zero (leader not seen this step).
    """
    weights = np.asarray(weights, dtype=np.float64)
    total = float(weights.sum())
    if total <= 0.0:
        return None
    d = float(np.dot(weights, ranges) / total)
    g = float(np.dot(weights, angles) / total)
    return LeaderMeasurement(distance=d, bearing=g, weights=weights, count=int(np.count_nonzero(weights)))



def assign_sonars(angles: np.ndarray, bearing: float, half_width: float) -> tuple[int, int]:
    """Adaptive Sonar Assignment [RECON, seed_facts 2.3]: the tracking set for a predicted bearing.

    The set is every sonar with |phi_i - bearing| <= ``half_width``; when none qualifies, the
    single nearest sonar. Returns (n_l, n_u).
    """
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
    """Leader bearing from *which* sonars see it [RECON; part of the Leader Estimate].

    A robot at distance d is seen by sonar i when |gamma - phi_i| <= h, with h = half cone +
    the body's angular half size (``half_visibility``). With the contiguous run i_a..i_b of candidate
    sonars whose centre range agrees with the prediction (within ``gate``), and the neighbours
    just outside the run that see *nothing* at that range, the bearing lies in
    [max(phi_{i_a} - h, phi_{i_b+1} + h), min(phi_{i_b} + h, phi_{i_a-1} - h)]; the midpoint is
    returned. This removes the dead zone of the plain weighted mean of Eq. 3 (which reports
    phi_i for every bearing while only sonar i sees the leader).

    Args:
        centre: (S,) latest centre-to-centre ranges [m] (stale readings allowed).
        angles: (S,) mounting angles [rad], decreasing with the index.
        candidates: (S,) bool, the tracking set.
        predicted_distance, gate: leader distance prediction and tolerance [m].
        half_visibility: h [rad].
        predicted_bearing: used to pick the run when several are seen [rad].
        clear_gate: a neighbour "sees nothing" only when its centre range exceeds the prediction by
            more than this [m] (default ``gate``); readings in between are a partial view: no constraint.

    Returns:
        (bearing [rad], (S,) bool mask of the run) or ``None`` if no candidate sees the leader.
    """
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
    """Raw reading [m] each sonar would give of a robot (a disc of ``body_radius``) at (distance, bearing).

    The echo comes from the nearest point of the disc inside the cone: on the beam's side of the
    disc when the disc centre is within ``half_cone`` of the axis, else along the cone's edge ray
    (infinite when the edge ray misses the disc). Used to tell an obstacle in front of the leader
    (a reading clearly shorter than this) from the leader itself [RECON].

    Args:
        distance, bearing: predicted centre-to-centre distance [m] and bearing [rad] (own frame).
        angles: (S,) mounting angles [rad]; positions: (S, 2) transducer positions [m].
        half_cone: half the cone width [rad]; body_radius: effective radius of the robot [m].
    """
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
    """Estimated leader state (x, y, theta, v) kept by one follower."""

    def __init__(self, window: int, min_travel: float, speed_gain: float, v0: float, ts: float,
                 max_turn_rate: float = np.inf, v_cap: float = np.inf) -> None:
        self.max_turn_rate = float(max_turn_rate)
        self.v_cap = float(v_cap)
        self.window = int(window)
        self.min_travel = float(min_travel)
        self.speed_gain = float(speed_gain)
        self.v0 = float(v0)
        self.ts = float(ts)
        self.position = np.zeros(2)
        self.theta = 0.0
        self.speed = 0.0
        self._history: deque[np.ndarray] = deque(maxlen=self.window + 1)
        self._headings: deque[float] = deque(maxlen=self.window + 1)
        self.rate = 0.0  # [rad/s] turn rate of the estimated heading over the window

    def reset(self, position: np.ndarray, theta: float, speed: float) -> None:
        """Start from a known guess (e.g. the formation the robots were placed in)."""
        self.position = np.asarray(position, dtype=np.float64).copy()
        self.theta = float(wrap_angle(theta))
        self.speed = float(speed)
        self._history.clear()
        self._history.append(self.position.copy())
        self._headings.clear()
        self.rate = 0.0

    @property
    def pose(self) -> np.ndarray:
        return np.array([self.position[0], self.position[1], self.theta])

    def propagate(self) -> None:
        """N-f prediction between fixes: constant velocity (speed, theta) for one sample."""
        self.position = self.position + self.speed * self.ts * np.array(
            [np.cos(self.theta), np.sin(self.theta)]
        )

    def move_predict(self) -> None:
        """Move Prediction, Eq. 6 (speed v0, heading held); also keeps the history continuous."""
        x, y, th = move_prediction(
            float(self.position[0]), float(self.position[1]), self.theta, self.v0, self.ts
        )
        self.position = np.array([x, y])
        self.theta = th
        self._history.append(self.position.copy())

    def correct(self, fix: np.ndarray | None, gain: float) -> None:
        """Blend an Eq. 3 fix (or nothing) into the position, then update heading and speed.

        Heading and speed are only re-estimated once the window is full (a short history is
        dominated by the first fixes' quantisation error); the heading then moves towards the
        windowed displacement direction by at most ``max_turn_rate * Ts`` per sample.
        """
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
        """The heading [rad] extrapolated ``lead`` [s] ahead at the windowed turn rate (bounded by
        ``max_turn_rate``): the windowed displacement and the low-pass make the estimate lag the leader
        by about (window / 2) Ts + Ts / speed_gain; a leader that turns is ahead by rate x lag."""
        rate = float(np.clip(self.rate, -self.max_turn_rate, self.max_turn_rate))
        return float(wrap_angle(self.theta + rate * lead))

    def reassign(self, position: np.ndarray, theta: float, speed: float | None = None) -> None:
        """Replace the estimate (Form Change / Eq. 9); the history restarts at the new point."""
        self.reset(position, theta, self.speed if speed is None else speed)



# -------------------- from echoes.py

def echo_points(pose: np.ndarray, ranges: np.ndarray, fired: np.ndarray, angles: np.ndarray,
                positions: np.ndarray, range_max: float) -> np.ndarray:
    """(S, 2) world-frame echo points [m] on the sonar axes (NaN where a sonar saw nothing / did not fire).

    Args:
        pose: (x, y, theta) dead-reckoned [m, rad]; ranges: (S,) raw readings [m]; fired: (S,) bool;
        angles: (S,) mounting angles [rad]; positions: (S, 2) transducer positions [m];
        range_max: readings at or beyond this are "nothing seen" [m].
    """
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
    """Sonars that see an obstacle: reading below its threshold.

    A sonar of the leader-tracking set (``tracking`` mask) is excluded unless its reading is shorter
    than the predicted leader range for that sonar (``leader_ranges``, raw-reading units) by more
    than ``gate``: then it sees something in front of the leader.
    """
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
    """Sub-mode flag (Table II) from the detections, or ``None`` when nothing is detected.

    Back when a front sonar reads below ``back_distance``; otherwise the set of groups with a
    detection picks Front, Left, Right, Front-Left, Front-Right, Left-Right or Left-Front-Right.
    """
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



def avoidance_command(
    flag: int,
    ranges: np.ndarray,
    groups: SonarGroups,
    thresholds: np.ndarray,
    cfg: NavigatorConfig,
    detected: np.ndarray | None = None,
) -> tuple[float, float]:
    """(v [m/s], omega [rad/s]) for an A-mode sub-mode [RECON, seed_facts 2.4 table].

    Front: slow, turn towards the side whose group has the longer clearance (left on a tie).
    Front-Left: slow, turn right. Front-Right: slow, turn left. Left / Right: v0, turn away in
    proportion to the intrusion (capped). Left-Right: v0, centre. Left-Front-Right: rotate in place
    towards the longer side. Back: reverse straight. Intrusions are measured on the ``detected``
    sonars only (all sonars when ``None``), so that a tracking sonar seeing the leader does not
    count.
    """
    ranges = np.asarray(ranges, dtype=np.float64)
    det = np.ones(ranges.size, dtype=bool) if detected is None else np.asarray(detected, dtype=bool)
    intrusion_all = np.where(det, thresholds - ranges, 0.0)
    left_clear = float(np.max(ranges[groups.left])) if groups.left.any() else 0.0
    right_clear = float(np.max(ranges[groups.right])) if groups.right.any() else 0.0
    side_sign = 1.0 if left_clear >= right_clear else -1.0
    if flag == FLAG_FRONT:
        return cfg.v_slow, side_sign * cfg.omega_avoid
    if flag == FLAG_FRONT_LEFT:
        return cfg.v_slow, -cfg.omega_avoid
    if flag == FLAG_FRONT_RIGHT:
        return cfg.v_slow, cfg.omega_avoid
    if flag == FLAG_LEFT:
        intrusion = float(np.max(intrusion_all[groups.left]))
        return cfg.v0, -min(cfg.omega_side_max, cfg.k_side * max(intrusion, 0.0))
    if flag == FLAG_RIGHT:
        intrusion = float(np.max(intrusion_all[groups.right]))
        return cfg.v0, min(cfg.omega_side_max, cfg.k_side * max(intrusion, 0.0))
    if flag == FLAG_LEFT_RIGHT:
        s_l = float(np.min(np.where(det, ranges, np.inf)[groups.left]))
        s_r = float(np.min(np.where(det, ranges, np.inf)[groups.right]))
        s_l, s_r = min(s_l, 10.0), min(s_r, 10.0)
        return cfg.v0, float(np.clip(cfg.k_centre * (s_l - s_r), -cfg.omega_side_max, cfg.omega_side_max))
    if flag == FLAG_LEFT_FRONT_RIGHT:
        return 0.0, side_sign * cfg.omega_avoid
    if flag == FLAG_BACK:
        return -cfg.v_back, 0.0
    raise ValueError(f"not an A-mode sub-mode flag: {flag}")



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
    """The SMI command (v_f [m/s], omega_f [rad/s]) before saturation.

    Args:
        d, gamma: current distance [m] and bearing [rad] of the (estimated) leader.
        d_ref, gamma_ref: references [m], [rad].
        v_leader, theta_leader: estimated leader speed [m/s] and heading [rad].
        theta_follower: own heading [rad].
        k_d, k_gamma: gains [1/s].
        min_cos: floor of |cos(gamma)|.
        d_min: floor of d in the 1/d term [m].
    """
    beta = float(wrap_angle(theta_leader - theta_follower - gamma))
    c = math.cos(gamma)
    if abs(c) < min_cos:
        c = math.copysign(min_cos, c if c != 0.0 else 1.0)
    v = (v_leader * math.cos(beta) - k_d * (d_ref - d)) / c
    e_gamma = float(wrap_angle(gamma_ref - gamma))
    omega = (v_leader * math.sin(beta) + v * math.sin(gamma)) / max(d, d_min) - k_gamma * e_gamma
    return v, omega

