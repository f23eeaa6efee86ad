"""Reactive obstacle avoidance of [12] as summarised in [S0] Sec. II.C: eight sub-modes.

[S0] names the sub-modes (Front, Left, Right, Front-Left, Front-Right, Left-Front-Right,
Left-Right, Back) and their Table II flags; the groups, thresholds and commands are our
reconstruction [RECON, seed_facts 2.4]. Units: m, rad, s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation_env.kernels import navigator_sonar as _k
from formation_env.policies.navigator import fastpath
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

_FRONT_HALF_ANGLE = {7: np.radians(20.0), 8: np.radians(35.0)}  # P1: 0, +-15 deg; P2: +-10, +-30 deg


def _reference():  # noqa: ANN202 - the reference module, imported on first use (it imports this one)
    from formation_env.policies.navigator import reference

    return reference


@dataclass(frozen=True)
class SonarGroups:
    """Boolean (S,) masks of the Left, Front and Right sonar groups."""

    left: np.ndarray
    front: np.ndarray
    right: np.ndarray


def sonar_groups(angles: np.ndarray) -> SonarGroups:
    """Left / Front / Right groups (seed_facts 2.4).

    Pioneer-1 (7 sonars): Left = {90, 30}, Front = {15, 0, -15}, Right = {-30, -90} deg.
    Pioneer-2 (8 sonars): Left = {90, 50}, Front = {30, 10, -10, -30}, Right = {-50, -90} deg.
    Other arrays: Front = |phi| < 20 deg.
    """
    angles = np.asarray(angles, dtype=np.float64)
    half = _FRONT_HALF_ANGLE.get(angles.size, np.radians(20.0))
    front = np.abs(angles) < half
    return SonarGroups(left=(angles > 0) & ~front, front=front, right=(angles < 0) & ~front)


def detection_thresholds(angles: np.ndarray, cfg: NavigatorConfig) -> np.ndarray:
    """Per-sonar obstacle threshold cap on the raw reading [m]: max(detect_side, detect_front |cos phi|).

    Rule [RECON]: a sonar at phi sees an obstacle that the robot reaches after driving
    reading * |cos phi|, so every sonar warns at the same forward distance ``detect_front``; the
    side sonars keep ``detect_side`` (they only see what the robot brushes).
    """
    a = np.asarray(angles, dtype=np.float64)
    return np.maximum(cfg.detect_side, cfg.detect_front * np.abs(np.cos(a)))


def calibrated_thresholds(caps: np.ndarray, start_ranges: np.ndarray, margin: float, floor: float) -> np.ndarray:
    """Thresholds that never fire on the formation itself [RECON].

    At the start the robots stand in formation ([S0] IV: what the followers see then is the
    formation), so each sonar's shortest reading ``start_ranges`` over the first second is a
    neighbour (or nothing). The threshold is the cap, lowered to that reading minus ``margin`` [m]
    (sensor noise and formation wobble), but not below ``floor`` [m].
    """
    return np.maximum(floor, np.minimum(np.asarray(caps), np.asarray(start_ranges) - margin))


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
    if fastpath.REFERENCE:
        return _reference().detect_obstacles(ranges, thresholds, tracking, leader_ranges, gate)
    ranges = np.asarray(ranges, dtype=np.float64)
    thr = np.asarray(thresholds, dtype=np.float64)
    if thr.ndim == 0:
        thr = np.broadcast_to(thr, ranges.shape)
    out = np.empty(ranges.size, dtype=bool)
    has_tracking = tracking is not None
    has_leader = leader_ranges is not None
    track = np.asarray(tracking, dtype=bool) if has_tracking else out
    lead = np.asarray(leader_ranges, dtype=np.float64) if has_leader else ranges
    if ranges.ndim != 1 or thr.shape != ranges.shape or track.shape != ranges.shape or lead.shape != ranges.shape:
        return _reference().detect_obstacles(ranges, thresholds, tracking, leader_ranges, gate)  # NumPy broadcasting
    _k.detect_kernel(ranges, thr, track, has_tracking, lead, has_leader, float(gate), out)
    return out


def classify(
    detected: np.ndarray, groups: SonarGroups, ranges: np.ndarray, back_distance: float
) -> int | None:
    """Sub-mode flag (Table II) from the detections, or ``None`` when nothing is detected.

    Back when a front sonar reads below ``back_distance``; otherwise the set of groups with a
    detection picks Front, Left, Right, Front-Left, Front-Right, Left-Right or Left-Front-Right.
    """
    if fastpath.REFERENCE:
        return _reference().classify(detected, groups, ranges, back_distance)
    det = np.asarray(detected, dtype=bool)
    rng = np.asarray(ranges, dtype=np.float64)
    left = np.asarray(groups.left, dtype=bool)
    front = np.asarray(groups.front, dtype=bool)
    right = np.asarray(groups.right, dtype=bool)
    if not (det.ndim == 1 and rng.shape == det.shape == left.shape == front.shape == right.shape):
        return _reference().classify(detected, groups, ranges, back_distance)
    code = _k.classify_kernel(det, left, front, right, rng, float(back_distance))
    return None if code < 0 else _CLASSES[code]


# detecting groups (4 left + 2 front + 1 right, 8 = Back) -> sub-mode flag of Table II
_CLASSES = {2: FLAG_FRONT, 4: FLAG_LEFT, 1: FLAG_RIGHT, 6: FLAG_FRONT_LEFT, 3: FLAG_FRONT_RIGHT,
            7: FLAG_LEFT_FRONT_RIGHT, 5: FLAG_LEFT_RIGHT, 8: FLAG_BACK}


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
