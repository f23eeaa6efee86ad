"""Tests of formation_env.geometry: scenes, bodies, ray casting, clearances, collisions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from formation_env import geometry as G
from formation_env.errors import ConfigError
from formation_env.geometry import (
    Scene,
    arena_segments,
    body_boxes,
    box_corners,
    cast_ray_reference,
    cast_rays,
    clearances,
    point_ellipse_distance,
    points_clearance,
)
from formation_env.kernels import rays


def make_scene(circles=(), ellipses=(), polygons=(), segments=(), batch: int = 1) -> Scene:
    """One-world scene (replicated over batch) from plain lists."""
    c = np.array(circles, dtype=float).reshape(1, -1, 3)
    e = np.array(ellipses, dtype=float).reshape(1, -1, 5)
    p = np.array(polygons, dtype=float).reshape(1, len(polygons), -1, 2) if polygons else np.zeros((1, 0, 3, 2))
    s = np.array(segments, dtype=float).reshape(1, -1, 4)
    rep = (batch, 1, 1)
    return Scene(np.tile(c, rep), np.tile(e, rep), np.tile(p, rep + (1,)), np.tile(s, rep))


def far_boxes(n: int, batch: int = 1) -> np.ndarray:
    """Robot boxes far away from everything (so only robot 0's rays matter)."""
    boxes = np.zeros((batch, n, 5))
    boxes[..., 0] = 1000.0 + 10.0 * np.arange(n)
    boxes[..., 1] = 1000.0
    boxes[..., 3] = 0.25
    boxes[..., 4] = 0.2
    return boxes


def one_ray(scene: Scene, x: float, y: float, angle: float, max_range: float = 50.0, boxes=None,
            include_robots: bool = True, precision: str = "float64") -> G.RayHits:
    boxes = far_boxes(1) if boxes is None else boxes
    n = boxes.shape[1]
    origins = np.zeros((1, n, 1, 2))
    origins[0, :, 0] = [1000.0, -1000.0]
    origins[0, 0, 0] = [x, y]
    angles = np.zeros((1, n, 1))
    angles[0, 0, 0] = angle
    return cast_rays(origins, angles, np.full(n, max_range), scene, boxes, include_robots, precision)


# ---------------------------------------------------------------------------------------------
# Scene validation and helpers
# ---------------------------------------------------------------------------------------------


def test_scene_empty_and_batch() -> None:
    s = Scene.empty(3)
    assert s.batch == 3
    assert s.circles.shape == (3, 0, 3) and s.polygons.shape == (3, 0, 3, 2)
    with pytest.raises(ConfigError, match="batch"):
        Scene.empty(0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"circles": np.zeros((1, 2, 2))}, r"Scene.circles.*shape \(B, K, 3\)"),
        ({"circles": np.array([[[0.0, 0.0, -1.0]]])}, "radius.*>= 0"),
        ({"ellipses": np.array([[[0.0, 0.0, 1.0, 0.0, 0.0]]])}, "semi-axes.*> 0"),
        ({"segments": np.array([[[0.0, 0.0, np.nan, 1.0]]])}, "finite"),
        ({"polygons": np.array([[[[0, 0], [0, 1], [1, 1], [1, 0]]]], float)}, "counter-clockwise"),
        ({"polygons": np.array([[[[0, 0], [2, 0], [1, 0.2], [2, 1], [0, 1]]]], float)}, "convex"),
        ({"polygons": np.array([[[[0, 0], [1, 0], [2, 0]]]], float)}, "positive area"),
        ({"segments": np.zeros((2, 1, 4))}, "batch"),
    ],
)
def test_scene_rejects_bad_input(kwargs: dict, match: str) -> None:
    base = {"circles": np.zeros((1, 0, 3)), "ellipses": np.zeros((1, 0, 5)), "polygons": np.zeros((1, 0, 3, 2)),
            "segments": np.zeros((1, 0, 4))}
    base.update(kwargs)
    with pytest.raises(ConfigError, match=match):
        Scene(**base)


def test_scene_accepts_padded_polygon_and_is_read_only() -> None:
    poly = [[0, 0], [1, 0], [1, 1], [0, 1], [0, 1], [0, 1]]  # padded by repeating the last vertex
    s = make_scene(polygons=[poly])
    assert s.polygons.shape == (1, 1, 6, 2)
    with pytest.raises(ValueError, match="read-only"):
        s.polygons[0, 0, 0, 0] = 5.0


def test_arena_segments_and_with_segments() -> None:
    walls = arena_segments(-1.0, -2.0, 3.0, 4.0)
    assert walls.shape == (4, 4)
    s = Scene.empty(2).with_segments(walls)
    assert s.segments.shape == (2, 4, 4)
    assert s.with_segments(np.zeros((2, 0, 4))).segments.shape == (2, 4, 4)
    hits = one_ray(make_scene(segments=walls), 0.0, 0.0, 0.0)
    assert hits.distance[0, 0, 0] == pytest.approx(3.0, abs=1e-12)
    assert one_ray(make_scene(segments=walls), 0.0, 0.0, np.pi / 2).distance[0, 0, 0] == pytest.approx(4.0)
    with pytest.raises(ConfigError, match="arena bounds"):
        arena_segments(1.0, 0.0, 0.0, 1.0)


def test_scene_stack_pads_with_inert_shapes() -> None:
    a = make_scene(circles=[[3.0, 0.0, 0.5]], segments=[[5.0, -5, 5, 5]])
    b = make_scene(ellipses=[[2.0, 0.0, 0.5, 0.3, 0.0]], polygons=[[[4, -1], [6, -1], [6, 1], [4, 1]]])
    s = Scene.stack([a, b])
    assert s.batch == 2 and s.circles.shape[1] == 1 and s.polygons.shape[1] == 1
    origins = np.zeros((2, 1, 1, 2))
    hits = cast_rays(origins, np.zeros((2, 1, 1)), np.array([50.0]), s, far_boxes(1, 2))
    assert hits.distance[:, 0, 0] == pytest.approx([2.5, 1.5], abs=1e-12)
    assert np.all(np.isfinite(points_clearance(np.zeros((2, 1, 2)), 0.0, s)))


# ---------------------------------------------------------------------------------------------
# Bodies
# ---------------------------------------------------------------------------------------------


def test_body_boxes_and_corners() -> None:
    poses = np.array([[[1.0, 2.0, np.pi / 2], [0.0, 0.0, 0.0]]])
    boxes = body_boxes(poses, np.array([0.25, 0.5]), np.array([0.2, 0.1]), np.array([0.1, -0.2]))
    assert boxes[0, 0] == pytest.approx([1.0, 2.1, np.pi / 2, 0.25, 0.2])
    assert boxes[0, 1] == pytest.approx([-0.2, 0.0, 0.0, 0.5, 0.1])
    corners = box_corners(boxes)
    assert corners[0, 1] == pytest.approx(np.array([[-0.7, -0.1], [0.3, -0.1], [0.3, 0.1], [-0.7, 0.1]]))
    x, y = corners[..., 0], corners[..., 1]
    area = 0.5 * np.sum(x * np.roll(y, -1, -1) - np.roll(x, -1, -1) * y, axis=-1)
    assert area == pytest.approx(4 * boxes[..., 3] * boxes[..., 4])  # positive: CCW
    with pytest.raises(ConfigError, match="poses"):
        body_boxes(np.zeros((2, 3)), 0.2, 0.2, 0.0)
    with pytest.raises(ConfigError, match="half_length"):
        body_boxes(poses, np.array([0.25, 0.0]), 0.2, 0.0)


# ---------------------------------------------------------------------------------------------
# Ray casting: hand-built worlds
# ---------------------------------------------------------------------------------------------


def test_ray_wall_head_on_and_oblique() -> None:
    s = make_scene(segments=[[2.0, -10.0, 2.0, 10.0]])
    hits = one_ray(s, 0.0, 0.0, 0.0)
    assert hits.distance[0, 0, 0] == pytest.approx(2.0, abs=1e-12)
    assert hits.cos_incidence[0, 0, 0] == pytest.approx(1.0)
    assert hits.hit_robot[0, 0, 0] == -1
    ang = np.deg2rad(30.0)
    hits = one_ray(s, 0.0, 0.0, ang)
    assert hits.distance[0, 0, 0] == pytest.approx(2.0 / np.cos(ang), abs=1e-12)
    assert hits.cos_incidence[0, 0, 0] == pytest.approx(np.cos(ang), abs=1e-12)
    assert np.isinf(one_ray(s, 0.0, 0.0, np.pi).distance[0, 0, 0])  # wall behind
    assert np.isinf(one_ray(s, 0.0, 0.0, 1.5).distance[0, 0, 0])  # passes the segment's end (y > 10)


def test_ray_max_range_cutoff() -> None:
    s = make_scene(segments=[[2.0, -1.0, 2.0, 1.0]])
    hits = one_ray(s, 0.0, 0.0, 0.0, max_range=1.5)
    assert np.isinf(hits.distance[0, 0, 0]) and hits.cos_incidence[0, 0, 0] == 1.0 and hits.hit_robot[0, 0, 0] == -1
    assert one_ray(s, 0.0, 0.0, 0.0, max_range=2.0).distance[0, 0, 0] == pytest.approx(2.0)


def test_ray_circle_hit_tangent_miss_and_inside() -> None:
    s = make_scene(circles=[[3.0, 0.0, 0.5]])
    assert one_ray(s, 0.0, 0.0, 0.0).distance[0, 0, 0] == pytest.approx(2.5, abs=1e-12)
    half = np.arcsin(0.5 / 3.0)
    assert np.isfinite(one_ray(s, 0.0, 0.0, half - 1e-6).distance[0, 0, 0])
    assert np.isinf(one_ray(s, 0.0, 0.0, half + 1e-6).distance[0, 0, 0])
    inside = one_ray(s, 3.1, 0.1, 2.0)
    assert inside.distance[0, 0, 0] == 0.0 and inside.cos_incidence[0, 0, 0] == 1.0
    # incidence: ray offset by h from the centre line hits at angle asin(h / r) from the normal
    hits = one_ray(s, 0.0, 0.3, 0.0)
    assert hits.distance[0, 0, 0] == pytest.approx(3.0 - np.sqrt(0.25 - 0.09), abs=1e-12)
    assert hits.cos_incidence[0, 0, 0] == pytest.approx(np.sqrt(1 - (0.3 / 0.5) ** 2), abs=1e-12)


def _ellipse_hit_analytic(ox, oy, ang, cx, cy, a, b, phi) -> float:
    """Independent closed form: substitute the ray into the rotated implicit equation."""
    c, s = math.cos(phi), math.sin(phi)
    dx, dy = math.cos(ang), math.sin(ang)
    px, py = ox - cx, oy - cy
    # local coordinates along the ellipse axes: u = c x + s y, v = -s x + c y
    pu, pv = c * px + s * py, -s * px + c * py
    du, dv = c * dx + s * dy, -s * dx + c * dy
    qa = du * du / a**2 + dv * dv / b**2
    qb = 2 * (pu * du / a**2 + pv * dv / b**2)
    qc = pu * pu / a**2 + pv * pv / b**2 - 1
    disc = qb * qb - 4 * qa * qc
    return (-qb - math.sqrt(disc)) / (2 * qa) if disc >= 0 else math.inf


@pytest.mark.parametrize("phi", [0.0, np.pi / 2, 0.4, -1.1])
def test_ray_ellipse_matches_analytic(phi: float) -> None:
    cx, cy, a, b = 3.0, 0.2, 0.8, 0.3
    s = make_scene(ellipses=[[cx, cy, a, b, phi]])
    for ang in np.linspace(-0.2, 0.25, 10):
        expect = _ellipse_hit_analytic(0.0, 0.0, ang, cx, cy, a, b, phi)
        got = one_ray(s, 0.0, 0.0, ang).distance[0, 0, 0]
        if math.isinf(expect):
            assert np.isinf(got)
        else:
            assert got == pytest.approx(expect, abs=1e-10)
            hx, hy = got * math.cos(ang) - cx, got * math.sin(ang) - cy
            u, v = math.cos(phi) * hx + math.sin(phi) * hy, -math.sin(phi) * hx + math.cos(phi) * hy
            assert (u / a) ** 2 + (v / b) ** 2 == pytest.approx(1.0, abs=1e-9)
    if phi == 0.0:  # axis-aligned: tip of the major axis at x = cx - a on the centre line
        assert one_ray(s, 0.0, cy, 0.0).distance[0, 0, 0] == pytest.approx(cx - a, abs=1e-12)
    if phi == np.pi / 2:  # rotated by 90 degrees: the minor axis faces the ray
        assert one_ray(s, 0.0, cy, 0.0).distance[0, 0, 0] == pytest.approx(cx - b, abs=1e-12)


def test_ray_polygon_including_axis_parallel_edges() -> None:
    square = [[3.0, -0.5], [4.0, -0.5], [4.0, 0.5], [3.0, 0.5]]
    s = make_scene(polygons=[square])
    hits = one_ray(s, 0.0, 0.0, 0.0)  # parallel to two edges (exact zero denominators)
    assert hits.distance[0, 0, 0] == pytest.approx(3.0, abs=1e-12) and hits.cos_incidence[0, 0, 0] == 1.0
    assert one_ray(s, 0.0, 0.49, 0.0).distance[0, 0, 0] == pytest.approx(3.0, abs=1e-12)
    assert np.isinf(one_ray(s, 0.0, 0.51, 0.0).distance[0, 0, 0])
    assert one_ray(s, 3.5, 0.0, 1.0).distance[0, 0, 0] == 0.0  # starts inside
    assert one_ray(s, 3.5, 2.0, -np.pi / 2).distance[0, 0, 0] == pytest.approx(1.5, abs=1e-12)
    tri = [[2.0, -1.0], [3.0, 0.0], [2.0, 1.0], [2.0, 1.0]]  # padded triangle, apex pointing +x
    hits = one_ray(make_scene(polygons=[tri]), 5.0, 0.5, np.pi)
    assert hits.distance[0, 0, 0] == pytest.approx(2.5, abs=1e-12)
    assert hits.cos_incidence[0, 0, 0] == pytest.approx(np.cos(np.pi / 4), abs=1e-12)


def test_ray_robot_boxes_seen_but_never_own() -> None:
    boxes = np.array([[[0.0, 0.0, 0.0, 0.25, 0.2], [3.0, 0.0, np.pi / 2, 0.25, 0.2]]])
    origins = np.array([[[[0.0, 0.0], [0.2, 0.1]], [[3.0, 0.0], [0.0, 3.0]]]])  # rays start in their own box
    angles = np.array([[[0.0, np.pi], [np.pi, -np.pi / 2]]])
    hits = cast_rays(origins, angles, np.array([10.0, 10.0]), Scene.empty(1), boxes)
    # robot 0 -> robot 1 (rotated 90 deg: its half-width 0.2 faces robot 0)
    assert hits.distance[0, 0, 0] == pytest.approx(2.8, abs=1e-12) and hits.hit_robot[0, 0, 0] == 1
    assert np.isinf(hits.distance[0, 0, 1]) and hits.hit_robot[0, 0, 1] == -1  # own box is never hit
    assert hits.distance[0, 1, 0] == pytest.approx(2.75, abs=1e-12) and hits.hit_robot[0, 1, 0] == 0
    assert hits.distance[0, 1, 1] == pytest.approx(3.0 - 0.2, abs=1e-12) and hits.hit_robot[0, 1, 1] == 0
    through_own = cast_rays(np.array([[[[5.0, 5.0]], [[3.0, 3.0]]]]), np.array([[[0.0], [-np.pi / 2]]]),
                            np.array([10.0, 10.0]), Scene.empty(1), boxes)
    assert np.isinf(through_own.distance[0, 1, 0])  # robot 1's ray crosses robot 1's box only
    none = cast_rays(origins, angles, np.array([10.0, 10.0]), Scene.empty(1), boxes, include_robots=False)
    assert np.all(np.isinf(none.distance)) and np.all(none.hit_robot == -1)
    inside = cast_rays(np.array([[[[0.0, 0.0]], [[0.1, 0.0]]]]), np.zeros((1, 2, 1)), np.array([5.0, 5.0]),
                       Scene.empty(1), boxes)
    assert inside.distance[0, 1, 0] == 0.0 and inside.hit_robot[0, 1, 0] == 0  # robot 1's ray starts in box 0


def test_cast_rays_rejects_bad_shapes() -> None:
    with pytest.raises(ConfigError, match="origins"):
        cast_rays(np.zeros((1, 1, 2)), np.zeros((1, 1)), np.ones(1), Scene.empty(1), far_boxes(1))
    with pytest.raises(ConfigError, match="angles"):
        cast_rays(np.zeros((1, 1, 2, 2)), np.zeros((1, 1, 3)), np.ones(1), Scene.empty(1), far_boxes(1))
    with pytest.raises(ConfigError, match="boxes"):
        cast_rays(np.zeros((1, 1, 2, 2)), np.zeros((1, 1, 2)), np.ones(1), Scene.empty(1), far_boxes(2))
    with pytest.raises(ConfigError, match="precision"):
        cast_rays(np.zeros((1, 1, 2, 2)), np.zeros((1, 1, 2)), np.ones(1), Scene.empty(1), far_boxes(1),
                  precision="half")


# ---------------------------------------------------------------------------------------------
# Ray casting: vectorised == plain loop on random worlds
# ---------------------------------------------------------------------------------------------


def random_convex(rng: np.random.Generator, center, radius: float, count: int, pad_to: int) -> np.ndarray:
    angles = np.sort(rng.uniform(0, 2 * np.pi, count))
    pts = np.stack([center[0] + radius * np.cos(angles), center[1] + radius * np.sin(angles)], axis=-1)
    return np.concatenate([pts, np.repeat(pts[-1:], pad_to - count, axis=0)])


def random_world(rng: np.random.Generator, batch: int = 3, n: int = 3):
    """Random scenes (circles, ellipses, padded polygons, segments, arena walls) and robot poses."""
    scenes = []
    for _ in range(batch):
        circles = [[rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(0.1, 0.5)] for _ in range(3)]
        ellipses = [[rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(0.2, 0.8), rng.uniform(0.1, 0.4),
                     rng.uniform(-np.pi, np.pi)] for _ in range(2)]
        polys = [random_convex(rng, rng.uniform(-3, 3, 2), rng.uniform(0.2, 0.6), rng.integers(3, 7), 6)
                 for _ in range(2)]
        segs = [[*rng.uniform(-3, 3, 2), *rng.uniform(-3, 3, 2)] for _ in range(2)]
        scenes.append(make_scene(circles, ellipses, polys, segs).with_segments(arena_segments(-4, -4, 4, 4)))
    scene = Scene.stack(scenes)
    poses = np.concatenate([rng.uniform(-3.5, 3.5, (batch, n, 2)), rng.uniform(-np.pi, np.pi, (batch, n, 1))], -1)
    boxes = body_boxes(poses, np.full(n, 0.25), np.full(n, 0.2), np.full(n, -0.04))
    return scene, poses, boxes


def reference_rays(origins, angles, max_range, scene, boxes, include_robots=True):
    b, n, r = angles.shape
    out = np.empty((3, b, n, r))
    for i in range(b):
        for j in range(n):
            for k in range(r):
                out[:, i, j, k] = cast_ray_reference(origins[i, j, k, 0], origins[i, j, k, 1], angles[i, j, k],
                                                     max_range[j], scene, i, boxes, j, include_robots)
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cast_rays_equals_reference_loop(seed: int, kernel_threads: int) -> None:
    rng = np.random.default_rng(seed)
    scene, poses, boxes = random_world(rng)
    origins = poses[:, :, None, :2] + rng.normal(0, 0.1, (3, 3, 40, 2))
    # a few rays start inside solid shapes: a circle, an ellipse, a polygon and another robot
    origins[:, :, 0] = scene.circles[:, None, 0, :2]
    origins[:, :, 1] = scene.ellipses[:, None, 0, :2]
    origins[:, :, 2] = scene.polygons[:, None, 0, :3].mean(axis=-2)
    origins[:, :, 3] = boxes[:, [1, 2, 0], :2]
    angles = rng.uniform(-np.pi, np.pi, (3, 3, 40))
    max_range = np.array([3.0, 5.0, 8.0])
    ref = reference_rays(origins, angles, max_range, scene, boxes)
    hits = cast_rays(origins, angles, max_range, scene, boxes, precision="float64")
    finite = np.isfinite(ref[0])
    assert finite.sum() > 200 and (~finite).sum() > 5
    assert np.array_equal(np.isfinite(hits.distance), finite)
    np.testing.assert_allclose(hits.distance[finite], ref[0][finite], rtol=0, atol=1e-9)
    np.testing.assert_allclose(hits.cos_incidence, ref[1], rtol=0, atol=1e-7)
    assert np.array_equal(hits.hit_robot, ref[2].astype(int))
    assert np.any(hits.hit_robot >= 0) and np.any(hits.distance == 0.0)  # robots and inside-starts covered
    # float32 arithmetic: same hits within 0.1 mm
    h32 = cast_rays(origins, angles, max_range, scene, boxes, precision="float32")
    assert h32.distance.dtype == np.float64
    agree = np.isfinite(h32.distance) == finite
    assert agree.mean() > 0.99  # a ray grazing a shape or ending near max_range may flip
    both = finite & np.isfinite(h32.distance)
    np.testing.assert_allclose(h32.distance[both], ref[0][both], rtol=0, atol=1e-4)


def test_batch_rows_and_thread_count_do_not_change_results() -> None:
    """A batch of 64 worlds == each world cast alone (B = 1) == the same batch on 2 threads, bit for bit."""
    rng = np.random.default_rng(7)
    batch = 64
    scene, poses, boxes = random_world(rng, batch=batch)
    origins = poses[:, :, None, :2] + rng.normal(0, 0.1, (batch, 3, 16, 2))
    angles = rng.uniform(-np.pi, np.pi, (batch, 3, 16))
    max_range = np.full(3, 6.0)
    whole = cast_rays(origins, angles, max_range, scene, boxes)
    assert np.isfinite(whole.distance).mean() > 0.5 and np.any(whole.hit_robot >= 0)
    for i in (0, 17, 63):
        one = Scene(scene.circles[i:i + 1], scene.ellipses[i:i + 1], scene.polygons[i:i + 1],
                    scene.segments[i:i + 1])
        row = cast_rays(origins[i:i + 1], angles[i:i + 1], max_range, one, boxes[i:i + 1])
        np.testing.assert_array_equal(row.distance[0], whole.distance[i])
        np.testing.assert_array_equal(row.cos_incidence[0], whole.cos_incidence[i])
        np.testing.assert_array_equal(row.hit_robot[0], whole.hit_robot[i])
    G.set_num_threads(2)
    try:
        threaded = cast_rays(origins, angles, max_range, scene, boxes)
    finally:
        G.set_num_threads(None)
    np.testing.assert_array_equal(threaded.distance, whole.distance)
    np.testing.assert_array_equal(threaded.cos_incidence, whole.cos_incidence)
    np.testing.assert_array_equal(threaded.hit_robot, whole.hit_robot)
    with pytest.raises(ConfigError, match="num_threads"):
        G.set_num_threads(0)


def cone_cast(origins: np.ndarray, bore: np.ndarray, ray_rot: np.ndarray, max_range: np.ndarray | None,
              scene: Scene, boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rr rays per origin (complex interface) through the ray kernel, as a sonar cone casts them.

    origins (B, N, G) complex x + iy; bore (B, N, G) complex unit directions; ray_rot (Rr,) unit
    complex rotations (ray k of an origin points along ray_rot[k] * bore). Returns the nearest
    distance over the Rr rays (inf: no hit within max_range[n]; None: no limit), |cos incidence|
    of the winning ray and the robot it hit (-1: none), each (B, N, G).
    """
    def xy(z: np.ndarray) -> np.ndarray:
        z = np.ascontiguousarray(z, dtype=np.complex128)
        return z.view(np.float64).reshape(z.shape + (2,))

    b, n, g = bore.shape
    limit = np.full(n, np.inf) if max_range is None else np.ascontiguousarray(max_range, dtype=np.float64)
    dist, cos_inc = np.empty((b, n, g)), np.empty((b, n, g))
    robot = np.empty((b, n, g), dtype=np.int64)
    rays.cast_kernel(xy(origins), xy(bore), xy(ray_rot), limit, *scene._rays64, np.ascontiguousarray(boxes), True,
                     dist, cos_inc, robot)
    return dist, cos_inc, robot


@pytest.mark.parametrize("offsets_deg", [[-15.0, -7.5, 0.0, 7.5, 15.0], [0.0, 0.0, 0.0], [40.0, -170.0, 5.0, 95.0],
                                         [-89.0, 89.0]])
def test_shared_origin_rays_equal_nearest_single_ray(offsets_deg: list[float]) -> None:
    """The ray kernel with Rr rays per origin (sonar cones, with or without the wedge skip test) == the
    nearest of the Rr single-ray casts; its incidence and robot are those of the first ray at that distance."""
    rng = np.random.default_rng(11)
    scene, poses, boxes = random_world(rng, batch=4)
    g = 12
    xy = poses[:, :, None, :2] + rng.normal(0, 0.3, (4, 3, g, 2))
    xy[:, :, 0] = boxes[:, [1, 2, 0], :2]  # inside another robot
    heading = rng.uniform(-np.pi, np.pi, (4, 3, g))
    off = np.deg2rad(offsets_deg)
    max_range = np.array([2.0, 4.0, 30.0])
    dist, cos_inc, robot = cone_cast(xy[..., 0] + 1j * xy[..., 1], np.exp(1j * heading), np.exp(1j * off), max_range,
                                     scene, boxes)
    # single rays along the same directions rot * bore (NumPy's complex product may round differently)
    singles = [cone_cast(xy[..., 0] + 1j * xy[..., 1], np.exp(1j * heading) * np.exp(1j * o), np.ones(1), max_range,
                         scene, boxes) for o in off]
    d = np.stack([h[0] for h in singles])
    first = np.argmin(d, axis=0)  # the lowest ray index among the nearest
    pick = np.take_along_axis
    assert np.isfinite(dist).sum() > 50 and np.any(dist == 0.0) and np.any(robot >= 0)
    np.testing.assert_allclose(dist, d.min(axis=0), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(cos_inc, pick(np.stack([h[1] for h in singles]), first[None], 0)[0], atol=1e-9)
    np.testing.assert_array_equal(robot, pick(np.stack([h[2] for h in singles]), first[None], 0)[0])
    # and the single-ray interface agrees with cast_rays to rounding (directions from angles there)
    h0 = cast_rays(xy, heading + off[0], max_range, scene, boxes)
    both = np.isfinite(h0.distance) & np.isfinite(d[0])
    assert both.mean() > 0.3
    np.testing.assert_allclose(h0.distance[both], d[0][both], rtol=0, atol=1e-9)
    no_limit, _, _ = cone_cast(xy[..., 0] + 1j * xy[..., 1], np.exp(1j * heading), np.exp(1j * off), None, scene,
                               boxes)
    np.testing.assert_array_equal(no_limit[np.isfinite(dist)], dist[np.isfinite(dist)])


def test_ray_inside_several_solids_reports_the_first_type() -> None:
    """Ties at distance 0 go to the first shape type (circle before the other robot's box)."""
    boxes = np.array([[[0.0, 0.0, 0.0, 0.25, 0.2], [5.0, 0.0, 0.0, 0.25, 0.2]]])
    origins = np.array([[[[0.1, 0.0]], [[0.0, 0.0]]]])  # both start inside box 0 and inside the circle
    scene = make_scene(circles=[[0.05, 0.0, 0.2]])
    hits = cast_rays(origins, np.zeros((1, 2, 1)), np.array([10.0, 10.0]), scene, boxes)
    assert hits.distance[0, 1, 0] == 0.0 and hits.hit_robot[0, 1, 0] == -1 and hits.cos_incidence[0, 1, 0] == 1.0
    assert hits.distance[0, 0, 0] == 0.0 and hits.hit_robot[0, 0, 0] == -1  # its own box is never hit
    alone = cast_rays(origins, np.zeros((1, 2, 1)), np.array([10.0, 10.0]), Scene.empty(1), boxes)
    assert alone.distance[0, 1, 0] == 0.0 and alone.hit_robot[0, 1, 0] == 0
    assert alone.distance[0, 0, 0] == pytest.approx(4.65, abs=1e-12) and alone.hit_robot[0, 0, 0] == 1


# ---------------------------------------------------------------------------------------------
# Clearances
# ---------------------------------------------------------------------------------------------


def two_boxes(b1) -> np.ndarray:
    return np.array([[[0.0, 0.0, 0.0, 0.25, 0.2], b1]], dtype=float)


def test_box_box_distances_and_collisions() -> None:
    cl = clearances(two_boxes([0.8, 0.0, 0.0, 0.25, 0.2]), Scene.empty(1))
    assert cl.robots[0, 0, 1] == pytest.approx(0.3, abs=1e-12) and cl.robots[0, 1, 0] == cl.robots[0, 0, 1]
    assert np.isinf(cl.robots[0, 0, 0]) and not cl.robot_collision.any()
    # rotated 45 deg: its corner points at box 0's front face (x = 0.25)
    h = 0.2
    cl = clearances(two_boxes([0.25 + 0.1 + h * np.sqrt(2), 0.0, np.pi / 4, h, h]), Scene.empty(1))
    assert cl.robots[0, 0, 1] == pytest.approx(0.1, abs=1e-12)
    # corner to corner, diagonal offset
    cl = clearances(two_boxes([0.25 + 0.3 + 0.25, 0.2 + 0.4 + 0.2, 0.0, 0.25, 0.2]), Scene.empty(1))
    assert cl.robots[0, 0, 1] == pytest.approx(0.5, abs=1e-12)
    # a cross: overlapping with no corner of either inside the other (SAT needed)
    cross = np.array([[[0.0, 0.0, 0.0, 1.0, 0.1], [0.0, 0.0, np.pi / 2, 1.0, 0.1]]])
    cl = clearances(cross, Scene.empty(1))
    assert cl.robots[0, 0, 1] == 0.0 and cl.robot_collision[0, 0, 1] and cl.robot_collision[0, 1, 0]
    assert not cl.robot_collision[0, 0, 0]


def test_box_obstacle_known_distances() -> None:
    box = np.array([[[0.0, 0.0, 0.0, 0.25, 0.2]]])
    cases = [
        (make_scene(circles=[[1.0, 0.0, 0.25]]), 0.5),
        (make_scene(circles=[[0.25 + 0.3, 0.2 + 0.4, 0.1]]), 0.4),  # nearest to a corner
        (make_scene(segments=[[1.0, -3.0, 1.0, 3.0]]), 0.75),
        (make_scene(segments=[[0.5, 0.5, 2.0, 2.0]]), np.hypot(0.25, 0.3)),  # endpoint to corner
        (make_scene(segments=[[1.0, 1.0, 1.0, 1.0]]), np.hypot(0.75, 0.8)),  # zero-length segment
        (make_scene(polygons=[[[1.0, -1.0], [2.0, -1.0], [2.0, 1.0], [1.0, 1.0]]]), 0.75),
        (make_scene(polygons=[[[1.0, 0.0], [2.0, -1.0], [2.0, 1.0], [2.0, 1.0]]]), 0.75),  # vertex to face
        (make_scene(polygons=[[[0.5, 0.5], [1.0, 0.5], [0.5, 1.0]]]), np.hypot(0.25, 0.3)),  # vertex to corner
        (make_scene(ellipses=[[2.0, 0.0, 0.5, 0.3, 0.0]]), 1.25),  # face-closest
        (make_scene(ellipses=[[0.0, 1.0, 0.5, 0.3, np.pi / 2]]), 1.0 - 0.5 - 0.2),  # rotated, face-closest
    ]
    for scene, expect in cases:
        cl = clearances(box, scene)
        assert cl.obstacle[0, 0] == pytest.approx(expect, abs=1e-9), scene
        assert not cl.obstacle_collision[0, 0]


def test_box_obstacle_overlaps_are_collisions() -> None:
    box = np.array([[[0.0, 0.0, 0.0, 0.25, 0.2]]])
    scenes = [
        make_scene(circles=[[0.3, 0.0, 0.1]]),
        make_scene(segments=[[0.0, -3.0, 0.0, 3.0]]),  # crosses the box, no endpoint inside
        make_scene(segments=[[0.1, 0.0, 0.1, 0.05]]),  # entirely inside
        make_scene(polygons=[[[-0.05, -3.0], [0.05, -3.0], [0.05, 3.0], [-0.05, 3.0]]]),  # thin bar across
        make_scene(ellipses=[[0.0, 0.0, 3.0, 0.05, 0.0]]),  # thin ellipse through the box, corners outside
        make_scene(ellipses=[[0.0, 0.0, 0.05, 0.05, 0.0]]),  # ellipse inside the box
        make_scene(ellipses=[[0.0, 0.0, 3.0, 3.0, 0.0]]),  # box inside the ellipse
        make_scene(ellipses=[[0.9, 0.0, 0.7, 0.3, 0.3]]),  # overlaps the front face
    ]
    for scene in scenes:
        cl = clearances(box, scene)
        assert cl.obstacle[0, 0] == 0.0 and cl.obstacle_collision[0, 0], scene
    cl = clearances(box, Scene.empty(1))
    assert np.isinf(cl.obstacle[0, 0]) and not cl.obstacle_collision[0, 0]


@pytest.mark.parametrize(("a", "b", "iterations"), [(1.0, 0.1, 7), (0.3, 0.9, 7), (0.5, 0.5, 7), (2.0, 0.02, 12)])
def test_point_ellipse_distance_matches_bounded_minimisation(a: float, b: float, iterations: int) -> None:
    rng = np.random.default_rng(3)
    ang = rng.uniform(0, 2 * np.pi, 60)
    rad = np.exp(rng.uniform(np.log(1.0001), np.log(30.0), 60))  # near the surface up to far away
    px, py = rad * a * np.cos(ang), rad * b * np.sin(ang)
    got = point_ellipse_distance(px, py, a, b, iterations)
    grid = np.linspace(0, 2 * np.pi, 4001)
    for i in range(60):

        def f(t: float, x: float = px[i], y: float = py[i]) -> float:
            return math.hypot(x - a * math.cos(t), y - b * math.sin(t))

        t0 = grid[np.argmin(np.hypot(px[i] - a * np.cos(grid), py[i] - b * np.sin(grid)))]
        res = minimize_scalar(f, bounds=(t0 - 0.002, t0 + 0.002), method="bounded", options={"xatol": 1e-13})
        assert got[i] == pytest.approx(res.fun, abs=1e-9)


def _polygon_distance_reference(pa: np.ndarray, pb: np.ndarray) -> float:
    """Distance between convex CCW point sets/polygons by brute force: 0 if a separating-axis test over
    every edge of both finds no separation, else the min over all vertex-edge pairs."""

    def separated(p: np.ndarray, q: np.ndarray) -> bool:
        e = np.roll(p, -1, axis=0) - p
        nrm = np.stack([e[:, 1], -e[:, 0]], axis=-1)  # outward for CCW
        side = np.einsum("kd,kjd->kj", nrm, q[None, :, :] - p[:, None, :])
        real = np.any(e != 0, axis=-1)
        return bool(np.any(real & np.all(side > 0, axis=1)))

    if not (separated(pa, pb) or separated(pb, pa)):
        return 0.0

    def vertex_edge(p: np.ndarray, q: np.ndarray) -> float:
        a = q
        e = np.roll(q, -1, axis=0) - q
        r = p[:, None, :] - a[None, :, :]
        ee = np.maximum(np.sum(e * e, axis=-1), 1e-300)
        s = np.clip(np.sum(r * e[None], axis=-1) / ee, 0.0, 1.0)
        return float(np.min(np.linalg.norm(r - s[..., None] * e[None], axis=-1)))

    return min(vertex_edge(pa, pb), vertex_edge(pb, pa))


def test_clearances_equal_reference_on_random_worlds() -> None:
    rng = np.random.default_rng(11)
    scene, poses, boxes = random_world(rng, batch=3, n=4)
    cl = clearances(boxes, scene)
    corners = box_corners(boxes)
    t = np.linspace(0, 2 * np.pi, 6000, endpoint=False)
    for w in range(3):
        for i in range(4):
            ref = math.inf
            for cx, cy, r in scene.circles[w]:
                ref = min(ref, max(_polygon_distance_reference(corners[w, i], np.array([[cx, cy]])) - r, 0.0))
            for cx, cy, a, b, ph in scene.ellipses[w]:  # fine polygon, circumscribed by 1/cos(pi/6000)
                k = 1 / np.cos(np.pi / 6000)
                ex, ey = k * a * np.cos(t), k * b * np.sin(t)
                poly = np.stack([cx + np.cos(ph) * ex - np.sin(ph) * ey, cy + np.sin(ph) * ex + np.cos(ph) * ey], -1)
                ref = min(ref, _polygon_distance_reference(corners[w, i], poly))
            for poly in scene.polygons[w]:
                ref = min(ref, _polygon_distance_reference(corners[w, i], poly))
            for x0, y0, x1, y1 in scene.segments[w]:
                ref = min(ref, _polygon_distance_reference(corners[w, i], np.array([[x0, y0], [x1, y1]])))
            # the circumscribed 6000-gon reference is low by at most 1.4e-7 * max(a, b)
            assert cl.obstacle[w, i] == pytest.approx(ref, abs=1e-6)
            assert cl.obstacle_collision[w, i] == (ref == 0.0)
            for j in range(4):
                if i == j:
                    continue
                ref_rr = _polygon_distance_reference(corners[w, i], corners[w, j])
                assert cl.robots[w, i, j] == pytest.approx(ref_rr, abs=1e-12)
                assert cl.robot_collision[w, i, j] == (ref_rr == 0.0)
    assert np.array_equal(cl.robots, cl.robots.transpose(0, 2, 1))
    assert np.array_equal(cl.robot_collision, cl.robot_collision.transpose(0, 2, 1))
    assert cl.obstacle_collision.any() or (cl.obstacle > 0).all()


def test_points_clearance_known_values() -> None:
    s = make_scene(circles=[[0.0, 0.0, 1.0]], ellipses=[[10.0, 0.0, 2.0, 1.0, np.pi / 2]],
                   polygons=[[[20.0, -1.0], [22.0, -1.0], [22.0, 1.0], [20.0, 1.0]]], segments=[[30.0, -1, 30.0, 1]])
    pts = np.array([[[0.0, 3.0], [0.0, 0.5], [12.0, 0.0], [10.0, -3.0], [21.0, 3.0], [21.5, 0.0], [33.0, 5.0]]])
    got = points_clearance(pts, 0.1, s)
    expect = [2.0 - 0.1, -0.5 - 0.1, 2.0 - 1.0 - 0.1, 1.0 - 0.1, 2.0 - 0.1, -0.5 - 0.1, 5.0 - 0.1]
    assert got[0] == pytest.approx(expect, abs=1e-9)
    inside_ellipse = points_clearance(np.array([[[10.0, 0.5]]]), 0.0, s)
    assert inside_ellipse[0, 0] < 0.0
    assert np.isinf(points_clearance(np.zeros((1, 2, 2)), 0.2, Scene.empty(1))).all()
    with pytest.raises(ConfigError, match="radius"):
        points_clearance(pts, -1.0, s)
    with pytest.raises(ConfigError, match="points"):
        points_clearance(np.zeros((1, 2)), 0.0, s)


def _world(scene: Scene, w: int) -> Scene:
    return Scene(scene.circles[w:w + 1], scene.ellipses[w:w + 1], scene.polygons[w:w + 1], scene.segments[w:w + 1])


@pytest.mark.parametrize("seed", [3, 4])
def test_one_world_equals_its_row_of_a_large_batch(seed: int) -> None:
    # the kernel's per-world work does not depend on the batch it runs in (B = 1 == row of B = 60)
    rng = np.random.default_rng(seed)
    scene, _, boxes = random_world(rng, batch=60, n=4)
    cl = clearances(boxes, scene)
    for w in range(0, 60, 7):
        one = clearances(boxes[w:w + 1], _world(scene, w))
        np.testing.assert_array_equal(one.obstacle[0], cl.obstacle[w])
        np.testing.assert_array_equal(one.obstacle_collision[0], cl.obstacle_collision[w])
        np.testing.assert_array_equal(one.robots[0], cl.robots[w])
        np.testing.assert_array_equal(one.robot_collision[0], cl.robot_collision[w])
    assert cl.obstacle_collision.any() and not cl.obstacle_collision.all()
    assert cl.robot_collision.any() and (cl.robots[np.isfinite(cl.robots)] > 0.5).any()


def test_clearances_equal_for_one_and_two_threads() -> None:
    from formation_env import kernels

    rng = np.random.default_rng(5)
    scene, _, boxes = random_world(rng, batch=131, n=3)
    serial = clearances(boxes, scene)
    kernels.set_num_threads(2)
    try:
        threaded = clearances(boxes, scene)
    finally:
        kernels.set_num_threads(None)
    for name in ("obstacle", "robots", "obstacle_collision", "robot_collision"):
        np.testing.assert_array_equal(getattr(threaded, name), getattr(serial, name))
    assert serial.obstacle_collision.any() and serial.robot_collision.any()


def test_box_box_distances_equal_brute_force_and_touching_is_zero() -> None:
    rng = np.random.default_rng(6)
    b = 400
    boxes = np.concatenate([rng.uniform(-1, 1, (b, 2, 2)), rng.uniform(-4, 4, (b, 2, 1)),
                            rng.uniform(0.05, 0.4, (b, 2, 2))], -1)
    # touching pairs: box 1 placed flush against box 0's front face (same heading)
    boxes[:50, 1] = boxes[:50, 0]
    boxes[:50, 1, 0] += np.cos(boxes[:50, 0, 2]) * 2 * boxes[:50, 0, 3]
    boxes[:50, 1, 1] += np.sin(boxes[:50, 0, 2]) * 2 * boxes[:50, 0, 3]
    cl = clearances(boxes, Scene.empty(b))
    d = cl.robots[:, 0, 1]
    assert np.all(d[:50] < 1e-12)  # touching: distance 0 (rounding may call it overlap or not)
    corners = box_corners(boxes)
    for k in range(50, b):
        ref = _polygon_distance_reference(corners[k, 0], corners[k, 1])
        assert d[k] == pytest.approx(ref, abs=1e-12)
        assert cl.robot_collision[k, 0, 1] == (ref == 0.0)
    assert 0.05 < cl.robot_collision[:, 0, 1].mean() < 0.95
    np.testing.assert_array_equal(cl.robots, cl.robots.transpose(0, 2, 1))
