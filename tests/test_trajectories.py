"""Trajectory library (Lissajous, circle, spline/waypoint paths, planned path) and the grid planner."""

from __future__ import annotations

import numpy as np
import pytest

from formation_env.errors import ConfigError
from formation_env.planning import (
    GridMap,
    application_waypoints,
    astar,
    get_map,
    line_of_sight,
    path_length,
    plan_path,
)
from formation_env.trajectories import (
    Circle,
    Lissajous,
    PlannedPath,
    SplinePath,
    _bspline_segment_matrix,
    make_trajectory,
)


def _numeric_derivative_check(traj, t):
    h = 1e-4
    d0, dp, dm = traj.derivatives(t), traj.derivatives(t + h), traj.derivatives(t - h)
    np.testing.assert_allclose((dp.p - dm.p) / (2 * h), d0.v, atol=1e-6)
    np.testing.assert_allclose((dp.v - dm.v) / (2 * h), d0.a, atol=1e-6)
    np.testing.assert_allclose((dp.a - dm.a) / (2 * h), d0.j, atol=1e-5)


def test_lissajous_matches_definition_and_starts_on_pose():
    tr = Lissajous(np.array([1.0, 2.0, 0.5]), amplitude=(3.0, 3.0), omega=0.03, ratio=2.0)
    s0 = tr.state(0.0)
    np.testing.assert_allclose(s0.pose, [1.0, 2.0, 0.5], atol=1e-12)
    assert tr.duration == pytest.approx(2 * np.pi / 0.03)
    # closed curve: back at the start after one period
    np.testing.assert_allclose(tr.state(tr.duration).pose[:2], [1.0, 2.0], atol=1e-9)
    # speed at t=0: |(A w, A r w)| = 3*0.03*sqrt(5)
    assert s0.speed == pytest.approx(0.09 * np.sqrt(5))
    _numeric_derivative_check(tr, np.linspace(1, 200, 13))


def test_circle_radius_and_omega():
    tr = Circle(np.zeros(3), radius=2.0, speed=0.3)
    s = tr.states(np.linspace(0, tr.duration, 50))
    np.testing.assert_allclose(s["omega"], 0.15)
    np.testing.assert_allclose(np.linalg.norm(s["pose"][:, :2] - [0.0, 2.0], axis=1), 2.0, atol=1e-12)


def test_uniform_cubic_bspline_matrix_is_the_textbook_one():
    m = _bspline_segment_matrix(3) * 6.0
    expected = np.array([[1, -3, 3, -1], [4, 0, -6, 3], [1, 3, 3, -3], [0, 0, 0, 1]], float)
    np.testing.assert_allclose(m, expected, atol=1e-9)
    m5 = _bspline_segment_matrix(5)
    np.testing.assert_allclose(m5.sum(axis=0), [1, 0, 0, 0, 0, 0], atol=1e-9)  # partition of unity


def test_spline_path_straight_line_is_exact():
    tr = SplinePath(np.zeros(3), waypoints=[(0, 0), (10, 0)], speed=0.3, start_speed=0.1, ramp_time=4.0)
    s = tr.states(np.linspace(0, tr.duration, 200))
    np.testing.assert_allclose(s["pose"][:, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(s["omega"], 0.0, atol=1e-12)
    assert s["speed"][0] == pytest.approx(0.1) and s["speed"][100] == pytest.approx(0.3)
    assert tr.state(tr.duration).pose[0] == pytest.approx(10.0)
    assert tr.length == pytest.approx(10.0, rel=1e-6)


def test_spline_path_smooth_and_passes_ends():
    wps = [(0, 0), (6, 0), (6, 6), (12, 8)]
    tr = SplinePath(np.array([0.0, 0.0, 0.0]), waypoints=wps, speed=0.25, spacing=1.0)
    np.testing.assert_allclose(tr.state(0.0).pose, [0, 0, 0], atol=1e-9)
    np.testing.assert_allclose(tr.state(tr.duration).pose[:2], [12, 8], atol=1e-9)
    t = np.linspace(0.5, tr.duration - 0.5, 400)
    _numeric_derivative_check(tr, t)
    s = tr.states(np.linspace(0, tr.duration, 4000))
    assert np.all(s["speed"] > 0.04) and np.all(s["speed"] < 0.26)
    assert np.max(np.abs(np.diff(s["omega"]))) < 0.01  # continuous angular rate
    # continues straight after the end
    late = tr.states(np.array([tr.duration + 5.0]))
    assert late["omega"][0] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize(
    "kw",
    [
        {"waypoints": [(0, 0)]},
        {"speed": 0.0},
        {"start_speed": 1.0, "speed": 0.5},
        {"ramp_time": 1e4},
        {"waypoints": [(0, 0), (np.nan, 1)]},
    ],
)
def test_spline_path_rejects_bad_input(kw):
    with pytest.raises(ConfigError):
        SplinePath(np.zeros(3), **kw)


def test_make_trajectory_kinds_and_errors():
    for spec in (
        {"type": "lissajous"},
        {"type": "circle", "radius": 3.0},
        {"type": "waypoints", "waypoints": [[0, 0], [5, 0], [5, 5]]},
        {"type": "spline", "waypoints": [[0, 0], [3, 1]]},
        {"type": "planned"},
    ):
        tr = make_trajectory(spec, np.array([1.0, -1.0, 0.3]))
        np.testing.assert_allclose(tr.state(0.0).pose, [1.0, -1.0, 0.3], atol=1e-9)
    with pytest.raises(ConfigError, match="unknown key"):
        make_trajectory({"type": "planned", "bogus": 1}, np.zeros(3))
    with pytest.raises(ConfigError, match="unknown planning map"):
        make_trajectory({"type": "planned", "map": "nowhere"}, np.zeros(3))


# ---------------------------------------------------------------------------- planner
def _dijkstra_cost(free, start, goal):
    """Plain Bellman-Ford-style relaxation over the whole grid (reference for A*)."""
    nx, ny = free.shape
    cost = np.full((nx, ny), np.inf)
    cost[start] = 0.0
    for _ in range(nx * ny):
        changed = False
        for i in range(nx):
            for j in range(ny):
                if not free[i, j] or not np.isfinite(cost[i, j]):
                    continue
                for di in (-1, 0, 1):
                    for dj in (-1, 0, 1):
                        a, b = i + di, j + dj
                        if (di or dj) and 0 <= a < nx and 0 <= b < ny and free[a, b]:
                            if di and dj and not (free[i + di, j] and free[i, j + dj]):
                                continue
                            c = cost[i, j] + (np.sqrt(2) if di and dj else 1.0)
                            if c < cost[a, b] - 1e-12:
                                cost[a, b] = c
                                changed = True
        if not changed:
            break
    return cost[goal]


def test_astar_finds_shortest_path_around_a_wall():
    free = np.ones((10, 10), bool)
    free[5, 0:8] = False
    path = astar(free, (1, 1), (8, 1))
    assert path[0] == (1, 1) and path[-1] == (8, 1)
    assert all(free[c] for c in path)
    steps = np.diff(np.array(path), axis=0)
    assert np.all(np.abs(steps).max(axis=1) == 1)
    cost = np.sum(np.where(np.abs(steps).sum(axis=1) == 2, np.sqrt(2), 1.0))
    assert cost == pytest.approx(_dijkstra_cost(free, (1, 1), (8, 1)))
    with pytest.raises(ConfigError, match="no path"):
        blocked = free.copy()
        blocked[5, :] = False
        astar(blocked, (1, 1), (8, 1))
    with pytest.raises(ConfigError, match="occupied"):
        astar(free, (5, 0), (8, 1))


def test_line_of_sight():
    free = np.ones((20, 20), bool)
    free[10, 5:15] = False
    assert line_of_sight(free, np.array([1.0, 1.0]), np.array([1.0, 4.5]), 0.25)
    assert not line_of_sight(free, np.array([0.5, 3.0]), np.array([4.5, 3.0]), 0.25)


def test_planned_path_is_collision_free_and_about_45_6_m():
    grid = get_map("recker_hall")
    wps = plan_path(grid)
    np.testing.assert_allclose(wps[0], grid.start)
    np.testing.assert_allclose(wps[-1], grid.goal)
    free = ~grid.inflated()
    for a, b in zip(wps[:-1], wps[1:], strict=True):
        assert line_of_sight(free, a, b, grid.resolution)
    tr = PlannedPath(np.array([*wps[0], np.arctan2(*(wps[1] - wps[0])[::-1])]))
    assert tr.length == pytest.approx(45.6, abs=0.5)
    # identity placement: the smoothed path keeps clear of the (non-inflated) obstacles by > 1 m
    s = tr.states(np.linspace(0, tr.duration, 3000))
    occ = grid.occupancy()
    cells = np.argwhere(occ)
    centres = (cells + 0.5) * grid.resolution
    dist = np.min(np.linalg.norm(s["pose"][:, None, :2] - centres[None, ::7], axis=2), axis=1)
    assert dist.min() > 1.0
    # turn radius >= 2.9 m: the 2 m square (follower at (0, -2)) never reaches the turn centre
    radius = s["speed"] / np.maximum(np.abs(s["omega"]), 1e-9)
    assert radius.min() > 2.9
    assert path_length(application_waypoints()) > tr.length


def test_gridmap_rejects_points_outside():
    g = GridMap(size=(5.0, 5.0), resolution=0.5)
    with pytest.raises(ConfigError, match="outside"):
        g.cell((6.0, 1.0))
