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
      polygons by half-plane clipping), in float64 for small batches and float32 for large ones
      (see :func:`cast_rays`, ``precision``). A ray grazing a flat face exactly along its line
      (zero measure) counts as a miss.
    * Box clearances are exact for boxes, circles, segments and polygons. Box-vs-ellipse clearance
      is also exact: face-normal support distances plus a Newton solve of the point-to-ellipse
      distance for the box corners (monotone, 10 iterations, error < 1e-9 m; no polygonisation).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from formation_env.errors import ConfigError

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
    "point_ellipse_distance",
    "points_clearance",
]

FAR = 1.0e6
"""Coordinate [m] of the inert shapes used to pad worlds with fewer obstacles."""

_BIG = 1.0e30  # penalty that pushes invalid ray hits far beyond any range
_TYPES = ("circle", "ellipse", "polygon", "segment", "box")
_BOX_TYPE = 4
_CHUNK_ELEMENTS = 1 << 16  # ray-shape pairs per chunk (keeps temporaries in L2 cache)
_FLOAT32_MIN_PAIRS = 1 << 17  # "auto" precision switches to float32 above this many ray-shape pairs
_NEWTON_ITERATIONS = 10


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
        tri = np.array([[FAR, FAR], [FAR + 1e-3, FAR], [FAR, FAR + 1e-3]])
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
    def _prep_cache(self) -> dict[str, dict[str, np.ndarray]]:
        return {}

    def _prepared(self, dtype: type) -> dict[str, np.ndarray]:
        """Shape parameters in kernel layout (K, B) [or (K, V, B)], cast to ``dtype``."""
        key = np.dtype(dtype).name
        cache = self._prep_cache
        if key in cache:
            return cache[key]
        p: dict[str, np.ndarray] = {}
        c = self.circles
        p["c_x"], p["c_y"], p["c_r"] = c[..., 0].T, c[..., 1].T, c[..., 2].T
        p["c_r2"] = (c[..., 2] ** 2).T
        e = self.ellipses
        ca, sa = np.cos(e[..., 4]), np.sin(e[..., 4])
        a, b = e[..., 2], e[..., 3]
        p["e_x"], p["e_y"], p["e_a"], p["e_b"] = e[..., 0].T, e[..., 1].T, a.T, b.T
        p["e_cos"], p["e_sin"] = ca.T, sa.T
        p["e_ca"], p["e_sa"], p["e_cb"], p["e_sb"] = (ca / a).T, (sa / a).T, (ca / b).T, (sa / b).T
        s = self.segments
        p["s_x0"], p["s_y0"], p["s_x1"], p["s_y1"] = (s[..., i].T for i in range(4))
        poly = self.polygons  # (B, Kp, V, 2)
        nxt = np.roll(poly, -1, axis=2)
        ex, ey = nxt[..., 0] - poly[..., 0], nxt[..., 1] - poly[..., 1]
        length = np.hypot(ex, ey)
        degenerate = length <= 1e-12 * (1.0 + np.abs(poly).max(axis=-1))
        safe = np.where(degenerate, 1.0, length)
        # unit inward normals (CCW polygon: inward is the left normal), 0 on padded edges
        inx = np.where(degenerate, 0.0, -ey / safe)
        iny = np.where(degenerate, 0.0, ex / safe)
        tr = (1, 2, 0)  # (B, Kp, V) -> (Kp, V, B)
        p["p_vx"], p["p_vy"] = poly[..., 0].transpose(tr), poly[..., 1].transpose(tr)
        p["p_inx"], p["p_iny"] = inx.transpose(tr), iny.transpose(tr)
        p["p_ex"], p["p_ey"] = ex.transpose(tr), ey.transpose(tr)
        p["p_len"] = length.transpose(tr)
        p["p_deg"] = degenerate.transpose(tr)
        out = {k: np.ascontiguousarray(v, dtype=bool if v.dtype == bool else dtype) for k, v in p.items()}
        cache[key] = out
        return out


def _pad(arr: np.ndarray, k: int, fill: np.ndarray) -> np.ndarray:
    missing = k - arr.shape[1]
    if missing <= 0:
        return arr
    block = np.broadcast_to(fill, (arr.shape[0], missing) + fill.shape)
    return np.concatenate([arr, block], axis=1)


def _check_convex_ccw(polygons: np.ndarray) -> None:
    """Raise ConfigError unless every polygon is convex, CCW and of positive area."""
    nxt = np.roll(polygons, -1, axis=2)
    ex, ey = nxt[..., 0] - polygons[..., 0], nxt[..., 1] - polygons[..., 1]
    scale = 1.0 + np.abs(polygons).max(axis=(-1, -2))
    # cross(e_k, v_j - v_k) >= 0 for all k, j: every vertex on the left of every edge
    rx = polygons[:, :, None, :, 0] - polygons[:, :, :, None, 0]  # (B, K, k, j)
    ry = polygons[:, :, None, :, 1] - polygons[:, :, :, None, 1]
    cross = ex[..., None] * ry - ey[..., None] * rx
    tol = 1e-9 * scale[..., None, None] ** 2
    bad = np.any(cross < -tol, axis=(-1, -2))
    area = 0.5 * np.sum(polygons[..., 0] * nxt[..., 1] - nxt[..., 0] * polygons[..., 1], axis=-1)
    bad |= area <= 1e-12 * scale**2
    if np.any(bad):
        b, k = np.argwhere(bad)[0]
        raise _fail(f"Scene.polygons[{b}, {k}]", polygons[b, k].tolist(),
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
    n = poses.shape[1]
    sizes = {}
    for name, val in (("half_length", half_length), ("half_width", half_width), ("center_offset", center_offset)):
        arr = np.asarray(val, dtype=np.float64)
        if arr.shape not in ((), (n,)) or not np.all(np.isfinite(arr)):
            raise _fail(name, val, f"must be a finite scalar or array of shape ({n},)")
        sizes[name] = arr
    if np.any(sizes["half_length"] <= 0) or np.any(sizes["half_width"] <= 0):
        raise _fail("half_length/half_width", (half_length, half_width), "must be > 0")
    out = np.empty(poses.shape[:-1] + (5,), dtype=np.float64)
    th = poses[..., 2]
    off = sizes["center_offset"]
    out[..., 0] = poses[..., 0] + off * np.cos(th)
    out[..., 1] = poses[..., 1] + off * np.sin(th)
    out[..., 2] = th
    out[..., 3] = half_length
    out[..., 4] = half_width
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


def _pick_dtype(precision: str, pairs: int) -> type:
    if precision == "float64":
        return np.float64
    if precision == "float32":
        return np.float32
    if precision == "auto":
        return np.float32 if pairs >= _FLOAT32_MIN_PAIRS else np.float64
    raise _fail("precision", precision, "must be 'auto', 'float32' or 'float64'")


def _check_boxes(boxes: np.ndarray, batch: int, n: int | None = None) -> np.ndarray:
    boxes = np.asarray(boxes, dtype=np.float64)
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
        max_range: (N,) [m]; hits farther than this are reported as misses.
        scene: static obstacles of the B worlds.
        boxes: (B, N, 5) robot bodies (:func:`body_boxes`).
        include_robots: whether rays hit the other robots' bodies. A ray never hits its own robot.
        precision: "auto" (float64 for small batches, float32 above ~1.3e5 ray-shape pairs),
            "float32" or "float64". Results are always float64 arrays.

    Returns:
        :class:`RayHits` with (B, N, R) arrays.
    """
    origins = np.asarray(origins, dtype=np.float64)
    angles = np.asarray(angles, dtype=np.float64)
    if origins.ndim != 4 or origins.shape[-1] != 2:
        raise _fail("origins", f"array of shape {origins.shape}", "must have shape (B, N, R, 2)")
    b, n, r = origins.shape[:3]
    if angles.shape != (b, n, r):
        raise _fail("angles", f"array of shape {angles.shape}", f"must have shape {(b, n, r)}")
    if scene.batch != b:
        raise _fail("scene.batch", scene.batch, f"must equal the rays' batch size {b}")
    boxes = _check_boxes(boxes, b, n)
    rmax = np.broadcast_to(np.asarray(max_range, dtype=np.float64), (n,))
    ox, oy = origins[..., 0], origins[..., 1]
    dx, dy = np.cos(angles)[None], np.sin(angles)[None]
    dist, cos_inc, robot = _trace(ox, oy, dx, dy, rmax, scene, boxes, include_robots, True, precision)
    return RayHits(dist, cos_inc, robot)


def _trace(ox: np.ndarray, oy: np.ndarray, dx: np.ndarray, dy: np.ndarray, rmax: np.ndarray, scene: Scene,
           boxes: np.ndarray, include_robots: bool, details: bool,
           precision: str) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Shared ray kernel.

    ox, oy: (B, N, G) origins; dx, dy: (Rr, B, N, G) unit directions (Rr rays share each origin).
    Returns the nearest distance over the Rr rays of each origin group, (B, N, G), inf for no hit
    within rmax[n]; with ``details`` also |cos incidence| and the robot index of that nearest hit.
    For Rr == 1 this is simply the per-ray result.
    """
    rr, b, n, g = dx.shape
    k_total = (scene.circles.shape[1] + scene.ellipses.shape[1] + scene.segments.shape[1]
               + scene.polygons.shape[1] * scene.polygons.shape[2] // 2 + (n if include_robots else 0))
    per_world = max(1, rr * n * g * max(k_total, 1))
    dtype = _pick_dtype(precision, per_world * b)
    prep = scene._prepared(dtype)
    kinds = [scene.circles.shape[1] > 0, scene.ellipses.shape[1] > 0, scene.polygons.shape[1] > 0,
             scene.segments.shape[1] > 0, include_robots and n > 1]
    box_prep = _box_prep(boxes, dtype) if kinds[_BOX_TYPE] else None
    dist = np.empty((b, n, g), dtype=np.float64)
    cos_inc = np.empty((b, n, g), dtype=np.float64) if details else None
    robot = np.empty((b, n, g), dtype=np.int64) if details else None
    chunk = max(1, _CHUNK_ELEMENTS // per_world)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for b0 in range(0, b, chunk):
            b1 = min(b, b0 + chunk)
            sl = slice(b0, b1)
            cox, coy = ox[sl].astype(dtype), oy[sl].astype(dtype)
            cdx, cdy = dx[:, sl].astype(dtype), dy[:, sl].astype(dtype)
            res = _trace_chunk(cox, coy, cdx, cdy, prep, box_prep, sl, kinds, details)
            dist[sl] = res[0]
            if details:
                cos_inc[sl] = res[1]
                robot[sl] = res[2]
    miss = ~(dist <= rmax[:, None])
    dist[miss] = np.inf
    if details:
        cos_inc[miss] = 1.0
        robot[miss] = -1
    return dist, cos_inc, robot


def _box_prep(boxes: np.ndarray, dtype: type) -> dict[str, np.ndarray]:
    bt = boxes.transpose(1, 0, 2)  # (N, B, 5)
    th = bt[..., 2]
    return {
        "x": bt[..., 0].astype(dtype), "y": bt[..., 1].astype(dtype),
        "cos": np.cos(th).astype(dtype), "sin": np.sin(th).astype(dtype),
        "hl": bt[..., 3].astype(dtype), "hw": bt[..., 4].astype(dtype),
    }


def _k4(a: np.ndarray, sl: slice) -> np.ndarray:
    """(K, B) parameter -> (K, Bc, 1, 1) for origin-level broadcasting."""
    x = a[:, sl]
    return x.reshape(x.shape + (1, 1))


def _trace_chunk(ox: np.ndarray, oy: np.ndarray, dx: np.ndarray, dy: np.ndarray, prep: dict[str, np.ndarray],
                 box: dict[str, np.ndarray] | None, sl: slice, kinds: list[bool],
                 details: bool) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Nearest hits for one chunk of worlds. Arrays: origins (Bc, N, G), directions (Rr, Bc, N, G).

    Each shape type yields V (K, Rr, Bc, N, G): hit distance, NaN or > 1e20 for a miss, 0 for a
    ray starting inside a solid shape.
    """
    big = ox.dtype.type(_BIG)
    nbig = ox.dtype.type(-_BIG)
    zero = ox.dtype.type(0.0)
    dxe, dye = dx[None], dy[None]  # (1, Rr, Bc, N, G)
    values: list[np.ndarray | None] = [None] * 5

    if kinds[0]:  # circles: |o + t d - c|^2 = r^2 with w = c - o
        wx = _k4(prep["c_x"], sl) - ox
        wy = _k4(prep["c_y"], sl) - oy
        cc = wx * wx + wy * wy - _k4(prep["c_r2"], sl)
        outside = (cc > 0).astype(ox.dtype)[:, None]
        bp = wx[:, None] * dxe + wy[:, None] * dye
        tn = bp - np.sqrt(bp * bp - cc[:, None])
        values[0] = np.maximum(tn, tn * nbig) * outside

    if kinds[1]:  # ellipses, exact, in the unit-circle frame of each ellipse
        rx = _k4(prep["e_x"], sl) - ox
        ry = _k4(prep["e_y"], sl) - oy
        ca, sa = prep["e_ca"][:, sl], prep["e_sa"][:, sl]
        cb, sb = prep["e_cb"][:, sl], prep["e_sb"][:, sl]
        ca4, sa4, cb4, sb4 = (x.reshape(x.shape + (1, 1)) for x in (ca, sa, cb, sb))
        px = ca4 * rx + sa4 * ry
        py = cb4 * ry - sb4 * rx
        cq = px * px + py * py - 1
        outside = (cq > 0).astype(ox.dtype)[:, None]
        ca5, sa5, cb5, sb5 = (x.reshape(x.shape[:1] + (1,) + x.shape[1:] + (1, 1)) for x in (ca, sa, cb, sb))
        qx = ca5 * dxe + sa5 * dye
        qy = cb5 * dye - sb5 * dxe
        aq = qx * qx + qy * qy
        bq = px[:, None] * qx + py[:, None] * qy
        tn = (bq - np.sqrt(bq * bq - aq * cq[:, None])) / aq
        values[1] = np.maximum(tn, tn * nbig) * outside

    if kinds[2]:  # convex polygons: half-plane clipping with unit inward normals
        vx, vy = prep["p_vx"][:, :, sl], prep["p_vy"][:, :, sl]  # (Kp, V, Bc)
        inx, iny = prep["p_inx"][:, :, sl], prep["p_iny"][:, :, sl]
        sh6 = inx.shape + (1, 1)
        sh7 = inx.shape[:2] + (1,) + inx.shape[2:] + (1, 1)
        inx6, iny6 = inx.reshape(sh6), iny.reshape(sh6)
        num = inx6 * (vx.reshape(sh6) - ox) + iny6 * (vy.reshape(sh6) - oy)  # (Kp, V, Bc, N, G)
        den = inx.reshape(sh7) * dxe[None] + iny.reshape(sh7) * dye[None]  # (Kp, V, Rr, Bc, N, G)
        rt = num[:, :, None] / den
        sg = np.copysign(big, den)
        t_enter = np.fmax.reduce(np.minimum(rt, sg), axis=1, initial=-np.inf)
        t_exit = np.fmin.reduce(np.maximum(rt, sg), axis=1, initial=np.inf)
        values[2] = np.maximum(np.maximum(np.maximum(t_enter, (t_enter - t_exit) * big), t_exit * nbig), zero)

    if kinds[3]:  # segments
        w0x = _k4(prep["s_x0"], sl) - ox
        w0y = _k4(prep["s_y0"], sl) - oy
        w1x = _k4(prep["s_x1"], sl) - ox
        w1y = _k4(prep["s_y1"], sl) - oy
        tnum = (w0x * w1y - w0y * w1x)[:, None]
        c0 = w0x[:, None] * dye - w0y[:, None] * dxe
        c1 = w1x[:, None] * dye - w1y[:, None] * dxe
        t = tnum / (c0 - c1)
        values[3] = np.maximum(np.maximum(t, t * nbig), (c0 * c1) * big)

    if kinds[4]:  # other robots' boxes: slab test in each box frame
        bx, by = _k4(box["x"], sl), _k4(box["y"], sl)
        bc, bs = box["cos"][:, sl], box["sin"][:, sl]
        bc4, bs4 = bc.reshape(bc.shape + (1, 1)), bs.reshape(bs.shape + (1, 1))
        hl, hw = _k4(box["hl"], sl), _k4(box["hw"], sl)
        rx = ox - bx
        ry = oy - by
        u = bc4 * rx + bs4 * ry
        w = bc4 * ry - bs4 * rx
        n_rob = ox.shape[1]
        lo_u, hi_u, lo_w, hi_w = -hl - u, hl - u, -hw - w, hw - w  # (N, Bc, N, G)
        own = np.arange(n_rob)
        for arr in (lo_u, hi_u, lo_w, hi_w):
            arr[own, :, own] = big  # a robot's rays never hit its own box
        bc5 = bc.reshape(bc.shape[:1] + (1,) + bc.shape[1:] + (1, 1))
        bs5 = bs.reshape(bc5.shape)
        iu = 1 / (bc5 * dxe + bs5 * dye)
        iw = 1 / (bc5 * dye - bs5 * dxe)
        a1, a2 = lo_u[:, None] * iu, hi_u[:, None] * iu
        b1, b2 = lo_w[:, None] * iw, hi_w[:, None] * iw
        t_enter = np.fmax(np.fmin(a1, a2), np.fmin(b1, b2))
        t_exit = np.fmin(np.fmax(a1, a2), np.fmax(b1, b2))
        values[4] = np.maximum(np.maximum(np.maximum(t_enter, (t_enter - t_exit) * big), t_exit * nbig), zero)

    present = [i for i in range(5) if values[i] is not None]
    rr, bc_, n_, g_ = dx.shape
    if not present:
        inf = np.full((bc_, n_, g_), np.inf)
        return inf, (np.ones_like(inf) if details else None), (np.full(inf.shape, -1) if details else None)
    mins = [np.fmin.reduce(values[i], axis=0, initial=np.inf) for i in present]  # each (Rr, Bc, N, G)
    if not details:
        best = mins[0]
        for m in mins[1:]:
            np.minimum(best, m, out=best)
        return best.min(axis=0), None, None

    stacked = np.stack(mins)  # (T, Rr, Bc, N, G)
    type_idx = np.argmin(stacked, axis=0)
    per_ray = np.take_along_axis(stacked, type_idx[None], axis=0)[0]  # (Rr, Bc, N, G)
    ray_idx = np.argmin(per_ray, axis=0)  # (Bc, N, G)
    t = np.take_along_axis(per_ray, ray_idx[None], axis=0)[0]
    t_type = np.asarray(present)[np.take_along_axis(type_idx, ray_idx[None], axis=0)[0]]
    sdx = np.take_along_axis(dx, ray_idx[None], axis=0)[0]
    sdy = np.take_along_axis(dy, ray_idx[None], axis=0)[0]
    hx, hy = ox + t * sdx, oy + t * sdy
    bidx = np.arange(sl.stop - sl.start)[:, None, None]
    cos_inc = np.ones(t.shape, dtype=np.float64)
    robot = np.full(t.shape, -1, dtype=np.int64)
    for ti in present:
        sel = t_type == ti
        if not np.any(sel):
            continue
        v = values[ti]
        vk = np.take_along_axis(v, np.broadcast_to(ray_idx, (v.shape[0],) + ray_idx.shape)[:, None], axis=1)[:, 0]
        k = np.argmin(np.where(np.isnan(vk), np.inf, vk), axis=0)  # (Bc, N, G)
        c = _incidence(ti, k, bidx, sl, hx, hy, sdx, sdy, prep, box)
        np.copyto(cos_inc, c, where=sel)
        if ti == _BOX_TYPE:
            robot[sel] = k[sel]
    cos_inc[~(t > 0)] = 1.0  # inside a solid shape (or no hit): head-on by convention
    return t, cos_inc, robot


def _incidence(ti: int, k: np.ndarray, bidx: np.ndarray, sl: slice, hx: np.ndarray, hy: np.ndarray,
               dx: np.ndarray, dy: np.ndarray, prep: dict[str, np.ndarray],
               box: dict[str, np.ndarray] | None) -> np.ndarray:
    """|cos| between ray direction and surface normal of shape k (of type ti) at hit point h."""
    b = bidx + sl.start
    if ti == 0:
        nx, ny = hx - prep["c_x"][k, b], hy - prep["c_y"][k, b]
    elif ti == 1:
        rx, ry = hx - prep["e_x"][k, b], hy - prep["e_y"][k, b]
        c, s = prep["e_cos"][k, b], prep["e_sin"][k, b]
        a, bb = prep["e_a"][k, b], prep["e_b"][k, b]
        lx, ly = (c * rx + s * ry) / (a * a), (c * ry - s * rx) / (bb * bb)  # local normal
        nx, ny = c * lx - s * ly, s * lx + c * ly
    elif ti == 2:
        vx, vy = prep["p_vx"][k, :, b], prep["p_vy"][k, :, b]  # (Bc, N, G, V)
        inx, iny = prep["p_inx"][k, :, b], prep["p_iny"][k, :, b]
        dist_in = inx * (hx[..., None] - vx) + iny * (hy[..., None] - vy)  # >= 0 inside
        dist_in = np.where(prep["p_deg"][k, :, b], np.inf, dist_in)
        e = np.argmin(dist_in, axis=-1)[..., None]
        nx = np.take_along_axis(inx, e, axis=-1)[..., 0]
        ny = np.take_along_axis(iny, e, axis=-1)[..., 0]
    elif ti == 3:
        ex = prep["s_x1"][k, b] - prep["s_x0"][k, b]
        ey = prep["s_y1"][k, b] - prep["s_y0"][k, b]
        nx, ny = -ey, ex
    else:
        assert box is not None
        c, s = box["cos"][k, b], box["sin"][k, b]
        rx, ry = hx - box["x"][k, b], hy - box["y"][k, b]
        u = np.abs(c * rx + s * ry) / box["hl"][k, b]
        w = np.abs(c * ry - s * rx) / box["hw"][k, b]
        xface = u >= w
        nx, ny = np.where(xface, c, -s), np.where(xface, s, c)
    nx = nx.astype(np.float64)
    ny = ny.astype(np.float64)
    norm = np.hypot(nx, ny)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.abs(nx * dx + ny * dy) / norm
    return np.where(np.isfinite(out), np.minimum(out, 1.0), 1.0)


# ---------------------------------------------------------------------------------------------
# Scalar reference (plain Python, used to check the vectorised kernels)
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
    """One ray in plain Python (reference for the vectorised kernel).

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


def _point_box_sdf(px: np.ndarray, py: np.ndarray, cx: np.ndarray, cy: np.ndarray, c: np.ndarray,
                   s: np.ndarray, hl: np.ndarray, hw: np.ndarray) -> np.ndarray:
    """Signed distance [m] from points to oriented boxes (negative inside); broadcasting."""
    rx, ry = px - cx, py - cy
    qx = np.abs(c * rx + s * ry) - hl
    qy = np.abs(c * ry - s * rx) - hw
    return np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0)) + np.minimum(np.maximum(qx, qy), 0.0)


def _point_segment_distance(px: np.ndarray, py: np.ndarray, ax: np.ndarray, ay: np.ndarray, ex: np.ndarray,
                            ey: np.ndarray) -> np.ndarray:
    """Distance from points to segments a + s e, s in [0, 1]; broadcasting."""
    rx, ry = px - ax, py - ay
    ee = ex * ex + ey * ey
    s = np.clip((rx * ex + ry * ey) / np.maximum(ee, 1e-300), 0.0, 1.0)
    return np.hypot(rx - s * ex, ry - s * ey)


def point_ellipse_distance(px: np.ndarray, py: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance [m] from points (ellipse frame) to the ellipse x^2/a^2 + y^2/b^2 = 1, for outside points.

    Solves (a x/(s+a^2))^2 + (b y/(s+b^2))^2 = 1 for the Lagrange multiplier s >= 0 by Newton's
    method started from a lower bound of the root; the function is convex and decreasing, so the
    iterates increase monotonically to the root. For points inside the ellipse the result is
    meaningless (callers test inside-ness separately).
    """
    ax2, by2 = a * a, b * b
    aa, bb = (a * px) ** 2, (b * py) ** 2
    s = np.maximum(np.sqrt(aa + bb) - np.maximum(ax2, by2), 0.0)
    for _ in range(_NEWTON_ITERATIONS):
        u, v = 1.0 / (s + ax2), 1.0 / (s + by2)
        f = aa * u * u + bb * v * v - 1.0
        fp = 2.0 * (aa * u * u * u + bb * v * v * v)
        s = s + np.maximum(f, 0.0) / np.maximum(fp, 1e-300)
    x, y = ax2 * px / (s + ax2), by2 * py / (s + by2)
    return np.hypot(px - x, py - y)


def _box_params(boxes: np.ndarray) -> tuple[np.ndarray, ...]:
    th = boxes[..., 2]
    return boxes[..., 0], boxes[..., 1], np.cos(th), np.sin(th), boxes[..., 3], boxes[..., 4]


def _box_vs_boxes(boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pairwise distances and overlap flags (B, P) for the P = N(N-1)/2 pairs i < j."""
    n = boxes.shape[1]
    iu, ju = np.triu_indices(n, 1)
    corners = box_corners(boxes)  # (B, N, 4, 2)
    cx, cy, c, s, hl, hw = _box_params(boxes)
    # SAT: axes u_i, v_i, u_j, v_j; separation = |n.(cj-ci)| - (r_i(n) + r_j(n))
    ax = np.stack([c[:, iu], -s[:, iu], c[:, ju], -s[:, ju]], axis=-1)  # (B, P, 4)
    ay = np.stack([s[:, iu], c[:, iu], s[:, ju], c[:, ju]], axis=-1)
    dcx, dcy = (cx[:, ju] - cx[:, iu])[..., None], (cy[:, ju] - cy[:, iu])[..., None]

    def radius(k: np.ndarray) -> np.ndarray:
        return hl[:, k, None] * np.abs(ax * c[:, k, None] + ay * s[:, k, None]) + hw[:, k, None] * np.abs(
            -ax * s[:, k, None] + ay * c[:, k, None])

    sep = np.abs(ax * dcx + ay * dcy) - radius(iu) - radius(ju)
    overlap = ~np.any(sep > 0.0, axis=-1)
    pi = (cx[:, iu, None], cy[:, iu, None], c[:, iu, None], s[:, iu, None], hl[:, iu, None], hw[:, iu, None])
    pj = (cx[:, ju, None], cy[:, ju, None], c[:, ju, None], s[:, ju, None], hl[:, ju, None], hw[:, ju, None])
    d_ij = _point_box_sdf(corners[:, iu, :, 0], corners[:, iu, :, 1], *pj).min(axis=-1)
    d_ji = _point_box_sdf(corners[:, ju, :, 0], corners[:, ju, :, 1], *pi).min(axis=-1)
    dist = np.where(overlap, 0.0, np.maximum(np.minimum(d_ij, d_ji), 0.0))
    return dist, overlap


def _box_obstacle_distance(boxes: np.ndarray, scene: Scene) -> np.ndarray:
    """(B, N) minimum distance from each box to the scene's obstacles (0 if overlapping)."""
    b, n = boxes.shape[:2]
    best = np.full((b, n), np.inf)
    cx, cy, c, s, hl, hw = (x[..., None] for x in _box_params(boxes))  # (B, N, 1)
    corners = box_corners(boxes)  # (B, N, 4, 2)
    kx, ky = corners[..., 0], corners[..., 1]
    ex4, ey4 = np.roll(kx, -1, axis=-1) - kx, np.roll(ky, -1, axis=-1) - ky  # box edges (B, N, 4)

    if scene.circles.shape[1]:
        cc = scene.circles[:, None]  # (B, 1, Kc, 3)
        d = _point_box_sdf(cc[..., 0], cc[..., 1], cx, cy, c, s, hl, hw) - cc[..., 2]
        best = np.minimum(best, np.maximum(d, 0.0).min(axis=-1))

    if scene.segments.shape[1]:
        sg = scene.segments[:, None]  # (B, 1, Ks, 4)
        x0, y0, x1, y1 = sg[..., 0], sg[..., 1], sg[..., 2], sg[..., 3]
        sx, sy = x1 - x0, y1 - y0
        # SAT axes: box u, box v, segment normal
        overlap = np.ones(x0.shape[:1] + (n,) + x0.shape[2:], dtype=bool)
        for axx, axy in ((c, s), (-s, c), (-sy, sx)):
            r_box = hl * np.abs(axx * c + axy * s) + hw * np.abs(axy * c - axx * s)
            pc = axx * cx + axy * cy
            p0, p1 = axx * x0 + axy * y0, axx * x1 + axy * y1
            overlap &= ~((np.minimum(p0, p1) > pc + r_box) | (np.maximum(p0, p1) < pc - r_box))
        d_end = np.minimum(_point_box_sdf(x0, y0, cx, cy, c, s, hl, hw), _point_box_sdf(x1, y1, cx, cy, c, s, hl, hw))
        d_cor = _point_segment_distance(kx[..., None, :], ky[..., None, :], x0[..., None], y0[..., None],
                                        sx[..., None], sy[..., None]).min(axis=-1)
        d = np.where(overlap, 0.0, np.maximum(np.minimum(d_end, d_cor), 0.0))
        best = np.minimum(best, d.min(axis=-1))

    if scene.polygons.shape[1]:
        prep = scene._prepared(np.float64)
        vx, vy = scene.polygons[:, None, :, :, 0], scene.polygons[:, None, :, :, 1]  # (B, 1, Kp, V)
        tr = (2, 0, 1)  # (Kp, V, B) -> (B, Kp, V)
        inx, iny = prep["p_inx"].transpose(tr)[:, None], prep["p_iny"].transpose(tr)[:, None]
        pex, pey = prep["p_ex"].transpose(tr)[:, None], prep["p_ey"].transpose(tr)[:, None]
        c5, s5, cx5, cy5, hl5, hw5 = (x[..., None] for x in (c, s, cx, cy, hl, hw))  # (B, N, 1, 1)
        # SAT on the box axes: polygon extent vs box extent
        overlap = np.ones((b, n, scene.polygons.shape[1]), dtype=bool)
        for axx, axy, h in ((c5, s5, hl5), (-s5, c5, hw5)):
            proj = axx * (vx - cx5) + axy * (vy - cy5)
            overlap &= ~((proj.min(axis=-1) > h[..., 0]) | (proj.max(axis=-1) < -h[..., 0]))
        # SAT on the polygon's edge normals (outward = -inward): box min along inward normal
        r_box = hl5 * np.abs(inx * c5 + iny * s5) + hw5 * np.abs(iny * c5 - inx * s5)
        box_in = inx * (cx5 - vx) + iny * (cy5 - vy) + r_box  # max over the box of inward distance
        overlap &= ~np.any(box_in < 0.0, axis=-1)
        d_vert = _point_box_sdf(vx, vy, cx5, cy5, c5, s5, hl5, hw5).min(axis=-1)
        d_cor = _point_segment_distance(kx[:, :, None, :, None], ky[:, :, None, :, None], vx[..., None, :],
                                        vy[..., None, :], pex[..., None, :], pey[..., None, :])
        d_cor = d_cor.min(axis=(-1, -2))
        d = np.where(overlap, 0.0, np.maximum(np.minimum(d_vert, d_cor), 0.0))
        best = np.minimum(best, d.min(axis=-1))

    if scene.ellipses.shape[1]:
        e = scene.ellipses[:, None]  # (B, 1, Ke, 5)
        ecx, ecy, ea, eb = e[..., 0], e[..., 1], e[..., 2], e[..., 3]
        eco, esi = np.cos(e[..., 4]), np.sin(e[..., 4])
        # corners in each ellipse's frame (B, N, Ke, 4)
        rx, ry = kx[:, :, None, :] - ecx[..., None], ky[:, :, None, :] - ecy[..., None]
        lx = eco[..., None] * rx + esi[..., None] * ry
        ly = eco[..., None] * ry - esi[..., None] * rx
        # overlap: in the unit-circle frame the box is a parallelogram; overlap iff its distance to
        # the origin is <= 1 (0 when the origin is inside it)
        ux, uy = lx / ea[..., None], ly / eb[..., None]
        uex, uey = np.roll(ux, -1, axis=-1) - ux, np.roll(uy, -1, axis=-1) - uy
        origin_inside = np.all(uex * (-uy) - uey * (-ux) >= 0.0, axis=-1)
        d_unit = _point_segment_distance(0.0, 0.0, ux, uy, uex, uey).min(axis=-1)
        overlap = origin_inside | (d_unit <= 1.0)
        d_corner = point_ellipse_distance(lx, ly, ea[..., None], eb[..., None]).min(axis=-1)
        # faces: outward normal nrm, support point of the ellipse in direction -nrm
        nfx = np.stack([c, -s, -c, s], axis=-1)[:, :, None]  # (B, N, 1, 4) front, left, rear, right
        nfy = np.stack([s, c, -s, -c], axis=-1)[:, :, None]
        hn = np.stack([hl, hw, hl, hw], axis=-1)[:, :, None]
        ht = np.stack([hw, hl, hw, hl], axis=-1)[:, :, None]
        n1 = nfx * eco[..., None] + nfy * esi[..., None]  # normal in ellipse frame
        n2 = nfy * eco[..., None] - nfx * esi[..., None]
        sup = np.sqrt((ea[..., None] * n1) ** 2 + (eb[..., None] * n2) ** 2)
        # support point y* = c_e - M n / sup, M = R diag(a^2, b^2) R^T
        m1, m2 = ea[..., None] ** 2 * n1 / sup, eb[..., None] ** 2 * n2 / sup
        yx = ecx[..., None] - (eco[..., None] * m1 - esi[..., None] * m2)
        yy = ecy[..., None] - (esi[..., None] * m1 + eco[..., None] * m2)
        bcx, bcy = cx[..., None], cy[..., None]  # (B, N, 1, 1)
        gap = nfx * (yx - bcx) + nfy * (yy - bcy) - hn
        along = np.abs(-nfy * (yx - bcx) + nfx * (yy - bcy))
        d_face = np.where((gap >= 0.0) & (along <= ht), gap, np.inf).min(axis=-1)
        d = np.where(overlap, 0.0, np.maximum(np.minimum(d_corner, d_face), 0.0))
        best = np.minimum(best, d.min(axis=-1))
    return best


def clearances(boxes: np.ndarray, scene: Scene) -> Clearance:
    """Robot-obstacle and robot-robot clearances and collisions.

    Args:
        boxes: (B, N, 5) robot bodies (:func:`body_boxes`).
        scene: the static obstacles of the B worlds.

    All distances are exact (float64). Touching counts as a collision.
    """
    boxes = _check_boxes(boxes, scene.batch)
    b, n = boxes.shape[:2]
    obstacle = _box_obstacle_distance(boxes, scene)
    robots = np.full((b, n, n), np.inf)
    overlap = np.zeros((b, n, n), dtype=bool)
    if n > 1:
        d, o = _box_vs_boxes(boxes)
        iu, ju = np.triu_indices(n, 1)
        robots[:, iu, ju] = d
        robots[:, ju, iu] = d
        overlap[:, iu, ju] = o
        overlap[:, ju, iu] = o
    return Clearance(obstacle, robots, obstacle <= 0.0, overlap)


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
        prep = scene._prepared(np.float64)
        tr = (2, 0, 1)
        vx, vy = scene.polygons[:, None, :, :, 0], scene.polygons[:, None, :, :, 1]  # (B, 1, Kp, V)
        inx, iny = prep["p_inx"].transpose(tr)[:, None], prep["p_iny"].transpose(tr)[:, None]
        pex, pey = prep["p_ex"].transpose(tr)[:, None], prep["p_ey"].transpose(tr)[:, None]
        deg = prep["p_deg"].transpose(tr)[:, None]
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
