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


@pytest.mark.parametrize("kernel", ["small", "large"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cast_rays_equals_reference_loop(seed: int, kernel: str, monkeypatch: pytest.MonkeyPatch) -> None:
    if kernel == "large":  # the chunked large-batch kernel, used from ~3e4 ray-shape pairs on
        monkeypatch.setattr(G, "_SOA_MIN_PAIRS", 0)
        monkeypatch.setattr(G, "_SOA_CHUNK_ELEMENTS", 2000)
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


def test_chunked_and_threaded_path_equals_single_pass(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(7)
    scene, poses, boxes = random_world(rng, batch=6)
    origins = poses[:, :, None, :2] + rng.normal(0, 0.1, (3 * 2, 3, 16, 2))
    angles = rng.uniform(-np.pi, np.pi, (6, 3, 16))
    max_range = np.full(3, 6.0)
    small = cast_rays(origins, angles, max_range, scene, boxes, precision="float64")
    monkeypatch.setattr(G, "_SOA_MIN_PAIRS", 0)  # large-batch kernel in one chunk ...
    single = cast_rays(origins, angles, max_range, scene, boxes, precision="float64")
    np.testing.assert_allclose(single.distance, small.distance, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(single.hit_robot, small.hit_robot)
    monkeypatch.setattr(G, "_SOA_CHUNK_ELEMENTS", 1)  # ... and with one world per chunk
    for threads in (1, 2):
        G.set_num_threads(threads)
        try:
            chunked = cast_rays(origins, angles, max_range, scene, boxes, precision="float64")
        finally:
            G.set_num_threads(None)
        np.testing.assert_array_equal(chunked.distance, single.distance)
        np.testing.assert_array_equal(chunked.cos_incidence, single.cos_incidence)
        np.testing.assert_array_equal(chunked.hit_robot, single.hit_robot)
    with pytest.raises(ConfigError, match="num_threads"):
        G.set_num_threads(0)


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


@pytest.mark.parametrize("corner_method", ["polygon", "newton", "broad"])
def test_clearances_equal_reference_on_random_worlds(corner_method: str, monkeypatch: pytest.MonkeyPatch) -> None:
    if corner_method != "polygon":  # the large-batch method for box-corner-to-ellipse distances
        monkeypatch.setattr(G, "_ELLIPSE_POLYGON_MAX_CORNERS", 0)
    if corner_method == "broad":  # the large-batch broad phase and vertex box-box distances
        monkeypatch.setattr(G, "_BROAD_MIN_BOXES", 0)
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
            if corner_method != "polygon":
                assert cl.obstacle[w, i] == pytest.approx(ref, abs=1e-6)
            else:  # circumscribed 128-gon: never above the truth, low by at most 3.0e-4 * max(a, b)
                tol = 3.0e-4 * scene.ellipses[w, :, 2:4].max()
                assert ref - tol - 1e-9 <= cl.obstacle[w, i] <= ref + 1e-6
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


def _clearances_full_path(boxes: np.ndarray, scene: Scene, monkeypatch: pytest.MonkeyPatch):
    """clearances() without the broad phase (every pair exact, SAT box-box), in one chunk."""
    with monkeypatch.context() as m:
        m.setattr(G, "_BROAD_MIN_BOXES", 10**9)
        m.setattr(G, "_CLEARANCE_CHUNK", 1 << 40)
        return clearances(boxes, scene)


@pytest.mark.parametrize("seed", [3, 4])
def test_broad_phase_equals_full_path_on_large_batch(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    # 60 worlds x 4 robots: the broad phase (gathered exact distances) and the vertex box-box route run
    monkeypatch.setattr(G, "_ELLIPSE_POLYGON_MAX_CORNERS", 0)  # the same (Newton) corners on both sides
    rng = np.random.default_rng(seed)
    scene, _, boxes = random_world(rng, batch=60, n=4)
    cl = clearances(boxes, scene)
    ref = _clearances_full_path(boxes, scene, monkeypatch)
    np.testing.assert_array_equal(cl.obstacle, ref.obstacle)  # the same formulas on the kept pairs
    np.testing.assert_array_equal(cl.obstacle_collision, ref.obstacle_collision)
    np.testing.assert_allclose(cl.robots, ref.robots, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(cl.robot_collision, ref.robot_collision)
    assert cl.obstacle_collision.any() and not cl.obstacle_collision.all()
    assert cl.robot_collision.any() and (cl.robots[np.isfinite(cl.robots)] > 0.5).any()


def test_grouped_clearance_chunks_equal_one_chunk(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(5)
    scene, _, boxes = random_world(rng, batch=131, n=3)
    monkeypatch.setattr(G, "_ELLIPSE_POLYGON_MAX_CORNERS", 0)
    ref = _clearances_full_path(boxes, scene, monkeypatch)
    per_world = 20 * 3 + 3 * (4 * scene.segments.shape[1] + (2 + 5 * scene.polygons.shape[2]) * scene.polygons.shape[1]
                              + 40 * scene.ellipses.shape[1] + 2 * scene.circles.shape[1])
    monkeypatch.setattr(G, "_CLEARANCE_CHUNK", 30 * per_world)  # chunks of 30 worlds (90 boxes), tail of 11
    monkeypatch.setattr(G, "_BROAD_GROUP_BOXES", 200)  # groups of 2 chunks
    cl = clearances(boxes, scene)
    np.testing.assert_array_equal(cl.obstacle, ref.obstacle)
    np.testing.assert_allclose(cl.robots, ref.robots, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(cl.robot_collision, ref.robot_collision)


def test_vertex_box_box_gap_equals_separating_axis_route() -> None:
    rng = np.random.default_rng(6)
    b = 4000
    boxes = np.concatenate([rng.uniform(-1, 1, (b, 2, 2)), rng.uniform(-4, 4, (b, 2, 1)),
                            rng.uniform(0.05, 0.4, (b, 2, 2))], -1)
    # touching pairs: box 1 placed flush against box 0's front face (same heading)
    boxes[:50, 1] = boxes[:50, 0]
    boxes[:50, 1, 0] += np.cos(boxes[:50, 0, 2]) * 2 * boxes[:50, 0, 3]
    boxes[:50, 1, 1] += np.sin(boxes[:50, 0, 2]) * 2 * boxes[:50, 0, 3]
    c, rot, hl, hw, k = G._box_frame(boxes)
    args = (c[:, :1], rot[:, :1], hl[:, :1], hw[:, :1], k[:, :, :1], c[:, 1:], rot[:, 1:], hl[:, 1:], hw[:, 1:],
            k[:, :, 1:])
    d0, o0 = G._box_box_gap(*args)
    d1, o1 = G._box_box_gap_vertex(*args)
    np.testing.assert_allclose(d1, d0, rtol=0, atol=1e-12)
    assert np.array_equal(o1[50:], o0[50:]) and 0.05 < o0.mean() < 0.95
    assert np.all(d1[:50] < 1e-12)  # touching: distance 0 (either route may call it overlap)
