"""Scenario validation gaps of issue 13: each bad value refused at load time with a message naming
the field, the value and the rule (trajectories, procedural conflicts, noise scale, NumPy scalars,
arena geometry, files, sizes, overrides)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from formation_env.config import RobotsConfig, load_scenario
from formation_env.errors import ConfigError, ScenarioFileError
from formation_env.vector import BatchedFormationEnv

LISS = "recker2020_lissajous6"
PATH4 = "recker2020_path4"
FUJI = "fujimori2018_large_obstacle"


def _traj(**params):
    return {"task": {"trajectory": params}}


# ------------------------------------------------------------------------------------------------
# (2) trajectory parameters
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("params", "pattern"),
    [
        ({"type": "circle", "radius": math.nan}, r"trajectory\.radius must be a finite number, got nan"),
        ({"type": "circle", "radius": 0.0}, r"trajectory\.radius must be non-zero"),
        ({"type": "circle", "speed": -0.2}, r"trajectory\.speed must be > 0, got -0\.2"),
        ({"type": "circle", "laps": math.inf}, r"trajectory\.laps must be a finite number, got inf"),
        ({"type": "circle", "radius": "2"}, r"trajectory\.radius must be a number, got str '2'"),
        ({"type": "circle", "speed": True}, r"trajectory\.speed must be a number, got bool True"),
        ({"type": "lissajous", "omega": -0.03}, r"trajectory\.omega must be > 0, got -0\.03"),
        ({"type": "lissajous", "amplitude": [3.0, math.nan]}, r"trajectory\.amplitude\[1\] must be a finite number"),
        ({"type": "lissajous", "amplitude": [3.0]}, r"trajectory\.amplitude must be a pair of numbers"),
        ({"type": "lissajous", "periods": 0.0}, r"trajectory\.periods must be > 0, got 0"),
        ({"type": "lissajous", "ratio": -2.0}, r"trajectory\.ratio must be > 0"),
        ({"type": "lissajous", "phase": math.inf}, r"trajectory\.phase must be a finite number"),
        ({"type": "lissajous", "amplitude": [0.0, 0.0]}, r"zero speed at t = 0"),
        ({"type": "spline", "waypoints": [[0, 0], [1, math.nan]]}, r"waypoints\[1\]\[1\] must be a finite number"),
        ({"type": "spline", "waypoints": [[0, 0], [5, 0]], "speed": 0.2, "start_speed": 0.5},
         r"start_speed must be <= speed"),
        ({"type": "spline", "waypoints": [[0, 0], [5, 0]], "spacing": 1e-9}, r"control points"),
        ({"type": "planned", "ramp_time": -1.0}, r"trajectory\.ramp_time must be > 0"),
    ],
)
def test_trajectory_parameters_are_checked_at_load(params, pattern):
    with pytest.raises(ConfigError, match=pattern):
        load_scenario(LISS, **_traj(**params))


def test_negative_speed_no_longer_gives_one_step_episodes():
    with pytest.raises(ConfigError, match=r"speed must be > 0"):
        BatchedFormationEnv(LISS, **_traj(type="circle", radius=2.0, speed=-0.2))


def test_trajectory_leaving_the_arena_is_refused():
    with pytest.raises(ConfigError, match=r"task\.trajectory .* leaves the arena x \[-12, 12\].*at t = "):
        load_scenario(LISS, **_traj(type="lissajous", amplitude=[30.0, 3.0]))
    # a circle that fits is fine
    cfg = load_scenario(LISS, **_traj(type="circle", radius=2.0, speed=0.2))
    assert cfg.task.trajectory == {"type": "circle", "radius": 2.0, "speed": 0.2}


# ------------------------------------------------------------------------------------------------
# (10) an override that changes a mapping's ``type`` replaces it
# ------------------------------------------------------------------------------------------------
def test_trajectory_type_change_replaces_the_mapping():
    cfg = load_scenario(LISS, **_traj(type="circle", radius=2.0))
    assert cfg.task.trajectory == {"type": "circle", "radius": 2.0}
    env = BatchedFormationEnv(LISS, **_traj(type="circle", radius=2.0))
    assert env.params.trajectory.radius == 2.0
    # same type: still merged key by key
    merged = load_scenario(LISS, **_traj(amplitude=[2.0, 2.0]))
    assert merged.task.trajectory["amplitude"] == [2.0, 2.0] and merged.task.trajectory["omega"] == 0.03


# ------------------------------------------------------------------------------------------------
# (3) procedural fields that would silently replace the user's values
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("overrides", "pattern"),
    [
        ({"task": {"goal": [1.0, 1.0]}}, r"scenario\.task\.goal \[1\.0, 1\.0\] cannot be combined with "
                                         r"scenario\.procedural"),
        ({"robots": {"leader": {"model": "pioneer1", "start": [0.0, 0.0]}}},
         r"scenario\.robots\.leader\.start cannot be combined with scenario\.procedural"),
        ({"robots": {"leader": {"model": "pioneer1", "start_heading_deg": 30.0}}},
         r"robots\.leader\.start_heading_deg cannot be combined"),
        ({"start_jitter": {"position": 0.1}}, r"scenario\.start_jitter cannot be combined with scenario\.procedural"),
        ({"task": {"trajectory": {"type": "circle", "radius": 1.0}}}, r"task\.trajectory cannot be combined"),
        ({"procedural": {"goal_distance": [30.0, 40.0]}}, r"goal_distance minimum 30 m is not below the arena "
                                                          r"diagonal"),
    ],
)
def test_procedural_refuses_values_it_would_replace(overrides, pattern):
    with pytest.raises(ConfigError, match=pattern):
        load_scenario("random", **overrides)


def test_procedural_sizes_are_limited_and_refused_at_once():
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match=r"procedural\.max_tries must be <= 1000 tries, got 1000000000"):
        BatchedFormationEnv("random", procedural={"max_tries": 1e9})
    with pytest.raises(ConfigError, match=r"procedural\.n_obstacles must be <= 256 obstacles, got 100000"):
        BatchedFormationEnv("random", procedural={"n_obstacles": 1e5})
    assert time.perf_counter() - t0 < 5.0


# ------------------------------------------------------------------------------------------------
# (4) noise_scale ceiling
# ------------------------------------------------------------------------------------------------
def test_noise_scale_ceiling_names_noise_scale_and_the_largest_value():
    with pytest.raises(ConfigError, match=r"scenario\.noise_scale=30 scales odometry\.track_error_std 0\.005 to "
                                          r"0\.15, above its maximum 0\.1; .*noise_scale must be <= 20"):
        load_scenario(LISS, noise_scale=30.0)
    with pytest.raises(ConfigError, match=r"scenario\.noise_scale must be in \[0, 100\], got 1e\+160"):
        load_scenario(LISS, noise_scale=1e160)
    assert load_scenario(LISS, noise_scale=20.0).noise_scale == 20.0
    BatchedFormationEnv(LISS, noise_scale=20.0)  # the documented ceiling builds


# ------------------------------------------------------------------------------------------------
# (5) NumPy scalars
# ------------------------------------------------------------------------------------------------
def test_numpy_scalars_are_accepted_like_python_numbers():
    cfg = load_scenario(FUJI, max_cycles=np.int64(100), noise_scale=np.float32(0.5), dt=np.float64(0.05),
                        sonar={"n_rays": np.int32(3)}, odometry={"slip_std": np.float32(0.25)},
                        task={"goal": np.array([6.0, 0.0])})
    assert (cfg.max_cycles, cfg.noise_scale, cfg.dt, cfg.sonar.n_rays) == (100, 0.5, 0.05, 3)
    assert type(cfg.max_cycles) is int and type(cfg.noise_scale) is float and cfg.task.goal == (6.0, 0.0)
    env = BatchedFormationEnv(FUJI, num_worlds=np.int64(2), max_cycles=np.int64(100),
                              odometry={"slip_std": np.float32(0.25)})
    assert env.num_worlds == 2 and env.params.odometry.slip_std == 0.25
    for value in np.linspace(0.0, 2.0, 3):  # a sweep built with linspace
        assert load_scenario(FUJI, noise_scale=value).noise_scale == float(value)


def test_numpy_bools_and_complex_are_still_refused_as_numbers():
    with pytest.raises(ConfigError, match=r"scenario\.max_cycles must be an integer, got bool True"):
        load_scenario(FUJI, max_cycles=np.bool_(True))
    with pytest.raises(ConfigError, match=r"scenario\.noise_scale must be a number, got complex"):
        load_scenario(FUJI, noise_scale=np.complex128(1 + 0j))


# ------------------------------------------------------------------------------------------------
# (6) geometry against the arena
# ------------------------------------------------------------------------------------------------
def test_goal_outside_the_arena_is_refused():
    with pytest.raises(ConfigError, match=r"scenario\.task\.goal \[100\.0, 0\.0\] lies outside the arena "
                                          r"x \[-1\.5, 7\.5\], y \[-2\.5, 2\.5\] m"):
        load_scenario(FUJI, task={"goal": [100.0, 0.0]})


@pytest.mark.parametrize(
    "obstacle",
    [
        {"type": "circle", "center": [100.0, 100.0], "radius": 1.0},
        {"type": "ellipse", "center": [-50.0, 0.0], "semi_axes": [1.0, 2.0]},
        {"type": "polygon", "vertices": [[20, 20], [21, 20], [21, 21]]},
        {"type": "wall", "start": [0.0, 9.0], "end": [5.0, 9.0]},
    ],
)
def test_obstacle_wholly_outside_the_arena_is_refused(obstacle):
    with pytest.raises(ConfigError, match=r"scenario\.obstacles\[0\] \(\w+, bounding box .* lies wholly outside "
                                          r"the arena"):
        load_scenario(FUJI, obstacles=[obstacle])


def test_obstacle_overlapping_the_arena_edge_is_kept():
    cfg = load_scenario(FUJI, obstacles=[{"type": "circle", "center": [7.5, 2.5], "radius": 0.5}])
    assert cfg.obstacles[0].center == (7.5, 2.5)


def test_huge_arena_is_refused_instead_of_overflowing():
    big = {"x_min": -1e300, "x_max": 1e300, "y_min": -1e300, "y_max": 1e300}
    with pytest.raises(ConfigError, match=r"scenario\.arena\.x_min must be within \+-100000 m, got -1e\+300"):
        BatchedFormationEnv("random", arena=big)
    edge = {"x_min": -1e5, "x_max": 1e5, "y_min": -1e5, "y_max": 1e5}
    env = BatchedFormationEnv("random", arena=edge)
    obs = env.reset(seed=0)
    assert np.all(np.isfinite(obs)) and math.isfinite(env.layout.position_scale)


# ------------------------------------------------------------------------------------------------
# (9) sizes
# ------------------------------------------------------------------------------------------------
def test_robot_count_limit_is_refused_at_once():
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match=r"n_followers=1000000 gives 1000001 robots; at most 256 robots"):
        BatchedFormationEnv("random", n_followers=10**6)
    with pytest.raises(ConfigError, match=r"robots\.followers lists 300 followers \(301 robots\); at most 256"):
        load_scenario(FUJI, robots={"followers": [{}] * 300})
    with pytest.raises(ConfigError, match=r"scenario\.obstacles lists 2000 obstacles; at most 1024"):
        load_scenario(FUJI, obstacles=[{"type": "circle", "center": [3, 0], "radius": 0.1}] * 2000)
    assert time.perf_counter() - t0 < 5.0


@pytest.mark.parametrize(
    ("overrides", "pattern"),
    [
        ({"max_cycles": 10**12}, r"scenario\.max_cycles must be <= 100000000 steps"),
        ({"sonar": {"n_rays": 10**6}}, r"scenario\.sonar\.n_rays must be <= 64 rays"),
        ({"dt": 1e-9}, r"scenario\.dt must be in \[0\.0001, 10\] s, got 1e-09"),
        ({"observation": {"position_scale": 1e-300}}, r"observation\.position_scale must be in \[0\.001, 1e\+06\] m"),
        ({"reward": {"w_mde": 1e300}}, r"scenario\.reward\.w_mde must be <= 1e\+06"),
    ],
)
def test_other_documented_limits(overrides, pattern):
    with pytest.raises(ConfigError, match=pattern):
        load_scenario(FUJI, **overrides)


def test_num_worlds_limits():
    with pytest.raises(ValueError, match=r"num_worlds must be <= 65536, got 10000000"):
        BatchedFormationEnv(FUJI, num_worlds=10**7)
    with pytest.raises(TypeError, match=r"auto_reset must be true or false, got str 'no'"):
        BatchedFormationEnv(FUJI, auto_reset="no")


# ------------------------------------------------------------------------------------------------
# (8) files and (10) file messages
# ------------------------------------------------------------------------------------------------
def test_latin1_file_is_a_scenario_file_error(tmp_path):
    path = tmp_path / "latin.yaml"
    path.write_bytes("name: caf\xe9\n".encode("latin-1"))
    with pytest.raises(ScenarioFileError, match=r"latin\.yaml' is not valid UTF-8 text \(byte b'\\xe9' at line 1"):
        load_scenario(path)


def test_utf16_file_with_bom_is_read(tmp_path):
    path = tmp_path / "u16.yaml"
    path.write_bytes("name: wide\nmax_cycles: 7\n".encode("utf-16"))
    cfg = load_scenario(path)
    assert (cfg.name, cfg.max_cycles) == ("wide", 7)
    bad = tmp_path / "u16bad.yaml"
    bad.write_bytes(b"\xff\xfe" + b"n\x00\x00\xd8")  # unpaired surrogate
    with pytest.raises(ScenarioFileError, match=r"is not valid UTF-16-LE text"):
        load_scenario(bad)


def test_deep_nesting_is_a_scenario_file_error(tmp_path):
    path = tmp_path / "deep.yaml"
    path.write_text("name: " + "[" * 10_000 + "]" * 10_000 + "\n")
    with pytest.raises(ScenarioFileError, match=r"deep\.yaml' nests too deeply \(at most 32 levels\)"):
        load_scenario(path)
    shallow = tmp_path / "shallow.yaml"
    shallow.write_text("name: x\ndescription: " + "[" * 100 + "]" * 100 + "\n")
    with pytest.raises(ConfigError, match=r"scenario\.description.* nests deeper than 32 levels"):
        load_scenario(shallow)


def test_deep_or_cyclic_mapping_is_a_config_error():
    deep: list = []
    node = deep
    for _ in range(10_000):
        node.append([])
        node = node[0]
    with pytest.raises(ConfigError, match=r"nests deeper than 32 levels"):
        load_scenario({"name": "x", "description": deep})
    cyclic: dict = {"name": "x"}
    cyclic["odometry"] = cyclic
    with pytest.raises(ConfigError, match=r"scenario\.odometry\.odometry.* nests deeper than 32 levels"):
        load_scenario(cyclic)


def test_duplicate_key_error_names_the_file(tmp_path):
    path = tmp_path / "dup.yaml"
    path.write_text("name: a\nname: b\n")
    with pytest.raises(ScenarioFileError, match=rf"duplicate key 'name' in {str(path)!s} at line 2, column 1"):
        load_scenario(path)


def test_directory_and_empty_paths_are_named_as_such(tmp_path):
    with pytest.raises(ScenarioFileError, match=r"is a directory, not a YAML file"):
        load_scenario(tmp_path)
    with pytest.raises(ConfigError, match=r"scenario must be a packaged name or a YAML path, got an empty string"):
        load_scenario("")
    from formation_env.config import read_yaml

    with pytest.raises(ScenarioFileError, match=r"scenario path is empty"):
        read_yaml("")


# ------------------------------------------------------------------------------------------------
# (10) messages under the user-facing name
# ------------------------------------------------------------------------------------------------
def test_dropout_angle_is_reported_under_its_name_in_degrees():
    for bad in (-5.0, 200.0):
        with pytest.raises(ConfigError, match=rf"scenario\.sonar\.dropout_critical_angle_deg must be in \[0, 90\] "
                                              rf"deg, got {bad}"):
            load_scenario(FUJI, sonar={"dropout_critical_angle_deg": bad})


def test_negative_procedural_clearance_is_reported_under_its_name():
    with pytest.raises(ConfigError, match=r"scenario\.procedural\.clearance must be >= 0 m, got -0\.8"):
        load_scenario("random", procedural={"clearance": -0.8})


def test_followers_count_mapping_points_to_n_followers():
    assert "count" not in (RobotsConfig.__doc__ or "")
    with pytest.raises(ConfigError, match=r"robots\.followers must be a list of robot mappings.*n_followers=N"):
        load_scenario(FUJI, robots={"followers": {"count": 3}})
    assert load_scenario("random", n_followers=4).n_robots == 5


def test_packaged_scenarios_pass_every_new_check():
    from formation_env.config import list_scenarios

    for name in list_scenarios():
        load_scenario(name)
    assert load_scenario(PATH4).task.trajectory["type"] == "planned"


def test_odometry_values_of_the_wrong_shape_name_the_field():
    with pytest.raises(ConfigError, match=r"scenario\.odometry\.slip_std must be a finite number, got list \[''\]"):
        BatchedFormationEnv(FUJI, odometry={"slip_std": [""]})
    with pytest.raises(ConfigError, match=r"scenario\.odometry\.ekf_wheel_var must be a list of 2 finite numbers"):
        BatchedFormationEnv(FUJI, odometry={"ekf_wheel_var": [{}, 1.0]})


def test_large_obstacle_family_keeps_the_scenario_goal_and_needs_one() -> None:
    """The large-obstacle family samples only the obstacle: task.goal is kept, and required."""
    cfg = load_scenario("fujimori2018_large_obstacle_random")
    assert cfg.procedural is not None and cfg.procedural.large_obstacle and cfg.task.goal == (6.0, 0.0)
    with pytest.raises(ConfigError, match=r"procedural\.large_obstacle needs scenario\.task\.goal"):
        load_scenario("fujimori2018_large_obstacle_random", task={"goal": None})


def test_trajectory_whose_derivatives_overflow_is_refused() -> None:
    """A 1e-308 m circle radius overflows the angular rate: a ConfigError naming the field, not OverflowError."""
    with pytest.raises(ConfigError, match=r"trajectory.*invalid parameters.*radius"):
        load_scenario("recker2020_lissajous6", task={"trajectory": {"type": "circle", "radius": 1.1e-308}})


@pytest.mark.parametrize("name", ["v_max", "omega_max", "accel_max", "alpha_max"])
def test_denormal_robot_limits_are_refused(name: str) -> None:
    """A 5e-324 limit made the 1/limit observation scale overflow to NaN; refused with the field's name."""
    with pytest.raises(ConfigError, match=rf"scenario\.robots\.leader\.{name} must be >= 0\.001"):
        load_scenario("random", robots={"leader": {name: 5e-324}})
