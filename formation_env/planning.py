"""Grid path planning for leader paths: occupancy maps, A*, line-of-sight shortcutting.

Recker et al. (2020, Fig. 4) drive their 4-robot formation along "a more application-oriented
trajectory" from "a standard path planner" (45.6 m long). This module reproduces that kind of
path: an occupancy grid of a small production hall, obstacles inflated by a clearance radius,
8-connected A* with the octile heuristic, then string pulling (keep a waypoint only where the
straight line to the next one would leave free space). :class:`formation_env.trajectories.SplinePath`
then smooths the corner polyline into a C4 quintic B-spline and time-parameterises it.

Units: metres. Randomness: none (A* ties are broken deterministically by insertion order).
"""

from __future__ import annotations

import heapq
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from formation_env.errors import ConfigError


@dataclass(frozen=True)
class GridMap:
    """A rectangular occupancy map.

    Attributes:
        size: (width, height) of the map [m]; the map covers [0, width] x [0, height].
        resolution: cell edge length [m].
        rectangles: axis-aligned obstacles (x_min, y_min, x_max, y_max) [m].
        start: planning start (x, y) [m].
        goal: planning goal (x, y) [m].
        via: intermediate points the path must visit in order (x, y) [m].
        clearance: obstacle inflation radius [m] (half the formation width plus margin).
    """

    size: tuple[float, float]
    resolution: float
    rectangles: tuple[tuple[float, float, float, float], ...] = ()
    start: tuple[float, float] = (1.0, 1.0)
    goal: tuple[float, float] = (2.0, 2.0)
    via: tuple[tuple[float, float], ...] = ()
    clearance: float = 0.5
    walls: bool = True
    extra: Mapping[str, Any] = field(default_factory=dict)

    @property
    def shape(self) -> tuple[int, int]:
        """Grid shape (n_x, n_y)."""
        return (int(round(self.size[0] / self.resolution)), int(round(self.size[1] / self.resolution)))

    def occupancy(self) -> np.ndarray:
        """(n_x, n_y) bool grid, True where a cell centre lies in an obstacle (not inflated)."""
        nx, ny = self.shape
        xs = (np.arange(nx) + 0.5) * self.resolution
        ys = (np.arange(ny) + 0.5) * self.resolution
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        occ = np.zeros((nx, ny), dtype=bool)
        for x0, y0, x1, y1 in self.rectangles:
            occ |= (gx >= x0) & (gx <= x1) & (gy >= y0) & (gy <= y1)
        return occ

    def inflated(self) -> np.ndarray:
        """Occupancy dilated by ``clearance`` (a disk), walls included when ``walls`` is set."""
        occ = self.occupancy()
        if self.walls:
            occ = np.pad(occ, 1, constant_values=True)
        else:
            occ = np.pad(occ, 1, constant_values=False)
        r = int(np.ceil(self.clearance / self.resolution))
        out = occ.copy()
        for dx in range(-r, r + 1):
            for dy in range(-r, r + 1):
                if dx * dx + dy * dy > (self.clearance / self.resolution) ** 2 + 1e-9:
                    continue
                out |= np.roll(np.roll(occ, dx, axis=0), dy, axis=1)
        return out[1:-1, 1:-1]

    def cell(self, point: Sequence[float]) -> tuple[int, int]:
        """Grid index of a world point [m]."""
        i = int(np.floor(point[0] / self.resolution))
        j = int(np.floor(point[1] / self.resolution))
        nx, ny = self.shape
        if not (0 <= i < nx and 0 <= j < ny):
            raise ConfigError(f"point {tuple(point)} lies outside the map [0, {self.size[0]}] x [0, {self.size[1]}]")
        return i, j

    def centre(self, cell: tuple[int, int]) -> np.ndarray:
        """World position of a cell centre [m]."""
        return (np.asarray(cell, dtype=np.float64) + 0.5) * self.resolution


def astar(free: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> list[tuple[int, int]]:
    """8-connected A* on a bool grid (True = free) with the octile-distance heuristic.

    Diagonal moves may not cut an occupied corner. Returns the cell path from ``start`` to ``goal``.

    Raises:
        ConfigError: start or goal occupied, or no path exists.
    """
    nx, ny = free.shape
    for name, c in (("start", start), ("goal", goal)):
        if not free[c]:
            raise ConfigError(f"A*: {name} cell {c} is occupied (after inflation)")
    sqrt2 = float(np.sqrt(2.0))

    def h(c: tuple[int, int]) -> float:
        dx, dy = abs(c[0] - goal[0]), abs(c[1] - goal[1])
        return max(dx, dy) + (sqrt2 - 1.0) * min(dx, dy)

    moves = [
        (1, 0, 1.0),
        (-1, 0, 1.0),
        (0, 1, 1.0),
        (0, -1, 1.0),
        (1, 1, sqrt2),
        (1, -1, sqrt2),
        (-1, 1, sqrt2),
        (-1, -1, sqrt2),
    ]
    g = {start: 0.0}
    parent: dict[tuple[int, int], tuple[int, int]] = {}
    heap: list[tuple[float, int, tuple[int, int]]] = [(h(start), 0, start)]
    counter = 0
    closed: set[tuple[int, int]] = set()
    while heap:
        _, _, cur = heapq.heappop(heap)
        if cur in closed:
            continue
        if cur == goal:
            path = [cur]
            while cur in parent:
                cur = parent[cur]
                path.append(cur)
            return path[::-1]
        closed.add(cur)
        for dx, dy, cost in moves:
            nb = (cur[0] + dx, cur[1] + dy)
            if not (0 <= nb[0] < nx and 0 <= nb[1] < ny) or not free[nb]:
                continue
            if dx and dy and not (free[cur[0] + dx, cur[1]] and free[cur[0], cur[1] + dy]):
                continue
            ng = g[cur] + cost
            if ng < g.get(nb, np.inf):
                g[nb] = ng
                parent[nb] = cur
                counter += 1
                heapq.heappush(heap, (ng + h(nb), counter, nb))
    raise ConfigError(f"A*: no path from {start} to {goal}")


def line_of_sight(free: np.ndarray, a: np.ndarray, b: np.ndarray, resolution: float) -> bool:
    """True when the segment a-b [m] stays in free cells (sampled every resolution/4)."""
    n = max(int(np.ceil(np.linalg.norm(b - a) / (0.25 * resolution))), 1)
    pts = a[None, :] + np.linspace(0.0, 1.0, n + 1)[:, None] * (b - a)[None, :]
    idx = np.floor(pts / resolution).astype(int)
    nx, ny = free.shape
    inside = (idx[:, 0] >= 0) & (idx[:, 0] < nx) & (idx[:, 1] >= 0) & (idx[:, 1] < ny)
    if not np.all(inside):
        return False
    return bool(np.all(free[idx[:, 0], idx[:, 1]]))


def shortcut(free: np.ndarray, points: np.ndarray, resolution: float) -> np.ndarray:
    """String pulling: greedily keep the farthest point still in line of sight, (K, 2) -> (M, 2)."""
    out = [points[0]]
    i = 0
    while i < len(points) - 1:
        j = len(points) - 1
        while j > i + 1 and not line_of_sight(free, points[i], points[j], resolution):
            j -= 1
        out.append(points[j])
        i = j
    return np.array(out)


def plan_path(grid: GridMap) -> np.ndarray:
    """Corner waypoints (M, 2) [m] of the shortest inflated-grid path start -> via... -> goal.

    Each leg is planned with :func:`astar` and shortcut with :func:`shortcut`; the exact start,
    via and goal points replace the cell centres at the leg ends.
    """
    free = ~grid.inflated()
    stops = [np.asarray(grid.start, float), *[np.asarray(v, float) for v in grid.via], np.asarray(grid.goal, float)]
    corners: list[np.ndarray] = [stops[0]]
    for a, b in zip(stops[:-1], stops[1:]):
        cells = astar(free, grid.cell(a), grid.cell(b))
        pts = np.array([grid.centre(c) for c in cells])
        pts[0], pts[-1] = a, b
        leg = shortcut(free, pts, grid.resolution)
        corners.extend(leg[1:])
    return np.array(corners)


def path_length(points: np.ndarray) -> float:
    """Length of a polyline (K, 2) [m]."""
    return float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1)))


# A production hall (30 m x 20 m) with two shelf rows; the formation (2 m square, leader at its
# front-left corner) picks up a load at the lower left, slaloms round both shelf rows and delivers
# it at the upper right. Clearance 2.0 m keeps the whole square off the obstacles. Smoothed with
# PlannedPath's default spacing (3 m) the path is 45.6 m long with turn radii >= 3 m (Recker et
# al. Fig. 4: "45.6 meters long trajectory" from a standard planner).
_MAPS: dict[str, GridMap] = {
    "recker_hall": GridMap(
        size=(30.0, 20.0),
        resolution=0.25,
        rectangles=(
            (8.0, 0.0, 10.0, 14.0),  # shelf row 1 (from the lower wall)
            (20.0, 7.0, 22.0, 20.0),  # shelf row 2 (from the upper wall)
        ),
        start=(2.5, 3.0),
        goal=(27.35, 17.0),
        via=(),
        clearance=2.0,
    ),
}


def list_maps() -> list[str]:
    """Names of the built-in planning maps."""
    return sorted(_MAPS)


def get_map(name: str) -> GridMap:
    """A built-in map by name."""
    if name not in _MAPS:
        raise ConfigError(f"unknown planning map {name!r} (known: {list_maps()})")
    return _MAPS[name]


@lru_cache(maxsize=8)
def _waypoints_cached(name: str) -> tuple[tuple[float, float], ...]:
    return tuple(map(tuple, plan_path(get_map(name))))


def application_waypoints(name: str = "recker_hall") -> np.ndarray:
    """Planned corner waypoints (M, 2) [m] on a built-in map (cached; A* runs once per process)."""
    return np.array(_waypoints_cached(name), dtype=np.float64)
