"""Formation model: shapes, chains, nominal distances (Recker/Fujimori geometry)."""

import numpy as np
import pytest

from formation_env.config import load_scenario
from formation_env.errors import ConfigError
from formation_env.formation import (
    agent_names,
    nominal_distances,
    offset_from_polar,
    polar_from_offset,
    resolve_formation,
)


def _spec(name, **kw):
    cfg = load_scenario(name, **kw)
    return resolve_formation(cfg, agent_names(cfg.n_robots))


def test_fujimori_triangle_offsets_match_derivation():
    spec = _spec("fujimori2018_large_obstacle")
    np.testing.assert_allclose(spec.offset[1], [-0.5796, -0.1553], atol=1e-3)
    np.testing.assert_allclose(spec.offset[2], [-0.5196, 0.3000], atol=1e-3)
    assert spec.shape_code.tolist() == [73, 73, 73]
    d = nominal_distances(spec.leader[None], spec.offset[None])[0]
    assert d[1, 2] == pytest.approx(0.459, abs=2e-3)  # seed_facts: F1-F2 ~ 0.459 m


def test_recker6_nominal_distances():
    spec = _spec("recker2020_lissajous6")
    d = nominal_distances(spec.leader[None], spec.offset[None])[0]
    assert d[0, 1] == pytest.approx(1.803, abs=1e-3)
    assert d[0, 3] == pytest.approx(2.915, abs=1e-3)
    assert d[1, 2] == pytest.approx(3.0)
    assert d[1, 4] == pytest.approx(3.5)
    assert d[1, 3] == pytest.approx(4.610, abs=1e-3)
    assert d[3, 5] == pytest.approx(1.803, abs=1e-3)


def test_line_chain_composes_offsets():
    cfg = load_scenario("fujimori2018_large_obstacle", formation={"shape": "fujimori_line"})
    spec = resolve_formation(cfg, agent_names(3))
    assert spec.leader.tolist() == [-1, 2, 0]
    d = nominal_distances(spec.leader[None], spec.offset[None])[0]
    assert d[0, 1] == pytest.approx(1.2)  # F1 two slots behind L
    assert spec.shape_code.tolist() == [71, 71, 71]


def test_polar_round_trip():
    off = offset_from_polar(0.6, np.deg2rad(15.0))
    d, g = polar_from_offset(off)
    assert d == pytest.approx(0.6) and g == pytest.approx(np.deg2rad(15.0))


def test_cycle_rejected():
    with pytest.raises(ConfigError, match="cycle"):
        _spec("fujimori2018_large_obstacle", robots={"followers": [
            {"model": "pioneer1", "leader": "follower_1", "offset": [-0.6, 0.0]},
            {"model": "pioneer1", "leader": "follower_0", "offset": [-0.6, 0.0]},
        ]})


def test_self_leader_and_unknown_leader_rejected():
    with pytest.raises(ConfigError, match="cannot follow itself"):
        _spec("random", robots={"followers": [{"leader": "follower_0", "offset": [-1, 0]}, {}]})
    with pytest.raises(ConfigError, match="'folower_1' is not an agent"):
        _spec("random", robots={"followers": [{"leader": "folower_1", "offset": [-1, 0]}, {}]})
