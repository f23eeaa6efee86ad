"""The tail return of the Fujimori wedge from the run-time roles and geometry, either side (issue 10, branch
navmirror4): the via point Q clear of the tail (``reform.tail_via_offset``), the tail margin only for a Line not
settled in the tail's track (``reform.settle_fraction``), and the mirrored world with 3 followers end to end.
Units: m, rad."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

import formation_env
from formation_env.errors import ConfigError
from formation_env.policies.navigator.config import NavigatorConfig
from formation_env.policies.navigator.evaluation import judge, scenario_variant
from formation_env.policies.navigator.reform import _segment_distance, settle_fraction, tail_via_offset

FLIP = np.array([1.0, -1.0])  # mirror about the drift line (y -> -y)


def _frame(tail: tuple[float, float], slot_rel_tail: tuple[float, float], behind: float = 0.6) -> tuple[Any, ...]:
    """(follower position, P, tail) with the tail at ``tail``, the follower ``behind`` straight behind it and P at
    ``slot_rel_tail`` from the tail (drift along +x)."""
    t = np.asarray(tail, dtype=float)
    return t + np.array([-behind, 0.0]), t + np.asarray(slot_rel_tail, dtype=float), t


def test_tail_via_keeps_q_behind_p_when_the_line_to_it_clears_the_tail() -> None:
    # unmirrored 4-wedge: F1 behind F4, P = F1's slot relative to F4 (0.459, -0.755): Q 0.6 m behind P clears F4
    pos, p, tail = _frame((2.0, 0.6), (0.459, -0.755))
    via = tail_via_offset(pos, p, 0.0, tail, 0.6, 0.5)
    assert via == pytest.approx([-0.6, 0.0])
    assert _segment_distance(tail, pos, p + via) >= 0.5


def test_tail_via_moves_q_back_until_the_line_clears_the_tail() -> None:
    # mirrored 3-wedge: F2 behind F3, P = F2's slot relative to F3 (0.639, 0.611): Q 0.6 m behind P is abreast of F3
    pos, p, tail = _frame((2.0, -0.3), (0.639, 0.611))
    assert _segment_distance(tail, pos, p + np.array([-0.6, 0.0])) < 0.5  # the fixed rule grazes F3's rear corner
    via = tail_via_offset(pos, p, 0.0, tail, 0.6, 0.55)
    q = p + via
    assert via[0] < -0.6 - 1e-9 and via[1] == pytest.approx(0.0)
    assert _segment_distance(tail, pos, q) >= 0.55
    assert q[0] >= pos[0] - 1e-9  # never behind the follower's own place along the drift


def test_tail_via_is_a_side_step_at_most() -> None:
    pos, p, tail = _frame((0.0, 0.0), (0.3, 0.4), behind=0.3)  # the tail too close for any forward Q to clear
    via = tail_via_offset(pos, p, 0.0, tail, 0.2, 2.0)
    assert (p + via)[0] == pytest.approx(pos[0])


@pytest.mark.parametrize("theta", [0.0, 0.7, -2.0])
@pytest.mark.parametrize("slot", [(0.639, 0.611), (0.459, -0.755), (0.1, 0.5)])
def test_tail_via_is_mirror_symmetric_and_rotation_invariant(theta: float, slot: tuple[float, float]) -> None:
    c, s = math.cos(theta), math.sin(theta)
    rot = np.array([[c, -s], [s, c]])
    pos, p, tail = _frame((1.0, 0.2), slot)
    base = tail_via_offset(pos, p, 0.0, tail, 0.6, 0.55)
    mirrored = tail_via_offset(pos * FLIP, p * FLIP, 0.0, tail * FLIP, 0.6, 0.55)
    assert mirrored == pytest.approx(base * FLIP)
    turned = tail_via_offset(rot @ pos, rot @ p, theta, rot @ tail, 0.6, 0.55)
    assert turned == pytest.approx(rot @ base)


def test_settle_fraction_ramps_with_the_course_off_the_tail_heading() -> None:
    angle = math.radians(7.5)
    start = np.zeros(2)
    for deg, expected in ((0.0, 0.0), (5.0, 0.0), (11.25, 0.5), (15.0, 1.0), (25.0, 1.0)):
        for sign in (1.0, -1.0):  # either side of the tail's heading
            end = 0.5 * np.array([math.cos(math.radians(sign * deg)), math.sin(math.radians(sign * deg))])
            assert settle_fraction(start, end, 0.0, angle) == pytest.approx(expected, abs=1e-9), (deg, sign)
    assert settle_fraction(start, start, 0.0, angle) == 1.0  # no course to judge by: the whole margin
    assert settle_fraction(start, np.array([0.0, 0.5]), math.pi / 2, angle) == pytest.approx(0.0)


@pytest.mark.parametrize("name", ["nr_tail_via_clear", "nr_tail_settle_time", "nr_tail_settle_angle"])
def test_tail_return_lengths_must_be_non_negative(name: str) -> None:
    with pytest.raises(ConfigError, match=rf"{name} = -0.05: must be a finite number >= 0"):
        NavigatorConfig(**{name: -0.05})


@pytest.mark.slow  # three episodes with 3 followers (~10 s on an idle core)
def test_mirrored_3_followers_f2_returns_from_the_tail_and_succeeds() -> None:
    """Mirrored world, 3 followers: F2 is blocked, its first choice F1 has F3 0.16 m from the Line slot behind it, so
    F2 lines up behind F3 (the tail) and comes back by N-r. Measured 20/20 over seeds 0-19 and the held-out 20-39
    (docs "Mirrored world with 3-4 followers"; 0/20 before): these 3 seeds all succeed, and without the branch's
    rules (fixed via 0.6 m behind P, whole margin, no body gate) at most one does."""
    old = {"nr_tail_via_clear": 0.0, "nr_tail_settle_time": 0.0, "nr_tail_body_gate": False}
    wins = {"new": 0, "old": 0}
    for seed in (0, 1, 2):
        for arm, params in (("new", {}), ("old", old)):
            res = formation_env.run_episode(scenario_variant(n_followers=3, mirror=True), "navigator",
                                            leader_policy="navigator-leader", seed=seed,
                                            policy_params={"navigator": params} if params else None)
            changes = [e for e in res.log.events if e[1] == "follower_1" and "formation change" in e[2]]
            assert changes and "follower_2" in changes[0][2], changes  # F2 behind F3, the tail
            out = judge(res)
            wins[arm] += out.success
            if arm == "new":
                assert out.success, (seed, out.cause)
    assert wins["old"] <= 1, wins
