"""The swept-body guard of the followers (issue 10, random family, branch navpassF): a command whose arc would bring
the own body onto an echo (taken as static) is scaled down to the nearest clear one.

Units: m, rad, s. Synthetic packets: Pioneer-1 layout (index 0 = +90 deg ... 6 = -90 deg).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _navigator_helpers import make_packet

from formation_env.errors import ConfigError
from formation_env.policies.navigator.config import NavigatorConfig
from formation_env.policies.navigator.modes import FollowerNavigator

_FREE = np.full(7, 3.5)


def _follower(**overrides: object) -> FollowerNavigator:
    cfg = NavigatorConfig(**{"calibrate_design": False, "sweep_time": 1.0, **overrides})
    nav = FollowerNavigator(cfg)
    nav.reset(make_packet(ranges=_FREE))
    return nav


def _noisy(ranges: np.ndarray, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.where(ranges < 3.0, ranges + rng.normal(0.0, 0.01, ranges.size), ranges)


@pytest.mark.parametrize(("name", "value", "rule"), [("sweep_time", -1.0, ">= 0"), ("sweep_margin", math.nan, ">= 0"),
                                                     ("sweep_spread", -0.5, ">= 0"), ("sweep_range", 0.0, "> 0"),
                                                     ("sweep_half_width", -0.2, "> 0")])
def test_config_rejects_bad_sweep_fields(name: str, value: float, rule: str) -> None:
    with pytest.raises(ConfigError, match=rf"NavigatorConfig\.{name} = .*must be a finite number {rule}"):
        NavigatorConfig(**{name: value})


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sweep_cuts_a_turn_into_a_neighbour_beside(seed: int) -> None:
    """A neighbour's side 6 cm right of the body (the -90 deg sonar reads 0.16 m, the -30 deg one its side at 0.4 m):
    turning right into it at 0.6 rad/s is cut (same sign, smaller), turning away and driving straight on are left
    alone."""
    nav = _follower()
    ranges = _noisy(np.array([3.5, 3.5, 3.5, 3.5, 3.5, 0.4, 0.16]), seed)
    v, w = nav._sweep_filter(0.1, -0.6, ranges)
    assert -0.6 < w <= 0.0
    assert nav._sweep_filter(0.1, 0.6, ranges) == (0.1, 0.6)
    assert nav._sweep_filter(0.1, 0.0, ranges) == (0.1, 0.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sweep_slows_for_a_robot_standing_ahead(seed: int) -> None:
    """A robot 5 cm ahead of the front (0 and +-15 deg sonars at 0.14-0.15 m): v0 for 1 s would hit it, the guard
    keeps at most a quarter of the speed; with the guard off nothing changes."""
    ranges = _noisy(np.array([3.5, 3.5, 0.15, 0.14, 0.15, 3.5, 3.5]), seed)
    v, _ = _follower()._sweep_filter(0.1, 0.0, ranges)
    assert 0.0 <= v <= 0.025
    assert _follower(sweep_time=0.0)._sweep_filter(0.1, 0.0, ranges) == (0.1, 0.0)


def test_sweep_skips_the_leader_cones() -> None:
    """The same robot ahead, but in the sonars given as the leader's (the Triangle's N-f): no cap."""
    ranges = np.array([3.5, 3.5, 0.15, 0.14, 0.15, 3.5, 3.5])
    skip = np.array([False, False, True, True, True, False, False])
    assert _follower()._sweep_filter(0.1, 0.0, ranges, skip) == (0.1, 0.0)


# the best combined switch set of the leader's and the followers' rounds (docs "Random family: swept-body guard")
_COMBINED = {"leader_pass": True, "leader_open_speed": 0.2, "open_base": 0.07, "yield_speed": 0.03,
             "guard_reverse": 0.06, "follow_reverse_max": 0.005}
_WORLDS = [0, 6, 18]  # random-family worlds whose first failure with the combined set is an F1-F2 contact


def test_sweep_guard_removes_f1_f2_contacts_after_form_change() -> None:
    """Random family, 2 followers, combined set: in each of the three worlds F1 hits F2 after Form Change (in or
    after N-r); with the swept-body guard none of them has a contact and each succeeds."""
    from formation_env.policies.navigator.evaluation import judged_episodes

    def run(params: dict[str, object]) -> list[str]:
        pp = {"navigator": params, "navigator-leader": params}
        return [o.cause if not o.success else "" for o in
                judged_episodes("fujimori2018_large_obstacle_random", _WORLDS, policy_params=pp)]

    without = run(_COMBINED)
    assert all("follower_0 collision with follower_1" in c for c in without), without
    with_guard = run({**_COMBINED, "sweep_time": 1.0, "sweep_spread": 0.5, "sweep_memory": 1.0})
    assert with_guard == ["", "", ""], with_guard


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sweep_memory_keeps_a_neighbour_seen_beside_through_a_turn(seed: int) -> None:
    """A neighbour's side seen 6 cm right of the body by the -90 deg sonar, then the follower turns right by 10 deg on
    the spot: its side is now just outside the -90 deg cone (no reading). Without memory a further right turn is let
    through; with ``sweep_memory`` the remembered echo cuts it."""
    ranges = _noisy(np.array([3.5, 3.5, 3.5, 3.5, 3.5, 3.5, 0.16]), seed)
    turned = np.array([0.0, 0.0, -math.radians(10.0)])
    out = {}
    for memory in (0.0, 1.0):
        nav = _follower(sweep_memory=memory)
        nav._sweep_remember(0.0, np.zeros(3), ranges, np.ones(7, dtype=bool))
        nav._sweep_remember(0.5, turned, _FREE, np.ones(7, dtype=bool))
        out[memory] = nav._sweep_filter(0.05, -0.6, _FREE, pose=turned)
    assert out[0.0] == (0.05, -0.6)
    assert -0.6 < out[1.0][1] <= 0.0


def test_sweep_memory_forgets_old_echoes() -> None:
    """An echo older than ``sweep_memory`` is dropped: the same turn is let through after 1.5 s."""
    nav = _follower(sweep_memory=1.0)
    nav._sweep_remember(0.0, np.zeros(3), np.array([3.5, 3.5, 3.5, 3.5, 3.5, 3.5, 0.16]), np.ones(7, dtype=bool))
    nav._sweep_remember(1.5, np.zeros(3), _FREE, np.ones(7, dtype=bool))
    assert nav._sweep_filter(0.05, -0.6, _FREE, pose=np.zeros(3)) == (0.05, -0.6)
