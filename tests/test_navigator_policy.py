"""Mode-machine tests of the navigator policies on hand-made SensorPackets (no env needed)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _navigator_helpers import P1_DEG, P2_DEG, make_packet

from formation_env.policies import list_policies, make
from formation_env.policies.navigator import NavigatorConfig, NavigatorLeaderPolicy, NavigatorPolicy
from formation_env.policies.navigator.config import (
    FLAG_FINAL,
    FLAG_NF,
    FLAG_NR,
    FLAG_NS,
    FLAG_RIGHT,
)
from formation_env.types import FormationChange

RNG = np.random.default_rng(0)


def _granted(req: FormationChange) -> dict:
    """make_packet keywords of a packet after the env granted ``req`` (the runner passes every
    request on; a packet still showing the old formation means the request was refused)."""
    return {"leader": req.leader, "d_ref": req.distance, "gamma_ref_deg": math.degrees(req.bearing),
            "shape_code": req.shape_code}


def _right_obstacle() -> np.ndarray:
    r = np.full(7, 3.5)
    r[6] = 0.08  # -90 deg sonar: below detect_side -> Right sub-mode
    return r


def _front_right_obstacle(neighbour_left: bool = True) -> np.ndarray:
    r = np.full(7, 3.5)
    r[5] = 0.15  # -30 deg (outside F1's tracking set 1..4), below its threshold: an obstacle ahead-right
    if neighbour_left:
        r[0] = 0.155  # +90 deg: F2 beside F1 where the Triangle puts it
    return r


def test_registered_names() -> None:
    names = list_policies()
    for name in ("navigator", "navigator-previous", "navigator-leader"):
        assert name in names
    assert isinstance(make("navigator"), NavigatorPolicy)
    prev = make("navigator-previous")
    assert isinstance(prev, NavigatorPolicy) and not prev.config.use_form_change
    assert isinstance(make("navigator-leader"), NavigatorLeaderPolicy)
    assert make("navigator", keep_time=0.7).config.keep_time == 0.7


def test_keep_command_holds_the_last_a_command_for_keep_time() -> None:
    # the synthetic packets show no neighbours; a 1 s start calibration keeps the step times of this test
    cfg = NavigatorConfig(keep_time=1.5, calibrate_design=False, calibration_time=1.0)
    pol = NavigatorPolicy(cfg)
    pol.reset(make_packet(agent="follower_1", gamma_ref_deg=-30.0), RNG)
    t = 0.0
    for _ in range(12):  # past the 1 s start calibration
        t += 0.1
        pol.act(make_packet(agent="follower_1", time=t, gamma_ref_deg=-30.0))
        assert pol.status()["mode_flag"] == FLAG_NF
    t += 0.1
    a_action = pol.act(make_packet(agent="follower_1", time=t, ranges=_right_obstacle(), gamma_ref_deg=-30.0))
    assert pol.status()["mode_flag"] == FLAG_RIGHT
    assert a_action[1] > 0  # turn left, away from the obstacle on the right
    held = []
    flags = []
    for _ in range(25):
        t += 0.1
        held.append(pol.act(make_packet(agent="follower_1", time=t, gamma_ref_deg=-30.0)))
        flags.append(pol.status()["mode_flag"])
    n_keep = round(cfg.keep_time / 0.1)
    assert flags[:n_keep] == [FLAG_NS] * n_keep
    assert flags[n_keep] == FLAG_NF
    for action in held[:n_keep]:
        np.testing.assert_array_equal(action, a_action)
    assert not np.array_equal(held[n_keep], a_action)


def test_previous_algorithm_has_no_keep_command() -> None:
    pol = NavigatorPolicy(previous=True, calibration_time=0.0)
    pol.reset(make_packet(agent="follower_1", gamma_ref_deg=-30.0), RNG)
    pol.act(make_packet(agent="follower_1", time=0.1, ranges=_right_obstacle(), gamma_ref_deg=-30.0))
    assert pol.status()["mode_flag"] == FLAG_RIGHT
    pol.act(make_packet(agent="follower_1", time=0.2, gamma_ref_deg=-30.0))
    assert pol.status()["mode_flag"] == FLAG_NF


def test_form_change_swaps_leader_references_and_waits() -> None:
    cfg = NavigatorConfig(wait_time=2.0, calibration_time=0.0)
    pol = NavigatorPolicy(cfg)
    pol.reset(make_packet(), RNG)
    pol.act(make_packet(time=0.1))
    assert pol.formation_request() is None
    before = pol.status()
    t = 0.2
    action = pol.act(make_packet(time=t, ranges=_front_right_obstacle()))
    st = pol.status()
    assert st["mode_flag"] == FLAG_RIGHT  # Right sub-mode seen by a diagonal sonar: Form Change is judged
    req = pol.formation_request()
    assert req == FormationChange(
        follower="follower_0", leader="follower_1", distance=0.6, bearing=0.0, shape_code=71
    )
    assert pol.formation_request() is None  # asked once
    assert st["leader"] == "follower_1" and st["shape_code"] == 71 and st["waiting"]
    np.testing.assert_array_equal(action, [0.0, 0.0])  # Wait
    # the estimate jumps to F2's design place seen from F1's own pose (origin, heading 0): F2 - F1 slot
    assert before["leader"] == "leader_0"
    assert st["leader_est_x"] == pytest.approx(0.6 * math.cos(math.radians(15)) - 0.6 * math.cos(math.radians(30)),
                                               abs=1e-6)
    assert st["leader_est_y"] == pytest.approx(0.6 * math.sin(math.radians(15)) + 0.3, abs=1e-6)
    # still waiting (and standing) for wait_time, even once the obstacle is out of view
    for k in range(1, 19):
        act = pol.act(make_packet(time=t + 0.1 * k, ranges=_front_right_obstacle() if k < 5 else None,
                                  **_granted(req)))
        np.testing.assert_array_equal(act, [0.0, 0.0])
    assert pol.events[0][1].startswith("Form Change")


def test_reconstruction_requests_the_original_formation_and_finishes_at_p() -> None:
    cfg = NavigatorConfig(wait_time=0.5, keep_time=0.2, nr_min_line_time=3.0, nr_clear_time=1.0,
                          calibration_time=0.0, nr_target_eq7=True, eq8_literal=True)
    pol = NavigatorPolicy(cfg)
    pol.reset(make_packet(), RNG)
    pol.act(make_packet(time=0.1, ranges=_front_right_obstacle()))
    line = pol.formation_request()
    assert line is not None
    t = 0.1
    pose = (0.0, 0.0, 0.0)
    flags = []
    prev_status = pol.status()
    while t < 4.5:
        t += 0.1
        pol.act(make_packet(time=t, pose=pose, **_granted(line)))
        flags.append(pol.status()["mode_flag"])
        if flags[-1] == FLAG_NR:
            break
        prev_status = pol.status()
    assert flags[-1] == FLAG_NR
    assert t >= 0.1 + cfg.nr_min_line_time - 1e-9
    req = pol.formation_request()
    assert req == FormationChange(
        follower="follower_0", leader="leader_0", distance=0.6, bearing=math.radians(15.0), shape_code=73
    )
    st = pol.status()
    assert st["leader"] == "leader_0" and st["shape_code"] == 73
    target = np.array([st["target_x"], st["target_y"]])
    # Eq. 7 with d_f1 = the estimated distance to F2 at t_k3 - 1 (F1 at the origin, heading 0)
    d_f = prev_status["d_est"]
    np.testing.assert_allclose(
        target, math.sqrt(2) * d_f * np.array([math.cos(-math.pi / 4), math.sin(-math.pi / 4)]), atol=1e-9
    )
    # Eq. 9 (literal): L's estimate = F2's estimate + d_ref (cos, sin)(theta_p + gamma_ref)
    theta_p = math.atan2(0.0 - target[1], 6.0 - target[0])
    f2 = np.array([prev_status["leader_est_x"], prev_status["leader_est_y"]])
    expect_l = f2 + 0.6 * np.array(
        [math.cos(theta_p + math.radians(15)), math.sin(theta_p + math.radians(15))]
    )
    # the status is after one Move Prediction step (Eq. 6) at v0 along theta_p
    expect_l += 0.01 * np.array([math.cos(theta_p), math.sin(theta_p)])
    np.testing.assert_allclose([st["leader_est_x"], st["leader_est_y"]], expect_l, atol=1e-9)
    # drive onto the target: reconstruction done, back to N-f behind L
    pol.act(make_packet(time=t + 0.1, pose=(float(target[0]), float(target[1]), 0.0)))
    assert pol.status()["mode_flag"] in (FLAG_NF, FLAG_FINAL)
    texts = [e[1] for e in pol.events]
    assert texts[0].startswith("Form Change") and texts[1].startswith("N-r start")
    assert texts[2].startswith("Reconstruction done")


@pytest.mark.parametrize("angles", [P1_DEG, P2_DEG])
def test_every_action_is_finite_and_inside_the_action_space(angles: np.ndarray) -> None:
    rng = np.random.default_rng(3)
    n = angles.size
    for previous in (False, True):
        for agent, g in (("follower_0", 15.0), ("follower_1", -30.0)):
            pol = NavigatorPolicy(previous=previous)
            pol.reset(make_packet(agent=agent, angles_deg=angles, gamma_ref_deg=g), rng)
            leader = NavigatorLeaderPolicy()
            leader.reset(make_packet(agent="leader_0", angles_deg=angles, leader=None), rng)
            raw: list[tuple[float, float]] = []  # the physical commands before normalise_command
            for core in (pol.core, leader.core):
                step = core.step
                core.step = lambda pkt, _step=step, _raw=raw: _raw.append(_step(pkt)) or _raw[-1]  # type: ignore
            pose = np.zeros(3)
            for k in range(400):
                ranges = rng.uniform(0.1, 3.5, n) if k % 3 else np.full(n, 3.5)
                fired = rng.random(n) < 0.4
                pose = pose + rng.normal(0, 0.02, 3)
                for p, a, ld in ((pol, agent, "leader_0"), (leader, "leader_0", None)):
                    pkt = make_packet(
                        agent=a,
                        time=0.1 * (k + 1),
                        ranges=ranges,
                        fired=fired,
                        angles_deg=angles,
                        pose=tuple(pose),
                        gamma_ref_deg=g,
                        leader=ld,
                    )
                    act = p.act(pkt)
                    assert act.shape == (2,) and act.dtype == np.float32
                    assert np.all(np.isfinite(act)) and np.all(np.abs(act) <= 1.0)
                    st = p.status()
                    assert isinstance(st["mode_flag"], int)
            assert len(raw) == 800 and np.all(np.isfinite(np.asarray(raw)))


def test_leader_decelerates_in_f_mode_and_stops_at_goal() -> None:
    leader = NavigatorLeaderPolicy()
    leader.reset(make_packet(agent="leader_0", leader=None), RNG)
    far = leader.act(make_packet(agent="leader_0", leader=None, pose=(0.0, 0.0, 0.0)))
    assert far[0] == pytest.approx(0.1 / 0.2)
    near = leader.act(make_packet(agent="leader_0", leader=None, pose=(5.8, 0.0, 0.0)))
    assert leader.status()["mode_flag"] == FLAG_FINAL and 0 < near[0] < far[0]
    stop = leader.act(make_packet(agent="leader_0", leader=None, pose=(5.99, 0.0, 0.0)))
    np.testing.assert_array_equal(stop, [0.0, 0.0])


def test_follower_holds_formation_on_ideal_sonar_readings() -> None:
    """Closed loop on a hand-made world: L drives straight, F1's sonars return the true range."""
    pol = NavigatorPolicy()
    pos = np.array([-0.6 * math.cos(math.radians(15)) - 0.1, -0.6 * math.sin(math.radians(15)) + 0.05])
    th = 0.05
    lead = np.array([0.0, 0.0])
    angles = np.radians(P1_DEG)
    pol.reset(make_packet(pose=(pos[0], pos[1], th), goal=None), RNG)
    for k in range(600):
        rel = lead - pos
        d = float(np.hypot(*rel))
        bearing = math.atan2(rel[1], rel[0]) - th
        ranges = np.full(7, 3.5)
        seen = np.abs(np.angle(np.exp(1j * (angles - bearing)))) < math.radians(15)
        ranges[seen] = d - 0.13 - 0.22  # centre distance minus transducer offset and echo depth
        fired = np.zeros(7, bool)
        fired[[k % 7, (k + 3) % 7]] = True
        act = pol.act(
            make_packet(time=0.1 * (k + 1), ranges=ranges, fired=fired, pose=(pos[0], pos[1], th), goal=None)
        )
        v, w = float(act[0]) * 0.2, float(act[1]) * 1.75
        pos = pos + 0.1 * v * np.array([math.cos(th), math.sin(th)])
        th += 0.1 * w
        lead = lead + np.array([0.01, 0.0])
    rel = lead - pos
    assert float(np.hypot(*rel)) == pytest.approx(0.6, abs=0.06)
    assert math.degrees(math.atan2(rel[1], rel[0]) - th) == pytest.approx(15.0, abs=8.0)
    assert pol.status()["mode_flag"] == FLAG_NF


def _blocked(agent: str, gamma: float, ranges: np.ndarray) -> NavigatorPolicy:
    pol = NavigatorPolicy(calibration_time=0.0)
    pol.reset(make_packet(agent=agent, gamma_ref_deg=gamma), RNG)
    pol.act(make_packet(agent=agent, time=0.1, gamma_ref_deg=gamma, ranges=ranges))
    return pol


def test_form_change_roles_are_decided_at_run_time() -> None:
    # F2 blocked on its left (the mirrored world): it lines up behind F1, seen on its right
    r = np.full(7, 3.5)
    r[1] = 0.15  # +30 deg obstacle ahead-left
    r[6] = 0.155  # -90 deg: F1 beside F2
    req = _blocked("follower_1", -30.0, r).formation_request()
    assert req is not None and req.follower == "follower_1" and req.leader == "follower_0"
    # F1 blocked on its right but nobody seen on its left (a lone follower): Line behind its own leader
    req = _blocked("follower_0", 15.0, _front_right_obstacle(neighbour_left=False)).formation_request()
    assert req is not None and req.leader == "leader_0" and req.shape_code == 71 and req.bearing == 0.0
    # F1 blocked on its LEFT: F2 is on the blocked side, so F1 does not line up behind it
    r = np.full(7, 3.5)
    r[1] = 0.05  # +30 deg (a tracking sonar): far shorter than the leader there -> an obstacle
    r[0] = 0.155
    req = _blocked("follower_0", 15.0, r).formation_request()
    assert req is not None and req.leader == "leader_0"


def test_normalise_command_refuses_non_finite_commands() -> None:
    from formation_env.policies.base import NonFiniteCommandError, normalise_command

    pkt = make_packet()
    np.testing.assert_allclose(normalise_command(0.1, -10.0, pkt), [0.5, -1.0])
    for v, w in ((math.nan, 0.0), (0.0, math.inf), (-math.inf, 0.0)):
        with pytest.raises(NonFiniteCommandError, match="follower_0: policy command .* is not finite"):
            normalise_command(v, w, pkt)


def test_start_calibration_takes_what_is_seen_in_the_first_second_for_the_formation() -> None:
    pol = NavigatorPolicy()
    pol.reset(make_packet(), RNG)
    r = _front_right_obstacle()
    pol.act(make_packet(time=0.5, ranges=r))  # inside calibration_time: a neighbour, not an obstacle
    assert pol.status()["mode_flag"] == FLAG_NF and pol.formation_request() is None
    r2 = r.copy()
    r2[5] = 0.15 - pol.config.calibration_margin - 0.01  # later and clearly closer than at the start
    pol.act(make_packet(time=pol.config.calibration_time + 0.5, ranges=r2))
    assert pol.status()["mode_flag"] != FLAG_NF and pol.formation_request() is not None


def test_default_reconstruction_target_is_the_design_slot_and_drifts_along_the_line_leader() -> None:
    cfg = NavigatorConfig(wait_time=0.5, keep_time=0.2, nr_min_line_time=3.0, nr_clear_time=1.0, calibration_time=0.0)
    pol = NavigatorPolicy(cfg)
    pol.reset(make_packet(), RNG)
    pol.act(make_packet(time=0.1, ranges=_front_right_obstacle()))
    t, prev = 0.1, pol.status()
    while pol.status()["mode_flag"] != FLAG_NR and t < 4.5:
        prev = pol.status()
        t += 0.1
        pol.act(make_packet(time=t))
    st = pol.status()
    assert st["mode_flag"] == FLAG_NR
    f2 = np.array([prev["leader_est_x"], prev["leader_est_y"]])
    back = 0.6 * math.cos(math.radians(15)) - 0.6 * math.cos(math.radians(30))  # F1 slot 0.06 m behind F2's
    side = 0.6 * math.sin(math.radians(15)) + 0.3  # and 0.455 m to its right
    # P(t_k3): F1's design slot relative to F2's estimate (F1 at the origin, heading 0)
    np.testing.assert_allclose([st["target_x"], st["target_y"]], f2 + np.array([-back, -side]), atol=1e-9)
    # P drifts along F2's estimated heading (0 here) and stops where L would be at the goal (far: it moves)
    pol.act(make_packet(time=t + 0.1))
    st2 = pol.status()
    assert st2["target_x"] > st["target_x"] and st2["target_y"] == pytest.approx(st["target_y"], abs=1e-9)


def test_line_follower_caps_its_speed_by_the_gap_its_front_sonars_measure() -> None:
    """In Line the front sonars see the Line leader's rear directly: v <= v0 (d - 0.52) / (0.6 - 0.52)
    with d = reading + along + echo_depth, in every mode; nothing is capped before the Form Change."""
    cfg = NavigatorConfig(wait_time=0.3, keep_time=0.1, calibration_time=0.0)
    pol = NavigatorPolicy(cfg)
    pol.reset(make_packet(), RNG)
    pol.act(make_packet(time=0.1, ranges=_front_right_obstacle()))
    line = pol.formation_request()
    assert line is not None and pol.status()["shape_code"] == 71
    along = 0.13  # P1 front transducers: 0.13 m ahead of the centre, along their beams
    behind_f2 = (0.06 - 0.6, 0.455, 0.0)  # F1 0.6 m straight behind F2's estimate (its design place)
    t = 0.1
    for gap, cap in ((0.56, 0.05), (0.50, 0.0)):
        r = np.full(7, 3.5)
        r[2:5] = gap - along - cfg.echo_depth
        for _ in range(8):
            t += 0.1
            pol.act(make_packet(time=t, ranges=r, pose=behind_f2, **_granted(line)))
        st = pol.status()
        assert st["mode_flag"] in (FLAG_NF, FLAG_NS) and st["v_cmd"] <= cap + 1e-9, (gap, st)
    # far enough behind: no cap from the gap (the SMI closes up at more than v0)
    r = np.full(7, 3.5)
    r[2:5] = 0.75 - along - cfg.echo_depth
    for _ in range(8):
        t += 0.1
        pol.act(make_packet(time=t, ranges=r, pose=behind_f2, **_granted(line)))
    assert pol.status()["v_cmd"] > cfg.v0


def test_refused_requests_undo_the_form_change_and_repeat_the_way_back() -> None:
    """A packet that still shows the old formation after a request means the env refused it (two
    followers asking for a cycle or one slot): a Form Change is undone, an N-r request asked again."""
    from formation_env.policies.navigator.reform import RETRY_TIME

    cfg = NavigatorConfig(wait_time=0.5, keep_time=0.2, nr_min_line_time=3.0, nr_clear_time=1.0, calibration_time=0.0)
    pol = NavigatorPolicy(cfg)
    pol.reset(make_packet(), RNG)
    pol.act(make_packet(time=0.1, ranges=_front_right_obstacle()))
    assert pol.formation_request() is not None and pol.status()["waiting"]
    action = pol.act(make_packet(time=0.2, ranges=_front_right_obstacle()))  # refused: old leader, shape 73
    st = pol.status()
    assert st["leader"] == "leader_0" and st["shape_code"] == 73 and not st["waiting"]
    assert st["mode_flag"] == FLAG_RIGHT and np.any(action != 0.0)  # avoids as the previous method would
    assert "Form Change refused" in st["event"] and pol.formation_request() is None
    # granted the second time (a new A-mode entry), then the way back (N-r) is refused and asked again
    pol.act(make_packet(time=0.3))
    pol.act(make_packet(time=0.4, ranges=_front_right_obstacle()))
    line = pol.formation_request()
    assert line is not None
    t = 0.4
    while pol.status()["mode_flag"] != FLAG_NR and t < 5.0:
        t += 0.1
        pol.act(make_packet(time=t, **_granted(line)))
    back = pol.formation_request()
    assert back is not None and back.leader == "leader_0" and back.shape_code == 73
    asked = []
    for k in range(1, 16):
        pol.act(make_packet(time=t + 0.1 * k, **_granted(line)))  # the env keeps the Line slot
        if pol.formation_request() == back:
            asked.append(round(0.1 * k, 6))
    assert len(asked) == 1 and RETRY_TIME + 0.1 - 1e-6 <= asked[0] <= RETRY_TIME + 0.2 + 1e-6  # seen at +0.1
