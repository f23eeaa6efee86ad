"""The leader's pass of a large obstacle (issue 10 item 3, branch navpassL): switches of ``navigator-leader``
that are off by default (docs "Random family: the leader's pass clears the obstacle").

Units: m, rad, s.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from formation_env.errors import ConfigError
from formation_env.policies.navigator.config import NavigatorConfig
from formation_env.policies.navigator.leader import LeaderNavigator
from formation_env.robots import list_robot_models

_P2 = list_robot_models()["pioneer2"]
_GOAL = np.array([6.0, 0.0])


def _leader(**params: object) -> LeaderNavigator:
    """A leader reset on a packet of a Pioneer-2 at the origin (the pass's geometry only)."""
    nav = LeaderNavigator(NavigatorConfig(**params))
    packet = SimpleNamespace(
        sonar_angles=_P2.sonar_angles, sonar_positions=_P2.sonar_positions, shape_code=73,
        pose_estimate=np.zeros(3), cone_width=math.radians(30.0), range_max=_P2.range_max,
    )
    nav.reset(packet)
    return nav


def _circle_hit(o: np.ndarray, d: np.ndarray, c: np.ndarray, r: float) -> np.ndarray:
    """Distances along the unit rays o + s d (d: (K, 2)) to the circle (c, r) [m]; inf where a ray misses."""
    f = o - c
    b = d @ f
    disc = b * b - (float(f @ f) - r * r)
    s = -b - np.sqrt(np.maximum(disc, 0.0))
    return np.where((disc >= 0.0) & (s > 0.0), s, np.inf)


def _polygon_hit(o: np.ndarray, d: np.ndarray, verts: np.ndarray) -> np.ndarray:
    """Distances along the unit rays o + s d (d: (K, 2)) to the polygon's edges [m]; inf where a ray misses."""
    a, e = verts, np.roll(verts, -1, axis=0) - verts  # (E, 2) edge starts and vectors
    den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]  # (K, E)
    w = a - o
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (w[None, :, 0] * e[None, :, 1] - w[None, :, 1] * e[None, :, 0]) / den
        t = (w[None, :, 0] * d[:, None, 1] - w[None, :, 1] * d[:, None, 0]) / den
    ok = (np.abs(den) > 1e-12) & (s > 0.0) & (t >= 0.0) & (t <= 1.0)
    return np.min(np.where(ok, s, np.inf), axis=1)


def _readings(pose: np.ndarray, hit, rng: np.random.Generator) -> np.ndarray:
    """Every transducer's reading of an ideal 30 deg cone (31 rays) with 1 % range noise, capped at range_max."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    out = np.empty(len(_P2.sonar_angles))
    spread = np.linspace(-math.radians(15.0), math.radians(15.0), 31)
    for i, (a, p) in enumerate(zip(_P2.sonar_angles, _P2.sonar_positions)):
        o = pose[:2] + np.array([c * p[0] - s * p[1], s * p[0] + c * p[1]])
        b = pose[2] + a + spread
        r = float(np.min(hit(o, np.stack([np.cos(b), np.sin(b)], axis=-1))))
        out[i] = min(_P2.range_max, r * (1.0 + 0.01 * rng.standard_normal())) if math.isfinite(r) else _P2.range_max
    return out


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_cone_test_does_not_take_an_obstacle_beside_the_strip_for_one_in_it(seed: int) -> None:
    """The packaged world's ellipse (top edge 0.25 m right of L's line, 3 m ahead) seen from jittered starts
    (heading -5 ... +2 deg, up to 0.05 m off): wherever both front cones read it within 2.5 m (the pass's trigger,
    the false positives of the jittered packaged starts), the cone test does not prove L's strip blocked."""
    rng = np.random.default_rng(seed)
    nav = _leader(leader_pass_cone=True)
    # the ellipse x^2/0.65^2 + y^2/0.4^2 = 1 about (3.0, -0.65) as a 64-gon
    a = np.linspace(0.0, 2.0 * math.pi, 64, endpoint=False)
    verts = np.stack([3.0 + 0.65 * np.cos(a), -0.65 + 0.4 * np.sin(a)], axis=-1)
    triggered = 0
    for _ in range(40):
        pose = np.array([rng.uniform(0.0, 1.2), rng.uniform(-0.05, 0.05), math.radians(rng.uniform(-5.0, 2.0))])
        ranges = _readings(pose, lambda o, d: _polygon_hit(o, d, verts), rng)
        if np.all(ranges[nav._front] < 2.5):
            triggered += 1
            assert not nav._cones_block_strip(pose, ranges, _GOAL), (pose, ranges)
    assert triggered >= 5  # the trigger alone fires in these poses (what the cone test must filter)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_cone_test_proves_an_obstacle_across_the_strip(seed: int) -> None:
    """A circle 0.4-1.0 m in radius whose centre lies within 0.1 m of L's line, its near edge 1.2-2.0 m ahead
    (the random family's obstacles across L's path), L's heading within 3 deg of the goal: the cones prove L's
    strip blocked in at least 80 % of the draws; a same-sized circle whose near edge lies 0.3 m or more beside
    the strip never."""
    rng = np.random.default_rng(seed)
    nav = _leader(leader_pass_cone=True)
    proved, n = 0, 30
    for _ in range(n):
        r = rng.uniform(0.4, 1.0)
        centre = np.array([rng.uniform(1.2, 2.0) + r, rng.uniform(-0.1, 0.1)])
        pose = np.array([0.0, 0.0, math.radians(rng.uniform(-3.0, 3.0))])
        ranges = _readings(pose, lambda o, d, c=centre, r=r: _circle_hit(o, d, c, r), rng)
        proved += nav._cones_block_strip(pose, ranges, _GOAL)
        side = rng.choice([-1.0, 1.0])
        beside = np.array([centre[0], side * (0.2 + 0.3 + r + rng.uniform(0.0, 0.3))])
        ranges = _readings(pose, lambda o, d, c=beside, r=r: _circle_hit(o, d, c, r), rng)
        assert not nav._cones_block_strip(pose, ranges, _GOAL)
    assert proved >= 0.8 * n, proved


def test_clear_heading_turns_past_a_face_the_lane_pursuit_would_cut() -> None:
    """``leader_pass_clear``: map cells of a face 0.5 m ahead running at 50 deg to L's line (world 27's diamond):
    the lane pursuit's 35 deg heading runs into it, the cleared heading turns further (to the pass side) until L's
    strip is free over the pursuit distance; with no cell it keeps the pursuit heading."""
    nav = _leader(leader_pass_clear=True)
    nav.pass_side = 1.0
    pose = np.array([0.0, 0.0, 0.0])
    s = np.linspace(-0.3, 1.5, 37)
    face = np.stack([0.5 + s * math.cos(math.radians(50.0)), 0.2 + s * math.sin(math.radians(50.0))], axis=-1)
    psi = math.radians(35.0)
    assert not nav._heading_clear(face, pose, psi)
    cleared = nav._clear_psi(face, pose, 0.0, psi)
    assert cleared > psi + math.radians(4.0)
    assert nav._heading_clear(face, pose, cleared)
    assert nav._clear_psi(np.zeros((0, 2)), pose, 0.0, psi) == psi


def test_pass_fields_refuse_bad_values() -> None:
    with pytest.raises(ConfigError, match=r"leader_pass_cone_tol = -0\.1: must be a finite number >= 0"):
        NavigatorConfig(leader_pass_cone_tol=-0.1)
    with pytest.raises(ConfigError, match="leader_pass_cone_tol"):
        NavigatorConfig(leader_pass_cone_tol=float("nan"))


_COMBINED = dict(leader_pass=True, leader_open_speed=0.2, open_base=0.07, yield_speed=0.03, guard_reverse=0.06,
                 follow_reverse_max=0.005)


def _leader_obstacle_contacts(worlds: list[int], **params: object) -> list[bool]:
    """Per random world: whether L touches the obstacle in its first 30 s (contacts counted, not terminating)."""
    from formation_env.episode_batch import run_episodes

    pp = dict(_COMBINED, **params)
    results = run_episodes("fujimori2018_large_obstacle_random", "navigator", worlds, leader_policy="navigator-leader",
                           policy_params={"navigator": pp, "navigator-leader": pp}, log_fields=("time",),
                           collision="count", max_cycles=300)
    return [any(e[1] == "leader_0" and "obstacle" in e[2] for e in r.log.events) for r in results]


def test_cleared_heading_takes_the_leader_round_near_obstacles() -> None:
    """Random worlds 5, 11, 27 (near edge 1.2-1.7 m ahead; the combined switch set's L-obstacle failures): the lane
    pursuit holds a heading that runs along the obstacle's face and L creeps into it in each world; with
    ``leader_pass_clear`` (and the side chosen again while L holds its heading) L touches it in none."""
    worlds = [5, 11, 27]
    assert all(_leader_obstacle_contacts(worlds))
    assert not any(_leader_obstacle_contacts(worlds, leader_pass_clear=True, leader_pass_replan=True))


def _passes_at_start(scenario: str, worlds: list[int], **params: object) -> list[bool]:
    """Per world: whether L leaves N-f in its first 2 s (a pass started: the reactive leader's thresholds,
    0.45 m, are not reached that early in these worlds), with the followers at their defaults."""
    from formation_env.episode_batch import run_episodes

    pp = dict(leader_pass=True, leader_open_speed=0.2, **params)
    overrides: dict[str, object] = {"max_cycles": 20}
    if scenario == "fujimori2018_large_obstacle":
        overrides["start_jitter"] = {"position": 0.05, "heading_deg": 5.0}
    results = run_episodes(scenario, "navigator", worlds, leader_policy="navigator-leader",
                           policy_params={"navigator-leader": pp}, log_fields=("time",), status=True, **overrides)
    return [any(st["leader_0"]["mode"] != "N-f" for st in r.log.status) for r in results]


def test_cone_test_keeps_the_pass_out_of_jittered_packaged_starts_and_in_blocked_random_worlds() -> None:
    """Jittered packaged starts 0, 8, 16 (0.05 m / 5 deg): both front sonars read the ellipse within 2.5 m at once
    and the plain trigger starts a pass in each; with ``leader_pass_cone`` none (F1's Form Change stays the
    paper's experiment). Random worlds 3, 7, 15 (the obstacle across L's strip, 1.2-1.9 m ahead): the pass starts
    in its first 2 s in each, with the cone test too."""
    packaged = "fujimori2018_large_obstacle"
    assert all(_passes_at_start(packaged, [0, 8, 16]))
    assert not any(_passes_at_start(packaged, [0, 8, 16], leader_pass_cone=True))
    assert all(_passes_at_start("fujimori2018_large_obstacle_random", [3, 7, 15], leader_pass_cone=True))


@pytest.mark.parametrize("front", [0.3, 0.4])
def test_open_speed_in_a_pass_only_leaves_the_reactive_leader_at_v0(front: float) -> None:
    """An obstacle 0.3-0.4 m ahead of both front sonars (A-Front of the reactive leader, no pass): with
    ``leader_open_speed`` 0.2 m/s L avoids at 0.2 m/s, with ``leader_open_pass_only`` at v0 (0.1 m/s), as without
    the open speed."""
    ranges = np.full(len(_P2.sonar_angles), _P2.range_max)
    ranges[np.abs(_P2.sonar_angles) < math.radians(20.0)] = front

    def speed(**params: object) -> float:
        nav = _leader(**params)
        packet = SimpleNamespace(time=1.0, pose_estimate=np.zeros(3), sonar_ranges=ranges,
                                 sonar_fired=np.ones(len(ranges), dtype=bool), goal=_GOAL, shape_code=73)
        return nav.step(packet)[0]

    assert speed() == pytest.approx(0.1)
    assert speed(leader_open_speed=0.2) == pytest.approx(0.2)
    assert speed(leader_open_speed=0.2, leader_open_pass_only=True) == pytest.approx(0.1)


def test_tight_corridor_halves_the_margin_before_leaving_the_formation() -> None:
    """``leader_pass_tight``: the corridors tried are the formation's, the formation's with half the margin
    (its lane 0.1 m nearer an obstacle beside it), then L's own; without it the formation's and L's own."""
    nav = _leader(leader_pass_tight=True)
    nav.team = frozenset({"leader_0", "follower_0", "follower_1"})
    assert nav._pass_scales() == (1.0, 0.5, 0.0)
    assert _leader()._pass_scales() == (1.0, 0.0)
    cells = np.array([[1.0 + 0.05 * k, y] for k in range(10) for y in (0.3, 0.4, 0.5)])
    lanes = {}
    for scale in (1.0, 0.5):
        nav.scale = scale
        lanes[scale] = nav._push(cells, -1.0, 0.0)
    assert lanes[0.5] - lanes[1.0] == pytest.approx(0.1)
