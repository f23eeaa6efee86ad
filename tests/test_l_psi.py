"""l-psi control (Desai; Recker et al. Eq. 2-5, corrected): exact linearisation, guards, convergence."""

from __future__ import annotations

import numpy as np
import pytest
from test_target_state import follow_trajectory, make_packet, traj_state

from formation_env.errors import ConfigError
from formation_env.kinematics import integrate_arc, wrap_angle
from formation_env.policies import make
from formation_env.policies.l_psi import LPsiPolicy, lpsi_command, offset_point
from formation_env.policies.target_state import lpsi_coordinates, rigid_target_position
from formation_env.trajectories import Circle
from formation_env.types import TrajectoryState


def _random_state(rng):
    while True:
        leader = np.array([*rng.uniform(-3, 3, 2), rng.uniform(-np.pi, np.pi)])
        follower = np.array([*rng.uniform(-3, 3, 2), rng.uniform(-np.pi, np.pi)])
        d = rng.uniform(0.2, 0.5)
        q = offset_point(follower, d)
        l, psi = lpsi_coordinates(leader, q)
        gamma = wrap_angle(leader[2] + psi - follower[2])
        if l > 0.8 and abs(np.cos(gamma)) > 0.35:
            return leader, follower, d, l, psi, gamma


@pytest.mark.parametrize("seed", range(8))
def test_closed_loop_is_linear_away_from_singularities(seed):
    """With the computed omega in Eq. 3: l' = alpha1 (l~ - l), psi' = alpha2 (psi~ - psi)."""
    rng = np.random.default_rng(seed)
    leader, follower, d, l, psi, gamma = _random_state(rng)
    v_l, w_l = rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5)
    l_ref, psi_ref = l + rng.uniform(-0.3, 0.3), psi + rng.uniform(-0.3, 0.3)
    a1, a2 = rng.uniform(0.5, 3), rng.uniform(1, 7)
    v_f, w_f = lpsi_command(l, psi, l_ref, psi_ref, gamma, v_l, w_l, a1, a2, d, cos_min=1e-6)
    h = 1e-5  # central differences of the exact arc motion of both robots

    def lpsi_at(t):
        leader_t = integrate_arc(leader, np.float64(v_l), np.float64(w_l), t)
        follower_t = integrate_arc(follower, np.float64(v_f), np.float64(w_f), t)
        return lpsi_coordinates(leader_t, offset_point(follower_t, d))

    (lp, pp), (lm, pm) = lpsi_at(h), lpsi_at(-h)
    assert (lp - lm) / (2 * h) == pytest.approx(a1 * (l_ref - l), rel=1e-5, abs=1e-7)
    assert wrap_angle(pp - pm) / (2 * h) == pytest.approx(a2 * wrap_angle(psi_ref - psi), rel=1e-5, abs=1e-7)


def test_measured_omega_in_eq3_would_break_the_linearisation():
    """The repo's variant (measured omega in v_f) does not give l' = alpha1 (l~ - l): the correction matters."""
    rng = np.random.default_rng(3)
    leader, follower, d, l, psi, gamma = _random_state(rng)
    v_f, w_f = lpsi_command(l, psi, l + 0.2, psi + 0.2, gamma, 0.3, 0.2, 1.0, 4.0, d, cos_min=1e-6)
    rho = v_f + d * w_f * np.tan(gamma)
    v_wrong = rho - d * 0.0 * np.tan(gamma)  # measured omega = 0 (robot was not turning)
    h = 1e-6
    l2, _ = lpsi_coordinates(
        integrate_arc(leader, np.float64(0.3), np.float64(0.2), h),
        offset_point(integrate_arc(follower, np.float64(v_wrong), np.float64(w_f), h), d),
    )
    assert abs((l2 - l) / h - 1.0 * 0.2) > 1e-3


def test_cos_gamma_guard_keeps_command_finite_and_signed():
    out = lpsi_command(2.0, -np.pi / 2, 2.0, -np.pi / 2, np.pi / 2 + 1e-12, 0.3, 0.0, 1.0, 4.0, 0.3, 0.2)
    assert np.all(np.isfinite(out))
    # tan(gamma) is replaced by sin(gamma)/(guarded cos): bounded by 1/0.2
    assert abs(out[0]) < 10.0


def test_follower_behind_straight_leader_hand_value():
    """Leader at the origin driving +x at 0.3 m/s, follower exactly in its slot (1.5 m behind): v = 0.3, omega = 0."""
    pol = LPsiPolicy()
    pk = make_packet(np.array([-1.5, 0.0, 0.0]), (-1.5, 0.0), np.zeros(3), (0.3, 0.0), v_max=1.0, omega_max=1.5)
    pol.reset(pk, np.random.default_rng(0))
    a = pol.act(pk)
    np.testing.assert_allclose(a, [0.3, 0.0], atol=1e-6)
    st = pol.status()
    assert st["l"] == pytest.approx(1.5) and abs(wrap_angle(st["psi"] - np.pi)) < 1e-9  # the centre (paper)
    assert st["l_ref"] == pytest.approx(1.5)
    off = LPsiPolicy(point="offset")  # Desai: offset point 0.3 m ahead, its target the slot moved 0.3 m
    off.reset(pk, np.random.default_rng(0))
    np.testing.assert_allclose(off.act(pk), [0.3, 0.0], atol=1e-6)
    assert off.status()["l"] == pytest.approx(1.2) and off.status()["l_ref"] == pytest.approx(1.2)


@pytest.mark.parametrize("seed", range(5))
def test_converges_from_perturbed_starts(seed):
    """Formation error below 2 cm within 40 s on a steady R = 4 m turn, for slots ahead, aside and behind."""
    rng = np.random.default_rng(seed)
    traj = Circle(np.zeros(3), radius=4.0, speed=0.2)
    for offset in [(-1.5, 0.0), (1.0, -1.5), (-2.5, 1.5)]:
        slot = rigid_target_position(np.zeros(3), np.array(offset))
        start = np.array([*(slot + rng.uniform(-0.4, 0.4, 2)), rng.uniform(-0.4, 0.4)])
        _, poses, slots = follow_trajectory(make("l-psi"), traj, offset, start, 60.0)
        err = np.linalg.norm(poses[:, :2] - slots, axis=1)
        assert err[0] > 0.05
        assert np.max(err[int(40.0 / 0.05) :]) < 0.02, (offset, err[int(40.0 / 0.05) :].max())


def test_reference_source_uses_the_reference_not_the_estimate():
    ref = TrajectoryState(
        pose=np.array([0.0, 0.0, 0.0]),
        velocity=np.array([0.3, 0.0]),
        acceleration=np.zeros(2),
        speed=0.3,
        omega=0.0,
        accel=0.0,
        alpha=0.0,
    )
    pk = make_packet(
        np.array([-1.5, 0.0, 0.0]), (-1.5, 0.0), np.array([0.5, 0.5, 0.3]), (0.0, 0.0), leader_reference=ref
    )
    pol = make("l-psi", source="reference")
    pol.reset(pk, np.random.default_rng(0))
    np.testing.assert_allclose(pol.act(pk), [0.3, 0.0], atol=1e-6)
    assert pol.status()["target_source"] == "reference"


def test_no_broadcast_stops():
    pol = make("l-psi")
    pk = make_packet(np.zeros(3))
    pol.reset(pk, np.random.default_rng(0))
    np.testing.assert_array_equal(pol.act(pk), [0.0, 0.0])
    assert pol.status()["mode"] == "no_leader"


@pytest.mark.parametrize(
    "kw", [{"d": 0.0}, {"d": -0.3}, {"alpha1": -1.0}, {"alpha2": float("nan")}, {"cos_min": 0.0}, {"source": "future"},
           {"point": "tip"}, {"gains_preset": "x"}, {"gains_preset": "mf_head", "alpha1": 1.0}]
)
def test_bad_parameters_raise(kw):
    with pytest.raises(ConfigError):
        make("l-psi", **kw)


def test_ideal_lissajous_slot_error_small():
    """Sanity on the paper's trajectory (ideal loop, one front follower): below 6 cm throughout."""
    from formation_env.trajectories import Lissajous

    traj = Lissajous(np.zeros(3))
    offset = (1.0, -1.5)
    start = np.array([*rigid_target_position(np.zeros(3), np.array(offset)), 0.0])
    _, poses, slots = follow_trajectory(make("l-psi"), traj, offset, start, 100.0)
    assert np.max(np.linalg.norm(poses[:, :2] - slots, axis=1)) < 0.06
    _ = traj_state  # re-exported helper used elsewhere
