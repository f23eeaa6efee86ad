"""Run-time Form Change roles [RECON]: which neighbour a blocked follower lines up behind.

[S0] fixes the roles of its experiment (F1 lines up behind F2). Here the blocked follower decides
from its own packet: the free side is the side away from its obstacle detections, and the new
leader is the neighbour of the formation design that lies farthest towards that side, among those
ahead of or abreast of it that its sonars actually see where the design puts them; with none, its
own leader. Units: m, rad.

More followers (the Fujimori wedge, issue 10) [RECON]: the Line slot behind the chosen neighbour
(``line_distance`` straight behind its design slot) must be free: when another robot's design slot
lies within ``clearance`` of it (in the 4-wedge F4 sits 0.31 m from the Line slot behind F2), the
follower lines up behind that robot instead, and so on to the tail of that column
(:func:`line_tail`). A second-rank follower (whose own leader is not the formation leader: F3 / F4)
lines up behind its own leader, which is on the same side and ahead of it and so meets the
obstacle first; its free side is the side of that leader's slot (:func:`chain_side`).

Two followers blocked at once may ask for a leader cycle (each behind the other) or for one slot;
the env grants the lower follower index and refuses the other (``formation_change``), which the
refused follower reads from its next packet (:func:`request_granted`) and keeps its role.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

import numpy as np

from formation_env.kinematics import wrap_angle
from formation_env.policies.navigator import sonar
from formation_env.policies.navigator.avoidance import SonarGroups
from formation_env.types import FormationChange, SensorPacket


def free_side(detected: np.ndarray, angles: np.ndarray, ranges: np.ndarray, groups: SonarGroups) -> float:
    """+1 (left) or -1 (right): away from the detections' mean bearing; the freer side on a tie."""
    detected = np.asarray(detected, dtype=bool)
    if detected.any():
        mean = float(np.mean(np.asarray(angles)[detected]))
        if abs(mean) > 1e-6:
            return -1.0 if mean > 0 else 1.0
    left = float(np.max(ranges[groups.left])) if groups.left.any() else 0.0
    right = float(np.max(ranges[groups.right])) if groups.right.any() else 0.0
    return 1.0 if left >= right else -1.0


def sees_robot(
    rel: np.ndarray,
    ranges: np.ndarray,
    angles: np.ndarray,
    positions: np.ndarray,
    half_cone: float,
    body_radius: float,
    echo_depth: float,
    tolerance: float,
) -> bool:
    """Whether a sonar sees a robot at ``rel`` (own body frame): a sonar within half cone + its angular
    half size of that bearing reads a centre range within ``tolerance`` of its distance."""
    d = float(np.hypot(rel[0], rel[1]))
    bearing = math.atan2(rel[1], rel[0])
    h = half_cone + math.atan2(body_radius, max(d, 0.1))
    near = np.abs(wrap_angle(np.asarray(angles) - bearing)) <= h
    centre = sonar.centre_ranges(ranges, angles, positions, echo_depth)
    return bool(np.any(near & (np.abs(centre - d) <= tolerance)))


def choose_new_leader(
    agent: str,
    slots: Mapping[str, tuple[float, float]],
    own_leader: str,
    side: float,
    sees: Callable[[np.ndarray], bool],
    max_behind: float,
    radius: float,
) -> tuple[str, np.ndarray]:
    """(new leader, its design position relative to ``agent``'s slot) for a Form Change.

    Candidates: every other robot of ``slots`` at most ``max_behind`` behind and within ``radius`` of
    ``agent``'s slot, on the free ``side`` and seen (``sees``); the one farthest towards the side
    wins. With none, ``own_leader``.
    """
    mine = np.asarray(slots[agent], dtype=np.float64)
    best: tuple[float, str, np.ndarray] | None = None
    for other, xy in slots.items():
        if other == agent:
            continue
        rel = np.asarray(xy, dtype=np.float64) - mine
        lateral = side * float(rel[1])
        if rel[0] < -max_behind or float(np.hypot(*rel)) > radius or lateral <= 0.0 or not sees(rel):
            continue
        if best is None or lateral > best[0]:
            best = (lateral, other, rel)
    if best is None:
        return own_leader, np.asarray(slots.get(own_leader, (mine[0] + 0.6, mine[1])), dtype=np.float64) - mine
    return best[1], best[2]


def line_tail(
    leader: str,
    agent: str,
    slots: Mapping[str, tuple[float, float]],
    line_distance: float,
    clearance: float,
) -> str:
    """The robot ``agent`` lines up behind when it chose ``leader``: ``leader`` itself when the Line slot
    ``line_distance`` [m] straight behind its design slot is at least ``clearance`` [m] from every other
    design slot (``agent``'s own excepted), else the robot whose slot is nearest to that Line slot,
    checked the same way (the tail of that column). Straight behind = along the formation's -x."""
    chosen, seen = leader, {agent, leader}
    while True:
        xy = np.asarray(slots[chosen], dtype=np.float64) + np.array([-line_distance, 0.0])
        near = [(float(np.hypot(*(np.asarray(p, dtype=np.float64) - xy))), k) for k, p in slots.items()
                if k not in seen]
        near = [(d, k) for d, k in near if d < clearance]
        if not near:
            return chosen
        chosen = min(near)[1]
        seen.add(chosen)


def chain_side(agent: str, own_leader: str, slots: Mapping[str, tuple[float, float]], default: float) -> float:
    """+1 / -1: the side of ``own_leader``'s design slot seen from ``agent``'s (``default`` when abreast
    within 1 mm or either is not in ``slots``)."""
    if agent not in slots or own_leader not in slots:
        return default
    lateral = float(slots[own_leader][1]) - float(slots[agent][1])
    return default if abs(lateral) < 1e-3 else math.copysign(1.0, lateral)


def request_granted(packet: SensorPacket, request: FormationChange) -> bool:
    """Whether the env granted ``request``: the follower's next packet shows its new leader, shape code
    and references. The env refuses a request that would make a leader cycle or put two robots in
    one slot (two followers blocked at once, ``formation_change``); the packet then still shows the
    old formation. Tolerance 1e-6 m / rad."""
    if packet.leader != request.leader or int(packet.shape_code) != int(request.shape_code):
        return False
    if request.distance is not None and abs(float(packet.reference_distance) - request.distance) > 1e-6:
        return False
    return request.bearing is None or abs(float(wrap_angle(packet.reference_bearing - request.bearing))) <= 1e-6
