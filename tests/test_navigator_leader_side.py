"""The random family from the leader's side (issue 10 item 3, branch navleader): switches of
``navigator-leader`` that are off by default (docs "Random family from the leader's side").

Units: m, rad, s.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from formation_env.episode import run_episode
from formation_env.errors import ConfigError
from formation_env.policies.navigator.config import NavigatorConfig
from formation_env.policies.navigator.leader import LeaderNavigator


def _fresh(**params: object) -> LeaderNavigator:
    nav = LeaderNavigator(NavigatorConfig(**params))
    nav.track_heading, nav.track_time = None, -math.inf
    return nav


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_track_cap_keeps_the_heading_near_the_followers_model(seed: int) -> None:
    """Random turn commands up to 0.5 rad/s for 30 s at v0: with ``leader_track_heading`` = 10 deg the
    heading never leads the modelled follower heading by more than 10 deg, so it turns far less than
    commanded; a zero command is passed through unchanged."""
    rng = np.random.default_rng(seed)
    cap = math.radians(10.0)
    nav = _fresh(leader_track_heading=cap)
    ts, theta, free = 0.1, 0.0, 0.0
    for k in range(300):
        w_cmd = float(rng.uniform(0.2, 0.5))
        v, w = nav._track_cap(k * ts, theta, 0.1, w_cmd)
        assert v == 0.1 and 0.0 <= w <= w_cmd + 1e-12
        theta += w * ts
        free += w_cmd * ts
        assert theta - nav.track_heading <= cap + 1e-9
    assert theta < 0.25 * free  # the cap binds: the model lags by 1.5 s + 0.6 m / v0 = 7.5 s
    assert nav._track_cap(30.0, theta, 0.1, 0.0)[1] == 0.0


def test_track_cap_model_lag_is_the_followers_estimate_lag_plus_their_distance() -> None:
    """The modelled lag: heading_window / 2 x Ts + Ts / speed_gain (1.5 s) + d / v: after L turned by
    a step and held it for one lag, the model has closed 1 - 1/e of the step (first-order lag)."""
    nav = _fresh(leader_track_heading=math.radians(30.0))
    assert nav._estimate_lag(0.1) == pytest.approx(1.5)
    lag = 1.5 + 0.6 / 0.1
    nav._track_cap(0.0, 0.0, 0.1, 0.0)
    step = math.radians(20.0)
    n = int(round(lag / 0.1))
    for k in range(1, n + 1):
        nav._track_cap(k * 0.1, step, 0.1, 0.0)
    assert nav.track_heading / step == pytest.approx(1.0 - math.exp(-1.0), abs=0.02)


def test_own_strip_test_tells_an_obstacle_in_the_way_from_one_beside_it() -> None:
    """``leader_pass_confirm``: map cells 0.25 m beside L's line to the goal (the packaged ellipse's top edge,
    which a 5 deg heading puts into both front cones) do not block L's own strip; cells 0.1 m beside it do,
    only within ``leader_pass_trigger`` ahead and not behind L."""
    nav = _fresh(leader_pass_confirm=True)
    pose, goal = np.array([0.0, 0.0, 0.0]), np.array([6.0, 0.0])
    beside = np.array([[x, -0.25] for x in np.arange(1.5, 3.0, 0.05)])
    assert not nav._own_strip_blocked(beside, pose, goal)
    assert nav._own_strip_blocked(np.array([[2.0, -0.1]]), pose, goal)
    assert not nav._own_strip_blocked(np.array([[2.6, 0.0]]), pose, goal)  # beyond the 2.5 m trigger
    assert not nav._own_strip_blocked(np.array([[-0.5, 0.0]]), pose, goal)  # behind L
    assert not nav._own_strip_blocked(np.zeros((0, 2)), pose, goal)


def test_leader_side_fields_refuse_bad_values() -> None:
    with pytest.raises(ConfigError, match="leader_track_heading"):
        NavigatorConfig(leader_track_heading=-0.1)
    with pytest.raises(ConfigError, match="leader_open_speed"):
        NavigatorConfig(leader_open_speed=float("nan"))
    with pytest.raises(ConfigError, match="leader_track_distance"):
        NavigatorConfig(leader_track_distance=0.0)
    with pytest.raises(ConfigError, match=r"leader_pass_side = 0\.5: must be -1"):
        NavigatorConfig(leader_pass_side=0.5)


def _leader_run(seed: int, **params: object):
    pp = dict(params)
    return run_episode("fujimori2018_large_obstacle_random", "navigator", leader_policy="navigator-leader", seed=seed,
                       policy_params={"navigator": pp, "navigator-leader": pp}).log


@pytest.mark.parametrize("seed", [1, 2])
def test_leader_without_reversing_never_backs_into_its_followers(seed: int) -> None:
    """Random worlds 1, 2 (obstacle across L's path): the reactive leader reaches Back and reverses into a
    follower (diagnosis: 40 of the 46 L-F contacts of worlds 0-49); with ``leader_no_back`` it never commands
    a negative speed and no follower contact comes from L reversing."""
    log = _leader_run(seed)
    assert np.any(log.commands[:, 0, 0] < 0.0)
    log = _leader_run(seed, leader_no_back=True)
    assert np.all(log.commands[:, 0, 0] >= 0.0)


def _lf_contacts(log) -> list:
    lead = log.agents[0]
    return [e for e in log.events if e[2].startswith("collision") and (e[1] == lead or lead in e[2])]


@pytest.mark.slow  # six full episodes (~30 s on an idle core)
def test_open_speed_keeps_the_followers_off_a_passing_leader() -> None:
    """Random worlds 1, 3, 10 with the formation pass (``leader_pass``): at v0 L's turn swings F2's front
    corner into L's rear (L-F2 contact at 6.3, 5.7, 11.3 s); with ``leader_open_speed`` = v_max the
    followers, whose estimate of L's speed is capped at v0, drop back ~0.1 m: no L-F contact in any of the
    three, and at least two succeed (measured: all three)."""
    from formation_env.episode_batch import run_episodes
    from formation_env.policies.navigator.evaluation import judge

    worlds = [1, 3, 10]

    def runs(**params: object) -> list:
        pp = dict(leader_pass=True, **params)
        return run_episodes("fujimori2018_large_obstacle_random", "navigator", worlds, leader_policy="navigator-leader",
                            policy_params={"navigator": pp, "navigator-leader": pp}, status=True)

    slow = runs()
    assert all(_lf_contacts(r.log) for r in slow), [r.log.events for r in slow]
    fast = runs(leader_open_speed=0.2)
    assert not any(_lf_contacts(r.log) for r in fast), [r.log.events for r in fast]
    assert sum(judge(r).success for r in fast) >= 2
