"""Batched 2-D geometry: static scenes, robot bodies, ray casting, clearances and collisions.

Everything works on ``B`` worlds with ``N`` robots each and uses SI units (metres, radians).
Angles are counter-clockwise; a body frame has x forward and y to the left.

Shapes
    * circles ``(cx, cy, r)``, ellipses ``(cx, cy, a, b, angle)`` with semi-axis ``a`` along the
      ellipse's own x axis, convex polygons (CCW, padded by repeating the last vertex), thin
      segments (walls), and the robots' bodies, which are oriented rectangles (see
      :func:`body_boxes`).
    * Solid shapes (circles, ellipses, polygons, robot boxes) have an interior: a ray that starts
      inside one hits it at distance 0, and a body overlapping one has clearance 0.
    * Worlds with fewer obstacles of a type than others are padded with inert shapes placed far
      away (:data:`FAR`); :meth:`Scene.stack` does this.

Exactness
    * Ray casting is exact for every shape (ellipses in their unit-circle frame, boxes by slabs,
      polygons by half-plane clipping), in float64 unless ``precision="float32"`` is asked for
      (see :func:`cast_rays`). A ray grazing a box face or a segment exactly along its line
      (zero measure) counts as a miss.
    * Box clearances are exact (float64, to rounding) for every shape: separating-axis overlap
      tests and vertex distances for boxes, segments and polygons; for ellipses the box seen in the
      ellipse's unit-circle frame (overlap), support points (faces) and a Newton solve run to
      convergence (corners); see :mod:`formation_env.kernels.clearance`.

Performance
    Ray casting runs in one compiled kernel (:mod:`formation_env.kernels.rays`) for every batch
    size, looping over worlds, origins, shapes and rays and skipping shapes that no ray can reach;
    the packed obstacle arrays are cached on the :class:`Scene`. The world loop can use several
    threads (:func:`set_num_threads`, or the ``FORMATION_ENV_THREADS`` environment variable;
    default 1); results do not depend on the thread count.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from formation_env import kernels as _kernels
from formation_env.errors import ConfigError
from formation_env.kernels import clearance as _clearance_kernel
from formation_env.kernels import motion
from formation_env.kernels import rays as _rays

__all__ = [
    "FAR",
    "Clearance",
    "RayHits",
    "Scene",
    "arena_segments",
    "body_boxes",
    "box_corners",
    "cast_ray_reference",
    "cast_rays",
    "clearances",
    "clearances_checked",
    "point_ellipse_distance",
    "points_clearance",
    "set_num_threads",
]

FAR = 1.0e6
"""Coordinate [m] of the inert shapes used to pad worlds with fewer obstacles."""


def _fail(field: str, value: object, constraint: str) -> ConfigError:
    return ConfigError(f"{field}={value!r}: {constraint}")


def _as_float_array(value: object, field: str, ndim: int, last: tuple[int, ...]) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise _fail(field, value, "must be a numeric array") from exc
    if arr.ndim != ndim or arr.shape[ndim - len(last):] != last:
        want = "(" + ", ".join(["B", "K", "V"][: ndim - len(last)] + [str(d) for d in last]) + ")"
        raise _fail(field, f"array of shape {arr.shape}", f"must have shape {want}")
    if not np.all(np.isfinite(arr)):
        raise _fail(field, "array with NaN/inf", "must be finite")
    return np.ascontiguousarray(arr)


# ---------------------------------------------------------------------------------------------
# Scene
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Scene:
    """Static obstacles of B worlds (metres, radians). Any K may be 0.

    Attributes:
        circles: (B, Kc, 3) ``cx, cy, r`` [m]; r >= 0.
        ellipses: (B, Ke, 5) ``cx, cy, a, b, angle`` [m, m, m, m, rad]; a is the semi-axis along
            the ellipse's own x axis (rotated by ``angle``); a, b > 0.
        polygons: (B, Kp, V, 2) convex polygons, CCW vertices [m], padded to V by repeating the
            last vertex; V >= 3 when Kp > 0.
        segments: (B, Ks, 4) ``x0, y0, x1, y1`` thin walls [m] (the core adds the arena walls here).

    The arrays are validated and stored as float64; derived data used by the kernels is cached on
    the instance, so build a Scene once (at reset) and reuse it every step.
    """

    circles: np.ndarray
    ellipses: np.ndarray
    polygons: np.ndarray
    segments: np.ndarray

    def __post_init__(self) -> None:
        circles = _as_float_array(self.circles, "Scene.circles", 3, (3,))
        ellipses = _as_float_array(self.ellipses, "Scene.ellipses", 3, (5,))
        polygons = _as_float_array(self.polygons, "Scene.polygons", 4, (2,))
        segments = _as_float_array(self.segments, "Scene.segments", 3, (4,))
        batches = {circles.shape[0], ellipses.shape[0], polygons.shape[0], segments.shape[0]}
        if len(batches) != 1:
            raise _fail(
                "Scene batch sizes",
                (circles.shape[0], ellipses.shape[0], polygons.shape[0], segments.shape[0]),
                "circles, ellipses, polygons and segments must share the leading batch dimension B",
            )
        if np.any(circles[..., 2] < 0):
            raise _fail("Scene.circles radius", float(circles[..., 2].min()), "must be >= 0")
        if ellipses.size and np.any(ellipses[..., 2:4] <= 0):
            raise _fail("Scene.ellipses semi-axes", float(ellipses[..., 2:4].min()), "must be > 0")
        if polygons.shape[1] > 0:
            _check_convex_ccw(polygons)
        for name, arr in (("circles", circles), ("ellipses", ellipses), ("polygons", polygons),
                          ("segments", segments)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @staticmethod
    def empty(batch: int) -> Scene:
        """A scene of ``batch`` worlds without any obstacle."""
        if int(batch) != batch or batch < 1:
            raise _fail("batch", batch, "must be an integer >= 1")
        b = int(batch)
        return Scene(np.zeros((b, 0, 3)), np.zeros((b, 0, 5)), np.zeros((b, 0, 3, 2)), np.zeros((b, 0, 4)))

    @property
    def batch(self) -> int:
        """Number of worlds B."""
        return int(self.circles.shape[0])

    def with_segments(self, segments: np.ndarray) -> Scene:
        """A copy with extra segments appended: (K, 4) for every world, or (B, K, 4)."""
        seg = np.asarray(segments, dtype=np.float64)
        if seg.ndim == 2:
            seg = np.broadcast_to(seg, (self.batch,) + seg.shape)
        return Scene(self.circles, self.ellipses, self.polygons, np.concatenate([self.segments, seg], axis=1))

    @staticmethod
    def stack(scenes: Sequence[Scene]) -> Scene:
        """Concatenate scenes along the batch axis, padding each obstacle type with inert far shapes."""
        if len(scenes) == 0:
            raise _fail("scenes", scenes, "must contain at least one Scene")
        kc = max(s.circles.shape[1] for s in scenes)
        ke = max(s.ellipses.shape[1] for s in scenes)
        kp = max(s.polygons.shape[1] for s in scenes)
        vp = max(s.polygons.shape[2] for s in scenes)
        ks = max(s.segments.shape[1] for s in scenes)
        vp = max(vp, 3)
        tri = np.array([[FAR, FAR], [FAR + 1.0, FAR], [FAR, FAR + 1.0]])
        tri = np.concatenate([tri, np.repeat(tri[-1:], vp - 3, axis=0)])
        parts: dict[str, list[np.ndarray]] = {"c": [], "e": [], "p": [], "s": []}
        for s in scenes:
            poly = s.polygons
            if poly.shape[1] == 0:
                poly = np.zeros((s.batch, 0, vp, 2))
            elif poly.shape[2] < vp:  # pad vertices by repeating the last one
                poly = np.concatenate([poly, np.repeat(poly[:, :, -1:], vp - poly.shape[2], axis=2)], axis=2)
            parts["c"].append(_pad(s.circles, kc, np.array([FAR, FAR, 0.0])))
            parts["e"].append(_pad(s.ellipses, ke, np.array([FAR, FAR, 1e-3, 1e-3, 0.0])))
            parts["p"].append(_pad(poly, kp, tri))
            parts["s"].append(_pad(s.segments, ks, np.array([FAR, FAR, FAR, FAR])))
        return Scene(*(np.concatenate(parts[k], axis=0) for k in "ceps"))

    # -- cached derived data ---------------------------------------------------------------------
    @cached_property
    def _obstacles(self) -> tuple[np.ndarray, np.ndarray]:
        """The obstacles packed for the clearance kernel: (B, L) float64 rows and their dims (5,) int64."""
        return _clearance_kernel.pack_obstacles(self.circles, self.ellipses, self.polygons, self.segments)

    @cached_property
    def _polygon_edges(self) -> dict[str, np.ndarray]:
        """Polygon edge data for :func:`points_clearance`: float64 (B, Kp, V) arrays.

        ``p_inx, p_iny``: unit inward normal of the edge starting at each vertex (0 on zero-length
        edges, ``p_deg`` True there); ``p_ex, p_ey``: the edge vectors.
        """
        poly = self.polygons  # (B, Kp, V, 2)
        nxt = np.roll(poly, -1, axis=2)
        ex, ey = nxt[..., 0] - poly[..., 0], nxt[..., 1] - poly[..., 1]
        length = np.hypot(ex, ey)
        degenerate = length <= 1e-12 * (1.0 + np.abs(poly).max(axis=-1))
        safe = np.where(degenerate, 1.0, length)
        # unit inward normals (CCW polygon: inward is the left normal), 0 on padded edges
        inx = np.where(degenerate, 0.0, -ey / safe)
        iny = np.where(degenerate, 0.0, ex / safe)
        return {"p_inx": inx, "p_iny": iny, "p_ex": ex, "p_ey": ey, "p_deg": degenerate}

    @cached_property
    def _rays64(self) -> tuple[np.ndarray, ...]:
        """The obstacles packed for the ray kernels in float64 (:func:`formation_env.kernels.rays.pack_scene`)."""
        return _rays.pack_scene(self.circles, self.ellipses, self.polygons, self.segments)

    @cached_property
    def _rays32(self) -> tuple[np.ndarray, ...]:
        """The same in float32 (``precision="float32"``)."""
        return tuple(a.astype(np.float32) for a in self._rays64)


def _pad(arr: np.ndarray, k: int, fill: np.ndarray) -> np.ndarray:
    missing = k - arr.shape[1]
    if missing <= 0:
        return arr
    block = np.broadcast_to(fill, (arr.shape[0], missing) + fill.shape)
    return np.concatenate([arr, block], axis=1)


def _check_convex_ccw(polygons: np.ndarray) -> None:
    """Raise ConfigError unless every polygon is convex, CCW and of positive area."""
    original = polygons
    polygons = polygons - polygons[:, :, :1]  # local coordinates: tolerances relative to the polygon's size
    nxt = np.roll(polygons, -1, axis=2)
    ex, ey = nxt[..., 0] - polygons[..., 0], nxt[..., 1] - polygons[..., 1]
    scale = np.abs(polygons).max(axis=(-1, -2))
    # cross(e_k, v_j - v_k) >= 0 for all k, j: every vertex on the left of every edge
    rx = polygons[:, :, None, :, 0] - polygons[:, :, :, None, 0]  # (B, K, k, j)
    ry = polygons[:, :, None, :, 1] - polygons[:, :, :, None, 1]
    cross = ex[..., None] * ry - ey[..., None] * rx
    tol = 1e-9 * scale[..., None, None] ** 2
    bad = np.any(cross < -tol, axis=(-1, -2))
    area = 0.5 * np.sum(polygons[..., 0] * nxt[..., 1] - nxt[..., 0] * polygons[..., 1], axis=-1)
    bad |= ~(area > 1e-9 * scale**2)
    if np.any(bad):
        b, k = np.argwhere(bad)[0]
        raise _fail(f"Scene.polygons[{b}, {k}]", original[b, k].tolist(),
                    "must be a convex polygon with counter-clockwise vertices and positive area")


def arena_segments(x_min: float, y_min: float, x_max: float, y_max: float) -> np.ndarray:
    """The 4 walls of a rectangular arena [m] as (4, 4) segments (for :meth:`Scene.with_segments`)."""
    if not (np.isfinite([x_min, y_min, x_max, y_max]).all() and x_max > x_min and y_max > y_min):
        raise _fail("arena bounds", (x_min, y_min, x_max, y_max), "need finite x_min < x_max and y_min < y_max")
    return np.array([[x_min, y_min, x_max, y_min], [x_max, y_min, x_max, y_max],
                     [x_max, y_max, x_min, y_max], [x_min, y_max, x_min, y_min]], dtype=np.float64)


# ---------------------------------------------------------------------------------------------
# Robot bodies
# ---------------------------------------------------------------------------------------------


def body_boxes(poses: np.ndarray, half_length: np.ndarray, half_width: np.ndarray,
               center_offset: np.ndarray) -> np.ndarray:
    """Oriented body rectangles of the robots.

    Args:
        poses: (B, N, 3) x [m], y [m], theta [rad] of each robot's reference point (wheel axle centre).
        half_length: (N,) half body length along the heading [m], > 0.
        half_width: (N,) half body width [m], > 0.
        center_offset: (N,) distance [m] of the rectangle's centre ahead of the pose point.

    Returns:
        (B, N, 5) boxes ``cx, cy, theta, half_length, half_width``.
    """
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[-1] != 3:
        raise _fail("poses", f"array of shape {poses.shape}", "must have shape (B, N, 3)")
    out = np.empty(poses.shape[:-1] + (5,), dtype=np.float64)
    try:
        out[..., 3] = half_length
        out[..., 4] = half_width
        out[..., 0] = center_offset
    except ValueError as exc:
        raise _fail("half_length/half_width/center_offset", (half_length, half_width, center_offset),
                    f"must be scalars or arrays of shape ({poses.shape[1]},)") from exc
    if not (out[..., 3:5].min(initial=1.0) > 0 and np.isfinite(out[..., 0]).all()):
        raise _fail("half_length/half_width/center_offset", (half_length, half_width, center_offset),
                    "need finite values and half_length, half_width > 0")
    body = np.ascontiguousarray(out[0, :, [3, 4, 0]].T) if out.shape[0] else np.zeros((poses.shape[1], 3))
    motion.body_boxes(np.ascontiguousarray(poses), body, out)
    return out


def box_corners(boxes: np.ndarray) -> np.ndarray:
    """(..., 5) boxes -> (..., 4, 2) corners [m], counter-clockwise.

    Order: rear-right, front-right, front-left, rear-left (body frame), i.e. CCW in the world frame.
    """
    boxes = np.asarray(boxes, dtype=np.float64)
    c, s = np.cos(boxes[..., 2]), np.sin(boxes[..., 2])
    hl, hw = boxes[..., 3], boxes[..., 4]
    lx = np.array([-1.0, 1.0, 1.0, -1.0])
    ly = np.array([-1.0, -1.0, 1.0, 1.0])
    u = lx * hl[..., None]
    v = ly * hw[..., None]
    out = np.empty(boxes.shape[:-1] + (4, 2), dtype=np.float64)
    out[..., 0] = boxes[..., 0, None] + c[..., None] * u - s[..., None] * v
    out[..., 1] = boxes[..., 1, None] + s[..., None] * u + c[..., None] * v
    return out


# ---------------------------------------------------------------------------------------------
# Ray casting
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class RayHits:
    """Result of :func:`cast_rays`.

    Attributes:
        distance: (B, N, R) metres to the first hit; ``np.inf`` if nothing within max_range.
        cos_incidence: (B, N, R) |cos| of the angle between the ray and the surface normal at the
            hit (1 = head-on); 1 where there is no hit or the ray starts inside a solid shape.
        hit_robot: (B, N, R) index of the robot whose body was hit, -1 for obstacles/walls/nothing.
    """

    distance: np.ndarray
    cos_incidence: np.ndarray
    hit_robot: np.ndarray


def _ray_dtype(precision: str) -> type:
    """Float type of the ray kernels for a ``precision`` setting ("auto" is float64, see :func:`cast_rays`)."""
    if precision == "auto" or precision == "float64":
        return np.float64
    if precision == "float32":
        return np.float32
    raise _fail("precision", precision, "must be 'auto', 'float32' or 'float64'")


def _check_boxes(boxes: np.ndarray, batch: int, n: int | None = None) -> np.ndarray:
    """(B, N, 5) float64 C-contiguous robot boxes (no copy when they already are)."""
    boxes = np.ascontiguousarray(boxes, dtype=np.float64)
    if boxes.ndim != 3 or boxes.shape[-1] != 5 or boxes.shape[0] != batch or (n is not None and boxes.shape[1] != n):
        want = f"({batch}, {'N' if n is None else n}, 5)"
        raise _fail("boxes", f"array of shape {boxes.shape}", f"must have shape {want}")
    return boxes


def cast_rays(origins: np.ndarray, angles: np.ndarray, max_range: np.ndarray, scene: Scene, boxes: np.ndarray,
              include_robots: bool = True, precision: str = "auto") -> RayHits:
    """Cast rays against a batch of scenes and robot bodies.

    Args:
        origins: (B, N, R, 2) world-frame ray starts [m]; the rays of robot n are owned by robot n.
        angles: (B, N, R) world-frame directions [rad].
        max_range: (N,) [m] (or a scalar); hits farther than this are reported as misses.
        scene: static obstacles of the B worlds.
        boxes: (B, N, 5) robot bodies (:func:`body_boxes`).
        include_robots: whether rays hit the other robots' bodies. A ray never hits its own robot.
        precision: "auto" (= "float64"), "float32" or "float64": the arithmetic of the intersection
            tests. float32 was measured slower than float64 in the compiled kernel (B = 4096 x 3
            robots x 8 rays, one core: about 1.1-1.2x the float64 time), so "auto" uses float64;
            float32 results differ by ~1e-6 m. Results are always float64 arrays.

    Returns:
        :class:`RayHits` with (B, N, R) arrays. A ray starting inside a solid shape (circle,
        ellipse, polygon, other robot) hits it at distance 0 with cos_incidence 1.
    """
    origins = np.ascontiguousarray(origins, dtype=np.float64)
    angles = np.ascontiguousarray(angles, dtype=np.float64)
    if origins.ndim != 4 or origins.shape[-1] != 2:
        raise _fail("origins", f"array of shape {origins.shape}", "must have shape (B, N, R, 2)")
    b, n, r = origins.shape[:3]
    if angles.shape != (b, n, r):
        raise _fail("angles", f"array of shape {angles.shape}", f"must have shape {(b, n, r)}")
    if scene.batch != b:
        raise _fail("scene.batch", scene.batch, f"must equal the rays' batch size {b}")
    boxes = _check_boxes(boxes, b, n)
    rmax = np.ascontiguousarray(np.broadcast_to(np.asarray(max_range, dtype=np.float64), (n,)))
    if not np.all(rmax > 0):
        raise _fail("max_range", max_range, "must be > 0")
    dtype = _ray_dtype(precision)
    dist = np.empty((b, n, r))
    cos_inc = np.empty((b, n, r))
    robot = np.empty((b, n, r), dtype=np.int64)
    if dtype is np.float64:
        _rays.cast_kernel(origins, angles[..., None], _ONE_RAY, rmax, *scene._rays64, boxes,
                          bool(include_robots), dist, cos_inc, robot)
    else:
        _rays.cast_kernel(origins.astype(dtype), angles[..., None].astype(dtype), _ONE_RAY.astype(dtype), rmax,
                          *scene._rays32, boxes.astype(dtype), bool(include_robots), dist, cos_inc, robot)
    return RayHits(dist, cos_inc, robot)


_ONE_RAY = np.array([[1.0, 0.0]])  # cos, sin of the single ray's rotation about its direction


def set_num_threads(n: int | None) -> None:
    """Threads of the parallel kernels (ray casting and the others): :func:`formation_env.kernels.set_num_threads`.

    ``None`` restores the default (the ``FORMATION_ENV_THREADS`` environment variable, else 1).
    Results do not depend on the thread count.
    """
    _kernels.set_num_threads(n)


# ---------------------------------------------------------------------------------------------
# Scalar reference (plain Python, used to check the compiled ray kernels)
# ---------------------------------------------------------------------------------------------


def _ray_segment_scalar(ox: float, oy: float, dx: float, dy: float, x0: float, y0: float, x1: float,
                        y1: float) -> float:
    ex, ey = x1 - x0, y1 - y0
    den = dx * ey - dy * ex
    if den == 0.0:
        return np.inf
    qx, qy = x0 - ox, y0 - oy
    t = (qx * ey - qy * ex) / den
    s = (qx * dy - qy * dx) / den
    if t >= 0.0 and 0.0 <= s <= 1.0:
        return t
    return np.inf


def _ray_convex_scalar(ox: float, oy: float, dx: float, dy: float, verts: list[tuple[float, float]]
                       ) -> tuple[float, float, float]:
    """Ray vs convex CCW polygon: (t, normal x, normal y); t=0 if the origin is inside."""
    m = len(verts)
    inside = True
    best, bnx, bny = np.inf, 0.0, 0.0
    for i in range(m):
        x0, y0 = verts[i]
        x1, y1 = verts[(i + 1) % m]
        if x0 == x1 and y0 == y1:
            continue
        if (x1 - x0) * (oy - y0) - (y1 - y0) * (ox - x0) < 0.0:
            inside = False
        t = _ray_segment_scalar(ox, oy, dx, dy, x0, y0, x1, y1)
        if t < best:
            best, bnx, bny = t, y1 - y0, -(x1 - x0)
    if inside:
        return 0.0, 0.0, 0.0
    return best, bnx, bny


def cast_ray_reference(ox: float, oy: float, angle: float, max_range: float, scene: Scene, world: int,
                       boxes: np.ndarray, owner: int, include_robots: bool = True) -> tuple[float, float, int]:
    """One ray in plain Python (reference for the compiled ray kernel).

    Args:
        ox, oy: ray start [m]; angle: direction [rad]; max_range [m].
        scene, world: the scene and the index of the world the ray is in.
        boxes: (B, N, 5) robot bodies; owner: index of the robot owning the ray (never hit).

    Returns:
        (distance [m] or inf, |cos incidence|, robot index or -1).
    """
    dx, dy = float(np.cos(angle)), float(np.sin(angle))
    best, nx, ny, rob = np.inf, 0.0, 0.0, -1
    for cx, cy, r in scene.circles[world]:
        mx, my = ox - cx, oy - cy
        c = mx * mx + my * my - r * r
        if c < 0.0:
            t = 0.0
        else:
            bh = mx * dx + my * dy
            disc = bh * bh - c
            if disc < 0.0:
                continue
            t = -bh - np.sqrt(disc)
            if t < 0.0:
                continue
        if t < best:
            best, nx, ny, rob = t, ox + t * dx - cx, oy + t * dy - cy, -1
    for cx, cy, a, b, ang in scene.ellipses[world]:
        # world-frame quadric (p - c)^T Q (p - c) = 1, Q = R diag(1/a^2, 1/b^2) R^T
        c, s = np.cos(ang), np.sin(ang)
        q11 = c * c / a**2 + s * s / b**2
        q22 = s * s / a**2 + c * c / b**2
        q12 = c * s * (1 / a**2 - 1 / b**2)
        mx, my = ox - cx, oy - cy
        qa = q11 * dx * dx + 2 * q12 * dx * dy + q22 * dy * dy
        qb = q11 * mx * dx + q12 * (mx * dy + my * dx) + q22 * my * dy
        qc = q11 * mx * mx + 2 * q12 * mx * my + q22 * my * my - 1.0
        if qc < 0.0:
            t = 0.0
        else:
            disc = qb * qb - qa * qc
            if disc < 0.0:
                continue
            t = (-qb - np.sqrt(disc)) / qa
            if t < 0.0:
                continue
        if t < best:
            hx, hy = ox + t * dx - cx, oy + t * dy - cy
            best, nx, ny, rob = t, q11 * hx + q12 * hy, q12 * hx + q22 * hy, -1
    for poly in scene.polygons[world]:
        t, px, py = _ray_convex_scalar(ox, oy, dx, dy, [(float(x), float(y)) for x, y in poly])
        if t < best:
            best, nx, ny, rob = t, px, py, -1
    for x0, y0, x1, y1 in scene.segments[world]:
        t = _ray_segment_scalar(ox, oy, dx, dy, x0, y0, x1, y1)
        if t < best:
            best, nx, ny, rob = t, -(y1 - y0), x1 - x0, -1
    if include_robots:
        corners = box_corners(boxes[world])
        for j in range(boxes.shape[1]):
            if j == owner:
                continue
            t, px, py = _ray_convex_scalar(ox, oy, dx, dy, [(float(x), float(y)) for x, y in corners[j]])
            if t < best:
                best, nx, ny, rob = t, px, py, j
    if not best <= max_range:
        return np.inf, 1.0, -1
    norm = np.hypot(nx, ny)
    cos_inc = 1.0 if best == 0.0 or norm == 0.0 else min(1.0, abs(nx * dx + ny * dy) / norm)
    return float(best), float(cos_inc), rob


# ---------------------------------------------------------------------------------------------
# Clearances
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Clearance:
    """Distances between robot bodies and obstacles.

    Attributes:
        obstacle: (B, N) min distance [m] from each robot body to any obstacle or wall, 0 if
            overlapping (inf when the scene is empty).
        robots: (B, N, N) pairwise body distances [m], 0 if overlapping, +inf on the diagonal.
        obstacle_collision: (B, N) bool, True where the body touches or overlaps an obstacle.
        robot_collision: (B, N, N) bool, symmetric, False on the diagonal.
    """

    obstacle: np.ndarray
    robots: np.ndarray
    obstacle_collision: np.ndarray
    robot_collision: np.ndarray


def _point_segment_distance(px: np.ndarray, py: np.ndarray, ax: np.ndarray, ay: np.ndarray, ex: np.ndarray,
                            ey: np.ndarray) -> np.ndarray:
    """Distance from points to segments a + s e, s in [0, 1]; broadcasting."""
    rx, ry = px - ax, py - ay
    ee = ex * ex + ey * ey
    s = np.clip((rx * ex + ry * ey) / np.maximum(ee, 1e-300), 0.0, 1.0)
    return np.hypot(rx - s * ex, ry - s * ey)


def point_ellipse_distance(px: np.ndarray, py: np.ndarray, a: np.ndarray, b: np.ndarray,
                           iterations: int = 12) -> np.ndarray:
    """Distance [m] from points (ellipse frame) to the ellipse x^2/a^2 + y^2/b^2 = 1, for outside points.

    The closest point is (a^2 x / (s + a^2), b^2 y / (s + b^2)) with s >= 0 the root of
    N(s) = |(a x / (s + a^2), b y / (s + b^2))| = 1. Newton's method is applied to 1/N(s) - 1, which
    is nearly linear in s (exactly linear for a circle), from a lower bound of the root. 12
    iterations reach ~1e-13 m for aspect ratios up to 100 (7 suffice up to 10). For points inside
    the ellipse the result is meaningless (callers test inside-ness separately).
    """
    ax2, by2 = a * a, b * b
    aa, bb = (a * px) ** 2, (b * py) ** 2
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        s = np.maximum(np.sqrt(aa + bb) - np.maximum(ax2, by2), 0.0)
        for _ in range(iterations):
            u, v = 1.0 / (s + ax2), 1.0 / (s + by2)
            p, q = aa * u * u, bb * v * v
            n2 = p + q
            nn = np.sqrt(n2)
            s = np.maximum(s - (1.0 / nn - 1.0) * (n2 * nn) / (p * u + q * v), 0.0)
        return np.hypot(px - ax2 * px / (s + ax2), py - by2 * py / (s + by2))


def clearances(boxes: np.ndarray, scene: Scene) -> Clearance:
    """Robot-obstacle and robot-robot clearances and collisions.

    Args:
        boxes: (B, N, 5) robot bodies (:func:`body_boxes`).
        scene: the static obstacles of the B worlds.

    Distances are exact in float64 (up to rounding) for every shape: circles, segments, polygons
    and other boxes by the separating-axis test and vertex distances, ellipses by the box seen in
    the ellipse's unit-circle frame (overlap), support points (faces) and a Newton solve run to
    convergence (corners); see :mod:`formation_env.kernels.clearance`. Touching counts as a
    collision. One compiled kernel serves every batch size; its world loop runs on
    :func:`formation_env.kernels.num_threads` threads (results do not depend on the count).
    """
    return Clearance(*clearances_checked(_check_boxes(boxes, scene.batch), scene))


def clearances_checked(boxes: np.ndarray, scene: Scene) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`clearances` for float64 C-contiguous (B, N, 5) ``boxes`` with B == ``scene.batch`` (the
    core's hot path; nothing is checked). Returns the :class:`Clearance` fields as a tuple, in order."""
    b, n = boxes.shape[0], boxes.shape[1]
    obs, dims = scene._obstacles
    obstacle = np.empty((b, n))
    collision = np.empty((b, n), dtype=np.bool_)
    robots = np.empty((b, n, n))
    overlap = np.empty((b, n, n), dtype=np.bool_)
    _clearance_kernel.clearances_kernel(boxes, obs, dims, obstacle, collision, robots, overlap)
    return obstacle, robots, collision, overlap


def points_clearance(points: np.ndarray, radius: np.ndarray | float, scene: Scene) -> np.ndarray:
    """Distance [m] from discs around points to the nearest obstacle or wall.

    Args:
        points: (B, M, 2) disc centres [m].
        radius: disc radius [m], scalar or broadcastable to (B, M), >= 0.
        scene: obstacles of the B worlds.

    Returns:
        (B, M) distance; <= 0 when the disc touches or overlaps an obstacle (negative values are
        the signed overlap: exact for circles, polygons and segments; for a centre inside an
        ellipse the depth is a lower bound, (1 - rho) * min(a, b), rho the centre's normalised
        radius). +inf when the scene has no obstacles.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 3 or pts.shape[-1] != 2 or pts.shape[0] != scene.batch:
        raise _fail("points", f"array of shape {pts.shape}", f"must have shape ({scene.batch}, M, 2)")
    rad = np.asarray(radius, dtype=np.float64)
    if np.any(rad < 0) or not np.all(np.isfinite(rad)):
        raise _fail("radius", radius, "must be finite and >= 0")
    px, py = pts[..., 0, None], pts[..., 1, None]  # (B, M, 1)
    best = np.full(pts.shape[:2], np.inf)
    if scene.circles.shape[1]:
        cc = scene.circles[:, None]
        best = np.minimum(best, (np.hypot(px - cc[..., 0], py - cc[..., 1]) - cc[..., 2]).min(axis=-1))
    if scene.segments.shape[1]:
        sg = scene.segments[:, None]
        d = _point_segment_distance(px, py, sg[..., 0], sg[..., 1], sg[..., 2] - sg[..., 0], sg[..., 3] - sg[..., 1])
        best = np.minimum(best, d.min(axis=-1))
    if scene.polygons.shape[1]:
        prep = scene._polygon_edges
        vx, vy = scene.polygons[:, None, :, :, 0], scene.polygons[:, None, :, :, 1]  # (B, 1, Kp, V)
        inx, iny = prep["p_inx"][:, None], prep["p_iny"][:, None]
        pex, pey = prep["p_ex"][:, None], prep["p_ey"][:, None]
        deg = prep["p_deg"][:, None]
        qx, qy = px[..., None], py[..., None]  # (B, M, 1, 1)
        d_out = _point_segment_distance(qx, qy, vx, vy, pex, pey).min(axis=-1)
        depth = np.where(deg, np.inf, inx * (qx - vx) + iny * (qy - vy)).min(axis=-1)  # >= 0 inside
        d = np.where(depth >= 0.0, -depth, d_out)
        best = np.minimum(best, d.min(axis=-1))
    if scene.ellipses.shape[1]:
        e = scene.ellipses[:, None]
        co, si = np.cos(e[..., 4]), np.sin(e[..., 4])
        rx, ry = px - e[..., 0], py - e[..., 1]
        lx, ly = co * rx + si * ry, co * ry - si * rx
        rho = np.hypot(lx / e[..., 2], ly / e[..., 3])
        d_out = point_ellipse_distance(lx, ly, e[..., 2], e[..., 3])
        d = np.where(rho > 1.0, d_out, -(1.0 - rho) * np.minimum(e[..., 2], e[..., 3]))
        best = np.minimum(best, d.min(axis=-1))
    return best - rad
