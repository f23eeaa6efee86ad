"""Unit tests of the navigator's pure modules on hand-made numbers (Fujimori et al. 2018)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _navigator_helpers import P1_DEG, P2_DEG

from formation_env.errors import ConfigError
from formation_env.policies.navigator import approach, avoidance, smi, sonar
from formation_env.policies.navigator.config import (
    FLAG_BACK,
    FLAG_FRONT,
    FLAG_FRONT_LEFT,
    FLAG_FRONT_RIGHT,
    FLAG_LEFT,
    FLAG_LEFT_FRONT_RIGHT,
    FLAG_LEFT_RIGHT,
    FLAG_RIGHT,
    NavigatorConfig,
)
from formation_env.policies.navigator.estimate import (
    LeaderEstimate,
    eq9_leader_position,
    fix_from_measurement,
    move_prediction,
)

P1 = np.radians(P1_DEG)
P2 = np.radians(P2_DEG)


# ------------------------------------------------------------------------------------- Eq. 3
def test_eq3_weighted_average_over_fired_sonars_of_the_set() -> None:
    ranges = np.array([0.16, 0.70, 0.60, 0.62, 0.40, 3.5, 3.5])
    fired = np.array([True, True, True, False, True, True, True])
    # set n_l..n_u = 1..3; sonar 3 did not fire; sonar 0 and 4 fired but are outside the set
    w = sonar.eq3_weights(ranges, fired, 1, 3)
    np.testing.assert_array_equal(w, [0, 1, 1, 0, 0, 0, 0])
    m = sonar.measure_leader(ranges, P1, w)
    assert m is not None and m.count == 2
    assert m.distance == pytest.approx((0.70 + 0.60) / 2)
    assert m.bearing == pytest.approx(math.radians((30 + 15) / 2))


def test_eq3_with_unequal_weights_matches_formula() -> None:
    ranges = np.array([3.5, 0.8, 0.6, 0.5, 3.5, 3.5, 3.5])
    w = np.array([0.0, 1.0, 2.0, 3.0, 0.0, 0.0, 0.0])
    m = sonar.measure_leader(ranges, P1, w)
    assert m is not None
    assert m.distance == pytest.approx((0.8 + 1.2 + 1.5) / 6)
    assert m.bearing == pytest.approx(math.radians((30 + 30 + 0) / 6))


def test_eq3_gate_drops_far_readings_and_none_when_nothing_counts() -> None:
    ranges = np.array([3.5, 0.62, 1.9, 0.58, 3.5, 3.5, 3.5])
    w = sonar.eq3_weights(ranges, np.ones(7, bool), 1, 3, predicted_distance=0.6, gate=0.25)
    np.testing.assert_array_equal(w, [0, 1, 0, 1, 0, 0, 0])
    w0 = sonar.eq3_weights(ranges, np.zeros(7, bool), 1, 3)
    assert sonar.measure_leader(ranges, P1, w0) is None


def test_centre_ranges_adds_transducer_offset_and_echo_depth() -> None:
    pos = np.array([[0.13, 0.0], [0.0, 0.1]])
    out = sonar.centre_ranges(np.array([0.3, 0.2]), np.radians([0.0, 90.0]), pos, 0.2)
    np.testing.assert_allclose(out, [0.3 + 0.13 + 0.2, 0.2 + 0.1 + 0.2])


# --------------------------------------------------------------------- sonar assignment
def test_adaptive_assignment_picks_sonars_around_bearing() -> None:
    assert sonar.assign_sonars(P1, math.radians(15), math.radians(25)) == (1, 3)  # 30, 15, 0
    assert sonar.assign_sonars(P1, math.radians(-30), math.radians(25)) == (4, 5)  # -15, -30
    assert sonar.assign_sonars(P1, math.radians(60), math.radians(25)) == (1, 1)  # nearest: 30 deg
    with pytest.raises(ConfigError, match="strictly decrease"):
        sonar.assign_sonars(P1[::-1], 0.0, 0.3)


# --------------------------------------------------------------------- Sonar Prediction
def _literal_p1_rule(n_l: int, n_u: int, dtheta: float) -> tuple[int, int]:
    """[S0]'s Pioneer-1 rule as printed, applied once relative to the set at t_k1 (F2 fix)."""
    phi = P1
    dn = n_u - n_l
    if phi[2] <= dtheta < phi[1]:
        n_u += 1
    elif phi[1] <= dtheta < phi[0]:
        n_u += 2
    elif dtheta >= phi[0]:
        n_u += 3
    n_l = n_u - dn
    if phi[5] < dtheta <= phi[4]:
        n_l -= 1
    elif phi[6] < dtheta <= phi[5]:
        n_l -= 2
    elif dtheta <= phi[6]:
        n_l -= 3
    n_u = n_l + dn
    return n_l, n_u


@pytest.mark.parametrize(
    "deg, shift",
    [
        (0.0, 0),
        (14.99, 0),
        (15.0, 1),
        (29.99, 1),
        (30.0, 2),
        (89.99, 2),
        (90.0, 3),
        (150.0, 3),
        (-14.99, 0),
        (-15.0, -1),
        (-29.99, -1),
        (-30.0, -2),
        (-89.99, -2),
        (-90.0, -3),
        (-170.0, -3),
    ],
)
def test_sonar_prediction_boundaries_pioneer1(deg: float, shift: int) -> None:
    assert sonar.prediction_shift(math.radians(deg), P1) == shift
    got = sonar.sonar_prediction(2, 3, math.radians(deg), P1)
    expected = _literal_p1_rule(2, 3, math.radians(deg))
    clamped = (min(max(expected[0], 0), 6 - 1), min(max(expected[1], 1), 6))
    assert got == clamped
    assert got[1] - got[0] == 1  # width dn kept


def test_sonar_prediction_boundaries_pioneer2() -> None:
    for deg, shift in [
        (9.9, 0),
        (10.0, 1),
        (30.0, 2),
        (49.9, 2),
        (50.0, 3),
        (90.0, 4),
        (-10.0, -1),
        (-50.0, -3),
    ]:
        assert sonar.prediction_shift(math.radians(deg), P2) == shift, deg
    assert sonar.sonar_prediction(3, 4, math.radians(30.0), P2) == (5, 6)
    assert sonar.sonar_prediction(3, 4, math.radians(-30.0), P2) == (1, 2)


def test_sonar_prediction_is_relative_to_the_switch_and_clamped() -> None:
    # F2 fix: the same delta_theta always gives the same set (no accumulation over steps)
    for _ in range(5):
        assert sonar.sonar_prediction(1, 3, math.radians(20), P1) == (2, 4)
    assert sonar.sonar_prediction(4, 5, math.radians(120), P1) == (5, 6)  # clamped at the last index
    assert sonar.sonar_prediction(0, 1, math.radians(-120), P1) == (0, 1)  # clamped at index 0


# ------------------------------------------------------------------ Move Prediction (Eq. 6)
def test_move_prediction_matches_eq6() -> None:
    x, y, th = move_prediction(1.0, 2.0, math.radians(30), 0.1, 0.1)
    assert (x, y, th) == pytest.approx(
        (1.0 + 0.01 * math.cos(math.radians(30)), 2.0 + 0.01 * math.sin(math.radians(30)), math.radians(30))
    )
    est = LeaderEstimate(window=5, min_travel=0.3, speed_gain=0.2, v0=0.1, ts=0.1)
    est.reset(np.array([0.0, 0.0]), math.radians(-45), 0.0)
    for _ in range(50):
        est.move_predict()
    np.testing.assert_allclose(
        est.position, 50 * 0.01 * np.array([math.cos(-math.pi / 4), math.sin(-math.pi / 4)])
    )
    assert est.theta == pytest.approx(math.radians(-45))


def test_leader_estimate_recovers_heading_and_speed_from_fixes() -> None:
    est = LeaderEstimate(window=10, min_travel=0.3, speed_gain=0.5, v0=0.1, ts=0.1)
    est.reset(np.array([0.0, 0.0]), 0.0, 0.0)
    heading = math.radians(20)
    for k in range(1, 80):
        fix = 0.12 * 0.1 * k * np.array([math.cos(heading), math.sin(heading)])
        est.propagate()
        est.correct(fix, 1.0)
    assert est.theta == pytest.approx(heading, abs=1e-6)
    assert est.speed == pytest.approx(0.12, rel=1e-3)


def test_fix_from_measurement() -> None:
    p = fix_from_measurement(np.array([1.0, 1.0, math.pi / 2]), 0.6, math.radians(-30))
    np.testing.assert_allclose(
        p, [1.0 + 0.6 * math.cos(math.radians(60)), 1.0 + 0.6 * math.sin(math.radians(60))]
    )


# --------------------------------------------------------------- Position Approach (Eqs. 7-9)
def test_position_approach_target_eq7_and_drift_eq8() -> None:
    pose = np.array([2.0, 0.3, 0.0])
    p = approach.approach_target(pose, 0.6)
    # right isosceles triangle: F2 at (2.6, 0.3); P is 0.6 to the right of F2
    np.testing.assert_allclose(p, [2.6, -0.3], atol=1e-12)
    pose2 = np.array([0.0, 0.0, math.radians(40)])
    p2 = approach.approach_target(pose2, 0.5)
    np.testing.assert_allclose(
        p2, math.sqrt(2) * 0.5 * np.array([math.cos(math.radians(-5)), math.sin(math.radians(-5))])
    )
    theta_p = approach.target_heading(np.array([2.6, -0.3]), np.array([6.0, 0.0]))
    assert theta_p == pytest.approx(math.atan2(0.3, 3.4))
    q = approach.drift_target(p, theta_p, 0.1, 0.1)
    np.testing.assert_allclose(q, p + 0.01 * np.array([math.cos(theta_p), math.sin(theta_p)]))
    # atan2, not tan^-1: a goal behind still gives the right quadrant
    assert approach.target_heading(np.array([1.0, 0.0]), np.array([0.0, -1.0])) == pytest.approx(
        -3 * math.pi / 4
    )


def test_eq9_and_approach_command() -> None:
    base = np.array([3.0, 0.3])
    p = eq9_leader_position(base, 0.1, 0.6, math.radians(15))
    np.testing.assert_allclose(
        p, base + 0.6 * np.array([math.cos(0.1 + math.radians(15)), math.sin(0.1 + math.radians(15))])
    )
    v, w = approach.approach_command(np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.0]), 0.2, 1.5)
    assert (v, w) == pytest.approx((0.2, 0.0))
    v, w = approach.approach_command(np.array([0.0, 0.0, 0.0]), np.array([0.0, -1.0]), 0.2, 1.5)
    assert v == pytest.approx(0.0, abs=1e-12) and w == pytest.approx(-1.5 * math.pi / 2)


# --------------------------------------------------------------------------------- SMI
def _simulate_smi(
    d0: float, g0: float, d_ref: float, g_ref: float, v_l: float, steps: int
) -> tuple[float, float]:
    dt = 0.01
    pl = np.array([0.0, 0.0])
    th_l = 0.0
    th_f = 0.2
    pf = pl - d0 * np.array([math.cos(th_f + g0), math.sin(th_f + g0)])
    for _ in range(steps):
        rel = pl - pf
        d = float(np.hypot(*rel))
        g = math.atan2(rel[1], rel[0]) - th_f
        v, w = smi.smi_command(d, g, d_ref, g_ref, v_l, th_l, th_f, 1.0, 2.0)
        pf = pf + dt * v * np.array([math.cos(th_f), math.sin(th_f)])
        th_f += dt * w
        pl = pl + dt * v_l * np.array([math.cos(th_l), math.sin(th_l)])
    rel = pl - pf
    return float(np.hypot(*rel)), float(math.atan2(rel[1], rel[0]) - th_f)


def test_smi_regulates_distance_and_bearing() -> None:
    d, g = _simulate_smi(0.9, math.radians(-5), 0.6, math.radians(15), 0.1, 3000)
    assert d == pytest.approx(0.6, abs=1e-3)
    assert g == pytest.approx(math.radians(15), abs=1e-3)


def test_smi_closed_form_and_cos_floor() -> None:
    # leader straight ahead, same heading, at reference -> v = v_l, omega = 0
    v, w = smi.smi_command(0.6, 0.0, 0.6, 0.0, 0.1, 0.0, 0.0, 1.0, 2.0)
    assert (v, w) == pytest.approx((0.1, 0.0))
    v, w = smi.smi_command(0.8, 0.0, 0.6, 0.0, 0.1, 0.0, 0.0, 1.0, 2.0)
    assert v == pytest.approx(0.1 + 0.2)
    v, _ = smi.smi_command(
        0.6, math.radians(89.9), 0.6, math.radians(89.9), 0.0, 0.0, 0.0, 1.0, 2.0, min_cos=0.3
    )
    assert abs(v) < 1e-9
    v, _ = smi.smi_command(
        0.7, math.radians(89.9), 0.6, math.radians(89.9), 0.0, 0.0, 0.0, 1.0, 2.0, min_cos=0.3
    )
    assert v == pytest.approx(0.1 / 0.3)


# ----------------------------------------------------------------------------- avoidance
def test_sonar_groups_of_both_pioneers() -> None:
    g1 = avoidance.sonar_groups(P1)
    np.testing.assert_array_equal(np.flatnonzero(g1.left), [0, 1])
    np.testing.assert_array_equal(np.flatnonzero(g1.front), [2, 3, 4])
    np.testing.assert_array_equal(np.flatnonzero(g1.right), [5, 6])
    g2 = avoidance.sonar_groups(P2)
    np.testing.assert_array_equal(np.flatnonzero(g2.left), [0, 1])
    np.testing.assert_array_equal(np.flatnonzero(g2.front), [2, 3, 4, 5])
    np.testing.assert_array_equal(np.flatnonzero(g2.right), [6, 7])


@pytest.mark.parametrize(
    "hits, flag",
    [
        ((), None),
        ((3,), FLAG_FRONT),
        ((0,), FLAG_LEFT),
        ((6,), FLAG_RIGHT),
        ((1, 2), FLAG_FRONT_LEFT),
        ((4, 5), FLAG_FRONT_RIGHT),
        ((0, 3, 6), FLAG_LEFT_FRONT_RIGHT),
        ((1, 5), FLAG_LEFT_RIGHT),
    ],
)
def test_classify_sub_modes(hits: tuple[int, ...], flag: int | None) -> None:
    detected = np.zeros(7, bool)
    detected[list(hits)] = True
    ranges = np.where(detected, 0.3, 3.5)
    assert avoidance.classify(detected, avoidance.sonar_groups(P1), ranges, 0.15) == flag


def test_back_and_detection_exclusion_of_tracking_set() -> None:
    cfg = NavigatorConfig()
    thr = avoidance.detection_thresholds(P1, cfg)
    np.testing.assert_allclose(thr, np.maximum(cfg.detect_side, cfg.detect_front * np.abs(np.cos(P1))))
    # calibration lowers a threshold below what the sonar saw of the formation at the start
    start = np.array([0.155, 0.2, 0.19, 0.19, 2.8, 3.2, 2.2])
    cal = avoidance.calibrated_thresholds(thr, start, 0.08, 0.05)
    np.testing.assert_allclose(cal[:4], np.maximum(0.05, start[:4] - 0.08))
    np.testing.assert_allclose(cal[4:], thr[4:])
    ranges = np.array([3.5, 3.5, 0.25, 0.12, 3.5, 3.5, 3.5])
    tracking = np.array([0, 1, 1, 1, 0, 0, 0], bool)
    # leader predicted at 0.30 m raw on sonars 1..3: sonar 2 (0.25) agrees with it, sonar 3 is much closer
    det = avoidance.detect_obstacles(ranges, thr, tracking, np.full(7, 0.30), gate=0.1)
    np.testing.assert_array_equal(np.flatnonzero(det), [3])
    assert avoidance.classify(det, avoidance.sonar_groups(P1), ranges, 0.15) == FLAG_BACK


def test_avoidance_commands_turn_away() -> None:
    cfg = NavigatorConfig()
    groups = avoidance.sonar_groups(P1)
    thr = avoidance.detection_thresholds(P1, cfg)
    r = np.full(7, 3.5)
    assert avoidance.avoidance_command(FLAG_FRONT_RIGHT, r, groups, thr, cfg) == (cfg.v_slow, cfg.omega_avoid)
    assert avoidance.avoidance_command(FLAG_FRONT_LEFT, r, groups, thr, cfg) == (cfg.v_slow, -cfg.omega_avoid)
    r_left = r.copy()
    r_left[0] = 0.05
    v, w = avoidance.avoidance_command(FLAG_LEFT, r_left, groups, thr, cfg)
    assert v == cfg.v0 and w == pytest.approx(-min(cfg.omega_side_max, cfg.k_side * (cfg.detect_side - 0.05)))
    r_right = r.copy()
    r_right[6] = 0.05
    _, w = avoidance.avoidance_command(FLAG_RIGHT, r_right, groups, thr, cfg)
    assert w > 0
    r_f = r.copy()
    r_f[5] = 0.5  # right side shorter -> Front turns left
    assert avoidance.avoidance_command(FLAG_FRONT, r_f, groups, thr, cfg)[1] > 0
    assert avoidance.avoidance_command(FLAG_BACK, r, groups, thr, cfg) == (-cfg.v_back, 0.0)
    assert avoidance.avoidance_command(FLAG_LEFT_FRONT_RIGHT, r_f, groups, thr, cfg)[0] == 0.0
    with pytest.raises(ValueError):
        avoidance.avoidance_command(20, r, groups, thr, cfg)


# -------------------------------------------------------------------------------- config
def test_config_validation_and_previous_switches() -> None:
    prev = NavigatorConfig.previous()
    assert not (
        prev.use_keep_command or prev.use_form_change or prev.use_sonar_prediction or prev.use_move_prediction
    )
    with pytest.raises(ConfigError, match="keep_time"):
        NavigatorConfig(keep_time=-1.0)
    with pytest.raises(ConfigError, match="estimate_gain"):
        NavigatorConfig(estimate_gain=0.0)
    with pytest.raises(ConfigError, match="unknown field"):
        NavigatorConfig().with_overrides(no_such=1)
    with pytest.raises(ConfigError, match="formation_slots"):
        NavigatorConfig(formation_slots={"follower_0": (0.0, 0.0)})
    with pytest.raises(ConfigError, match=r"formation_slots\['follower_0'\]"):
        NavigatorConfig(formation_slots={"leader_0": (0.0, 0.0), "follower_0": (float("nan"), 0.0)})


def test_form_change_roles_pick_the_farthest_free_neighbour_of_the_team() -> None:
    from formation_env.formation import fujimori_slots
    from formation_env.policies.navigator import roles

    slots = fujimori_slots(4)
    seen = lambda rel: True  # noqa: E731
    # F1 blocked on its right: F2 (0.455 m to the left) beats L (0.155 m)
    assert roles.choose_new_leader("follower_0", slots, "leader_0", 1.0, seen, 0.2, 1.0)[0] == "follower_1"
    # ... unless F2 is not seen where the design puts it
    not_f2 = lambda rel: abs(rel[1] - 0.455) > 0.01  # noqa: E731
    assert roles.choose_new_leader("follower_0", slots, "leader_0", 1.0, not_f2, 0.2, 1.0)[0] == "leader_0"
    # F3 blocked on its right: F4 is farthest left; without F4 in the team, F1 or F2 (never an absent robot)
    assert roles.choose_new_leader("follower_2", slots, "follower_0", 1.0, seen, 0.2, 1.0)[0] == "follower_3"
    three = {k: v for k, v in slots.items() if k != "follower_3"}
    assert roles.choose_new_leader("follower_2", three, "follower_0", 1.0, seen, 0.2, 1.0)[0] == "follower_1"
    # blocked on the left with nobody further right: the own leader, at its design offset
    name, rel = roles.choose_new_leader("follower_0", slots, "leader_0", -1.0, seen, 0.2, 1.0)
    np.testing.assert_allclose(rel, np.asarray(slots["leader_0"]) - np.asarray(slots["follower_0"]))
    assert name == "leader_0"


def test_line_tail_skips_a_taken_line_slot_and_chain_side_is_the_leaders_side() -> None:
    """3-4 followers (issue 10): in the 4-wedge the Line slot behind F2 is 0.31 m from F4's slot, so F1
    lines up behind F4; in the 3-wedge (no F4) behind F2; mirrored (F2 blocked) the Line slot behind
    F1 is F3's place, so F2 lines up behind F3. A clearance of 0 or 0.3 m keeps the first choice."""
    from formation_env.formation import fujimori_slots
    from formation_env.policies.navigator import roles

    four, three = fujimori_slots(4), fujimori_slots(3)
    assert roles.line_tail("follower_1", "follower_0", four, 0.6, 0.45) == "follower_3"
    assert roles.line_tail("follower_1", "follower_0", four, 0.6, 0.3) == "follower_1"
    assert roles.line_tail("follower_1", "follower_0", three, 0.6, 0.45) == "follower_1"
    assert roles.line_tail("follower_0", "follower_1", three, 0.6, 0.45) == "follower_2"
    assert roles.line_tail("follower_0", "follower_1", fujimori_slots(2), 0.6, 0.45) == "follower_0"
    # the own slot never counts as taken: F3 behind F1 (its Line slot is 0.155 m from F3's wedge slot)
    assert roles.line_tail("follower_0", "follower_2", four, 0.6, 0.45) == "follower_0"
    # F3's leader F1 is on its left, F4's leader F2 on its right; unknown agents keep the default
    assert roles.chain_side("follower_2", "follower_0", four, -1.0) == 1.0
    assert roles.chain_side("follower_3", "follower_1", four, 1.0) == -1.0
    assert roles.chain_side("follower_9", "follower_1", four, 1.0) == 1.0


def test_line_slot_clearance_must_be_non_negative() -> None:
    with pytest.raises(ConfigError, match=r"line_slot_clearance = -0.1: must be a finite number >= 0"):
        NavigatorConfig(line_slot_clearance=-0.1)


@pytest.mark.parametrize("name", ["chain_line_extra", "nr_tail_margin", "nr_tail_via", "nr_tail_gap_stop",
                                  "nr_tail_side_clear", "nr_tail_side_see", "nr_tail_fit_cut"])
def test_wedge_round_2_lengths_must_be_non_negative(name: str) -> None:
    with pytest.raises(ConfigError, match=rf"{name} = -0.05: must be a finite number >= 0"):
        NavigatorConfig(**{name: -0.05})


def test_clamped_bearing_limits_the_cut_towards_one_side_only() -> None:
    ref, cut = 0.1, 0.05
    # towards the limited side (left, +1): turned back to ref + cut
    assert approach.clamped_bearing(0.5, ref, 1.0, cut) == pytest.approx(ref + cut)
    # the other side and small deviations are unchanged
    assert approach.clamped_bearing(-0.4, ref, 1.0, cut) == pytest.approx(-0.4)
    assert approach.clamped_bearing(0.12, ref, 1.0, cut) == pytest.approx(0.12)
    assert approach.clamped_bearing(-0.4, ref, -1.0, cut) == pytest.approx(ref - cut)
    # the bearing override of approach_command: straight ahead although the target is to the left
    v, w = approach.approach_command(np.array([0.0, 0.0, 0.0]), np.array([1.0, 1.0]), 0.2, 1.5, bearing=0.0)
    assert (v, w) == pytest.approx((0.2, 0.0))


def test_line_bearing_joins_the_drift_line_before_the_point() -> None:
    theta_p, look, cap = 0.2, 0.3, math.radians(45.0)
    c, s = math.cos(theta_p), math.sin(theta_p)
    aim = np.array([1.0, 0.5])

    def at(a: float, e: float) -> np.ndarray:  # the robot a [m] behind and e [m] right of the aim point
        return np.array([aim[0] - a * c + e * s, aim[1] - a * s - e * c, theta_p])

    # far behind on the line: along the drift; far behind and to the side: the straight bearing
    assert approach.line_bearing(at(2.0, 0.0), aim, theta_p, look, cap) == pytest.approx(theta_p)
    bearing = approach.line_bearing(at(2.0, 0.2), aim, theta_p, look, cap)
    assert bearing == pytest.approx(theta_p + math.atan2(0.2, 2.0))
    # abreast (a = 0) and 0.1 m right: it steers onto the line over the look-ahead, not at 90 deg
    bearing = approach.line_bearing(at(0.0, 0.1), aim, theta_p, look, cap)
    assert bearing == pytest.approx(theta_p + math.atan2(0.1, look))
    # a large offset is capped; mirrored offsets give mirrored courses
    assert approach.line_bearing(at(0.0, 1.0), aim, theta_p, look, cap) == pytest.approx(theta_p + cap)
    assert approach.line_bearing(at(0.0, -1.0), aim, theta_p, look, cap) == pytest.approx(theta_p - cap)


@pytest.mark.parametrize("name", ["nr_approach_angle", "nr_lookahead", "nr_via_lateral", "nr_pass_width"])
def test_navmirror_parameters_refuse_bad_values(name: str) -> None:
    with pytest.raises(ConfigError, match=name):
        NavigatorConfig(**{name: -0.1})
    with pytest.raises(ConfigError, match=name):
        NavigatorConfig(**{name: float("nan")})
