"""The followers' side of the random family (issue 10, branch navfollow): a follower yields to a leader that
brakes or backs away in front of it (range rate of its echo), keeps a standing margin behind it, and the
opening's far-obstacle trigger can be limited to an obstacle in the leader's own way.

Units: m, rad, s. The episode test uses the packaged Fujimori world without its obstacle and a scripted leader
that stops and backs away (what the reactive ``navigator-leader`` does at an obstacle it cannot turn past).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from _navigator_helpers import make_packet

from formation_env.config import load_scenario
from formation_env.episode import run_episode
from formation_env.errors import ConfigError
from formation_env.policies.base import BasePolicy, normalise_command
from formation_env.policies.navigator.config import NavigatorConfig
from formation_env.policies.navigator.modes import FollowerNavigator
from formation_env.types import SensorPacket

# F1 of the Triangle: the leader's rear seen at ~0.18 m by the 30, 15 and 0 deg sonars (index 1-3), F2 at 0.15 m
# by the 90 deg sonar, nothing on the right
_START = np.array([0.15, 0.20, 0.18, 0.18, 3.5, 3.5, 3.5])


def _follower(**overrides: object) -> FollowerNavigator:
    cfg = NavigatorConfig(calibrate_design=False, yield_speed=0.01, guard_reverse=0.06, **overrides)
    nav = FollowerNavigator(cfg)
    nav.reset(make_packet(ranges=_START))
    nav._calibrate_until = -math.inf  # the start calibration is over
    nav.state.command = (0.1, 0.0)  # driving at v0
    return nav


def _feed(nav: FollowerNavigator, readings: list[np.ndarray], dt: float = 0.28, v: float = 0.1) -> list[float]:
    """Caps [m/s] after each firing of every sonar, the follower driving straight at ``v`` along +x."""
    return [nav._yield_speed(k * dt, r, np.ones(r.size, dtype=bool), np.array([v * k * dt, 0.0, 0.0]))
            for k, r in enumerate(readings)]


@pytest.mark.parametrize(("name", "value"), [("guard_reverse", -0.05), ("yield_speed", -0.1),
                                             ("open_leader_strip", -0.2), ("follow_reverse_max", -0.1),
                                             ("yield_hold", math.nan)])
def test_config_rejects_bad_navfollow_fields(name: str, value: float) -> None:
    with pytest.raises(ConfigError, match=rf"NavigatorConfig\.{name} = .*must be a finite number >= 0"):
        NavigatorConfig(**{name: value})


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_yield_leaves_a_neighbour_at_formation_speed_alone(seed: int) -> None:
    """Readings that stay at the start ranges (1 cm sonar noise): no cap, over 40 firings."""
    rng = np.random.default_rng(seed)
    nav = _follower()
    readings = [_START + np.where(_START < 3.0, rng.normal(0.0, 0.01, _START.size), 0.0) for _ in range(40)]
    caps = _feed(nav, readings)
    assert sum(math.isfinite(c) for c in caps) <= 2  # a rare noise dip may cap for a moment, never for long


@pytest.mark.parametrize("v_leader", [0.0, -0.05])
def test_yield_matches_a_leader_that_stops_or_backs(v_leader: float) -> None:
    """The leader's echo closes at v0 - v_leader: the cap is the leader's speed (floored at -guard_reverse)."""
    nav = _follower()
    close = (0.1 - v_leader) * 0.28
    readings = [_START - np.where(np.arange(_START.size) == 3, k * close, 0.0) for k in range(3)]
    cap = _feed(nav, readings)[-1]
    assert cap == pytest.approx(max(v_leader, -0.06), abs=0.01)


def test_yield_ignores_an_obstacle_approaching_from_afar() -> None:
    """An echo that was far (not at formation distance) and closes at v0 is an obstacle: no yield (A-mode)."""
    nav = _follower()
    readings = [np.where(np.arange(_START.size) == 4, 0.9 - 0.028 * k, _START) for k in range(3)]
    assert all(math.isinf(c) for c in _feed(nav, readings))


def test_in_leader_way_tells_the_leaders_strip_from_the_side() -> None:
    """Echo points on the sonar axes, leader estimate 0.6 m ahead heading +x: only echoes ahead of the leader and
    within ``open_leader_strip`` of its centre line count."""
    nav = _follower(open_leader_strip=0.22, open_leader_ahead=0.3)
    nav.est.reset(np.array([0.6, 0.0]), 0.0, 0.1)
    far = np.ones(_START.size, dtype=bool)
    # 0 deg sonar (index 3, on the axis y = 0): an echo 1.5 m ahead is 0.9 m ahead of the leader, on its line
    r = np.full(_START.size, 3.5)
    r[3] = 1.5
    assert nav._in_leader_way(np.zeros(3), r, far)[3]
    # the same echo seen from 0.4 m to the right of the leader's line is beside the strip
    assert not nav._in_leader_way(np.array([0.0, -0.4, 0.0]), r, far)[3]
    # an echo between the follower and the leader is not ahead of the leader
    r[3] = 0.5
    assert not nav._in_leader_way(np.zeros(3), r, far)[3]


class _StopAndBack(BasePolicy):
    """Straight at v0 until ``stop`` [s], stands 0.3 s, then backs at 0.05 m/s for 1.5 s (the reactive
    leader's A-Back at an obstacle), then stands."""

    name = "test-stop-and-back"

    def __init__(self, stop: float = 11.0) -> None:
        self.stop = stop

    def act(self, packet: SensorPacket) -> np.ndarray:
        t = float(packet.time) - self.stop
        v = 0.1 if t < 0.0 else (-0.05 if 0.3 <= t < 1.8 else 0.0)
        return normalise_command(v, 0.0, packet)


def _open_world() -> dict:
    data = dataclasses.asdict(load_scenario("fujimori2018_large_obstacle"))
    data["obstacles"] = []
    data["max_cycles"] = 200
    return data


def _contacts(seed: int, **params: float) -> list:
    res = run_episode(_open_world(), "navigator", leader_policy=_StopAndBack(), seed=seed,
                      policy_params={"navigator": dict(use_form_change=False, **params)})
    return [e for e in res.log.events if e[2].startswith("collision")]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_standing_margin_keeps_the_followers_off_a_leader_that_backs(seed: int) -> None:
    """With the Triangle's 3.5 cm corner gap a follower meets the leader when it stops and backs (the Leader
    Estimate's 2 s window still says v0); with the 0.1 m standing margin and the yield, no contact."""
    assert _contacts(seed)
    assert not _contacts(seed, open_base=0.1, yield_speed=0.03, guard_reverse=0.06, follow_reverse_max=0.005)
