"""Scenario loading and validation: every bad input gets a clear, pinned error."""

import math

import numpy as np
import pytest

import formation_env
from formation_env.config import ScenarioConfig, list_scenarios, load_scenario
from formation_env.errors import ConfigError, ScenarioError, ScenarioFileError
from formation_env.world import compile_world


def test_packaged_scenarios_load_and_round_trip():
    names = list_scenarios()
    assert {"fujimori2018_large_obstacle", "recker2020_lissajous6", "recker2020_path4", "random"} <= set(names)
    for name in names:
        cfg = load_scenario(name)
        again = load_scenario(cfg.to_dict())
        assert again == cfg
        compile_world(cfg)


def test_scenario_from_mapping_and_path(tmp_path):
    cfg = load_scenario("random")
    path = tmp_path / "s.yaml"
    import yaml

    path.write_text(yaml.safe_dump(cfg.to_dict()))
    assert load_scenario(str(path)) == cfg
    assert load_scenario(path) == cfg
    assert isinstance(load_scenario(cfg), ScenarioConfig)


def test_unknown_key_suggests_the_right_one():
    with pytest.raises(ConfigError, match=r"unknown key 'scenario.sonar.n_rayz'; did you mean 'n_rays'\?"):
        load_scenario("random", sonar={"n_rayz": 3})
    with pytest.raises(ConfigError, match=r"unknown key 'scenario.max_cycle'; did you mean 'max_cycles'"):
        load_scenario("random", max_cycle=10)
    with pytest.raises(ConfigError, match=r"unknown key 'scenario.odometry.wheel_noise_rell'; did you mean"):
        compile_world(load_scenario("random", odometry={"wheel_noise_rell": 0.1}))


def test_unknown_scenario_name():
    with pytest.raises(ConfigError, match=r"unknown scenario 'randon'; did you mean 'random'\?"):
        load_scenario("randon")


def _write(tmp_path, text):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    return p


def test_duplicate_yaml_key(tmp_path):
    p = _write(tmp_path, "name: a\ndt: 0.1\ndt: 0.2\n")
    with pytest.raises(ScenarioFileError, match=r"duplicate key 'dt' .* line 3"):
        load_scenario(p)


def test_yaml_exponent_trap(tmp_path):
    p = _write(tmp_path, "max_cycles: 100\ndt: 1e-1\n")
    with pytest.raises(ConfigError, match=r"scenario.dt must be a number, got str '1e-1' \(YAML 1.1"):
        load_scenario(p)


def test_empty_and_non_mapping_files(tmp_path):
    with pytest.raises(ScenarioFileError, match="must hold a mapping at top level, got NoneType"):
        load_scenario(_write(tmp_path, ""))
    with pytest.raises(ScenarioFileError, match="got list"):
        load_scenario(_write(tmp_path, "- 1\n- 2\n"))


def test_yaml_syntax_error_has_line(tmp_path):
    with pytest.raises(ScenarioFileError, match=r"YAML syntax error .* at line \d+, column \d+"):
        load_scenario(_write(tmp_path, "name: a\ndt: [0.1\n"))


def test_missing_file():
    with pytest.raises(ScenarioFileError, match="does not exist"):
        load_scenario("no/such/file.yaml")


@pytest.mark.parametrize(
    "overrides,match",
    [
        ({"dt": 0.0}, r"scenario.dt must be > 0, got 0.0"),
        ({"dt": -0.1}, r"scenario.dt must be > 0"),
        ({"max_cycles": 0}, r"scenario.max_cycles must be >= 1, got 0"),
        ({"dt": math.nan}, r"scenario.dt must be a finite number, got nan"),
        ({"dt": math.inf}, r"scenario.dt must be a finite number, got inf"),
        ({"dt": True}, r"scenario.dt must be a number, got bool True"),
        ({"max_cycles": 2.5}, r"scenario.max_cycles must be an integer"),
        ({"collision": "explode"}, r"scenario.collision must be one of \['terminate', 'count'\]"),
        ({"arena": {"x_min": 3.0, "x_max": 1.0}}, r"scenario.arena must have x_max > x_min"),
        ({"sonar": {"n_rays": 0}}, r"scenario.sonar.n_rays must be >= 1, got 0"),
        ({"sonar": {"cone_width_deg": 0.0}}, r"scenario.sonar.cone_width_deg must be in \(0, 180\)"),
        ({"sonar": {"sigma_rel": -1.0}}, r"scenario.sonar.sigma_rel must be >= 0"),
        ({"sonar": {"fire_interval": 0.0}}, r"scenario.sonar.fire_interval must be > 0"),
        ({"robots": {"leader": {"v_max": 0.0}}}, r"scenario.robots.leader.v_max must be > 0, got 0.0"),
        ({"robots": {"leader": {"model": "roomba"}}}, r"robots.leader.model must be one of \['pioneer1'"),
        ({"n_followers": 0}, r"n_followers must be >= 1, got 0"),
        ({"robots": {"followers": []}}, r"at least 1 follower"),
        ({"noise_scale": -1.0}, r"scenario.noise_scale must be >= 0"),
        ({"obstacles": [{"type": "circle", "center": [1, 1]}]}, r"obstacles\[0\] of type circle needs 'radius'"),
        ({"obstacles": [{"type": "circle", "center": [1, 1], "radius": -1}]}, r"obstacles\[0\].radius must be > 0"),
        ({"obstacles": [{"type": "polygon", "vertices": [[0, 0], [1, 1], [1, 0], [0, 1]]}]}, r"strictly convex"),
        ({"obstacles": [{"type": "ellipse", "center": [1, math.nan], "semi_axes": [1, 1]}]},
         r"obstacles\[0\].center\[1\] must be a finite number"),
        ({"observation": {"include_leader_broadcast": True}, "communication": False},
         r"include_leader_broadcast needs scenario.communication: true"),
        ({"task": {"trajectory": {"amplitude": [1, 1]}}}, r"task.trajectory needs a 'type'"),
    ],
)
def test_invalid_values_name_field_value_and_constraint(overrides, match):
    with pytest.raises(ConfigError, match=match):
        load_scenario("random", **overrides)


def test_n_followers_only_for_scalable_shapes():
    assert load_scenario("random", n_followers=5).n_robots == 6
    with pytest.raises(ConfigError, match=r"n_followers=3 does not fit formation.shape 'fujimori_triangle'"):
        load_scenario("fujimori2018_large_obstacle", n_followers=3)


def test_overlapping_start_poses():
    with pytest.raises(ScenarioError, match=r"robots leader_0 and follower_0 overlap at start"):
        compile_world(load_scenario("fujimori2018_large_obstacle", robots={
            "leader": {"model": "pioneer2", "start": [0.0, 0.0]},
            "followers": [{"model": "pioneer1", "start": [0.1, 0.0]}, {"model": "pioneer1"}],
        }))


def test_start_inside_obstacle_and_outside_arena():
    with pytest.raises(ScenarioError, match=r"start pose of leader_0 .* is inside an obstacle"):
        compile_world(load_scenario("fujimori2018_large_obstacle",
                                    obstacles=[{"type": "circle", "center": [0.0, 0.0], "radius": 0.3}]))
    with pytest.raises(ScenarioError, match=r"is outside the arena"):
        compile_world(load_scenario("fujimori2018_large_obstacle",
                                    arena={"x_min": -0.3, "x_max": 7.0, "y_min": -2.0, "y_max": 2.0}))


def test_infeasible_procedural_request_raises_fast():
    import time

    env = formation_env.parallel_env("random", n_followers=30,
                                     arena={"x_min": -1.0, "x_max": 1.0, "y_min": -1.0, "y_max": 1.0},
                                     procedural={"max_tries": 50, "goal_distance": [0.5, 1.0]})
    t0 = time.perf_counter()
    with pytest.raises(ScenarioError, match=r"no feasible world found in procedural.max_tries=50"):
        env.reset(seed=0)
    assert time.perf_counter() - t0 < 5.0


def test_units_mm_are_converted():
    cfg = load_scenario({"units": "mm", "arena": {"x_min": -5000, "x_max": 5000, "y_min": -5000, "y_max": 5000},
                         "robots": {"leader": {"start": [0, 0]}, "followers": [{"offset": [-600, 0]}]},
                         "formation": {"shape": "custom"}})
    assert cfg.arena.x_max == pytest.approx(5.0)
    assert cfg.robots.followers[0].offset == pytest.approx((-0.6, 0.0))
    params = compile_world(cfg)
    np.testing.assert_allclose(params.start_pose[1, :2], [-0.6, 0.0])
