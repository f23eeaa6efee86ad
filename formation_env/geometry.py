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
    * Box clearances are exact for boxes, circles, segments and polygons (maximum projection gap
      over the candidate directions: edge normals and vertex-to-vertex directions). Box-vs-ellipse
      overlap is exact (the box seen in the ellipse's unit-circle frame), the face distances are
      exact (support points), and the corner-to-ellipse distances use a Newton solve (< 1e-12 m)
      for large batches or, for at most 256 corner-ellipse pairs, a circumscribed 128-gon that
      can under-report by at most 3.0e-4 * max(a, b) (0.2 mm for a = 0.65 m).

Performance
    Small batches run each shape type in a handful of complex-number NumPy calls. From about
    3e4 ray-shape pairs on, the ray kernel switches to a chunked layout (world axis innermost,
    float32 by default, reused scratch buffers); the chunks can run on a thread pool
    (:func:`set_num_threads`, or the ``FORMATION_ENV_GEOMETRY_THREADS`` environment variable;
    default 1 thread).
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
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
    "set_num_threads",
]

FAR = 1.0e6
"""Coordinate [m] of the inert shapes used to pad worlds with fewer obstacles."""

_BIG = 1.0e30  # penalty that pushes invalid ray hits far beyond any range
_BOX_TYPE = 4
_FLOAT32_MIN_PAIRS = 1 << 17  # "auto" precision switches to float32 above this many ray-shape pairs
_SOA_MIN_PAIRS = 1 << 15  # ray-shape pairs from which the chunked large-batch kernel is used
_SOA_CHUNK_ELEMENTS = 1 << 18  # ray-shape pairs per chunk of the large-batch kernel (1 << 19 was ~5 % slower)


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
    def _obstacles(self) -> _Obstacles:
        return _Obstacles.of(self)

    @cached_property
    def _prep_cache(self) -> dict[type, dict[str, np.ndarray]]:
        return {}

    def _prepared(self, dtype: type) -> dict[str, np.ndarray]:
        """Shape parameters in kernel layout, cast to ``dtype`` (complex entries to its complex type).

        Per-shape parameters have shape (K, B, 1, 1) (polygon edges (Kp, V, B, 1, 1)); points and
        rotations are complex numbers x + iy.
        """
        cache = self._prep_cache
        if dtype in cache:
            return cache[dtype]
        cdtype = np.complex64 if np.dtype(dtype) == np.float32 else np.complex128
        p: dict[str, np.ndarray] = {}
        c = self.circles
        p["c_c"] = c[..., 0] + 1j * c[..., 1]
        p["c_cc"] = c[..., 0] - 1j * c[..., 1]  # conjugate centre
        p["c_r2"] = c[..., 2] ** 2
        e = self.ellipses
        rot = np.exp(1j * e[..., 4])
        p["e_c"] = e[..., 0] + 1j * e[..., 1]
        p["e_crot"] = np.conj(rot)
        p["e_a"], p["e_b"] = e[..., 2], e[..., 3]
        sg = self.segments
        p["s_p0"] = sg[..., 0] + 1j * sg[..., 1]
        p["s_p1"] = sg[..., 2] + 1j * sg[..., 3]
        p["s_cp0"], p["s_cp1"] = np.conj(p["s_p0"]), np.conj(p["s_p1"])
        poly = self.polygons  # (B, Kp, V, 2)
        nxt = np.roll(poly, -1, axis=2)
        ex, ey = nxt[..., 0] - poly[..., 0], nxt[..., 1] - poly[..., 1]
        length = np.hypot(ex, ey)
        degenerate = length <= 1e-12 * (1.0 + np.abs(poly).max(axis=-1))
        safe = np.where(degenerate, 1.0, length)
        # unit inward normals (CCW polygon: inward is the left normal), 0 on padded edges
        inx = np.where(degenerate, 0.0, -ey / safe)
        iny = np.where(degenerate, 0.0, ex / safe)
        out: dict[str, np.ndarray] = {}
        for k, v in p.items():  # (B, K) -> (K, B, 1, 1)
            v4 = np.ascontiguousarray(v.T)[..., None, None]
            out[k] = v4.astype(cdtype if np.iscomplexobj(v4) else dtype)
        out["e_inv"] = np.ascontiguousarray(np.stack([1.0 / e[..., 2], 1.0 / e[..., 3]], axis=-1).transpose(
            1, 0, 2)[:, :, None, None, :], dtype=dtype)  # (Ke, B, 1, 1, 2)
        tr = (1, 2, 0)  # (B, Kp, V) -> (Kp, V, B)
        pv = (poly[..., 0] + 1j * poly[..., 1]).transpose(tr)[..., None, None]
        pn = (inx - 1j * iny).transpose(tr)[..., None, None]  # conj of the inward normal
        out["p_v"] = np.ascontiguousarray(pv, dtype=cdtype)
        out["p_cn"] = np.ascontiguousarray(pn, dtype=cdtype)
        # float64 (B, Kp, V) arrays for the clearance code
        out["p_inx"], out["p_iny"], out["p_ex"], out["p_ey"], out["p_deg"] = inx, iny, ex, ey, degenerate
        cache[dtype] = out
        return out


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
    th = poses[..., 2]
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
    out[..., 1] = poses[..., 1] + out[..., 0] * np.sin(th)
    out[..., 0] = poses[..., 0] + out[..., 0] * np.cos(th)
    out[..., 2] = th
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
        max_range: (N,) [m] (or a scalar); hits farther than this are reported as misses.
        scene: static obstacles of the B worlds.
        boxes: (B, N, 5) robot bodies (:func:`body_boxes`).
        include_robots: whether rays hit the other robots' bodies. A ray never hits its own robot.
        precision: "auto" (float64 for small batches, float32 from about 1.3e5 ray-shape pairs on),
            "float32" or "float64". Results are always float64 arrays.

    Returns:
        :class:`RayHits` with (B, N, R) arrays. A ray starting inside a solid shape (circle,
        ellipse, polygon, other robot) hits it at distance 0 with cos_incidence 1.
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
    if not np.all(rmax > 0):
        raise _fail("max_range", max_range, "must be > 0")
    o = origins[..., 0] + 1j * origins[..., 1]
    dist, cos_inc, robot = _trace(o, np.exp(1j * angles), _ONE_RAY, rmax, scene, boxes, include_robots, True,
                                  precision)
    return RayHits(dist, cos_inc, robot)


_ONE_RAY = np.ones(1, dtype=np.complex128)


def _trace(o: np.ndarray, bore: np.ndarray, ray_rot: np.ndarray, rmax: np.ndarray | None, scene: Scene,
           boxes: np.ndarray, include_robots: bool, details: bool,
           precision: str) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Shared ray kernel.

    o: (B, N, G) complex origins x + iy; bore: (B, N, G) complex unit directions; ray_rot: (Rr,)
    unit complex rotations: the Rr rays of origin (b, n, g) point along ray_rot * bore[b, n, g]
    (Rr rays share each origin, e.g. the rays of a sonar cone). Returns the nearest distance over
    the Rr rays of each origin, (B, N, G), inf where nothing is hit within rmax[n] (rmax None: no
    cut-off, misses are inf or > 1e20); with ``details`` also |cos incidence| and the robot index
    of that hit. For Rr == 1 this is simply the per-ray result.

    Small problems run in one pass with complex arithmetic (few NumPy calls); large ones
    (>= _SOA_MIN_PAIRS ray-shape pairs) run in chunks of worlds with separate x/y arrays, the
    world axis innermost and reused scratch buffers (long contiguous SIMD loops), optionally on a
    thread pool (:func:`set_num_threads`).
    """
    b, n, g = bore.shape
    rr = ray_rot.shape[0]
    kinds = (scene.circles.shape[1], scene.ellipses.shape[1], scene.polygons.shape[1] * scene.polygons.shape[2],
             scene.segments.shape[1], n if include_robots and n > 1 else 0)
    per_world = rr * n * g * (sum(kinds) or 1)
    if precision == "auto":
        dtype = np.float32 if per_world * b >= _FLOAT32_MIN_PAIRS else np.float64
    else:
        dtype = _pick_dtype(precision, 0)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        if per_world * b >= _SOA_MIN_PAIRS:
            dist, cos_inc, robot = _trace_soa(o, bore, ray_rot, scene, boxes, kinds, details, dtype, per_world)
        else:
            cdtype = np.complex64 if dtype is np.float32 else np.complex128
            prep = scene._prep_cache.get(dtype) or scene._prepared(dtype)
            box_prep = _box_prep(boxes, dtype) if kinds[_BOX_TYPE] else None
            d = bore[None] if rr == 1 else ray_rot[:, None, None, None] * bore
            if o.dtype != cdtype:
                o, d = o.astype(cdtype), d.astype(cdtype)
            dist, cos_inc, robot = _trace_chunk(o, d, prep, box_prep, kinds, details)
            if dist.dtype != np.float64:
                dist = dist.astype(np.float64)
    if rmax is not None:
        miss = ~(dist <= rmax[:, None])
        if details:
            dist[miss] = np.inf
            cos_inc[miss] = 1.0
            robot[miss] = -1
        else:
            np.copyto(dist, np.inf, where=miss)
    return dist, cos_inc, robot


def _soa_prep(scene: Scene, dtype: type) -> dict[str, np.ndarray]:
    """Scene parameters for the large-batch kernel: float arrays (K, B) [polygons (Kp, V, B)], world axis last."""
    cache = scene._prep_cache
    key = ("soa", dtype)
    if key in cache:
        return cache[key]
    c, e, s = scene.circles, scene.ellipses, scene.segments
    ca, sa = np.cos(e[..., 4]), np.sin(e[..., 4])
    small = scene._prepared(np.float64)
    p = {
        "cx": c[..., 0], "cy": c[..., 1], "cr2": c[..., 2] ** 2,
        "ex": e[..., 0], "ey": e[..., 1], "eca": ca / e[..., 2], "esa": sa / e[..., 2], "ecb": ca / e[..., 3],
        "esb": sa / e[..., 3],
        "x0": s[..., 0], "y0": s[..., 1], "x1": s[..., 2], "y1": s[..., 3],
    }
    out = {k: np.ascontiguousarray(v.T, dtype=dtype) for k, v in p.items()}
    tr = (1, 2, 0)  # (B, Kp, V) -> (Kp, V, B)
    out["pvx"] = np.ascontiguousarray(scene.polygons[..., 0].transpose(tr), dtype=dtype)
    out["pvy"] = np.ascontiguousarray(scene.polygons[..., 1].transpose(tr), dtype=dtype)
    out["pnx"] = np.ascontiguousarray(small["p_inx"].transpose(tr), dtype=dtype)
    out["pny"] = np.ascontiguousarray(small["p_iny"].transpose(tr), dtype=dtype)
    cache[key] = out
    return out


def _trace_soa(o: np.ndarray, bore: np.ndarray, ray_rot: np.ndarray, scene: Scene, boxes: np.ndarray,
               kinds: tuple[int, ...], details: bool, dtype: type,
               per_world: int) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Large-batch ray kernel (see :func:`_trace`); results in the (B, N, G) layout."""
    b, n, g = bore.shape
    ox = np.ascontiguousarray(o.real.transpose(1, 2, 0), dtype=dtype)  # (N, G, B)
    oy = np.ascontiguousarray(o.imag.transpose(1, 2, 0), dtype=dtype)
    ux = np.ascontiguousarray(bore.real.transpose(1, 2, 0), dtype=dtype)
    uy = np.ascontiguousarray(bore.imag.transpose(1, 2, 0), dtype=dtype)
    rc = ray_rot.real.astype(dtype)[:, None, None, None]
    rs = ray_rot.imag.astype(dtype)[:, None, None, None]
    dx = rc * ux - rs * uy  # (Rr, N, G, B) ray directions
    dy = rc * uy + rs * ux
    prep = _soa_prep(scene, dtype)
    bx = {}
    if kinds[_BOX_TYPE]:
        # robot n tests only the N - 1 other boxes: slot m holds robot (n + 1 + m) % N
        others = (np.arange(n)[None, :] + np.arange(1, n)[:, None]) % n  # (N-1, N)
        bt = boxes.transpose(2, 1, 0)[:, others][..., None, :]  # (5, N-1, N, 1, B)
        bx = {"x": bt[0], "y": bt[1], "c": np.cos(bt[2]), "s": np.sin(bt[2]), "hl": bt[3], "hw": bt[4]}
        bx = {k: np.ascontiguousarray(v, dtype=dtype) for k, v in bx.items()}
    chunk = max(1, min(b, _SOA_CHUNK_ELEMENTS // per_world))
    dist = np.empty((n, g, b), dtype=dtype)
    wins: list[tuple[int, dict[str, np.ndarray]]] = []

    def work(b0: int) -> None:
        sl = slice(b0, min(b, b0 + chunk))
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            res = _soa_chunk(ox[..., sl], oy[..., sl], dx[..., sl], dy[..., sl], prep, bx, sl, kinds, details)
        dist[..., sl] = res[0]
        if details:
            wins.append((b0, res[1]))

    _run_chunks(work, range(0, b, chunk))
    t = dist.transpose(2, 0, 1).astype(np.float64)
    if not details:
        return t, None, None
    # nearest hits' incidence and robot index, on the small-kernel layout of the parameters
    wins.sort(key=lambda w: w[0])
    win = {k: np.concatenate([w[1][k] for w in wins], axis=-1).transpose(2, 0, 1) for k in wins[0][1]}
    ds = ray_rot[win["ray"]] * bore  # (B, N, G) direction of the nearest hit's ray
    h = o + np.where(np.isfinite(t), t, 0.0) * ds
    small = scene._prepared(np.float64)
    box_small = _box_prep(boxes, np.float64) if kinds[_BOX_TYPE] else None
    bidx = np.arange(b)[:, None, None]
    cos_inc = np.ones(t.shape, dtype=np.float64)
    robot = np.full(t.shape, -1, dtype=np.int64)
    for ti in range(5):
        sel = win["type"] == ti
        if not kinds[ti] or not np.any(sel):
            continue
        k = win[f"k{ti}"]
        np.copyto(cos_inc, _incidence(ti, k, bidx, h, ds, small, box_small), where=sel)
        if ti == _BOX_TYPE:
            robot[sel] = k[sel]
    cos_inc[~(t > 0)] = 1.0
    return t, cos_inc, robot


def _soa_chunk(ox: np.ndarray, oy: np.ndarray, dx: np.ndarray, dy: np.ndarray, prep: dict[str, np.ndarray],
               bx: dict[str, np.ndarray], sl: slice, kinds: tuple[int, ...],
               details: bool) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """One chunk of the large kernel: ox, oy (N, G, Bc); dx, dy (Rr, N, G, Bc), world axis innermost.

    Same per-type formulas as :func:`_trace_chunk`, written with separate x/y arrays. Returns the
    nearest distance (N, G, Bc) and, with ``details``, the winner's ray, type and per-type shape
    index arrays (N, G, Bc).
    """
    ft = ox.dtype
    big, nbig, zero = ft.type(_BIG), ft.type(-_BIG), ft.type(0.0)
    rr, n, g, bc = dx.shape
    S = _Scratch()  # noqa: N806
    dxe, dye = dx[None], dy[None]  # (1, Rr, N, G, Bc)

    def o4(name: str) -> np.ndarray:  # (K, B) -> (K, 1, 1, Bc)
        return prep[name][:, None, None, sl]

    def r5(name: str) -> np.ndarray:  # (K, B) -> (K, 1, 1, 1, Bc)
        return prep[name][:, None, None, None, sl]

    values: list[np.ndarray | None] = [None] * 5
    if kinds[0]:  # circles
        so, sr = (kinds[0], n, g, bc), (kinds[0], rr, n, g, bc)
        wx = np.subtract(o4("cx"), ox, out=S("C0", so, ft))
        wy = np.subtract(o4("cy"), oy, out=S("C1", so, ft))
        cc = np.multiply(wx, wx, out=S("C2", so, ft))
        tmp = np.multiply(wy, wy, out=S("C3", so, ft))
        np.add(cc, tmp, out=cc)
        np.subtract(cc, o4("cr2"), out=cc)
        inside_any = not cc.min() > 0  # some ray starts inside a circle
        bp = np.multiply(wx[:, None], dxe, out=S("C5", sr, ft))
        t = np.multiply(wy[:, None], dye, out=S("C6", sr, ft))
        np.add(bp, t, out=bp)  # (c - o) . d
        np.multiply(bp, bp, out=t)
        np.subtract(t, cc[:, None], out=t)
        np.sqrt(t, out=t)
        np.subtract(bp, t, out=t)
        np.multiply(t, nbig, out=bp)
        np.maximum(t, bp, out=t)
        if inside_any:  # such rays hit at distance 0
            np.multiply(t, np.greater(cc, zero)[:, None], out=t)
        values[0] = t

    if kinds[1]:  # ellipses in their unit-circle frames
        so, sr = (kinds[1], n, g, bc), (kinds[1], rr, n, g, bc)
        rx = np.subtract(o4("ex"), ox, out=S("E0", so, ft))
        ry = np.subtract(o4("ey"), oy, out=S("E1", so, ft))
        px = np.multiply(o4("eca"), rx, out=S("E2", so, ft))
        tmp = np.multiply(o4("esa"), ry, out=S("E3", so, ft))
        np.add(px, tmp, out=px)
        py = np.multiply(o4("ecb"), ry, out=ry)
        np.multiply(o4("esb"), rx, out=tmp)
        np.subtract(py, tmp, out=py)
        cq = np.multiply(px, px, out=rx)
        np.multiply(py, py, out=tmp)
        np.add(cq, tmp, out=cq)
        np.subtract(cq, ft.type(1.0), out=cq)
        inside_any = not cq.min() > 0
        qx = np.multiply(r5("eca"), dxe, out=S("E5", sr, ft))
        t = np.multiply(r5("esa"), dye, out=S("E6", sr, ft))
        np.add(qx, t, out=qx)
        qy = np.multiply(r5("ecb"), dye, out=S("E7", sr, ft))
        np.multiply(r5("esb"), dxe, out=t)
        np.subtract(qy, t, out=qy)
        aq = np.multiply(qx, qx, out=S("E8", sr, ft))
        np.multiply(qy, qy, out=t)
        np.add(aq, t, out=aq)
        np.multiply(qx, px[:, None], out=qx)
        np.multiply(qy, py[:, None], out=qy)
        bq = np.add(qx, qy, out=qx)
        np.multiply(aq, cq[:, None], out=qy)
        np.multiply(bq, bq, out=t)
        np.subtract(t, qy, out=t)
        np.sqrt(t, out=t)
        np.subtract(bq, t, out=t)
        np.divide(t, aq, out=t)
        np.multiply(t, nbig, out=qy)
        np.maximum(t, qy, out=t)
        if inside_any:
            np.multiply(t, np.greater(cq, zero)[:, None], out=t)
        values[1] = t

    if kinds[2]:  # convex polygons, half-plane clipping with unit inward normals
        kp, v = prep["pnx"].shape[:2]
        so, sp = (kp, v, n, g, bc), (kp, v, rr, n, g, bc)
        nx, ny = prep["pnx"][:, :, None, None, sl], prep["pny"][:, :, None, None, sl]  # (Kp, V, 1, 1, Bc)
        num = np.subtract(prep["pvx"][:, :, None, None, sl], ox, out=S("P0", so, ft))
        np.multiply(num, nx, out=num)
        tmp = np.subtract(prep["pvy"][:, :, None, None, sl], oy, out=S("P1", so, ft))
        np.multiply(tmp, ny, out=tmp)
        np.add(num, tmp, out=num)  # n . (v - o)
        den = np.multiply(nx[:, :, None], dxe[None], out=S("P2", sp, ft))
        rt = np.multiply(ny[:, :, None], dye[None], out=S("P3", sp, ft))
        np.add(den, rt, out=den)  # n . d
        np.divide(num[:, :, None], den, out=rt)
        sg = np.copysign(big, den, out=den)
        lo = np.minimum(rt, sg, out=S("P4", sp, ft))
        np.maximum(rt, sg, out=rt)
        sr = (kp, rr, n, g, bc)
        t = np.fmax.reduce(lo, axis=1, initial=-np.inf, out=S("P5", sr, ft))
        t_exit = np.fmin.reduce(rt, axis=1, initial=np.inf, out=S("P6", sr, ft))
        np.maximum(t, zero, out=t)
        np.subtract(t, t_exit, out=t_exit)
        np.multiply(t_exit, big, out=t_exit)
        values[2] = np.maximum(t, t_exit, out=t)

    if kinds[3]:  # segments
        so, sr = (kinds[3], n, g, bc), (kinds[3], rr, n, g, bc)
        w0x = np.subtract(o4("x0"), ox, out=S("S0", so, ft))
        w0y = np.subtract(o4("y0"), oy, out=S("S1", so, ft))
        w1x = np.subtract(o4("x1"), ox, out=S("S2", so, ft))
        w1y = np.subtract(o4("y1"), oy, out=S("S3", so, ft))
        tnum = np.multiply(w0x, w1y, out=S("S4", so, ft))
        tmp = np.multiply(w0y, w1x, out=S("S5", so, ft))
        np.subtract(tnum, tmp, out=tnum)  # (p0 - o) x (p1 - o)
        c0 = np.multiply(w0x[:, None], dye, out=S("S6", sr, ft))
        t = np.multiply(w0y[:, None], dxe, out=S("S7", sr, ft))
        np.subtract(c0, t, out=c0)  # (p0 - o) x d
        c1 = np.multiply(w1x[:, None], dye, out=S("S8", sr, ft))
        np.multiply(w1y[:, None], dxe, out=t)
        np.subtract(c1, t, out=c1)
        np.subtract(c0, c1, out=t)
        np.divide(tnum[:, None], t, out=t)
        np.multiply(c0, c1, out=c0)
        np.multiply(c0, big, out=c0)
        np.multiply(t, nbig, out=c1)
        np.maximum(t, c1, out=t)
        values[3] = np.maximum(t, c0, out=t)

    if kinds[4]:  # the other robots' boxes (slot m: robot (n + 1 + m) % N), slab test in each box frame
        so, sr = (n - 1, n, g, bc), (n - 1, rr, n, g, bc)
        c, s = bx["c"][..., sl], bx["s"][..., sl]  # (N-1, N, 1, Bc)
        rx = np.subtract(ox, bx["x"][..., sl], out=S("B0", so, ft))
        ry = np.subtract(oy, bx["y"][..., sl], out=S("B1", so, ft))
        u = np.multiply(c, rx, out=S("B2", so, ft))
        tmp = np.multiply(s, ry, out=S("B3", so, ft))
        np.add(u, tmp, out=u)
        w = np.multiply(c, ry, out=ry)
        np.multiply(s, rx, out=tmp)
        np.subtract(w, tmp, out=w)
        hl, hw = bx["hl"][..., sl], bx["hw"][..., sl]
        lu = np.subtract(np.negative(hl), u, out=S("B4", so, ft))  # slab bounds - o, in the box frame
        hu = np.subtract(hl, u, out=u)
        lw = np.subtract(np.negative(hw), w, out=rx)
        hw = np.subtract(hw, w, out=w)
        c5, s5 = c[:, None], s[:, None]
        du = np.multiply(c5, dxe, out=S("B5", sr, ft))
        t = np.multiply(s5, dye, out=S("B6", sr, ft))
        np.add(du, t, out=du)
        dw = np.multiply(c5, dye, out=S("B7", sr, ft))
        np.multiply(s5, dxe, out=t)
        np.subtract(dw, t, out=dw)
        np.reciprocal(du, out=du)
        np.reciprocal(dw, out=dw)
        a1 = np.multiply(lu[:, None], du, out=S("B8", sr, ft))
        np.multiply(hu[:, None], du, out=du)  # a2
        b1 = np.multiply(lw[:, None], dw, out=S("B9", sr, ft))
        np.multiply(hw[:, None], dw, out=dw)  # b2
        np.fmin(a1, du, out=t)  # entry along u
        np.fmax(a1, du, out=du)  # exit along u
        np.fmin(b1, dw, out=a1)  # entry along w
        np.fmax(b1, dw, out=dw)  # exit along w
        np.fmax(t, a1, out=t)  # entry
        np.fmin(du, dw, out=du)  # exit
        np.maximum(t, zero, out=t)
        np.subtract(t, du, out=du)
        np.multiply(du, big, out=du)
        values[4] = np.maximum(t, du, out=t)

    present = [i for i in range(5) if values[i] is not None]
    if not present:
        return np.full((n, g, bc), np.inf, dtype=ft), {}
    mins = [np.fmin.reduce(values[i], axis=0, initial=np.inf, out=S(f"M{i}", dx.shape, ft)) for i in present]
    if not details:
        best = mins[0]
        for m in mins[1:]:
            np.minimum(best, m, out=best)
        return best.min(axis=0), {}
    stacked = np.stack(mins)  # (T, Rr, N, G, Bc)
    type_pos = np.argmin(stacked, axis=0)
    per_ray = np.take_along_axis(stacked, type_pos[None], axis=0)[0]
    ray = np.argmin(per_ray, axis=0)
    t = np.take_along_axis(per_ray, ray[None], axis=0)[0]
    win = {"ray": ray, "type": np.asarray(present)[np.take_along_axis(type_pos, ray[None], axis=0)[0]]}
    for ti in present:
        vals = values[ti]
        vk = np.take_along_axis(vals, np.broadcast_to(ray[None, None], (vals.shape[0], 1) + ray.shape), axis=1)[:, 0]
        win[f"k{ti}"] = np.argmin(np.where(np.isnan(vk), np.inf, vk), axis=0)
    if kinds[4]:  # box slot m of robot n is robot (n + 1 + m) % N
        win["k4"] = (win["k4"] + 1 + np.arange(n)[:, None, None]) % n
    return t, win


_OWN_CACHE: dict[tuple[int, type], np.ndarray] = {}
_POOL: list = [None, 0, 0]  # executor, its pid, its size


def set_num_threads(n: int | None) -> None:
    """Threads used by the ray kernel for large batches (several chunks of worlds).

    ``None`` restores the default: the ``FORMATION_ENV_GEOMETRY_THREADS`` environment variable,
    else 1 (no threading: safe when several environments already share the cores). Results do
    not depend on the thread count.
    """
    global _NUM_THREADS
    if n is None:
        _NUM_THREADS = _default_threads()
        return
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise _fail("num_threads", n, "must be an integer >= 1 (or None)")
    _NUM_THREADS = int(n)


def _default_threads() -> int:
    env = os.environ.get("FORMATION_ENV_GEOMETRY_THREADS")
    if env:
        try:
            return max(1, int(env))
        except ValueError as exc:
            raise _fail("FORMATION_ENV_GEOMETRY_THREADS", env, "must be an integer >= 1") from exc
    return 1


_NUM_THREADS = _default_threads()


def _run_chunks(work: Callable[[int], None], starts: Sequence[int]) -> None:
    """Run work(b0) for every chunk start, on a thread pool when several threads are allowed.

    NumPy releases the GIL inside its ufunc loops, so chunks overlap on several cores. The pool is
    re-created after a fork (a forked child does not inherit the parent's threads).
    """
    threads = min(_NUM_THREADS, len(starts))
    if threads <= 1:
        for b0 in starts:
            work(b0)
        return
    pool, pid, size = _POOL
    if pool is None or pid != os.getpid() or size != threads:
        if pool is not None and pid == os.getpid():
            pool.shutdown(wait=False)
        pool = ThreadPoolExecutor(max_workers=threads, thread_name_prefix="formation_env_geometry")
        _POOL[:] = [pool, os.getpid(), threads]
    for future in [pool.submit(work, b0) for b0 in starts]:
        future.result()


def _box_prep(boxes: np.ndarray, dtype: type) -> dict[str, np.ndarray]:
    """Robot boxes for the small kernel: centre c and conj(rotation) crot (N, B, 1, 1), half-extents
    ext (N, B, 1, 1, 2), and own (N, 1, N, 1, 2): +BIG on the local x of a robot's own box, which
    puts the ray start far outside it (the own box is never hit)."""
    n = boxes.shape[1]
    own = _OWN_CACHE.get((n, dtype))
    if own is None:
        own = np.zeros((n, 1, n, 1, 2), dtype=dtype)
        own[np.arange(n), 0, np.arange(n), 0, 0] = _BIG
        _OWN_CACHE[(n, dtype)] = own
    bt = boxes.transpose(1, 0, 2)[:, :, None, None, :]  # (N, B, 1, 1, 5) view
    c = bt[..., 0] + 1j * bt[..., 1]
    crot = np.exp(-1j * bt[..., 2])
    ext = bt[..., 3:5]
    if dtype is np.float32:
        c, crot, ext = c.astype(np.complex64), crot.astype(np.complex64), ext.astype(np.float32)
    return {"c": c, "crot": crot, "ext": ext, "own": own}


def _pairs(z: np.ndarray) -> np.ndarray:
    """View a contiguous complex array (...) as a float array (..., 2)."""
    return z.view(z.real.dtype).reshape(z.shape + (2,))


class _Scratch:
    """Reusable work arrays of the large-batch kernel, one store per thread.

    A fresh large temporary costs NumPy a page-faulting allocation; reusing buffers keyed by
    (name, shape, dtype) keeps the chunk loop in warm memory. The store is cleared when it grows
    past a few hundred arrays (many different batch sizes).
    """

    _local = threading.local()

    def __init__(self) -> None:
        store = getattr(self._local, "store", None)
        if store is None or len(store) > 400:
            store = self._local.store = {}
        self.store: dict[tuple, np.ndarray] = store

    def __call__(self, name: str, shape: tuple[int, ...], dtype: np.dtype) -> np.ndarray:
        key = (name, shape, dtype)
        a = self.store.get(key)
        if a is None:
            a = self.store[key] = np.empty(shape, dtype)
        return a


def _trace_chunk(o: np.ndarray, d: np.ndarray, prep: dict[str, np.ndarray], box: dict[str, np.ndarray] | None,
                 kinds: tuple[int, ...],
                 details: bool) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Small-batch kernel: origins o (B, N, G), directions d (Rr, B, N, G), complex x + iy.

    Each shape type writes V (K, Rr, B, N, G) into its slice of one array: the hit distance; NaN
    or > 1e20 for a miss; 0 for a ray starting inside a solid shape.
    """
    ct = o.dtype
    ft = o.real.dtype
    big, nbig, zero = ft.type(_BIG), ft.type(-_BIG), ft.type(0.0)
    rr, bc, n, g = d.shape
    de = d[None]  # (1, Rr, B, N, G)
    counts = (kinds[0], kinds[1], prep["p_cn"].shape[0] if kinds[2] else 0, kinds[3], kinds[4])
    start = [0]
    for c in counts:
        start.append(start[-1] + c)
    if start[-1] == 0:
        inf = np.full(o.shape, np.inf)
        return inf, (np.ones_like(inf) if details else None), (np.full(inf.shape, -1) if details else None)
    values = np.empty((start[-1], rr, bc, n, g), dtype=ft)
    part = [values[start[i]:start[i + 1]] for i in range(5)]
    oc = np.conj(o)

    if kinds[0]:  # circles: |o + t d - c|^2 = r^2; wc = conj(c - o)
        wc = prep["c_cc"] - oc
        cc = (wc * np.conj(wc)).real - prep["c_r2"]
        bp = (wc[:, None] * de).real  # (c - o) . d
        t = bp * bp
        np.subtract(t, cc[:, None], out=t)
        np.sqrt(t, out=t)
        np.subtract(bp, t, out=t)
        if cc.min() > 0:
            np.maximum(t, t * nbig, out=part[0])
        else:  # rays starting inside a circle hit it at 0
            np.maximum(t, t * nbig, out=t)
            np.multiply(t, cc[:, None] > 0, out=part[0])

    if kinds[1]:  # ellipses, exact, in the unit-circle frame of each ellipse
        crot, inv = prep["e_crot"], prep["e_inv"]  # (K, B, 1, 1), (K, B, 1, 1, 2)
        pu = (_pairs((prep["e_c"] - o) * crot) * inv).view(ct)[..., 0]  # (c - o) in the unit frame
        pc = np.conj(pu)
        cq = ((pu * pc).real - 1)[:, None]
        qu = de * crot[:, None]  # ray direction in the unit frame
        qp = _pairs(qu)
        np.multiply(qp, inv[:, None], out=qp)
        aq = (qu * np.conj(qu)).real
        bq = (pc[:, None] * qu).real
        u = aq * cq
        t = bq * bq
        np.subtract(t, u, out=t)
        np.sqrt(t, out=t)
        np.subtract(bq, t, out=t)
        np.divide(t, aq, out=t)
        if cq.min() > 0:
            np.maximum(t, t * nbig, out=part[1])
        else:
            np.maximum(t, t * nbig, out=t)
            np.multiply(t, cq > 0, out=part[1])

    if kinds[2]:  # convex polygons: half-plane clipping with unit inward normals n (cn = conj(n))
        cn = prep["p_cn"]  # (Kp, V, B, 1, 1)
        num = ((prep["p_v"] - o) * cn).real[:, :, None]  # n . (v - o)
        den = (cn[:, :, None] * de[None]).real  # n . d
        rt = num / den
        sg = np.copysign(big, den)
        lo = np.minimum(rt, sg)
        np.maximum(rt, sg, out=rt)
        t = np.fmax.reduce(lo, axis=1, initial=-np.inf)
        t_exit = np.fmin.reduce(rt, axis=1, initial=np.inf)
        np.maximum(t, zero, out=t)
        np.subtract(t, t_exit, out=t_exit)
        np.multiply(t_exit, big, out=t_exit)
        np.maximum(t, t_exit, out=part[2])

    if kinds[3]:  # segments p0 -> p1
        cw0 = prep["s_cp0"] - oc  # conj(p0 - o)
        cw1 = prep["s_cp1"] - oc
        tnum = (cw0 * np.conj(cw1)).imag[:, None]  # (p0 - o) x (p1 - o)
        c0 = (cw0[:, None] * de).imag  # (p0 - o) x d
        c1 = (cw1[:, None] * de).imag
        t = c0 - c1
        np.divide(tnum, t, out=t)
        np.maximum(t, t * nbig, out=t)
        u = c0 * c1
        np.multiply(u, big, out=u)
        np.maximum(t, u, out=part[3])

    if kinds[4]:  # other robots' boxes: slab test in each box frame
        crot = box["crot"]  # (N, B, 1, 1)
        rel = _pairs((o - box["c"]) * crot)  # (N, B, N, G, 2) ray start in each box frame
        np.add(rel, box["own"], out=rel)  # the ray's own robot: far away, never hit
        ext = box["ext"]
        lo, hi = -ext - rel, ext - rel  # slab bounds
        a2 = _pairs(de * crot[:, None])
        np.reciprocal(a2, out=a2)
        a1 = lo[:, None] * a2
        np.multiply(hi[:, None], a2, out=a2)
        tmin = np.fmin(a1, a2)
        np.fmax(a1, a2, out=a2)
        t = np.fmax(tmin[..., 0], tmin[..., 1])
        t_exit = np.fmin(a2[..., 0], a2[..., 1])
        np.maximum(t, zero, out=t)
        np.subtract(t, t_exit, out=t_exit)
        np.multiply(t_exit, big, out=t_exit)
        np.maximum(t, t_exit, out=part[4])

    if not details:
        best = np.fmin.reduce(values, axis=0, initial=np.inf)  # (Rr, B, N, G)
        return (best[0] if rr == 1 else best.min(axis=0)), None, None

    present = [i for i in range(5) if counts[i]]
    stacked = np.stack([np.fmin.reduce(part[i], axis=0, initial=np.inf) for i in present])  # (T, Rr, B, N, G)
    type_idx = np.argmin(stacked, axis=0)
    per_ray = np.take_along_axis(stacked, type_idx[None], axis=0)[0]  # (Rr, B, N, G)
    ray_idx = np.argmin(per_ray, axis=0)[None]  # (1, B, N, G)
    t = np.take_along_axis(per_ray, ray_idx, axis=0)[0]
    t_type = np.asarray(present)[np.take_along_axis(type_idx, ray_idx, axis=0)[0]]
    ds = np.take_along_axis(d, ray_idx, axis=0)[0].astype(np.complex128)
    h = o.astype(np.complex128) + np.where(np.isfinite(t), t, 0.0) * ds
    bidx = np.arange(o.shape[0])[:, None, None]
    cos_inc = np.ones(t.shape, dtype=np.float64)
    robot = np.full(t.shape, -1, dtype=np.int64)
    for ti in present:
        sel = t_type == ti
        if not np.any(sel):
            continue
        v = part[ti]
        vk = np.take_along_axis(v, np.broadcast_to(ray_idx[None], (v.shape[0],) + ray_idx.shape), axis=1)[:, 0]
        k = np.argmin(np.where(np.isnan(vk), np.inf, vk), axis=0)  # (B, N, G)
        np.copyto(cos_inc, _incidence(ti, k, bidx, h, ds, prep, box), where=sel)
        if ti == _BOX_TYPE:
            robot[sel] = k[sel]
    cos_inc[~(t > 0)] = 1.0  # inside a solid shape (or no hit): head-on by convention
    return t.astype(np.float64), cos_inc, robot


def _incidence(ti: int, k: np.ndarray, b: np.ndarray, h: np.ndarray, d: np.ndarray, prep: dict[str, np.ndarray],
               box: dict[str, np.ndarray] | None) -> np.ndarray:
    """|cos| between the ray direction d and the surface normal of shape k (of type ti) at hit point h."""
    if ti == 0:
        nrm = h - prep["c_c"][k, b, 0, 0]
    elif ti == 1:
        crot = prep["e_crot"][k, b, 0, 0].astype(np.complex128)
        loc = (h - prep["e_c"][k, b, 0, 0]) * crot
        inv = prep["e_inv"][k, b, 0, 0].astype(np.float64)  # (..., 2)
        nrm = (loc.real * inv[..., 0] ** 2 + 1j * loc.imag * inv[..., 1] ** 2) * np.conj(crot)
    elif ti == 2:
        cn = prep["p_cn"][k, :, b, 0, 0].astype(np.complex128)  # (Bc, N, G, V)
        inside = ((h[..., None] - prep["p_v"][k, :, b, 0, 0]) * cn).real  # >= 0 inside, 0 on the hit edge
        inside = np.where(cn == 0, np.inf, inside)
        e = np.argmin(inside, axis=-1)[..., None]
        nrm = np.conj(np.take_along_axis(cn, e, axis=-1)[..., 0])
    elif ti == 3:
        nrm = 1j * (prep["s_p1"][k, b, 0, 0] - prep["s_p0"][k, b, 0, 0])
    else:
        assert box is not None
        crot = box["crot"][k, b, 0, 0].astype(np.complex128)
        ext = box["ext"][k, b, 0, 0].astype(np.float64)
        loc = (h - box["c"][k, b, 0, 0]) * crot
        dl = d * crot
        xface = np.abs(loc.real) * ext[..., 1] >= np.abs(loc.imag) * ext[..., 0]
        return np.where(xface, np.abs(dl.real), np.abs(dl.imag))
    nrm = nrm.astype(np.complex128)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.abs((np.conj(nrm) * d).real) / np.abs(nrm)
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


_CORNER_SIGNS = np.array([-1 - 1j, 1 - 1j, 1 + 1j, -1 + 1j])  # box corners CCW: (±hl, ±hw)
_FACE_DIRS = np.array([1, 1j, -1, -1j])  # box face normals in the body frame: front, left, rear, right
_ELLIPSE_POLYGON = 128  # vertices of the circumscribed polygon used for few corner-ellipse pairs
_ELLIPSE_POLYGON_MAX_CORNERS = 256  # more corner-ellipse pairs than this (per chunk): Newton instead
_CLEARANCE_CHUNK = 1 << 17  # candidate-direction elements per chunk of worlds
_BROAD_MIN_BOXES = 64  # boxes per chunk from which segment / ellipse clearances use a broad phase
_BROAD_MARGIN = 1e-6  # [m] slack on the broad-phase bounds (covers their rounding)
_BROAD_GROUP_BOXES = 1 << 13  # boxes per group of broad-phase clearance chunks run together
_NEXT4 = np.array([1, 2, 3, 0])
_FACE_AXIS = np.array([False, True, False, True])[:, None, None, None]  # faces whose normal is the body's y
_TRIU: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def _triu(n: int) -> tuple[np.ndarray, np.ndarray]:
    if n not in _TRIU:
        _TRIU[n] = np.triu_indices(n, 1)
    return _TRIU[n]


def _lead(a: np.ndarray) -> np.ndarray:
    """Move the last axis to the front (small per-item axes lead, so reductions over them are fast)."""
    return np.moveaxis(a, -1, 0)


class _Obstacles:
    """The scene data used by the clearance code, sliceable along the world axis.

    circles (B, 1, Kc, 3), ellipses (B, 1, Ke, 5); segments and polygons as complex vertices and
    unit edge normals (V, B, 1, K) (segments are 2-vertex polygons; normals 0 on zero-length
    edges); epoly (V, B, 1, Ke): circumscribed polygons of the ellipses in their own frames.
    """

    def __init__(self, circles: np.ndarray, ellipses: np.ndarray, seg: tuple[np.ndarray, np.ndarray],
                 poly: tuple[np.ndarray, np.ndarray], epoly: np.ndarray, iterations: int,
                 edges: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        self.circles, self.ellipses, self.seg, self.poly, self.epoly = circles, ellipses, seg, poly, epoly
        if edges is None:
            edge = epoly[np.r_[1:epoly.shape[0], 0]] - epoly
            edges = (edge, (edge * np.conj(edge)).real)
        self.epoly_edge, self.epoly_edge2 = edges
        self.iterations = iterations

    @staticmethod
    def of(scene: Scene) -> _Obstacles:
        sg = scene.segments
        verts = np.stack([sg[..., 0] + 1j * sg[..., 1], sg[..., 2] + 1j * sg[..., 3]])  # (2, B, Ks)
        e = verts[1] - verts[0]
        length = np.abs(e)
        nrm = np.where(length > 0, -1j * e / np.where(length > 0, length, 1.0), 0.0)
        seg = (verts[:, :, None], np.stack([nrm, -nrm])[:, :, None])
        prep = scene._prepared(np.float64)
        pv = _lead(scene.polygons[..., 0] + 1j * scene.polygons[..., 1])  # (V, B, Kp)
        poly = (pv[:, :, None], _lead(prep["p_inx"] + 1j * prep["p_iny"])[:, :, None])
        el = scene.ellipses
        t = np.linspace(0.0, 2 * np.pi, _ELLIPSE_POLYGON, endpoint=False)[:, None, None, None]
        k = 1.0 / np.cos(np.pi / _ELLIPSE_POLYGON)
        epoly = k * (el[None, :, None, :, 2] * np.cos(t) + 1j * el[None, :, None, :, 3] * np.sin(t))
        iterations = 7
        if el.shape[1] and float(np.max(el[..., 2:4].max(-1) / el[..., 2:4].min(-1))) > 10.0:
            iterations = 12  # Newton iterations for point-ellipse distances (see point_ellipse_distance)
        return _Obstacles(scene.circles[:, None], el[:, None], seg, poly, epoly, iterations)

    def take(self, sl: slice) -> _Obstacles:
        return _Obstacles(self.circles[sl], self.ellipses[sl], (self.seg[0][:, sl], self.seg[1][:, sl]),
                          (self.poly[0][:, sl], self.poly[1][:, sl]), self.epoly[:, sl], self.iterations,
                          (self.epoly_edge[:, sl], self.epoly_edge2[:, sl]))


def _box_frame(boxes: np.ndarray) -> tuple[np.ndarray, ...]:
    """Complex centre c, rotation rot, half-extents hl, hw (B, N) and corners (4, B, N) of boxes."""
    c = boxes[..., 0] + 1j * boxes[..., 1]
    rot = np.exp(1j * boxes[..., 2])
    hl, hw = boxes[..., 3], boxes[..., 4]
    offs = hl * _CORNER_SIGNS.real[:, None, None] + 1j * (hw * _CORNER_SIGNS.imag[:, None, None])
    return c, rot, hl, hw, c + rot * offs


def _unit(z: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return z / np.abs(z)  # NaN for zero vectors: ignored by the fmax reductions


def _box_convex_gap(c: np.ndarray, rot: np.ndarray, hl: np.ndarray, hw: np.ndarray, corners: np.ndarray,
                    verts: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact distance and overlap flag between boxes and convex polygons (segments: 2 vertices).

    Box arrays have a broadcastable shape S (corners (4,) + S); polygon vertices and unit edge
    normals (0 on padded edges) (V,) + S'. The distance between two convex sets is the largest
    separation of their projections over all directions, attained at an edge normal of either set
    (vertex-edge or edge-edge contact) or at the direction between two vertices (vertex-vertex).
    So the maximum over those candidate directions is exact; the sets overlap iff no edge normal
    separates them (touching counts as overlap).
    """
    shape = np.broadcast_shapes(c.shape, verts.shape[1:])
    v = verts.shape[0]
    vv = _unit((verts[None, :] - corners[:, None]).reshape((4 * v,) + shape))
    cd = np.conj(np.concatenate([np.broadcast_to(np.stack([rot, 1j * rot]), (2,) + shape),
                                 np.broadcast_to(normals, (v,) + shape), vv]))  # (C,) + shape
    centre = (cd * c).real
    z = cd * rot
    radius = hl * np.abs(z.real) + hw * np.abs(z.imag)
    pmin = pmax = (cd * verts[0]).real
    for k in range(1, v):
        p = (cd * verts[k]).real
        pmin, pmax = np.minimum(pmin, p), np.maximum(pmax, p)
    sep = np.maximum(pmin - centre - radius, centre - radius - pmax)
    overlap = ~np.any(sep[: 2 + v] > 0.0, axis=0)
    return np.where(overlap, 0.0, np.fmax.reduce(sep, axis=0, initial=0.0)), overlap


def _box_box_gap(ci: np.ndarray, roti: np.ndarray, hli: np.ndarray, hwi: np.ndarray, ki: np.ndarray,
                 cj: np.ndarray, rotj: np.ndarray, hlj: np.ndarray, hwj: np.ndarray,
                 kj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact distance and overlap of box pairs (same candidate directions as :func:`_box_convex_gap`,
    with both supports in closed form)."""
    vv = _unit((kj[None, :] - ki[:, None]).reshape((16,) + ci.shape))
    cd = np.conj(np.concatenate([np.stack([roti, 1j * roti, rotj, 1j * rotj]), vv]))  # (20,) + shape
    zi, zj = cd * roti, cd * rotj
    sep = (np.abs((cd * (cj - ci)).real) - hli * np.abs(zi.real) - hwi * np.abs(zi.imag)
           - hlj * np.abs(zj.real) - hwj * np.abs(zj.imag))
    overlap = ~np.any(sep[:4] > 0.0, axis=0)
    return np.where(overlap, 0.0, np.fmax.reduce(sep, axis=0, initial=0.0)), overlap


def _box_box_gap_vertex(ci: np.ndarray, roti: np.ndarray, hli: np.ndarray, hwi: np.ndarray, ki: np.ndarray,
                        cj: np.ndarray, rotj: np.ndarray, hlj: np.ndarray, hwj: np.ndarray,
                        kj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Same as :func:`_box_box_gap` by a cheaper exact route (equal up to rounding).

    Overlap by the separating-axis test on the 4 face normals; otherwise the distance between two
    disjoint convex polygons is attained at a vertex of one of them, so it is the smallest
    corner-to-box distance over the 4 corners of each box seen in the other box's frame.
    """
    rel = np.conj(roti) * rotj  # box j's rotation in box i's frame
    d = cj - ci
    di, dj = d * np.conj(roti), d * np.conj(rotj)  # centre offset in the frames of i and j
    ar, ai = np.abs(rel.real), np.abs(rel.imag)
    sep = np.stack([np.abs(di.real) - hli - hlj * ar - hwj * ai, np.abs(di.imag) - hwi - hlj * ai - hwj * ar,
                    np.abs(dj.real) - hlj - hli * ar - hwi * ai, np.abs(dj.imag) - hwj - hli * ai - hwi * ar])
    overlap = ~np.any(sep > 0.0, axis=0)
    qj = (kj - ci) * np.conj(roti)  # corners of j in the frame of i (4,) + shape
    qi = (ki - cj) * np.conj(rotj)
    dist = np.minimum(
        np.hypot(np.maximum(np.abs(qj.real) - hli, 0.0), np.maximum(np.abs(qj.imag) - hwi, 0.0)).min(axis=0),
        np.hypot(np.maximum(np.abs(qi.real) - hlj, 0.0), np.maximum(np.abs(qi.imag) - hwj, 0.0)).min(axis=0))
    return np.where(overlap, 0.0, dist), overlap


def _box_point_sdf(q: np.ndarray, hl: np.ndarray, hw: np.ndarray) -> np.ndarray:
    """Signed distance from points q (complex, box frame) to the box [-hl, hl] x [-hw, hw]."""
    dx, dy = np.abs(q.real) - hl, np.abs(q.imag) - hw
    return np.hypot(np.maximum(dx, 0.0), np.maximum(dy, 0.0)) + np.minimum(np.maximum(dx, dy), 0.0)


def _box_segment_gap(c: np.ndarray, rot: np.ndarray, hl: np.ndarray, hw: np.ndarray, p0: np.ndarray,
                     p1: np.ndarray) -> np.ndarray:
    """Exact distance between boxes (S) and segments p0-p1 (S', complex), 0 where they overlap.

    In the box frame: overlap by the separating-axis test (box axes and segment normal); otherwise
    the distance is the smallest of the endpoints' distances to the box and the corners' distances
    to the segment.
    """
    crot = np.conj(rot)
    q0, q1 = (p0 - c) * crot, (p1 - c) * crot
    e = q1 - q0
    sep = ((np.minimum(q0.real, q1.real) > hl) | (np.maximum(q0.real, q1.real) < -hl)
           | (np.minimum(q0.imag, q1.imag) > hw) | (np.maximum(q0.imag, q1.imag) < -hw)
           | (np.abs((e * np.conj(q0)).imag) > hl * np.abs(e.imag) + hw * np.abs(e.real)))
    corner = hl * _CORNER_SIGNS.real[:, None, None, None] + 1j * (hw * _CORNER_SIGNS.imag[:, None, None, None])
    w = corner - q0  # (4,) + shape
    ee = np.maximum((e * np.conj(e)).real, 1e-300)
    t = np.minimum(np.maximum((np.conj(e) * w).real / ee, 0.0), 1.0)
    w -= t * e
    d = np.minimum(np.minimum(_box_point_sdf(q0, hl, hw), _box_point_sdf(q1, hl, hw)),
                   np.sqrt((w * np.conj(w)).real.min(axis=0)))
    return np.where(sep, np.maximum(d, 0.0), 0.0)


def _box_ellipse_gap(c: np.ndarray, rot: np.ndarray, hl: np.ndarray, hw: np.ndarray, corners: np.ndarray,
                     obs: _Obstacles, newton: bool | None = None, e: np.ndarray | None = None) -> np.ndarray:
    """(B, N, Ke) distances between boxes (B, N) and ellipses, 0 where they overlap.

    ``newton``: corner distances by Newton (True) or the circumscribed polygon (False); None picks
    the polygon for at most _ELLIPSE_POLYGON_MAX_CORNERS corner-ellipse pairs. ``e``: ellipse
    parameters (B, N or 1, Ke, 5) to use instead of ``obs.ellipses`` (Newton only).
    """
    if e is None:
        e = obs.ellipses  # (B, 1, Ke, 5)
    ce = e[..., 0] + 1j * e[..., 1]
    erot = np.exp(1j * e[..., 4])
    ea, eb = e[..., 2], e[..., 3]
    c3, rot3, hl3, hw3 = c[..., None], rot[..., None], hl[..., None], hw[..., None]  # (B, N, 1)
    local = (corners[..., None] - ce) * np.conj(erot)  # corners in each ellipse frame (4, B, N, Ke)
    # overlap: in the unit-circle frame the box is a parallelogram; overlap iff it comes within 1 of
    # the origin (or contains it)
    unit = local.real / ea + 1j * (local.imag / eb)
    edge = unit[_NEXT4] - unit
    ce_u = np.conj(edge) * -unit
    inside = np.logical_and.reduce(ce_u.imag >= 0.0, axis=0)
    s = np.minimum(np.maximum(ce_u.real / np.maximum((edge * np.conj(edge)).real, 1e-300), 0.0), 1.0)
    near = unit + s * edge
    overlap = inside | ((near * np.conj(near)).real.min(axis=0) <= 1.0)
    # faces: support point of the ellipse against each face's outward normal n
    n = _FACE_DIRS[:, None, None, None] * rot3  # (4, B, N, 1)
    nl = n * np.conj(erot)  # normal in the ellipse frame
    sup = np.hypot(ea * nl.real, eb * nl.imag)
    ystar = ce - erot * ((ea * ea) * nl.real + 1j * (eb * eb) * nl.imag) / sup
    rel = np.conj(n) * (ystar - c3)
    hn = np.where(_FACE_AXIS, hw3, hl3)  # (4, B, N, 1) half-extent along each face normal ...
    ht = np.where(_FACE_AXIS, hl3, hw3)  # ... and along the face
    gap = rel.real - hn
    d_face = np.where((gap >= 0.0) & (np.abs(rel.imag) <= ht), gap, np.inf).min(axis=0)
    # corners: distance to the ellipse
    if newton is None:
        newton = local.size > _ELLIPSE_POLYGON_MAX_CORNERS
    if not newton:
        poly, pe, pe2 = obs.epoly[:, None], obs.epoly_edge[:, None], obs.epoly_edge2[:, None]  # (V, 1, B, 1, Ke)
        w = local[None] - poly
        s = np.minimum(np.maximum((np.conj(pe) * w).real / pe2, 0.0), 1.0)
        w -= s * pe
        d_corner = np.sqrt((w * np.conj(w)).real.min(axis=(0, 1)))
    else:
        d_corner = point_ellipse_distance(local.real, local.imag, ea, eb, obs.iterations).min(axis=0)
    return np.where(overlap, 0.0, np.maximum(np.minimum(d_corner, d_face), 0.0))


def _broad_phase(c: np.ndarray, rot: np.ndarray, hl: np.ndarray, hw: np.ndarray, corners: np.ndarray,
                 obs: _Obstacles, best: np.ndarray) -> np.ndarray:
    """Fold the exact segment and ellipse distances (Newton corners) into ``best`` (B, N).

    Bounding circles give for each box-shape pair a lower bound (circumscribed disc of the box vs
    the segment / the ellipse's circumscribed disc) and an upper bound (inscribed disc of the box
    vs the segment / a point of the ellipse at distance min(a, b) from its centre). A pair whose
    lower bound exceeds the smallest upper bound of its box (or the box's exact circle / polygon
    distance in ``best``) cannot be the minimum, so the exact distances, with the same formulas
    as the full path, are computed only for the other pairs (gathered with np.nonzero).
    """
    c3 = c[..., None]  # (B, N, 1)
    r_out = np.hypot(hl, hw)[..., None]
    r_in = np.minimum(hl, hw)[..., None]
    bound = best
    lower: list[np.ndarray | None] = [None, None]
    if obs.seg[0].shape[-1]:
        p0, p1 = obs.seg[0][0], obs.seg[0][1]  # (B, 1, Ks)
        e = p1 - p0
        w = c3 - p0
        t = np.minimum(np.maximum((np.conj(e) * w).real / np.maximum((e * np.conj(e)).real, 1e-300), 0.0), 1.0)
        w -= t * e
        dc = np.sqrt((w * np.conj(w)).real)  # centre to segment (B, N, Ks)
        lower[0] = dc - r_out
        bound = np.minimum(bound, np.maximum(dc - r_in, 0.0).min(axis=-1))
    if obs.ellipses.shape[2]:
        el = obs.ellipses  # (B, 1, Ke, 5)
        dc = np.hypot(c3.real - el[..., 0], c3.imag - el[..., 1])  # centre to centre (B, N, Ke)
        ea, eb = el[..., 2], el[..., 3]
        lower[1] = dc - np.maximum(ea, eb) - r_out
        bound = np.minimum(bound, np.maximum(dc - np.minimum(ea, eb) - r_in, 0.0).min(axis=-1))
    thr = (bound + _BROAD_MARGIN)[..., None]
    if lower[0] is not None:
        bi, ni, ki = np.nonzero(lower[0] <= thr)
        p0, p1 = obs.seg[0][0][bi, 0, ki], obs.seg[0][1][bi, 0, ki]
        sub = (bi, ni)
        gap = _box_segment_gap(c[sub][:, None, None], rot[sub][:, None, None], hl[sub][:, None, None],
                               hw[sub][:, None, None], p0[:, None, None], p1[:, None, None])
        full = np.full(lower[0].shape, np.inf)
        full[bi, ni, ki] = gap.reshape(-1)
        best = np.minimum(best, full.min(axis=-1))
    if lower[1] is not None:
        bi, ni, ki = np.nonzero(lower[1] <= thr)
        sub = (bi, ni)
        gap = _box_ellipse_gap(c[sub][:, None], rot[sub][:, None], hl[sub][:, None], hw[sub][:, None],
                               corners[:, bi, ni][..., None], obs, True, obs.ellipses[bi, 0, ki][:, None, None])
        full = np.full(lower[1].shape, np.inf)
        full[bi, ni, ki] = gap.reshape(-1)
        best = np.minimum(best, full.min(axis=-1))
    return best


def _clearance_chunk(boxes: np.ndarray, obs: _Obstacles) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Obstacle clearance (B, N) and pair distances / overlaps (B, P) for the pairs i < j."""
    c, rot, hl, hw, corners = _box_frame(boxes)
    best = np.full(c.shape, np.inf)
    c3, rot3, hl3, hw3 = c[..., None], rot[..., None], hl[..., None], hw[..., None]  # (B, N, 1)
    if obs.circles.shape[2]:
        cc = obs.circles  # (B, 1, Kc, 3)
        q = (cc[..., 0] + 1j * cc[..., 1] - c3) * np.conj(rot3)
        best = np.minimum(best, np.maximum(_box_point_sdf(q, hl3, hw3) - cc[..., 2], 0.0).min(axis=-1))
    if obs.poly[0].shape[-1]:
        gap = _box_convex_gap(c3, rot3, hl3, hw3, corners[..., None], *obs.poly)[0]
        best = np.minimum(best, gap.min(axis=-1))
    newton = 4 * c.size * obs.ellipses.shape[2] > _ELLIPSE_POLYGON_MAX_CORNERS
    if c.size >= _BROAD_MIN_BOXES and (obs.ellipses.shape[2] == 0 or newton):
        best = _broad_phase(c, rot, hl, hw, corners, obs, best)
    else:
        if obs.seg[0].shape[-1]:
            gap = _box_segment_gap(c3, rot3, hl3, hw3, obs.seg[0][0], obs.seg[0][1])
            best = np.minimum(best, gap.min(axis=-1))
        if obs.ellipses.shape[2]:
            best = np.minimum(best, _box_ellipse_gap(c, rot, hl, hw, corners, obs, newton).min(axis=-1))
    n = boxes.shape[1]
    if n < 2:
        return best, np.zeros((boxes.shape[0], 0)), np.zeros((boxes.shape[0], 0), dtype=bool)
    iu, ju = _triu(n)
    gap = _box_box_gap_vertex if c.size >= _BROAD_MIN_BOXES else _box_box_gap
    d, o = gap(c[:, iu], rot[:, iu], hl[:, iu], hw[:, iu], corners[:, :, iu],
                        c[:, ju], rot[:, ju], hl[:, ju], hw[:, ju], corners[:, :, ju])
    return best, d, o


def clearances(boxes: np.ndarray, scene: Scene) -> Clearance:
    """Robot-obstacle and robot-robot clearances and collisions.

    Args:
        boxes: (B, N, 5) robot bodies (:func:`body_boxes`).
        scene: the static obstacles of the B worlds.

    Distances are exact (float64) except box-to-ellipse corner distances for small problems
    (at most 256 corner-ellipse pairs), which use a circumscribed 128-gon and may be low by at
    most 3.0e-4 * max(a, b) (0.2 mm for a 0.65 m semi-axis; conservative: never reports a gap that
    is not there); larger batches use a Newton solve (< 1e-12 m). Collision flags are exact.
    Touching counts as a collision.
    """
    boxes = _check_boxes(boxes, scene.batch)
    b, n = boxes.shape[:2]
    obs = scene._obstacles
    pairs = n * (n - 1) // 2
    v_poly = scene.polygons.shape[2]
    per_world = max(1, 20 * pairs + n * (4 * scene.segments.shape[1] + (2 + 5 * v_poly) * scene.polygons.shape[1]
                                         + 40 * scene.ellipses.shape[1] + 2 * scene.circles.shape[1]))
    chunk = max(1, _CLEARANCE_CHUNK // per_world)
    if chunk >= b:
        obstacle, d, o = _clearance_chunk(boxes, obs)
    else:
        obstacle = np.empty((b, n))
        d = np.empty((b, pairs))
        o = np.empty((b, pairs), dtype=bool)

        # Whole chunks that take the broad phase run several at a time: the per-world formulas
        # depend only on which path a chunk takes, and a larger chunk takes the same path.
        ke = scene.ellipses.shape[1]
        group = 1
        if chunk * n >= _BROAD_MIN_BOXES and (ke == 0 or 4 * chunk * n * ke > _ELLIPSE_POLYGON_MAX_CORNERS):
            group = max(1, _BROAD_GROUP_BOXES // (chunk * n))
        stops = list(range(0, (b // chunk) * chunk + 1, chunk * group))
        if stops[-1] != (b // chunk) * chunk:
            stops.append((b // chunk) * chunk)
        if stops[-1] != b:
            stops.append(b)  # the partial last chunk on its own
        ends = dict(zip(stops[:-1], stops[1:]))

        def work(b0: int) -> None:
            sl = slice(b0, ends[b0])
            obstacle[sl], d[sl], o[sl] = _clearance_chunk(boxes[sl], obs.take(sl))

        _run_chunks(work, stops[:-1])
    robots = np.full((b, n, n), np.inf)
    overlap = np.zeros((b, n, n), dtype=bool)
    if n > 1:
        iu, ju = _triu(n)
        robots[:, iu, ju] = robots[:, ju, iu] = d
        overlap[:, iu, ju] = overlap[:, ju, iu] = o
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
