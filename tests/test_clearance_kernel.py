"""Tests of formation_env.kernels.clearance against plain-Python references.

The references use other algorithms than the kernel: convex overlap by vertex containment and
edge intersection (not separating axes), distances by vertex-to-edge minima, and box-ellipse
distances by minimising the signed distance to the box along the ellipse boundary (dense grid,
then a bounded scalar solve), so they check the kernel's formulas rather than repeat them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from formation_env.geometry import Scene, arena_segments, box_corners, clearances
from formation_env.kernels import clearance as K

# ---------------------------------------------------------------------------------------------
# Plain-Python references (floats and lists only)
# ---------------------------------------------------------------------------------------------

Point = tuple[float, float]


def corners_of(box) -> list[Point]:
    """CCW corners of a box (cx, cy, theta, hl, hw)."""
    cx, cy, th, hl, hw = (float(v) for v in box)
    c, s = math.cos(th), math.sin(th)
    return [(cx + c * u - s * v, cy + s * u + c * v) for u, v in ((-hl, -hw), (hl, -hw), (hl, hw), (-hl, hw))]


def cross(o: Point, a: Point, b: Point) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def point_segment(p: Point, a: Point, b: Point) -> float:
    ex, ey = b[0] - a[0], b[1] - a[1]
    ee = ex * ex + ey * ey
    t = 0.0 if ee == 0.0 else min(max(((p[0] - a[0]) * ex + (p[1] - a[1]) * ey) / ee, 0.0), 1.0)
    return math.hypot(p[0] - a[0] - t * ex, p[1] - a[1] - t * ey)


def edges(poly: list[Point]) -> list[tuple[Point, Point]]:
    if len(poly) == 2:
        return [(poly[0], poly[1])]
    return [(poly[k], poly[(k + 1) % len(poly)]) for k in range(len(poly))]


def inside_convex(p: Point, poly: list[Point]) -> bool:
    """p inside or on the CCW convex polygon (>= 3 vertices; repeated vertices allowed)."""
    return len(poly) >= 3 and all(cross(a, b, p) >= 0.0 for a, b in edges(poly) if a != b)


def segments_meet(a: Point, b: Point, c: Point, d: Point) -> bool:
    """Closed segments ab and cd intersect (touching included)."""
    d1, d2, d3, d4 = cross(c, d, a), cross(c, d, b), cross(a, b, c), cross(a, b, d)
    if ((d1 > 0 and d2 < 0) or (d1 < 0 and d2 > 0)) and ((d3 > 0 and d4 < 0) or (d3 < 0 and d4 > 0)):
        return True
    return point_segment(a, c, d) == 0.0 or point_segment(b, c, d) == 0.0 or point_segment(c, a, b) == 0.0 \
        or point_segment(d, a, b) == 0.0


def convex_distance(pa: list[Point], pb: list[Point]) -> float:
    """Distance between two convex sets given by vertices (a polygon, a segment or a point); 0 if they meet."""
    meet = any(inside_convex(p, pb) for p in pa) or any(inside_convex(p, pa) for p in pb)
    meet = meet or any(segments_meet(a, b, c, d) for a, b in edges(pa) for c, d in edges(pb))
    if meet:
        return 0.0
    ea = edges(pa) if len(pa) > 1 else [(pa[0], pa[0])]
    eb = edges(pb) if len(pb) > 1 else [(pb[0], pb[0])]
    return min(min(point_segment(p, a, b) for p in pa for a, b in eb),
               min(point_segment(p, a, b) for p in pb for a, b in ea))


def box_signed_distance(p: Point, box_corners_: list[Point]) -> float:
    d = min(point_segment(p, a, b) for a, b in edges(box_corners_))
    return -d if inside_convex(p, box_corners_) else d


def ellipse_distance_reference(box, ellipse) -> float:
    """Box-ellipse distance: min over the ellipse boundary of the signed distance to the box."""
    x, y, a, b, phi = (float(v) for v in ellipse)
    cs = corners_of(box)
    c, s = math.cos(phi), math.sin(phi)

    def point(t: float) -> Point:
        u, v = a * math.cos(t), b * math.sin(t)
        return (x + c * u - s * v, y + s * u + c * v)

    def f(t: float) -> float:
        return box_signed_distance(point(t), cs)

    grid = np.linspace(0.0, 2.0 * math.pi, 1500, endpoint=False)
    values = np.array([f(t) for t in grid])
    best = float(values.min())
    step = grid[1] - grid[0]
    for k in np.argsort(values)[:3]:  # refine around the best grid points
        res = minimize_scalar(f, bounds=(grid[k] - step, grid[k] + step), method="bounded",
                              options={"xatol": 1e-13})
        best = min(best, float(res.fun))
    if best <= 0.0:
        return 0.0  # the boundary reaches into the box
    q = ((cs[0][0] - x) * c + (cs[0][1] - y) * s, -(cs[0][0] - x) * s + (cs[0][1] - y) * c)
    if (q[0] / a) ** 2 + (q[1] / b) ** 2 <= 1.0:
        return 0.0  # the box lies inside the ellipse
    return best


def point_ellipse_reference(px: float, py: float, a: float, b: float) -> float:
    """Distance from an outside point to the ellipse by bisection on s in extended precision."""
    px_, py_, a_, b_ = (np.longdouble(v) for v in (px, py, a, b))
    aa, bb = (a_ * px_) ** 2, (b_ * py_) ** 2
    lo, hi = np.longdouble(0.0), np.sqrt(aa + bb)
    for _ in range(200):
        mid = (lo + hi) / 2
        if aa / (mid + a_ * a_) ** 2 + bb / (mid + b_ * b_) ** 2 > 1:
            lo = mid
        else:
            hi = mid
    s = (lo + hi) / 2
    return float(np.hypot(px_ * s / (s + a_ * a_), py_ * s / (s + b_ * b_)))


# ---------------------------------------------------------------------------------------------
# Kernel calls
# ---------------------------------------------------------------------------------------------


def kernel_shape_distance(box, kind: str, shape) -> float:
    cx, cy, th, hl, hw = (float(v) for v in box)
    co, si = math.cos(th), math.sin(th)
    if kind == "circle":
        return K.box_circle_distance(cx, cy, co, si, hl, hw, *map(float, shape))
    if kind == "segment":
        return K.box_segment_distance(cx, cy, co, si, hl, hw, *map(float, shape))
    if kind == "polygon":
        verts = np.ascontiguousarray(np.asarray(shape, dtype=float).reshape(1, -1))
        return K.box_polygon_distance(cx, cy, co, si, hl, hw, verts, 0, 0, len(shape))
    x, y, a, b, phi = (float(v) for v in shape)
    return K.box_ellipse_distance(cx, cy, co, si, hl, hw, x, y, a, b, math.cos(phi), math.sin(phi), 1.0 / a,
                                  1.0 / b, math.inf)


def reference_shape_distance(box, kind: str, shape) -> float:
    cs = corners_of(box)
    if kind == "circle":
        x, y, r = (float(v) for v in shape)
        return max(max(box_signed_distance((x, y), cs), 0.0) - r, 0.0)
    if kind == "segment":
        return convex_distance(cs, [(float(shape[0]), float(shape[1])), (float(shape[2]), float(shape[3]))])
    if kind == "polygon":
        return convex_distance(cs, [(float(p[0]), float(p[1])) for p in shape])
    return ellipse_distance_reference(box, shape)


def random_box(rng: np.random.Generator):
    return [rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-np.pi, np.pi), rng.uniform(0.05, 0.5),
            rng.uniform(0.05, 0.5)]


def random_polygon(rng: np.random.Generator, pad: int = 0) -> list[list[float]]:
    centre = rng.uniform(-1.2, 1.2, 2)
    angles = np.sort(rng.uniform(0, 2 * np.pi, rng.integers(3, 7)))
    radius = rng.uniform(0.05, 0.6)
    pts = [[float(centre[0] + radius * np.cos(t)), float(centre[1] + radius * np.sin(t))] for t in angles]
    return pts + [pts[-1]] * pad  # padded by repeating the last vertex, as Scene stores them


def random_shape(rng: np.random.Generator, kind: str):
    if kind == "circle":
        return [*rng.uniform(-1.2, 1.2, 2), rng.uniform(0.0, 0.5)]
    if kind == "segment":
        return list(rng.uniform(-1.5, 1.5, 4))
    if kind == "polygon":
        return random_polygon(rng, pad=int(rng.integers(0, 3)))
    a = np.exp(rng.uniform(np.log(0.05), np.log(1.0)))
    return [*rng.uniform(-1.2, 1.2, 2), a, a / np.exp(rng.uniform(0, np.log(20))), rng.uniform(-np.pi, np.pi)]


# ---------------------------------------------------------------------------------------------
# Scalar shape distances
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["circle", "segment", "polygon", "ellipse"])
def test_box_shape_distance_equals_reference_on_random_pairs(kind: str) -> None:
    rng = np.random.default_rng({"circle": 1, "segment": 2, "polygon": 3, "ellipse": 4}[kind])
    pairs = 200 if kind == "ellipse" else 400
    hits = 0
    for _ in range(pairs):
        box, shape = random_box(rng), random_shape(rng, kind)
        got = kernel_shape_distance(box, kind, shape)
        ref = reference_shape_distance(box, kind, shape)
        assert got == pytest.approx(ref, abs=1e-9), (box, shape)
        assert (got == 0.0) == (ref == 0.0), (box, shape)
        hits += ref == 0.0
    assert 0.1 * pairs < hits < 0.9 * pairs  # both overlapping and separated pairs were tested


BOX = [0.0, 0.0, 0.0, 0.25, 0.125]  # dyadic sizes: the touching cases below are exact in binary
TOUCHING = [
    ("circle", [0.75, 0.0, 0.5]),  # front face
    ("circle", [0.25, 0.625, 0.5]),  # front-left corner
    ("segment", [0.25, -1.0, 0.25, 1.0]),  # along the front face's line
    ("segment", [0.25, 0.125, 1.0, 1.0]),  # endpoint on a corner
    ("segment", [-1.0, 0.125, 1.0, 0.125]),  # along the left face
    ("polygon", [[0.25, -1.0], [1.0, -1.0], [1.0, 1.0], [0.25, 1.0]]),  # face to face
    ("polygon", [[0.25, 0.125], [1.0, 0.125], [1.0, 1.0]]),  # corner to corner
    ("polygon", [[-0.5, 0.5], [0.0, 0.125], [0.5, 0.5]]),  # vertex on the left face
    ("ellipse", [0.75, 0.0, 0.5, 0.25, 0.0]),  # front face
    ("ellipse", [0.0, 0.375, 0.5, 0.25, 0.0]),  # left face
    ("ellipse", [0.0, -0.625, 0.25, 0.5, 0.0]),  # right face
]


@pytest.mark.parametrize(("kind", "shape"), TOUCHING)
def test_touching_shapes_have_distance_zero_and_a_gap_just_beyond(kind: str, shape: list) -> None:
    assert reference_shape_distance(BOX, kind, shape) == 0.0
    assert kernel_shape_distance(BOX, kind, shape) == 0.0
    # moved away by 2^-20 m along the contact normal: a gap of that size, no contact
    eps = 2.0**-20
    centre = np.mean(np.asarray(shape, dtype=float).reshape(-1, 2), axis=0) if kind in ("segment", "polygon") \
        else np.asarray(shape[:2], dtype=float)
    normal = np.sign(centre) * (np.abs(centre) >= np.abs(centre).max())  # the axis of the touched face
    moved = np.array(shape, dtype=float)
    if kind in ("segment", "polygon"):
        moved = (moved.reshape(-1, 2) + eps * normal).reshape(moved.shape)
    else:
        moved[:2] += eps * normal
    got = kernel_shape_distance(BOX, kind, moved.tolist())
    assert got == pytest.approx(eps, rel=1e-6, abs=1e-15)


def test_box_box_touching_and_exact() -> None:
    touching = [[0.5, 0.0, 0.0, 0.25, 0.125], [0.5, 0.25, 0.0, 0.25, 0.125], [0.0, 0.25, 0.0, 0.5, 0.125]]
    for other in touching:
        cl = clearances(np.array([[BOX, other]]), Scene.empty(1))
        assert cl.robots[0, 0, 1] == 0.0 and cl.robot_collision[0, 0, 1] and cl.robot_collision[0, 1, 0]
    rng = np.random.default_rng(9)
    boxes = np.array([[random_box(rng), random_box(rng)] for _ in range(300)])
    boxes[:, 1, :2] *= 2.5
    cl = clearances(boxes, Scene.empty(300))
    for k in range(300):
        ref = convex_distance(corners_of(boxes[k, 0]), corners_of(boxes[k, 1]))
        assert cl.robots[k, 0, 1] == pytest.approx(ref, abs=1e-12)
        assert cl.robot_collision[k, 0, 1] == (ref == 0.0)
    assert 0.1 < cl.robot_collision[:, 0, 1].mean() < 0.9


@pytest.mark.parametrize(("a", "b"), [(1.0, 0.1), (0.3, 0.9), (0.5, 0.5), (2.0, 0.02), (0.01, 1.0)])
def test_point_ellipse_distance_equals_extended_precision_solve(a: float, b: float) -> None:
    rng = np.random.default_rng(3)
    for _ in range(150):
        t = rng.uniform(0, 2 * np.pi)
        rho = np.exp(rng.uniform(np.log(1.0 + 1e-6), np.log(50.0)))  # from the surface to far away
        px, py = rho * a * np.cos(t), rho * b * np.sin(t)
        got = K.point_ellipse_distance(px, py, a, b)
        assert got == pytest.approx(point_ellipse_reference(px, py, a, b), abs=1e-12 * max(a, b))
    assert K.point_ellipse_distance(0.0, 3.0, 2.0, 1.0) == pytest.approx(2.0, abs=1e-15)  # on the minor axis
    assert K.point_ellipse_distance(5.0, 0.0, 2.0, 1.0) == pytest.approx(3.0, abs=1e-15)  # on the major axis


# ---------------------------------------------------------------------------------------------
# The batched kernel through geometry.clearances
# ---------------------------------------------------------------------------------------------


def random_scene_world(rng: np.random.Generator):
    circles = [random_shape(rng, "circle") for _ in range(2)]
    ellipses = [random_shape(rng, "ellipse") for _ in range(2)]
    polygons = [random_polygon(rng, pad=0) for _ in range(2)]
    v = max(len(p) for p in polygons)
    polygons = [p + [p[-1]] * (v - len(p)) for p in polygons]
    segments = [random_shape(rng, "segment") for _ in range(2)]
    return circles, ellipses, polygons, segments


def test_clearances_equal_scalar_reference_on_random_worlds() -> None:
    rng = np.random.default_rng(21)
    scenes, worlds = [], []
    for _ in range(4):
        c, e, p, s = random_scene_world(rng)
        worlds.append((c, e, p, s))
        scenes.append(Scene(np.array([c]), np.array([e]), np.array([p]), np.array([s])).with_segments(
            arena_segments(-2, -2, 2, 2)))
    scene = Scene.stack(scenes)
    boxes = np.array([[random_box(rng) for _ in range(4)] for _ in range(4)])
    boxes[..., :2] *= 3.0
    cl = clearances(boxes, scene)
    arena = arena_segments(-2, -2, 2, 2).tolist()
    for w, (c, e, p, s) in enumerate(worlds):
        for i in range(4):
            ref = min([reference_shape_distance(boxes[w, i], "circle", x) for x in c]
                      + [reference_shape_distance(boxes[w, i], "ellipse", x) for x in e]
                      + [reference_shape_distance(boxes[w, i], "polygon", x) for x in p]
                      + [reference_shape_distance(boxes[w, i], "segment", x) for x in s + arena])
            assert cl.obstacle[w, i] == pytest.approx(ref, abs=1e-9)
            assert cl.obstacle_collision[w, i] == (ref == 0.0)
    assert cl.obstacle_collision.any() and not cl.obstacle_collision.all()
    corners = box_corners(boxes)
    for w in range(4):
        for i in range(4):
            assert np.isinf(cl.robots[w, i, i]) and not cl.robot_collision[w, i, i]
            for j in range(i + 1, 4):
                ref = convex_distance([tuple(q) for q in corners[w, i]], [tuple(q) for q in corners[w, j]])
                assert cl.robots[w, i, j] == cl.robots[w, j, i] == pytest.approx(ref, abs=1e-12)
                assert cl.robot_collision[w, i, j] == cl.robot_collision[w, j, i] == (ref == 0.0)


def test_nearest_obstacle_found_whatever_the_order_of_the_shapes() -> None:
    # the bounding-circle skips never change the minimum: reversing the shape order gives the same result
    rng = np.random.default_rng(22)
    c, e, p, s = random_scene_world(rng)
    boxes = np.array([[random_box(rng) for _ in range(6)]])
    boxes[..., :2] *= 3.0
    forward = clearances(boxes, Scene(np.array([c]), np.array([e]), np.array([p]), np.array([s])))
    backward = clearances(boxes, Scene(np.array([c[::-1]]), np.array([e[::-1]]), np.array([p[::-1]]),
                                       np.array([s[::-1]])))
    np.testing.assert_array_equal(forward.obstacle, backward.obstacle)
    # one type at a time: the minimum over types equals the combined result
    parts = [Scene(np.array([c]), np.zeros((1, 0, 5)), np.zeros((1, 0, 3, 2)), np.zeros((1, 0, 4))),
             Scene(np.zeros((1, 0, 3)), np.array([e]), np.zeros((1, 0, 3, 2)), np.zeros((1, 0, 4))),
             Scene(np.zeros((1, 0, 3)), np.zeros((1, 0, 5)), np.array([p]), np.zeros((1, 0, 4))),
             Scene(np.zeros((1, 0, 3)), np.zeros((1, 0, 5)), np.zeros((1, 0, 3, 2)), np.array([s]))]
    each = np.min([clearances(boxes, part).obstacle for part in parts], axis=0)
    np.testing.assert_array_equal(forward.obstacle, each)


def test_single_robot_and_empty_scene() -> None:
    cl = clearances(np.array([[BOX]]), Scene.empty(1))
    assert cl.robots.shape == (1, 1, 1) and np.isinf(cl.robots[0, 0, 0]) and not cl.robot_collision[0, 0, 0]
    assert np.isinf(cl.obstacle[0, 0]) and not cl.obstacle_collision[0, 0]
    cl = clearances(np.zeros((2, 0, 5)), Scene.empty(2))
    assert cl.obstacle.shape == (2, 0) and cl.robots.shape == (2, 0, 0)


def test_pack_obstacles_layout() -> None:
    scene = Scene(np.array([[[1.0, 2.0, 0.5]]]), np.array([[[3.0, 4.0, 2.0, 0.5, np.pi / 2]]]),
                  np.array([[[[0.0, 0.0], [2.0, 0.0], [0.0, 2.0]]]]), np.array([[[0.0, 0.0, 1.0, 1.0]]]))
    obs, dims = scene._obstacles
    assert dims.tolist() == [1, 1, 1, 3, 1] and obs.flags.c_contiguous and obs.dtype == np.float64
    np.testing.assert_allclose(obs[0, :3], [1.0, 2.0, 0.5])
    np.testing.assert_allclose(obs[0, 3:11], [3.0, 4.0, 2.0, 0.5, 0.0, 1.0, 0.5, 2.0], atol=1e-15)
    mid = np.array([2.0 / 3.0, 2.0 / 3.0])
    np.testing.assert_allclose(obs[0, 11:14], [*mid, np.hypot(*(np.array([2.0, 0.0]) - mid))])
    np.testing.assert_allclose(obs[0, 14:20], [0.0, 0.0, 2.0, 0.0, 0.0, 2.0])
    np.testing.assert_allclose(obs[0, 20:], [0.0, 0.0, 1.0, 1.0])
    assert scene._obstacles is scene._obstacles  # packed once per scene
