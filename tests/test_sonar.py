"""Tests of formation_env.sonar: cone geometry, noise, dropout, firing schedule, reference equality."""

from __future__ import annotations

import math

import numpy as np
import pytest

from formation_env import geometry
from formation_env.errors import ConfigError
from formation_env.geometry import Scene, arena_segments, body_boxes
from formation_env.sonar import (
    SonarParams,
    _fires_reference,
    fired_mask,
    ray_offsets,
    sense,
    sense_reference_loop,
)

P1_ANGLES = np.deg2rad([90, 30, 15, 0, -15, -30, -90])
P2_ANGLES = np.deg2rad([90, 50, 30, 10, -10, -30, -50, -90])
P1_XY = np.array([[100, 100], [120, 80], [130, 40], [130, 0], [130, -40], [120, -80], [100, -100]]) / 1000
P2_XY = np.array([[69, 136], [114, 119], [148, 78], [166, 27], [166, -27], [148, -78], [114, -119],
                  [69, -136]]) / 1000
HALF_LENGTH, HALF_WIDTH, OFFSET = 0.25, 0.2, -0.04


def scene_of(circles=(), ellipses=(), polygons=(), segments=(), batch: int = 1) -> Scene:
    c = np.array(circles, dtype=float).reshape(1, -1, 3)
    e = np.array(ellipses, dtype=float).reshape(1, -1, 5)
    p = np.array(polygons, dtype=float).reshape(1, len(polygons), -1, 2) if polygons else np.zeros((1, 0, 3, 2))
    s = np.array(segments, dtype=float).reshape(1, -1, 4)
    return Scene(np.tile(c, (batch, 1, 1)), np.tile(e, (batch, 1, 1)), np.tile(p, (batch, 1, 1, 1)),
                 np.tile(s, (batch, 1, 1)))


def single(angle: float = 0.0, xy=(0.0, 0.0), **kw) -> SonarParams:
    """One robot with one transducer."""
    base = {"range_min": 0.1, "range_max": 5.0, "noise_model": "none"}
    base.update(kw)
    return SonarParams(np.array([[xy]], float), np.array([[angle]]), np.ones((1, 1), bool), **base)


def pioneer_mix(n: int = 3, **kw) -> SonarParams:
    """Robot 0 is a Pioneer-1 (7 sonars, padded to 8), the others Pioneer-2s."""
    xy = np.zeros((n, 8, 2))
    ang = np.zeros((n, 8))
    valid = np.ones((n, 8), bool)
    xy[0, :7], ang[0, :7], valid[0, 7] = P1_XY, P1_ANGLES, False
    xy[1:], ang[1:] = P2_XY, P2_ANGLES
    base = {"range_min": np.full(n, 0.1), "range_max": np.array([3.5] + [5.0] * (n - 1))}
    base.update(kw)
    return SonarParams(xy, ang, valid, **base)


def boxes_for(poses: np.ndarray) -> np.ndarray:
    n = poses.shape[1]
    return body_boxes(poses, np.full(n, HALF_LENGTH), np.full(n, HALF_WIDTH), np.full(n, OFFSET))


def run(params: SonarParams, poses, scene: Scene, seed: int = 0, step: int = 0, previous=None, dt: float = 0.1):
    poses = np.asarray(poses, float)
    steps = np.full(poses.shape[0], step, dtype=np.int64)
    return sense(params, poses, boxes_for(poses), scene, steps, dt, np.random.default_rng(seed), previous)


# ---------------------------------------------------------------------------------------------
# Validation
# ---------------------------------------------------------------------------------------------

GOOD = {"mount_xy": np.zeros((2, 3, 2)), "mount_angle": np.zeros((2, 3)), "valid": np.ones((2, 3), bool),
        "range_min": 0.1, "range_max": 5.0}


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"mount_xy": np.zeros((2, 3))}, r"mount_xy.*shape \(N, S, 2\)"),
        ({"mount_xy": np.full((2, 3, 2), np.nan)}, "mount_xy.*finite"),
        ({"mount_angle": np.zeros((2, 4))}, r"mount_angle.*shape \(2, 3\)"),
        ({"valid": np.ones((3, 2), bool)}, r"valid.*shape \(2, 3\)"),
        ({"valid": np.full((2, 3), 2)}, "valid.*boolean"),
        ({"range_min": -0.1}, "range_min.*>= 0"),
        ({"range_max": 0.05}, "range_max.*> range_min"),
        ({"range_max": np.ones(3)}, "range_max.*shape"),
        ({"cone_width": np.pi}, "cone_width.*< 3.14"),
        ({"cone_width": -0.1}, "cone_width.*>= 0"),
        ({"n_rays": 0}, r"n_rays.*\[1, 64\]"),
        ({"n_rays": 2.5}, "n_rays.*integer"),
        ({"noise_model": "gauss"}, "noise_model.*one of"),
        ({"sigma_min": -1.0}, "sigma_min.*>= 0"),
        ({"sigma_rel": float("inf")}, "sigma_rel.*finite"),
        ({"cubic_coeff": -0.1}, "cubic_coeff.*>= 0"),
        ({"dropout_probability": 1.5}, "dropout_probability.*<= 1"),
        ({"dropout_critical_angle": 2.0}, "dropout_critical_angle.*<= 1.57"),
        ({"firing_mode": "random"}, "firing_mode.*one of"),
        ({"fire_interval": 0.0}, "fire_interval.*> 0"),
        ({"precision": "half"}, "precision.*one of"),
    ],
)
def test_params_validation(change: dict, match: str) -> None:
    kw = dict(GOOD)
    kw.update(change)
    with pytest.raises(ConfigError, match=match):
        SonarParams(**kw)


def test_params_broadcast_and_read_only() -> None:
    p = SonarParams(**GOOD)
    assert p.range_min.shape == (2,) and p.range_max.tolist() == [5.0, 5.0]
    assert p.n_robots == 2 and p.n_sensors == 3
    with pytest.raises(ValueError, match="read-only"):
        p.mount_xy[0, 0, 0] = 1.0


def test_sense_input_validation() -> None:
    p = single()
    scene = Scene.empty(1)
    poses = np.zeros((1, 1, 3))
    rng = np.random.default_rng(0)
    with pytest.raises(ConfigError, match="poses"):
        sense(p, np.zeros((1, 2, 3)), boxes_for(np.zeros((1, 2, 3))), scene, np.zeros(1, int), 0.1, rng, None)
    with pytest.raises(ConfigError, match="previous"):
        sense(p, poses, boxes_for(poses), scene, np.zeros(1, int), 0.1, rng, np.zeros((1, 1, 2)))
    with pytest.raises(ConfigError, match="dt"):
        sense(p, poses, boxes_for(poses), scene, np.zeros(1, int), 0.0, rng, None)
    with pytest.raises(ConfigError, match="step_index"):
        sense(p, poses, boxes_for(poses), scene, np.array([-1]), 0.1, rng, None)
    with pytest.raises(ConfigError, match="step_index"):
        sense(p, poses, boxes_for(poses), scene, np.zeros(2, int), 0.1, rng, None)
    with pytest.raises(ConfigError, match="scene.batch"):
        sense(p, poses, boxes_for(poses), Scene.empty(2), np.zeros(1, int), 0.1, rng, None)


def test_ray_offsets() -> None:
    assert ray_offsets(single(n_rays=5)) == pytest.approx(np.deg2rad([-15, -7.5, 0, 7.5, 15]))
    assert ray_offsets(single(n_rays=1)) == pytest.approx([0.0])
    assert ray_offsets(single(n_rays=3, cone_width=np.deg2rad(20))) == pytest.approx(np.deg2rad([-10, 0, 10]))


# ---------------------------------------------------------------------------------------------
# Hand-built worlds (noise off)
# ---------------------------------------------------------------------------------------------


def test_wall_ahead_reads_distance_minus_mount_offset() -> None:
    wall = scene_of(segments=[[2.0, -10.0, 2.0, 10.0]])
    for xy in [(0.0, 0.0), (0.166, 0.027), (0.13, -0.04)]:
        r = run(single(xy=xy), [[[0.0, 0.0, 0.0]]], wall)
        assert r.ranges[0, 0, 0] == pytest.approx(2.0 - xy[0], abs=1e-12)
        assert r.true_ranges[0, 0, 0] == pytest.approx(2.0 - xy[0], abs=1e-12)
        assert r.fired[0, 0, 0]
    # robot pose and heading are applied: at (0.5, 1) heading 30 deg, the transducer at 10 deg sees the wall
    # along 40 deg from its mount point
    p = single(angle=np.deg2rad(10), xy=(0.166, 0.027), n_rays=1)
    th = np.deg2rad(30)
    mx = 0.5 + 0.166 * np.cos(th) - 0.027 * np.sin(th)
    r = run(p, [[[0.5, 1.0, th]]], wall)
    assert r.ranges[0, 0, 0] == pytest.approx((2.0 - mx) / np.cos(np.deg2rad(40)), abs=1e-12)


def test_cone_edges_decide_visibility() -> None:
    radius, dist = 0.05, 2.0
    alpha = math.asin(radius / dist)  # angular half-size of the target
    edge = np.deg2rad(15.0)
    for delta, seen in [(+0.5, False), (-0.5, True)]:
        bearing = edge + alpha + np.deg2rad(delta)
        target = scene_of(circles=[[dist * np.cos(bearing), dist * np.sin(bearing), radius]])
        r = run(single(n_rays=5), [[[0.0, 0.0, 0.0]]], target)
        if seen:
            assert r.ranges[0, 0, 0] < 5.0
            # seen by the edge ray only: distance along the 15 deg ray to the circle
            c = np.array([np.cos(bearing), np.sin(bearing)]) * dist
            dvec = np.array([np.cos(edge), np.sin(edge)])
            bproj = c @ dvec
            expect = bproj - math.sqrt(bproj**2 - (c @ c - radius**2))
            assert r.ranges[0, 0, 0] == pytest.approx(expect, abs=1e-12)
        else:
            assert r.ranges[0, 0, 0] == 5.0
        # symmetric on the other side of the cone
        mirrored = scene_of(circles=[[dist * np.cos(bearing), -dist * np.sin(bearing), radius]])
        assert (run(single(n_rays=5), [[[0.0, 0.0, 0.0]]], mirrored).ranges[0, 0, 0] < 5.0) == seen


def test_other_robot_seen_at_right_distance_and_self_never() -> None:
    p = SonarParams(np.array([[[0.166, 0.0]], [[0.166, 0.0]]]), np.zeros((2, 1)), np.ones((2, 1), bool), 0.1, 5.0,
                    noise_model="none")
    poses = [[[0.0, 0.0, 0.0], [2.0, 0.0, np.pi]]]  # facing each other
    r = run(p, poses, Scene.empty(1))
    # robot 1's box centre is OFFSET ahead of it (towards -x), its near face HALF_LENGTH closer
    near_face = 2.0 + OFFSET * np.cos(np.pi) - HALF_LENGTH
    assert r.ranges[0, 0, 0] == pytest.approx(near_face - 0.166, abs=1e-12)
    assert r.ranges[0, 1, 0] == pytest.approx(near_face - 0.166, abs=1e-12)  # symmetric


def test_robot_alone_in_empty_arena_reads_range_max() -> None:
    arena = Scene.empty(1).with_segments(arena_segments(-20.0, -20.0, 20.0, 20.0))
    p = pioneer_mix(1, noise_model="proportional")
    # mount points on / inside the own body: the body must stay invisible to its own rays
    r = run(p, [[[0.3, -0.2, 0.7]]], arena, seed=5)
    assert np.all(r.ranges == 3.5) and np.all(r.true_ranges == 3.5)
    assert r.fired[0, 0].tolist() == [True] * 7 + [False]
    # the same with a second robot out of range: bodies are in the ray test, the own one stays invisible
    two = pioneer_mix(2, noise_model="proportional")
    r = run(two, [[[0.3, -0.2, 0.7], [0.0, 10.0, np.pi / 2]]], arena, seed=5)
    assert np.all(r.ranges[0, 0] == 3.5) and np.all(r.ranges[0, 1] == 5.0)


def test_below_range_min_reports_range_min() -> None:
    wall = scene_of(segments=[[0.2, -1.0, 0.2, 1.0]])
    r = run(single(xy=(0.15, 0.0), range_min=0.1), [[[0.0, 0.0, 0.0]]], wall)
    assert r.ranges[0, 0, 0] == 0.1 and r.true_ranges[0, 0, 0] == 0.1
    inside = scene_of(circles=[[0.15, 0.0, 0.3]])  # the transducer itself is inside an obstacle
    assert run(single(xy=(0.15, 0.0)), [[[0.0, 0.0, 0.0]]], inside).ranges[0, 0, 0] == 0.1


@pytest.mark.parametrize("phi", [0.0, 0.4, np.pi / 2])
def test_ellipse_reading_matches_analytic(phi: float) -> None:
    cx, cy, a, b = 3.0, 0.2, 0.8, 0.3
    scene = scene_of(ellipses=[[cx, cy, a, b, phi]])
    r = run(single(n_rays=1), [[[0.0, 0.0, 0.0]]], scene)
    # along the x axis from the origin: solve ((c(x-cx) - s cy)/a)^2 + ((-s(x-cx) - c cy)/b)^2 = 1 ... in u = x - cx
    c, s = math.cos(phi), math.sin(phi)
    # u' = c*u + s*(-cy), v' = -s*u + c*(-cy)
    qa = c * c / a**2 + s * s / b**2
    qb = 2 * (c * (-s * cy) / a**2 + (-s) * (-c * cy) / b**2)
    qc = (s * cy) ** 2 / a**2 + (c * cy) ** 2 / b**2 - 1
    u = (-qb - math.sqrt(qb * qb - 4 * qa * qc)) / (2 * qa)
    assert r.ranges[0, 0, 0] == pytest.approx(cx + u, abs=1e-12)


# ---------------------------------------------------------------------------------------------
# Vectorised == reference loop
# ---------------------------------------------------------------------------------------------


def random_setup(seed: int, batch: int = 3, n: int = 3):
    rng = np.random.default_rng(seed)
    scenes = []
    for _ in range(batch):
        circles = [[*rng.uniform(-2.5, 2.5, 2), rng.uniform(0.1, 0.4)] for _ in range(3)]
        ellipses = [[*rng.uniform(-2.5, 2.5, 2), rng.uniform(0.2, 0.7), rng.uniform(0.1, 0.4),
                     rng.uniform(-np.pi, np.pi)] for _ in range(2)]
        ang = np.sort(rng.uniform(0, 2 * np.pi, 5))
        cen = rng.uniform(-2.5, 2.5, 2)
        poly = np.stack([cen[0] + 0.4 * np.cos(ang), cen[1] + 0.4 * np.sin(ang)], -1)
        poly = np.concatenate([poly, poly[-1:]])  # padded
        segs = [[*rng.uniform(-2.5, 2.5, 2), *rng.uniform(-2.5, 2.5, 2)]]
        scenes.append(scene_of(circles, ellipses, [poly], segs).with_segments(arena_segments(-3, -3, 3, 3)))
    scene = Scene.stack(scenes)
    poses = np.concatenate([rng.uniform(-2.0, 2.0, (batch, n, 2)), rng.uniform(-np.pi, np.pi, (batch, n, 1))], -1)
    poses[:, 1, :2] = poses[:, 0, :2] + rng.uniform(0.5, 0.9, (batch, 2)) * rng.choice([-1, 1], (batch, 2))
    return scene, poses


@pytest.mark.parametrize(
    "kw",
    [
        {"noise_model": "none"},
        {"noise_model": "proportional", "dropout_probability": 0.5},
        {"noise_model": "cubic", "firing_mode": "sequential", "dropout_probability": 0.3, "n_rays": 3},
    ],
)
def test_sense_equals_reference_loop(kw: dict, kernel_threads: int) -> None:
    params = pioneer_mix(**kw)
    for seed in range(3):
        scene, poses = random_setup(seed)
        boxes = boxes_for(poses)
        steps = np.array([0, 3, 7])
        previous = np.random.default_rng(seed + 100).uniform(0.1, 3.5, (3, 3, 8))
        args = (params, poses, boxes, scene, steps, 0.1)
        vec = sense(*args, np.random.default_rng(seed), previous)
        ref = sense_reference_loop(*args, np.random.default_rng(seed), previous)
        np.testing.assert_array_equal(vec.fired, ref.fired)
        np.testing.assert_allclose(vec.true_ranges, ref.true_ranges, rtol=0, atol=1e-9)
        np.testing.assert_allclose(vec.ranges, ref.ranges, rtol=0, atol=1e-9)
        assert np.all(vec.ranges >= 0.1) and np.all(vec.ranges[:, 0] <= 3.5) and np.all(vec.ranges <= 5.0)
        assert (vec.true_ranges < params.range_max[None, :, None]).sum() > 10  # real echoes were compared
        np.testing.assert_array_equal(vec.fired, fired_mask(params, steps, 0.1))
        # float32 ray casting stays within 0.1 mm of the reference (noise-free part)
        p32 = pioneer_mix(**kw, precision="float32")
        v32 = sense(p32, *args[1:], np.random.default_rng(seed), previous)
        close = np.abs(v32.true_ranges - ref.true_ranges) < 1e-4
        assert close.mean() > 0.98
        np.testing.assert_array_equal(v32.fired, vec.fired)
        # the default precision ("auto") casts in float64
        f64 = sense(pioneer_mix(**kw, precision="float64"), *args[1:], np.random.default_rng(seed), previous)
        np.testing.assert_array_equal(f64.ranges, vec.ranges)


class _Replay:
    """Stands in for a Generator: returns given standard normals and uniforms (one world's share)."""

    def __init__(self, normals: np.ndarray, uniforms: np.ndarray) -> None:
        self.normals, self.uniforms = normals, uniforms

    def standard_normal(self, shape: tuple[int, ...]) -> np.ndarray:
        return self.normals.reshape(shape)

    def random(self, shape: tuple[int, ...]) -> np.ndarray:
        return self.uniforms.reshape(shape)


@pytest.mark.parametrize("kw", [{"noise_model": "proportional", "dropout_probability": 0.4},
                                {"noise_model": "cubic", "firing_mode": "sequential", "n_rays": 4}])
def test_batch_of_one_equals_row_of_a_batch_and_threads(kw: dict) -> None:
    """sense on 64 worlds == sense on each world alone (same noise draws) == sense on 2 threads, bit for bit."""
    batch = 64
    params = pioneer_mix(**kw)
    scene, poses = random_setup(5, batch=batch)
    boxes = boxes_for(poses)
    steps = np.arange(batch) % 9
    previous = np.random.default_rng(1).uniform(0.1, 3.5, (batch, 3, 8))
    whole = sense(params, poses, boxes, scene, steps, 0.1, np.random.default_rng(4), previous)
    draws = np.random.default_rng(4)
    z, u = draws.standard_normal((batch, 3, 8)), draws.random((batch, 3, 8))
    for i in (0, 31, 63):
        one = Scene(scene.circles[i:i + 1], scene.ellipses[i:i + 1], scene.polygons[i:i + 1], scene.segments[i:i + 1])

        row = sense(params, poses[i:i + 1], boxes[i:i + 1], one, steps[i:i + 1], 0.1,
                    _Replay(z[i:i + 1], u[i:i + 1]), previous[i:i + 1])
        np.testing.assert_array_equal(row.ranges[0], whole.ranges[i])
        np.testing.assert_array_equal(row.true_ranges[0], whole.true_ranges[i])
        np.testing.assert_array_equal(row.fired[0], whole.fired[i])
    geometry.set_num_threads(2)
    try:
        threaded = sense(params, poses, boxes, scene, steps, 0.1, np.random.default_rng(4), previous)
    finally:
        geometry.set_num_threads(None)
    np.testing.assert_array_equal(threaded.ranges, whole.ranges)
    np.testing.assert_array_equal(threaded.true_ranges, whole.true_ranges)
    np.testing.assert_array_equal(threaded.fired, whole.fired)
    assert (whole.true_ranges < params.range_max[None, :, None]).mean() > 0.3


# ---------------------------------------------------------------------------------------------
# Noise and dropout statistics
# ---------------------------------------------------------------------------------------------


def wall_batch(batch: int, distance: float, incidence_deg: float = 0.0) -> tuple[Scene, np.ndarray]:
    """B identical worlds: a long wall whose normal makes `incidence_deg` with the robot's heading."""
    phi = np.deg2rad(incidence_deg)
    nrm = np.array([np.cos(phi), np.sin(phi)])
    tan = np.array([-nrm[1], nrm[0]])
    p0, p1 = distance * nrm - 50 * tan, distance * nrm + 50 * tan
    return scene_of(segments=[[*p0, *p1]], batch=batch), np.zeros((batch, 1, 3))


@pytest.mark.parametrize(("model", "distance", "sigma"), [
    ("proportional", 2.0, 0.02),
    ("proportional", 0.5, 0.01),  # sigma_min floor
    ("cubic", 1.5, math.sqrt(0.0017 * 1.5**3)),
])
def test_noise_statistics(model: str, distance: float, sigma: float) -> None:
    n = 10_000
    scene, poses = wall_batch(n, distance)
    params = single(noise_model=model, n_rays=1, range_max=5.0, range_min=0.1)
    r = sense(params, poses, boxes_for(poses), scene, np.zeros(n, np.int64), 0.1, np.random.default_rng(1), None)
    x = r.ranges[:, 0, 0]
    assert r.true_ranges == pytest.approx(distance, abs=1e-12)
    assert abs(x.mean() - distance) < 4 * sigma / math.sqrt(n)
    assert x.std(ddof=1) == pytest.approx(sigma, rel=0.03)


def test_no_noise_on_range_max_and_clipping() -> None:
    n = 2000
    scene, poses = wall_batch(n, 4.95)  # close to range_max: noise may push above it -> clipped
    params = single(noise_model="proportional", sigma_rel=0.05, n_rays=1)
    r = sense(params, poses, boxes_for(poses), scene, np.zeros(n, np.int64), 0.1, np.random.default_rng(2), None)
    assert np.all(r.ranges <= 5.0) and np.any(r.ranges == 5.0) and np.any(r.ranges < 4.95)
    empty, _ = wall_batch(n, 100.0)
    r = sense(params, poses, boxes_for(poses), empty, np.zeros(n, np.int64), 0.1, np.random.default_rng(2), None)
    assert np.all(r.ranges == 5.0)  # no echo: exactly range_max, never noisy


def test_dropout_frequency() -> None:
    n = 10_000
    p_drop = 0.3
    params = single(dropout_probability=p_drop, n_rays=5)
    # steep: the wall normal is 50 deg off the beam, so even the best cone ray (35 deg) exceeds 20 deg
    scene, poses = wall_batch(n, 1.0, incidence_deg=50.0)
    r = sense(params, poses, boxes_for(poses), scene, np.zeros(n, np.int64), 0.1, np.random.default_rng(3), None)
    frac = np.mean(r.ranges[:, 0, 0] == 5.0)
    assert abs(frac - p_drop) < 4 * math.sqrt(p_drop * (1 - p_drop) / n)
    assert np.all(r.true_ranges < 5.0)  # the true cone reading is unaffected
    # head-on: never dropped
    scene, poses = wall_batch(n, 1.0, incidence_deg=0.0)
    r = sense(params, poses, boxes_for(poses), scene, np.zeros(n, np.int64), 0.1, np.random.default_rng(3), None)
    assert np.all(r.ranges[:, 0, 0] < 5.0)
    # 30 deg off: the cone's 15 deg edge ray is the nearest hit at 15 deg incidence < 20 deg -> kept
    scene, poses = wall_batch(n, 1.0, incidence_deg=30.0)
    r = sense(params, poses, boxes_for(poses), scene, np.zeros(n, np.int64), 0.1, np.random.default_rng(3), None)
    assert np.all(r.ranges[:, 0, 0] < 5.0)


def test_random_draw_count_is_fixed() -> None:
    scene, poses = wall_batch(4, 1.0)
    for kw in [{"noise_model": "none"}, {"noise_model": "cubic", "dropout_probability": 0.5}]:
        rng = np.random.default_rng(9)
        sense(pioneer_mix(1, **kw), poses, boxes_for(poses), scene, np.zeros(4, np.int64), 0.1, rng, None)
        expect = np.random.default_rng(9)
        expect.standard_normal((4, 1, 8))
        expect.random((4, 1, 8))
        assert rng.random() == expect.random()


# ---------------------------------------------------------------------------------------------
# Firing schedule
# ---------------------------------------------------------------------------------------------


def test_fired_mask_step0_and_all_mode() -> None:
    params = pioneer_mix(firing_mode="all")
    m = fired_mask(params, np.array([0, 5]), 0.1)
    assert m.shape == (2, 3, 8)
    assert np.array_equal(m[0], params.valid) and np.array_equal(m[1], params.valid)
    seq = pioneer_mix(firing_mode="sequential")
    assert np.array_equal(fired_mask(seq, np.array([0]), 0.1)[0], seq.valid)


def test_sequential_schedule() -> None:
    params = pioneer_mix(firing_mode="sequential", fire_interval=0.04)
    steps = np.arange(0, 41)
    m = fired_mask(params, steps, 0.1)
    counts = m[1:].sum(axis=-1)  # (steps, robots)
    assert set(np.unique(counts)) <= {2, 3} and (counts == 2).any() and (counts == 3).any()
    assert not m[:, 0, 7].any()  # padded transducer never fires
    cycle_steps = 4  # 8 x 40 ms = 0.32 s <= 4 steps of 0.1 s
    for k in range(1, 41 - cycle_steps + 1):
        window = m[k:k + cycle_steps].any(axis=0)
        assert np.array_equal(window, params.valid), k
    # first steps of a Pioneer-2: instants 40, 80 ms -> sonars 0, 1; 120, 160, 200 ms -> 2, 3, 4
    assert np.flatnonzero(m[1, 1]).tolist() == [0, 1]
    assert np.flatnonzero(m[2, 1]).tolist() == [2, 3, 4]
    assert np.flatnonzero(m[3, 1]).tolist() == [5, 6]
    assert np.flatnonzero(m[4, 1]).tolist() == [0, 1, 7]
    # the 7-sonar Pioneer-1 cycles with period 7
    for k in range(1, 41):
        for n in range(3):
            assert m[k, n].tolist() == _fires_reference(params.valid[n], k, 0.1, 0.04)


def test_sequential_sense_keeps_previous_readings() -> None:
    params = pioneer_mix(1, firing_mode="sequential", noise_model="none")
    scene = Scene.empty(1).with_segments(arena_segments(-2.0, -2.0, 2.0, 2.0))
    poses = np.zeros((1, 1, 3))
    previous = np.full((1, 1, 8), 1.234)
    r = run(params, poses, scene, step=2, previous=previous)
    fired = r.fired[0, 0]
    assert fired.tolist() == _fires_reference(params.valid[0], 2, 0.1, 0.04)
    assert np.all(r.ranges[0, 0][~fired & params.valid[0]] == 1.234)
    assert np.all(r.ranges[0, 0][fired] == r.true_ranges[0, 0][fired])
    assert r.ranges[0, 0, 7] == 3.5  # padded
