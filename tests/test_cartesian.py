"""Cartesian (Kanayama) control, trajectory leader, and the action contract of the Recker policies."""

from __future__ import annotations

import numpy as np
import pytest
from test_target_state import follow_trajectory, make_packet

from formation_env.errors import ConfigError
from formation_env.policies import list_policies, make
from formation_env.policies.cartesian import body_frame_error, kanayama_command
from formation_env.policies.target_state import rigid_target_position
from formation_env.trajectories import Circle, Lissajous
from formation_env.types import TrajectoryState


def test_registered():
    names = list_policies()
    for n in ("cartesian", "l-psi", "trajectory-leader"):
        assert n in names


def test_body_frame_error_hand_values():
    # robot at (1, 1) heading +90 deg, target at (1, 2) heading 180 deg: 1 m ahead, heading error +90 deg
    e = body_frame_error(np.array([1.0, 1.0, np.pi / 2]), np.array([1.0, 2.0, np.pi]))
    np.testing.assert_allclose(e, [1.0, 0.0, np.pi / 2], atol=1e-12)
    e = body_frame_error(np.array([0.0, 0.0, np.pi / 2]), np.array([1.0, 0.0, -np.pi / 2 + 0.1]))
    assert e[1] == pytest.approx(-1.0)  # target to the right
    assert e[2] == pytest.approx(-np.pi + 0.1)  # wrapped, not 2 pi - ...


def test_world_frame_differences_would_be_wrong():
    """Seed fact R3: the paper's world-frame (x~ - x) steers the wrong way when theta != 0."""
    e = body_frame_error(np.array([0.0, 0.0, np.pi]), np.array([-1.0, 0.0, np.pi]))
    assert e[0] == pytest.approx(1.0)  # target ahead of a robot facing -x; world dx = -1 would reverse
    v, _ = kanayama_command(e, 0.0, 0.0)
    assert v > 0


def test_kanayama_hand_values_and_variants():
    e = np.array([0.1, 0.05, 0.2])
    v, w = kanayama_command(e, 0.3, 0.1, (7.0, 12.0, 1.0))
    assert v == pytest.approx(0.3 * np.cos(0.2) + 0.7)
    assert w == pytest.approx(0.1 + 12 * 0.3 * 0.05 + np.sin(0.2))
    _, w2 = kanayama_command(e, 0.3, 0.1, (7.0, 12.0, 1.0), scale_heading_gain=True)
    assert w2 == pytest.approx(0.1 + 0.3 * (12 * 0.05 + np.sin(0.2)))
    batch = kanayama_command(np.tile(e, (4, 1)), np.full(4, 0.3), np.full(4, 0.1))
    np.testing.assert_allclose(batch, np.tile([v, w], (4, 1)))


def test_lyapunov_decreases_along_kanayama_error_dynamics():
    """V = (x_e^2 + y_e^2)/2 + (1 - cos phi_e)/k_y is non-increasing (original law, v_r > 0)."""
    rng = np.random.default_rng(0)
    k = (10.0, 64.0, 16.0)
    for _ in range(200):
        xe, ye, pe = rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-2, 2)
        vr, wr = rng.uniform(0.05, 0.5), rng.uniform(-0.5, 0.5)
        v, w = kanayama_command(np.array([xe, ye, pe]), vr, wr, k, scale_heading_gain=True)
        dxe = w * ye - v + vr * np.cos(pe)
        dye = -w * xe + vr * np.sin(pe)
        dpe = wr - w
        dv = xe * dxe + ye * dye + np.sin(pe) * dpe / k[1]
        assert dv <= 1e-12
        assert dv == pytest.approx(-k[0] * xe**2 - vr * k[2] * np.sin(pe) ** 2 / k[1], abs=1e-9)


@pytest.mark.parametrize("seed", range(5))
def test_converges_from_perturbed_starts(seed):
    rng = np.random.default_rng(seed)
    traj = Circle(np.zeros(3), radius=4.0, speed=0.2)
    for offset in [(-1.5, 0.0), (1.0, -1.5), (-2.5, 1.5)]:
        slot = rigid_target_position(np.zeros(3), np.array(offset))
        start = np.array([*(slot + rng.uniform(-0.4, 0.4, 2)), rng.uniform(-0.4, 0.4)])
        _, poses, slots = follow_trajectory(make("cartesian"), traj, offset, start, 60.0)
        err = np.linalg.norm(poses[:, :2] - slots, axis=1)
        assert err[0] > 0.05
        assert np.max(err[int(40.0 / 0.05) :]) < 0.02, (offset, err[int(40.0 / 0.05) :].max())


def test_exact_feedforward_tracks_lissajous_to_the_millimetre():
    """Closed-form feed-forward, no filter, exact leader data: the slot is tracked within 2 mm."""
    traj = Lissajous(np.zeros(3))
    offset = (1.0, -1.5)
    start = np.array([*rigid_target_position(np.zeros(3), np.array(offset)), 0.0])
    pol = make("cartesian", feedforward="closed_form", filter_window_s=0.0)
    _, poses, slots = follow_trajectory(pol, traj, offset, start, 100.0)
    assert np.max(np.linalg.norm(poses[:, :2] - slots, axis=1)) < 0.002


def test_input_filter_helps_numerical_feedforward_under_noisy_leader_velocity():
    """Paper Fig. 7 (III): without the moving average the numerically differentiated feed-forward is worse."""
    traj = Lissajous(np.zeros(3))
    offset = (1.0, -1.5)
    start = np.array([*rigid_target_position(np.zeros(3), np.array(offset)), 0.0])
    rms = {}
    for n in (0.0, 1.0):
        pol = make("cartesian", feedforward="numerical", filter_window_s=n)
        _, poses, slots = follow_trajectory(pol, traj, offset, start, 60.0, leader_noise=0.02, seed=1)
        rms[n] = np.sqrt(np.mean(np.sum((poses[:, :2] - slots) ** 2, axis=1)))
    assert rms[1.0] < rms[0.0]


def test_trajectory_leader_tracks_its_reference():
    traj = Lissajous(np.zeros(3))
    pol = make("trajectory-leader")
    pose = np.array([0.1, -0.1, 0.2])
    dt = 0.05
    s = traj.states(np.arange(0, 30, dt))
    for k in range(len(s["speed"])):
        ref = TrajectoryState(
            pose=s["pose"][k],
            velocity=s["velocity"][k],
            acceleration=s["acceleration"][k],
            speed=float(s["speed"][k]),
            omega=float(s["omega"][k]),
            accel=0.0,
            alpha=0.0,
        )
        pk = make_packet(pose, (0.0, 0.0), reference=ref, agent="leader_0", time=k * dt)
        if k == 0:
            pol.reset(pk, np.random.default_rng(0))
        from formation_env.kinematics import integrate_arc

        a = pol.act(pk)
        pose = integrate_arc(pose, np.float64(a[0] * 1.0), np.float64(a[1] * 1.5), dt)
    end = traj.state(len(s["speed"]) * dt)
    assert np.linalg.norm(pose[:2] - end.pose[:2]) < 0.01
    pk = make_packet(pose, (0.0, 0.0), agent="leader_0")
    np.testing.assert_array_equal(pol.act(pk), [0.0, 0.0])


def _random_packet(rng):
    def ref():
        if rng.random() < 0.3:
            return None
        return TrajectoryState(
            pose=np.array([*rng.uniform(-50, 50, 2), rng.uniform(-4, 4)]),
            velocity=rng.uniform(-3, 3, 2),
            acceleration=rng.uniform(-3, 3, 2),
            speed=float(rng.uniform(-2, 2)),
            omega=float(rng.uniform(-5, 5)),
            accel=float(rng.uniform(-5, 5)),
            alpha=float(rng.uniform(-5, 5)),
        )

    leader_pose = None if rng.random() < 0.2 else np.array([*rng.uniform(-50, 50, 2), rng.uniform(-4, 4)])
    offset = np.zeros(2) if rng.random() < 0.2 else rng.uniform(-5, 5, 2)
    if rng.random() < 0.2 and leader_pose is not None:  # degenerate: follower on top of the leader
        pose = leader_pose.copy()
    else:
        pose = np.array([*rng.uniform(-50, 50, 2), rng.uniform(-4, 4)])
    return make_packet(
        pose,
        offset,
        leader_pose,
        rng.uniform(-3, 3, 2),
        reference=ref(),
        leader_reference=ref(),
        time=float(rng.uniform(0, 100)),
        v_max=float(rng.uniform(0.1, 2)),
        omega_max=float(rng.uniform(0.2, 6)),
        agent="leader_0" if rng.random() < 0.2 else "follower_0",
    )


@pytest.mark.parametrize(
    "name,kw",
    [
        ("cartesian", {}),
        ("cartesian", {"feedforward": "numerical", "filter_window_s": 0.0}),
        ("cartesian", {"source": "reference"}),
        ("l-psi", {}),
        ("l-psi", {"source": "reference"}),
        ("trajectory-leader", {}),
    ],
)
def test_every_packet_gives_finite_action_in_space(name, kw):
    from gymnasium.spaces import Box

    space = Box(-1.0, 1.0, (2,), np.float32)
    rng = np.random.default_rng(42)
    pol = make(name, **kw)
    pol.reset(_random_packet(rng), np.random.default_rng(0))
    for _ in range(300):
        a = pol.act(_random_packet(rng))
        assert a.shape == (2,) and a.dtype == np.float32
        assert np.all(np.isfinite(a)) and space.contains(a)
        assert isinstance(pol.status(), dict)
        assert pol.formation_request() is None


@pytest.mark.parametrize(
    "kw",
    [
        {"gains": (7.0, 12.0)},
        {"gains": (7.0, -1.0, 1.0)},
        {"gains": "abc"},
        {"filter_window_s": -1.0},
        {"gains": (7.0, 12.0, 1.0), "gains_preset": "paper2020"},
        {"gains_preset": "nope"},
        {"feedforward": "magic"},
    ],
)
def test_bad_parameters_raise(kw):
    with pytest.raises(ConfigError):
        make("cartesian", **kw)
