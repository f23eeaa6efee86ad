"""Compiled scalar loops of the navigator's per-step sonar geometry (issue 14).

The readable pure-NumPy reference of every function here lives in
:mod:`formation_env.policies.navigator.reference`; the navigator modules (``sonar``, ``estimate``,
``echoes``, ``avoidance``) call these kernels unless the reference is switched on
(:func:`formation_env.policies.navigator.reference.use_reference`). Each kernel does the same
float64 operations in the same order as its reference (``fastmath`` off), so results agree
bit for bit up to the order of a few sums (documented where it differs). The wrap of an angle is
NumPy's ``(a + pi) % (2 pi) - pi`` (floor modulo, as in NumPy and Python). Units: m, rad.
"""

from __future__ import annotations

import math

import numpy as np

from formation_env.kernels import jit

__all__ = [
    "wrap",
    "strictly_decreasing",
    "centre_ranges_kernel",
    "eq3_weights_kernel",
    "weighted_means_kernel",
    "assign_kernel",
    "visibility_kernel",
    "predicted_readings_kernel",
    "echo_points_kernel",
    "static_match_kernel",
    "estimate_correct_kernel",
    "detect_kernel",
    "classify_kernel",
]

_TWO_PI = 2.0 * math.pi
_HALF_PI = math.pi / 2.0


@jit
def wrap(a: float) -> float:
    """Angle [rad] wrapped to [-pi, pi) exactly as ``formation_env.kinematics.wrap_angle``."""
    return (a + math.pi) % _TWO_PI - math.pi


@jit
def _abs_angle(a: float) -> float:
    """|np.angle(np.exp(1j a))| [rad]: the modulus of the angle wrapped to (-pi, pi]."""
    return abs(math.atan2(math.sin(a), math.cos(a)))


@jit
def strictly_decreasing(angles: np.ndarray) -> bool:
    """True when ``angles`` strictly decrease with the index (a single angle counts)."""
    for i in range(angles.size - 1):
        if not angles[i + 1] - angles[i] < 0.0:
            return False
    return True


@jit
def centre_ranges_kernel(ranges: np.ndarray, angles: np.ndarray, positions: np.ndarray, echo_depth: float,
                         out: np.ndarray) -> None:
    """out_i = ranges_i + (x_i cos phi_i + y_i sin phi_i) + echo_depth [m]."""
    for i in range(angles.size):
        along = positions[i, 0] * math.cos(angles[i]) + positions[i, 1] * math.sin(angles[i])
        out[i] = ranges[i] + along + echo_depth


@jit
def eq3_weights_kernel(ranges: np.ndarray, fired: np.ndarray, n_l: int, n_u: int, predicted: float,
                       use_gate: bool, gate: float, base: np.ndarray, out: np.ndarray) -> None:
    """out_i = base_i where i in n_l..n_u, fired, finite and (``use_gate``) |r_i - predicted| <= gate; else 0."""
    for i in range(ranges.size):
        r = ranges[i]
        ok = i >= n_l and i <= n_u and fired[i] and np.isfinite(r)
        if ok and use_gate:
            ok = abs(r - predicted) <= gate
        out[i] = base[i] if ok else 0.0


@jit
def weighted_means_kernel(weights: np.ndarray, ranges: np.ndarray, angles: np.ndarray) -> tuple[float, float, float,
                                                                                               int]:
    """(sum w, sum w s / sum w, sum w phi / sum w, count of w != 0); sums in index order (the reference's
    ``np.dot`` may sum in another order: equal to rounding)."""
    total = 0.0
    for i in range(weights.size):
        total += weights[i]
    count = 0
    sd = 0.0
    sg = 0.0
    for i in range(weights.size):
        w = weights[i]
        if w != 0.0:
            count += 1
        sd += w * ranges[i]
        sg += w * angles[i]
    if total <= 0.0:
        return total, math.nan, math.nan, count
    return total, sd / total, sg / total, count


@jit
def assign_kernel(angles: np.ndarray, bearing: float, half_width: float) -> tuple[int, int]:
    """(n_l, n_u): first and last sonar with |wrap(phi_i - bearing)| <= half_width, else the nearest one twice."""
    lo = -1
    hi = -1
    best = 0
    best_err = math.inf
    for i in range(angles.size):
        err = _abs_angle(angles[i] - bearing)
        if err <= half_width:
            if lo < 0:
                lo = i
            hi = i
        if err < best_err:
            best_err = err
            best = i
    if lo < 0:
        return best, best
    return lo, hi


@jit
def visibility_kernel(centre: np.ndarray, angles: np.ndarray, candidates: np.ndarray, predicted_distance: float,
                      gate: float, half_visibility: float, predicted_bearing: float,
                      clear_gate: float) -> tuple[int, int, float]:
    """(i_a, i_b, bearing) of ``sonar.visibility_bearing``; i_a = -1 when no candidate sees the leader.

    The run picked is the first contiguous run of seen sonars whose smallest |phi_i - predicted_bearing|
    is the least (Python's ``min`` keeps the first of equal keys).
    """
    count = angles.size
    best_a = -1
    best_b = -1
    best_key = math.inf
    i = 0
    while i < count:
        if candidates[i] and abs(centre[i] - predicted_distance) <= gate:
            a = i
            key = abs(angles[i] - predicted_bearing)
            i += 1
            while i < count and candidates[i] and abs(centre[i] - predicted_distance) <= gate:
                key = min(key, abs(angles[i] - predicted_bearing))
                i += 1
            if best_a < 0 or key < best_key:
                best_a = a
                best_b = i - 1
                best_key = key
        else:
            i += 1
    if best_a < 0:
        return -1, -1, math.nan
    lower = angles[best_a] - half_visibility
    upper = angles[best_b] + half_visibility
    limit = predicted_distance + clear_gate
    if best_b + 1 < count and centre[best_b + 1] > limit:
        lower = max(lower, angles[best_b + 1] + half_visibility)
    if best_a - 1 >= 0 and centre[best_a - 1] > limit:
        upper = min(upper, angles[best_a - 1] - half_visibility)
    return best_a, best_b, 0.5 * (lower + upper)


@jit
def predicted_readings_kernel(distance: float, bearing: float, angles: np.ndarray, positions: np.ndarray,
                              half_cone: float, body_radius: float, r2: float, out: np.ndarray) -> None:
    """Raw reading [m] per sonar of a disc of ``body_radius`` at (distance, bearing); inf where none.

    ``r2`` is ``body_radius ** 2`` as Python computes it (libm ``pow``, which may differ from
    ``body_radius * body_radius`` in the last bit; the reference uses ``**``).
    """
    bx = distance * math.cos(bearing)
    by = distance * math.sin(bearing)
    for i in range(angles.size):
        cx = bx - positions[i, 0]
        cy = by - positions[i, 1]
        dist = np.hypot(cx, cy)
        off = _abs_angle(math.atan2(cy, cx) - angles[i])
        delta = max(off - half_cone, 0.0)
        dm = min(delta, _HALF_PI)
        lateral = dist * math.sin(dm)
        if lateral < body_radius and delta < _HALF_PI:
            chord = math.sqrt(max(r2 - lateral * lateral, 0.0))
            out[i] = max(dist * math.cos(dm) - chord, 0.0)
        else:
            out[i] = math.inf


@jit
def echo_points_kernel(x: float, y: float, theta: float, ranges: np.ndarray, fired: np.ndarray, angles: np.ndarray,
                       positions: np.ndarray, range_max: float, out: np.ndarray) -> None:
    """(S, 2) world-frame echo points [m] of ``echoes.echo_points`` (NaN where nothing was seen)."""
    c = math.cos(theta)
    s = math.sin(theta)
    for i in range(angles.size):
        r = ranges[i]
        if fired[i] and np.isfinite(r) and r < range_max:
            tx = x + c * positions[i, 0] - s * positions[i, 1]
            ty = y + s * positions[i, 0] + c * positions[i, 1]
            ang = theta + angles[i]
            out[i, 0] = tx + r * math.cos(ang)
            out[i, 1] = ty + r * math.sin(ang)
        else:
            out[i, 0] = math.nan
            out[i, 1] = math.nan


@jit
def static_match_kernel(points: np.ndarray, ref: np.ndarray, n_ref: int, radius2: float, out: np.ndarray) -> None:
    """out_i = some finite row of ref[:n_ref] lies within sqrt(radius2) of finite points_i (else False)."""
    for i in range(points.shape[0]):
        px = points[i, 0]
        out[i] = False
        if not np.isfinite(px):
            continue
        py = points[i, 1]
        best = math.inf
        for j in range(n_ref):
            qx = ref[j, 0]
            if not np.isfinite(qx):
                continue
            dx = px - qx
            dy = py - ref[j, 1]
            d2 = dx * dx + dy * dy
            if d2 < best:
                best = d2
        out[i] = best <= radius2


@jit
def estimate_correct_kernel(px: float, py: float, hx: float, hy: float, theta: float, span: int,
                            min_travel: float, v0: float, ts: float, speed_gain: float,
                            max_turn_rate: float) -> tuple[float, float, float]:
    """Heading step of ``LeaderEstimate.correct``: (new theta [rad], disp_x, disp_y [m]) from the position
    (px, py) and the oldest stored one (hx, hy) ``span`` samples back."""
    dx = px - hx
    dy = py - hy
    dist = np.hypot(dx, dy)
    if dist >= min_travel * v0 * span * ts:
        heading = math.atan2(dy, dx)
        step = speed_gain * wrap(heading - theta)
        limit = max_turn_rate * ts
        step = min(max(step, -limit), limit)
        theta = wrap(theta + step)
    return theta, dx, dy


@jit
def detect_kernel(ranges: np.ndarray, thresholds: np.ndarray, tracking: np.ndarray, has_tracking: bool,
                  leader_ranges: np.ndarray, has_leader: bool, gate: float, out: np.ndarray) -> None:
    """``avoidance.detect_obstacles``: r_i < threshold_i; on a tracking sonar only when also r_i < leader_i - gate."""
    for i in range(ranges.size):
        hit = ranges[i] < thresholds[i]
        if has_tracking and tracking[i]:
            hit = hit and has_leader and ranges[i] < leader_ranges[i] - gate
        out[i] = hit


@jit
def classify_kernel(detected: np.ndarray, left: np.ndarray, front: np.ndarray, right: np.ndarray,
                    ranges: np.ndarray, back_distance: float) -> int:
    """-1: nothing detected; 8: Back (a detecting front sonar below ``back_distance``); else the groups with a
    detection as 4 left + 2 front + 1 right."""
    any_hit = False
    back = False
    code = 0
    for i in range(detected.size):
        if detected[i]:
            any_hit = True
            if front[i]:
                code |= 2
                if ranges[i] < back_distance:
                    back = True
            if left[i]:
                code |= 4
            if right[i]:
                code |= 1
    if not any_hit:
        return -1
    if back:
        return 8
    return code
