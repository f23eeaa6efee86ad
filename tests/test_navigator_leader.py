"""Leader avoidance and turning-leader tracking of the Fujimori navigator (issue 10, branch navlead).

Units: m, rad, s. The episode tests use the packaged Fujimori world without its obstacle and a scripted
leader that turns (an S-curve), so that only the followers' tracking of a turning leader is tested.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from formation_env.config import load_scenario
from formation_env.episode import run_episode
from formation_env.errors import ConfigError
from formation_env.policies.base import BasePolicy, normalise_command
from formation_env.policies.navigator.config import NavigatorConfig
from formation_env.policies.navigator.echoes import StaticEchoMemory, echo_points
from formation_env.policies.navigator.estimate import LeaderEstimate
from formation_env.types import SensorPacket


class _TurningLeader(BasePolicy):
    """Straight at v0 until ``start`` [s], then an S-curve: ``omega`` [rad/s] for ``turn`` [s], -omega
    for 2 ``turn``, omega for ``turn``; straight again afterwards."""

    name = "test-turning-leader"

    def __init__(self, omega: float, turn: float = 5.0, start: float = 8.0, v: float = 0.1) -> None:
        self.omega, self.turn, self.start, self.v = omega, turn, start, v

    def act(self, packet: SensorPacket) -> np.ndarray:
        t = float(packet.time) - self.start
        w = 0.0
        if 0.0 <= t < self.turn or 3 * self.turn <= t < 4 * self.turn:
            w = self.omega
        elif self.turn <= t < 3 * self.turn:
            w = -self.omega
        return normalise_command(self.v, w, packet)


def _open_world() -> dict:
    data = dataclasses.asdict(load_scenario("fujimori2018_large_obstacle"))
    data["obstacles"] = []
    data["max_cycles"] = 220
    return data


def _robot_contacts(omega: float, seed: int, **params: float) -> list:
    res = run_episode(_open_world(), "navigator", leader_policy=_TurningLeader(omega), seed=seed,
                      policy_params={"navigator": dict(use_form_change=False, **params)})
    return [e for e in res.log.events if e[2].startswith("collision")]


def test_estimate_turn_rate_and_lead_heading_follow_a_turning_leader() -> None:
    """Fixes along a circle (v0 = 0.1 m/s, 0.1 rad/s): the windowed turn rate has the leader's sign and
    size, and the heading extrapolated by the estimate's lag is nearer the true heading than the estimate."""
    ts, v0, omega = 0.1, 0.1, 0.1
    est = LeaderEstimate(window=20, min_travel=0.3, speed_gain=0.2, v0=v0, ts=ts, max_turn_rate=0.2, v_cap=v0)
    est.reset(np.zeros(2), 0.0, v0)
    x = y = th = 0.0
    for _ in range(150):  # 15 s of turning
        x, y, th = x + v0 * ts * math.cos(th), y + v0 * ts * math.sin(th), th + omega * ts
        est.propagate()
        est.correct(np.array([x, y]), 0.3)
    assert 0.05 < est.rate < 0.15
    lag_now = abs(th - est.theta)
    lag_lead = abs(th - est.predicted_heading(1.5))
    assert lag_now > 0.1  # the plain estimate lags by > 5.7 deg at 0.1 rad/s
    assert lag_lead < 0.5 * lag_now


def test_lead_heading_is_bounded_by_the_turn_limit() -> None:
    est = LeaderEstimate(window=5, min_travel=0.3, speed_gain=0.2, v0=0.1, ts=0.1, max_turn_rate=0.05)
    est.reset(np.zeros(2), 0.0, 0.1)
    est.rate = 3.0  # a corrupted rate must not spin the extrapolated heading
    assert abs(est.predicted_heading(2.0)) <= 0.05 * 2.0 + 1e-12


@pytest.mark.parametrize("field", ["open_distance", "heading_lead", "leader_corridor", "fix_gate_extra",
                                   "guard_stall_time", "open_turn_rate", "static_echo_age",
                                   "leader_ramp_time"])
def test_new_fields_refuse_negative_values(field: str) -> None:
    with pytest.raises(ConfigError, match=rf"NavigatorConfig\.{field} = -1\.0: must be a finite number >= 0"):
        NavigatorConfig(**{field: -1.0})


@pytest.mark.parametrize("field", ["open_lookahead", "leader_lookahead", "open_half_angle"])
def test_new_lengths_refuse_zero(field: str) -> None:
    with pytest.raises(ConfigError, match=rf"NavigatorConfig\.{field} = 0\.0: must be a finite number > 0"):
        NavigatorConfig(**{field: 0.0})


@pytest.mark.parametrize("omega", [0.1, -0.1])
def test_followers_that_open_up_track_a_turning_leader(omega: float) -> None:
    """An S-curve of the leader at 0.1 rad/s (turn radius 1 m): the Triangle followers collide with the
    leader or with each other without opening (the documented limit), and stay clear in every seed when
    they drop back by ``open_distance`` while their estimate of the leader turns."""
    closed = [_robot_contacts(omega, s, estimate_turn_rate=0.2) for s in (0, 1)]
    opened = [_robot_contacts(omega, s, estimate_turn_rate=0.2, open_distance=0.3) for s in (0, 1, 2)]
    assert all(closed), closed
    assert not any(opened), opened


def _run_past(rng: np.random.Generator, leader_speed: float, steps: int = 40) -> list[bool]:
    """A follower drives along x at v0 (dead-reckoned pose with cm noise); sonar 0 looks ahead (0 deg) at a
    target that starts 1 m ahead and moves along x at ``leader_speed`` [m/s]. Returns the static flags."""
    angles = np.array([0.0])
    positions = np.zeros((1, 2))
    memory = StaticEchoMemory(horizon=3.0, min_age=1.5, radius=0.5 * 0.1 * 1.5)
    flags = []
    for k in range(steps):
        t = 0.1 * k
        x_f = 0.1 * t + rng.normal(0.0, 0.005)
        x_t = 1.0 + leader_speed * t
        reading = x_t - x_f + rng.normal(0.0, 0.01)
        pts = echo_points(np.array([x_f, 0.0, 0.0]), np.array([reading]), np.array([True]), angles,
                          positions, range_max=3.0)
        flags.append(bool(memory.update(t, pts)[0]))
    return flags


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_static_echo_memory_tells_an_obstacle_from_a_moving_leader(seed: int) -> None:
    """An echo that stays put in the world frame while the follower moves is static once it has been seen
    for ``min_age``; the echo of a leader moving at v0 never is (it moves 0.15 m in 1.5 s)."""
    rng = np.random.default_rng(seed)
    obstacle = _run_past(rng, leader_speed=0.0)
    leader = _run_past(rng, leader_speed=0.1)
    assert not any(obstacle[:15])  # nothing is older than 1.5 s yet
    assert all(obstacle[16:]), obstacle
    assert not any(leader), leader


def test_echo_points_ignore_unfired_and_out_of_range_sonars() -> None:
    pts = echo_points(np.array([1.0, 2.0, math.pi / 2]), np.array([0.5, 0.5, 3.0]), np.array([True, False, True]),
                      np.array([0.0, 0.1, -0.1]), np.zeros((3, 2)), range_max=3.0)
    assert np.allclose(pts[0], [1.0, 2.5])
    assert np.isnan(pts[1]).all() and np.isnan(pts[2]).all()


def test_static_echo_memory_refuses_bad_ages() -> None:
    with pytest.raises(ValueError, match="horizon > min_age > 0"):
        StaticEchoMemory(horizon=1.0, min_age=1.5, radius=0.075)


_SET_A = dict(leader_pass=False, open_distance=0.3, open_lookahead=3.0, leader_detect_front=1.2, leader_omega=0.1,
              estimate_turn_rate=0.1, guard_stall_time=2.0, fix_gate_extra=0.15)


def _form_change_in_random_world(seed: int, **params: float) -> bool:
    """Whether a follower requests Form Change in the first 40 s of random world ``seed`` (set A + params)."""
    data = dataclasses.asdict(load_scenario("fujimori2018_large_obstacle_random"))
    data["max_cycles"] = 400
    pp = dict(_SET_A, **params)
    res = run_episode(data, "navigator", leader_policy="navigator-leader", seed=seed,
                      policy_params={"navigator": pp, "navigator-leader": pp})
    return any(e[2].startswith("formation change") for e in res.log.events)


def test_static_echoes_let_the_blocked_follower_reach_form_change() -> None:
    """Random worlds 0, 3, 6 (the obstacle blocks one follower behind an avoiding, opened formation): with
    set A the follower's leader estimate walks onto the obstacle's echoes and no Form Change comes in 40 s;
    with ``static_echo_age`` those echoes are no fix and count as an obstacle, and Form Change comes in each."""
    seeds = (0, 3, 6)
    without = [_form_change_in_random_world(s) for s in seeds]
    with_static = [_form_change_in_random_world(s, static_echo_age=1.5) for s in seeds]
    assert not any(without), without
    assert all(with_static), with_static


def test_evaluation_cli_parses_set_values_as_yaml_and_refuses_a_bare_key():
    """`--set close_in_line=true` is YAML (a bool), repeated --set keep every value; a bare key is refused."""
    from formation_env.errors import ConfigError
    from formation_env.policies.navigator import evaluation

    with pytest.raises(ConfigError, match="key=value"):
        evaluation.main(["--seeds", "0", "--set", "close_in_line"])
    with pytest.raises(ConfigError, match="no_such_field"):
        evaluation.main(["--seeds", "0", "--set", "no_such_field=1", "--set", "close_in_line=true"])


# ---- navrand: the leader's formation pass (leader_map.SonarGrid, LeaderNavigator._pass_step) ----
def test_sonar_grid_keeps_the_obstacle_and_clears_the_free_part_of_the_arc() -> None:
    """A wall segment x = 2 m, y in [-1, -0.2]: a sonar at the origin looking at -10 deg reads it; its
    30 deg arc also covers y > -0.2, which a second sonar looking at +10 deg (reading nothing) and
    later readings from poses further on see free. The wall's cells stay occupied, the free part does not."""
    from formation_env.policies.navigator.leader_map import SonarGrid

    grid = SonarGrid((-1.0, 4.0), (-2.0, 2.0), cell=0.05, max_range=3.0, hit_band=0.05)
    half = math.radians(15.0)
    for x0 in np.arange(0.0, 1.01, 0.1):  # the robot drives along y = 0 towards the wall
        for phi in np.radians([-10.0, -30.0, -50.0, -90.0]):  # the Pioneer-2's right half
            bearings = np.linspace(phi - half, phi + half, 31)
            hits = []
            for b in bearings:  # exact range of the nearest wall point in the cone
                if math.sin(b) < 0.0 and math.cos(b) > 1e-6:
                    t = (2.0 - x0) / math.cos(b)
                    y = t * math.sin(b)
                    if -1.0 <= y <= -0.2:
                        hits.append(t)
            grid.update(np.array([x0, 0.0]), float(phi), min(hits) if hits else 5.0, half, 5.0)
        grid.update(np.array([x0, 0.0]), math.radians(10.0), 5.0, half, 5.0)
    occ = grid.occupied(2.0)
    assert len(occ) > 0
    assert np.all(np.abs(occ[:, 0] - 2.0) < 0.2)  # every occupied cell is at the wall
    assert np.all(occ[:, 1] < -0.1)  # none in the robot's own strip (the free part of the arc)


def test_leader_pass_refuses_bad_parameters() -> None:
    with pytest.raises(ConfigError, match="leader_pass_trigger"):
        NavigatorConfig(leader_pass_trigger=0.0)
    with pytest.raises(ConfigError, match="leader_pass_margin"):
        NavigatorConfig(leader_pass_margin=-0.1)


_OPEN = dict(open_distance=0.3, open_lookahead=3.0, estimate_turn_rate=0.1)  # the followers' opening (off by default)
_PASS_WORLDS = (0, 12, 15, 16, 20, 22)  # obstacle left (0, 22) and right (12, 15, 16, 20) of L's path


def _random_world(seed: int, **params: object) -> tuple[bool, float]:
    from formation_env.policies.navigator.evaluation import judge

    pp = dict(_OPEN, **params)
    res = run_episode("fujimori2018_large_obstacle_random", "navigator", leader_policy="navigator-leader", seed=seed,
                      policy_params={"navigator": pp, "navigator-leader": pp})
    return judge(res).success, float(np.max(np.abs(res.log.true_pose[:, 0, 1])))


def test_leader_pass_takes_the_opened_formation_past_random_obstacles() -> None:
    """Six random-family worlds, obstacle on either side of L's path, followers opening (``_OPEN``): with the
    formation pass (``leader_pass``, off by default since the merge, docs) at least 4 of 6 succeed and L
    side-steps by more than its own half width in each;
    with the reactive leader (``leader_pass`` off) at most 1 of three does (measured: 6/6 with the pass, at most
    1/6 without; worlds 0-23 with the pass 9/24, see docs "Random family, round 3")."""
    with_pass = [_random_world(s, leader_pass=True) for s in _PASS_WORLDS]
    assert sum(ok for ok, _ in with_pass) >= 4, with_pass
    assert all(step > 0.3 for _, step in with_pass), with_pass
    without = [_random_world(s, leader_pass=False) for s in _PASS_WORLDS[::2]]
    assert sum(ok for ok, _ in without) <= 1, without
