"""The leader's sonar map of the obstacles ahead of the formation (issue 10, random family) [RECON].

[S0] gives no leader law. To pass a large obstacle in a way its followers can follow, the leader
(``navigator-leader``) needs to know where the obstacle is before it reaches it, not only which
sonar reads short now. This is a plain sonar occupancy grid (Moravec-Elfes style, log-odds) in the
leader's own dead-reckoned world frame: every fired transducer marks the cells of its cone closer
than its reading as free and the cells at its reading (within ``hit_band``) as hit. One reading
cannot say where in its 30 deg cone the echo is; the neighbouring cones and the readings from later
poses clear the parts of the arc that are free, so only the cells hit more often than seen free
remain occupied. The leader uses its own sonars and pose estimate only. Units: m, rad.
"""

from __future__ import annotations

import math

import numpy as np


class SonarGrid:
    """Log-odds occupancy grid on a rectangle of the world frame [m].

    Args:
        x_range, y_range: (min, max) extent of the grid [m].
        cell: cell size [m].
        max_range: readings are used up to this range [m] (beyond it only free space is marked).
        hit_band: half width [m] of the band around a reading whose cells count as hit.
        hit, miss: log-odds added per hit / per free observation (miss < 0).
        limit: log-odds are clamped to [-limit, limit].
    """

    def __init__(self, x_range: tuple[float, float], y_range: tuple[float, float], cell: float = 0.05,
                 max_range: float = 3.0, hit_band: float = 0.05, hit: float = 1.0, miss: float = -2.0,
                 limit: float = 4.0) -> None:
        self.x0, self.y0 = float(x_range[0]), float(y_range[0])
        self.cell = float(cell)
        self.nx = max(1, int(math.ceil((x_range[1] - x_range[0]) / cell)))
        self.ny = max(1, int(math.ceil((y_range[1] - y_range[0]) / cell)))
        self.logodds = np.zeros((self.nx, self.ny))
        self.max_range = float(max_range)
        self.hit_band = float(hit_band)
        self.hit, self.miss, self.limit = float(hit), float(miss), float(limit)

    def update(self, origin: np.ndarray, direction: float, reading: float, half_cone: float,
               range_max: float) -> None:
        """One fired transducer at ``origin`` (x, y) [m] pointing at ``direction`` [rad] read ``reading`` [m]."""
        reach = min(reading + self.hit_band, self.max_range)
        if reach <= 0.0:
            return
        ox, oy = float(origin[0]), float(origin[1])
        # bounding box of the cone's sector: its apex, its two edge ends and any axis extreme of the arc inside it
        angles = [direction - half_cone, direction + half_cone]
        angles += [k * 0.5 * math.pi for k in range(-4, 5)
                   if abs((k * 0.5 * math.pi - direction + math.pi) % (2.0 * math.pi) - math.pi) <= half_cone]
        px = [0.0] + [reach * math.cos(a) for a in angles]
        py = [0.0] + [reach * math.sin(a) for a in angles]
        pad = self.cell
        i0 = max(0, int((ox + min(px) - pad - self.x0) / self.cell))
        i1 = min(self.nx, int((ox + max(px) + pad - self.x0) / self.cell) + 1)
        j0 = max(0, int((oy + min(py) - pad - self.y0) / self.cell))
        j1 = min(self.ny, int((oy + max(py) + pad - self.y0) / self.cell) + 1)
        if i0 >= i1 or j0 >= j1:
            return
        xs = self.x0 + (np.arange(i0, i1) + 0.5) * self.cell - ox
        ys = self.y0 + (np.arange(j0, j1) + 0.5) * self.cell - oy
        dx, dy = np.meshgrid(xs, ys, indexing="ij")
        dist = np.hypot(dx, dy)
        off = np.abs((np.arctan2(dy, dx) - direction + math.pi) % (2.0 * math.pi) - math.pi)
        cone = off <= half_cone
        free = cone & (dist < min(reading - self.hit_band, self.max_range))
        patch = self.logodds[i0:i1, j0:j1]
        patch[free] += self.miss
        if reading < min(range_max, self.max_range):
            patch[cone & (np.abs(dist - reading) <= self.hit_band)] += self.hit
        np.clip(patch, -self.limit, self.limit, out=patch)

    def occupied(self, threshold: float = 1.0) -> np.ndarray:
        """(K, 2) world positions [m] of the cells whose log-odds reach ``threshold``."""
        i, j = np.nonzero(self.logodds >= threshold)
        return np.stack([self.x0 + (i + 0.5) * self.cell, self.y0 + (j + 0.5) * self.cell], axis=-1)
