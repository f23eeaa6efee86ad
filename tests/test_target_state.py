"""Target-state block (Recker et al. Eq. 9-17, corrected): rigid transform, feed-forward, reversal.

Also holds the shared helpers of the Recker policy tests (hand-built SensorPackets and an ideal
closed loop); test_l_psi / test_cartesian import them from here.
"""

from __future__ import annotations

import numpy as np
import pytest

from formation_env.errors import ConfigError
from formation_env.kinematics import integrate_arc, wrap_angle
from formation_env.policies.target_state import (
    TargetStateGenerator,
    closed_form_feedforward,
    continuous_heading,
    curvature_rate,
    lpsi_coordinates,
    rigid_target_position,
    rotate,
    target_velocity,
)
from formation_env.trajectories import Lissajous
from formation_env.types import LeaderBroadcast, SensorPacket, TrajectoryState


# ------------------------------------------------------------------------------ helpers
def traj_state(d: dict, k: int) -> TrajectoryState:
    """Row ``k`` of ``Trajectory.states`` as a TrajectoryState."""
    return TrajectoryState(
        pose=d["pose"][k],
        velocity=d["velocity"][k],
        acceleration=d["acceleration"][k],
        speed=float(d["speed"][k]),
        omega=float(d["omega"][k]),
        accel=float(d["accel"][k]),
        alpha=float(d["alpha"][k]),
    )


def make_packet(
    pose,
    offset=(-1.0, 0.0),
    leader_pose=None,
    leader_velocity=(0.0, 0.0),
    reference: TrajectoryState | None = None,
    leader_reference: TrajectoryState | None = None,
    time: float = 0.0,
    dt: float = 0.05,
    v_max: float = 1.0,
    omega_max: float = 1.5,
    agent: str = "follower_0",
) -> SensorPacket:
    """A hand-built MiR200-like packet; no broadcast when ``leader_pose`` is None."""
    lb = None
    if leader_pose is not None:
        lb = LeaderBroadcast(
            agent="leader_0",
            pose=np.asarray(leader_pose, float),
            velocity=np.asarray(leader_velocity, float),
            command=np.asarray(leader_velocity, float),
            reference=leader_reference,
        )
    off = np.asarray(offset, float)
    return SensorPacket(
        agent=agent,
        time=time,
        dt=dt,
        model="mir200",
        sonar_ranges=np.full(8, 5.0),
        sonar_fired=np.ones(8, bool),
        sonar_angles=np.deg2rad([90, 50, 30, 10, -10, -30, -50, -90.0]),
        sonar_positions=np.zeros((8, 2)),
        range_min=0.1,
        range_max=5.0,
        cone_width=np.deg2rad(30.0),
        pose_estimate=np.asarray(pose, float),
        velocity_estimate=np.zeros(2),
        last_command=np.zeros(2),
        v_max=v_max,
        omega_max=omega_max,
        leader=None if agent == "leader_0" else "leader_0",
        reference_offset=off,
        reference_distance=float(np.hypot(*off)),
        reference_bearing=float(np.arctan2(-off[1], -off[0])),
        shape_code=0,
        goal=None,
        goal_tolerance=0.2,
        reference=reference,
        leader_broadcast=lb,
    )


def follow_trajectory(
    policy, traj, offset, start_pose, t_end, dt=0.05, seed=0, leader_noise=0.0, v_max=1.0, omega_max=1.5
):
    """Ideal closed loop: the leader sits exactly on ``traj``; one follower runs ``policy``.

    ``leader_noise`` adds white noise (std [m/s], [rad/s]) to the broadcast leader velocity.
    Returns (times (T+1,), follower poses (T+1, 3), exact slot positions (T+1, 2)).
    """
    rng = np.random.default_rng(seed)
    n = int(round(t_end / dt))
    times = np.arange(n + 1) * dt
    states = traj.states(times)
    pose = np.asarray(start_pose, float).copy()
    poses = [pose.copy()]
    for k in range(n):
        ref = traj_state(states, k)
        vel = np.array([ref.speed, ref.omega]) + leader_noise * rng.standard_normal(2)
        pk = make_packet(
            pose, offset, ref.pose, vel, leader_reference=ref, time=times[k], dt=dt, v_max=v_max, omega_max=omega_max
        )
        if k == 0:
            policy.reset(pk, np.random.default_rng(seed))
        a = policy.act(pk)
        pose = integrate_arc(pose, np.float64(a[0] * v_max), np.float64(a[1] * omega_max), dt)
        poses.append(pose.copy())
    slots = rigid_target_position(states["pose"], np.broadcast_to(np.asarray(offset, float), (n + 1, 2)))
    return times, np.array(poses), slots


# ------------------------------------------------------------------------------ pure math
def test_rigid_transform_hand_values():
    # leader at (1, 2) heading +90 deg; offset 1 m behind, 0.5 m left -> world (1.5, 1)
    p = rigid_target_position(np.array([1.0, 2.0, np.pi / 2]), np.array([-1.0, 0.5]))
    np.testing.assert_allclose(p, [0.5, 1.0], atol=1e-12)
    np.testing.assert_allclose(rotate(np.array([1.0, 0.0]), np.pi / 2), [0.0, 1.0], atol=1e-12)


def test_target_velocity_is_rigid_body_velocity():
    rng = np.random.default_rng(0)
    for _ in range(20):
        phi, v, w = rng.uniform(-np.pi, np.pi), rng.uniform(-1, 1), rng.uniform(-1, 1)
        r = rng.uniform(-3, 3, 2)
        h = 1e-6
        p0 = np.array([0.3, -0.2])
        p_a = rigid_target_position(np.array([*p0, phi]), r)
        p_b = rigid_target_position(np.array([*(p0 + h * v * np.array([np.cos(phi), np.sin(phi)])), phi + h * w]), r)
        np.testing.assert_allclose((p_b - p_a) / h, target_velocity(phi, v, w, r), atol=1e-5)


@pytest.mark.parametrize("seed", range(5))
def test_closed_form_omega_equals_curvature_formula_on_random_smooth_motion(seed):
    """omega~ (closed form) == (x'y'' - y'x'')/(x'^2 + y'^2) of the attached point, numerically."""
    rng = np.random.default_rng(seed)
    traj = Lissajous(
        np.zeros(3),
        amplitude=tuple(rng.uniform(1.5, 4.0, 2)),
        omega=rng.uniform(0.02, 0.08),
        ratio=float(rng.choice([1.0, 2.0, 3.0])),
        phase=rng.uniform(0, np.pi),
    )
    offset = rng.uniform(-3, 3, 2)
    t = rng.uniform(0, traj.duration, 40)
    h = 1e-3
    tt = np.concatenate([t - h, t, t + h])
    s = traj.states(tt)
    pts = rigid_target_position(s["pose"], np.broadcast_to(offset, (len(tt), 2)))
    pm, p0, pp = pts[:40], pts[40:80], pts[80:]
    vel = (pp - pm) / (2 * h)
    acc = (pp - 2 * p0 + pm) / h**2
    numeric = curvature_rate(vel, acc)
    k = slice(40, 80)
    speed, delta, omega_t = closed_form_feedforward(
        s["speed"][k], s["omega"][k], s["accel"][k], s["alpha"][k], np.broadcast_to(offset, (40, 2))
    )
    ok = speed > 0.03  # away from the instantaneous centre of rotation
    assert ok.sum() >= 20
    np.testing.assert_allclose(omega_t[ok], numeric[ok], rtol=1e-3, atol=1e-4)
    np.testing.assert_allclose(speed, np.linalg.norm(vel, axis=1), rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(
        np.cos(delta + s["pose"][k, 2])[ok], (vel[:, 0] / np.linalg.norm(vel, axis=1))[ok], atol=1e-5
    )


def test_steady_turn_omega_equals_leader_omega():
    # Seed fact 4.3: with a_l = alpha_l = 0 every attached point turns at omega_l
    speed, delta, w = closed_form_feedforward(np.float64(0.3), np.float64(0.2), 0.0, 0.0, np.array([-2.5, 1.5]))
    assert w == pytest.approx(0.2)
    assert speed == pytest.approx(np.hypot(0.3 - 0.2 * 1.5, 0.2 * -2.5))


def test_vectorised_equals_loop():
    rng = np.random.default_rng(1)
    n = 50
    v, w, a, al = rng.normal(size=(4, n))
    off = rng.normal(size=(n, 2)) * 2
    sp, de, om = closed_form_feedforward(v, w, a, al, off)
    for i in range(n):
        s1, d1, o1 = closed_form_feedforward(v[i], w[i], a[i], al[i], off[i])
        assert (s1, d1, o1) == pytest.approx((sp[i], de[i], om[i]))


def test_continuous_heading_reversal_and_hold():
    # velocity opposite to the previous heading -> heading kept, speed negative
    h, s, held = continuous_heading(np.array([-0.2, 0.0]), np.float64(0.0), 0.02)
    assert h == pytest.approx(0.0, abs=1e-12) and s == pytest.approx(-0.2) and not held
    h, s, held = continuous_heading(np.array([0.0, 0.3]), np.float64(0.1), 0.02)
    assert h == pytest.approx(np.pi / 2) and s == pytest.approx(0.3)
    h, s, held = continuous_heading(np.array([0.001, 0.0]), np.float64(1.0), 0.02)
    assert held and h == pytest.approx(1.0)


def test_lpsi_coordinates_leader_frame():
    # point 2 m behind a leader heading +90 deg: l = 2, psi = pi (behind) regardless of world frame
    l, psi = lpsi_coordinates(np.array([0.0, 0.0, np.pi / 2]), np.array([0.0, -2.0]))
    assert l == pytest.approx(2.0)
    assert abs(wrap_angle(psi - np.pi)) < 1e-12


# ------------------------------------------------------------------------------ block
def test_block_sources_and_passing_through_the_icr():
    """Follower at (0, -2) while the leader turns right on R = 2 m: speed passes 0, heading stays continuous."""
    gen = TargetStateGenerator(source="reference", feedforward="closed_form", filter_window_s=0.0)
    headings, speeds = [], []
    for k, omega in enumerate(np.linspace(-0.05, -0.25, 41)):  # R = v/omega passes 2 m at omega = -0.15
        ref = TrajectoryState(
            pose=np.array([0.0, 0.0, 0.0]),
            velocity=np.array([0.3, 0.0]),
            acceleration=np.zeros(2),
            speed=0.3,
            omega=float(omega),
            accel=0.0,
            alpha=0.0,
        )
        pk = make_packet(
            np.zeros(3), (0.0, -2.0), np.array([5.0, 5.0, 1.0]), (0.0, 0.0), leader_reference=ref, time=0.05 * k
        )
        ts = gen.update(pk)
        assert ts.source == "reference"
        headings.append(ts.heading)
        speeds.append(ts.speed)
    headings, speeds = np.array(headings), np.array(speeds)
    assert np.max(np.abs(np.diff(np.unwrap(headings)))) < 0.2  # no pi jump
    assert speeds[0] > 0.1 and speeds[-1] < -0.1  # drives backwards beyond the ICR
    np.testing.assert_allclose(np.abs(speeds), np.abs(0.3 + 2.0 * np.linspace(-0.05, -0.25, 41)), atol=1e-9)


def test_block_actual_uses_broadcast_and_falls_back():
    gen = TargetStateGenerator(source="reference")
    pk = make_packet(np.zeros(3), (-1.0, 0.0), np.array([1.0, 2.0, 0.0]), (0.2, 0.0), leader_reference=None)
    ts = gen.update(pk)
    assert ts.source == "actual" and gen.status()["target_source"] == "actual"
    np.testing.assert_allclose(ts.position, [0.0, 2.0])
    assert ts.speed == pytest.approx(0.2) and ts.heading == pytest.approx(0.0)
    assert gen.update(make_packet(np.zeros(3))) is None


def test_moving_average_filter_window():
    gen = TargetStateGenerator(source="actual", feedforward="closed_form", filter_window_s=0.2)
    for k, v in enumerate([0.4, 0.0, 0.0, 0.0, 0.0]):
        ts = gen.update(make_packet(np.zeros(3), (-1.0, 0.0), np.zeros(3), (v, 0.0), time=0.05 * k))
        expected = 0.4 / min(k + 1, 4) if k < 4 else 0.0
        assert ts.leader_velocity[0] == pytest.approx(expected)


def test_numerical_feedforward_matches_closed_form_on_smooth_motion():
    traj = Lissajous(np.zeros(3))
    offset = np.array([1.0, -1.5])
    num = TargetStateGenerator("actual", "numerical", filter_window_s=0.0)
    cf = TargetStateGenerator("reference", "closed_form", filter_window_s=0.0)
    s = traj.states(np.arange(0, 60, 0.05))
    errs = []
    for k in range(len(s["speed"])):
        ref = traj_state(s, k)
        pk = make_packet(np.zeros(3), offset, ref.pose, (ref.speed, ref.omega), leader_reference=ref, time=0.05 * k)
        a, b = num.update(pk), cf.update(pk)
        if k > 5:
            errs.append(a.omega - b.omega)
            assert a.speed == pytest.approx(b.speed, abs=1e-9)
    assert np.max(np.abs(errs)) < 0.02  # backward difference: O(dt) lag only


@pytest.mark.parametrize(
    "kw", [{"source": "x"}, {"feedforward": "spline"}, {"filter_window_s": -0.1}, {"filter_window_s": float("inf")},
           {"filter_window_s": True}, {"v_min": -1.0}]
)
def test_bad_parameters_raise(kw):
    with pytest.raises(ConfigError):
        TargetStateGenerator(**kw)
