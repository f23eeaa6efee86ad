"""Unicycle kinematics against the closed form."""

import numpy as np
import pytest

from formation_env.kinematics import body_velocity, integrate_arc, limit_command, wheel_speeds, wrap_angle


def test_straight_line_closed_form():
    pose = np.array([[1.0, 2.0, np.deg2rad(30.0)]])
    out = integrate_arc(pose, np.array([0.5]), np.array([0.0]), 2.0)
    np.testing.assert_allclose(out[0], [1.0 + np.cos(np.pi / 6), 2.0 + np.sin(np.pi / 6), np.pi / 6], atol=1e-12)


@pytest.mark.parametrize("v,w,theta0", [(0.3, 0.7, 0.2), (-0.2, 1.5, -2.0), (1.0, -0.4, 3.0)])
def test_arc_closed_form_over_many_steps(v, w, theta0):
    """N exact steps equal the analytic circle x = x0 + v/w (sin(th0 + w t) - sin th0) ..."""
    pose = np.array([[0.5, -0.5, theta0]])
    dt, steps = 0.1, 137
    for _ in range(steps):
        pose = integrate_arc(pose, np.array([v]), np.array([w]), dt)
    t = dt * steps
    expected = [
        0.5 + v / w * (np.sin(theta0 + w * t) - np.sin(theta0)),
        -0.5 - v / w * (np.cos(theta0 + w * t) - np.cos(theta0)),
        wrap_angle(theta0 + w * t),
    ]
    np.testing.assert_allclose(pose[0, :2], expected[:2], atol=1e-10)
    assert abs(wrap_angle(pose[0, 2] - expected[2])) < 1e-10


def test_small_omega_continuous_with_straight():
    pose = np.zeros((1, 3))
    a = integrate_arc(pose, np.array([1.0]), np.array([1e-12]), 1.0)
    b = integrate_arc(pose, np.array([1.0]), np.array([0.0]), 1.0)
    np.testing.assert_allclose(a, b, atol=1e-9)


def test_heading_wrapped_to_minus_pi_pi():
    out = integrate_arc(np.array([[0.0, 0.0, 3.1]]), np.array([0.0]), np.array([1.0]), 0.1)
    assert -np.pi <= out[0, 2] < np.pi
    assert wrap_angle(np.pi) == pytest.approx(-np.pi)


def test_batched_shapes_and_independence():
    rng = np.random.default_rng(0)
    pose = rng.normal(size=(4, 3, 3))
    v, w = rng.normal(size=(4, 3)), rng.normal(size=(4, 3))
    out = integrate_arc(pose, v, w, 0.1)
    for b in range(4):
        for n in range(3):
            single = integrate_arc(pose[b, n][None], v[b, n][None], w[b, n][None], 0.1)[0]
            np.testing.assert_allclose(out[b, n], single)


def test_limits_speed_and_acceleration():
    cmd = np.array([[2.0, -9.0]])
    prev = np.array([[0.0, 0.0]])
    out = limit_command(cmd, prev, np.array([1.0]), np.array([1.5]), np.array([2.0]), np.array([2.5]), 0.1)
    np.testing.assert_allclose(out, [[0.2, -0.25]])
    free = limit_command(cmd, prev, np.array([1.0]), np.array([1.5]), np.array([np.inf]), np.array([np.inf]), 0.1)
    np.testing.assert_allclose(free, [[1.0, -1.5]])


def test_wheel_round_trip():
    v, w = np.array([0.3, -0.1]), np.array([0.5, 2.0])
    wheels = wheel_speeds(v, w, 0.0625, 0.445)
    np.testing.assert_allclose(body_velocity(wheels, 0.0625, 0.445), np.stack([v, w], -1))
