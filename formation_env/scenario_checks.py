"""Scenario checks beyond one field's type: documented limits, geometry against the arena,
trajectory parameters, procedural conflicts and the noise-scale ceiling.

:func:`check_sizes` runs on the merged mapping before it is converted (so a huge list is refused
before anything is built from it); :func:`check_scenario` runs on the converted
:class:`~formation_env.config.ScenarioConfig` after the per-field range checks. Both raise
:class:`~formation_env.errors.ConfigError` naming the field, the value and the rule. The limits are
listed in ``docs/scenarios.md`` ("Limits"). Units: m, deg, s.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from formation_env.errors import ConfigError

if TYPE_CHECKING:
    from formation_env.config import ObstacleConfig, ScenarioConfig

MAX_ROBOTS = 256
"""Most robots (leader + followers) of one scenario; set-up cost grows with the square of the count."""
MAX_OBSTACLES = 1024
"""Most configured obstacles of one scenario."""
MAX_POLYGON_VERTICES = 64
"""Most vertices of one polygon obstacle."""
MAX_PROCEDURAL_OBSTACLES = 256
"""Most circle obstacles a procedural world may sample."""
MAX_PROCEDURAL_TRIES = 1_000
"""Largest ``procedural.max_tries`` (rejection-sampling budget per reset)."""
MAX_ARENA_COORD = 1.0e5
"""Largest absolute arena bound, obstacle coordinate or obstacle size [m] (100 km)."""
MAX_NOISE_SCALE = 100.0
"""Largest ``noise_scale`` (each scaled odometry magnitude must also stay inside its own bound)."""
MAX_SONAR_RAYS = 64
"""Most rays per sonar cone (``sonar.n_rays``)."""
MAX_CYCLES = 100_000_000
"""Largest ``max_cycles``."""
DT_RANGE = (1.0e-4, 10.0)
"""Allowed control period ``dt`` [s] (inclusive)."""
POSITION_SCALE_RANGE = (1.0e-3, 1.0e6)
"""Allowed ``observation.position_scale`` [m] (inclusive)."""
MAX_WEIGHT = 1.0e6
"""Largest reward weight or penalty."""
MAX_NESTING = 32
"""Deepest nesting of mappings and lists in a scenario or an override."""
MAX_SEED = 2**63 - 1
"""Largest seed (seeds go into int64 table columns)."""
MAX_BENCH_CELLS = 100_000
"""Most cells (scenarios x policies x seeds) of one bench grid."""
MAX_WORLDS = 65_536
"""Most worlds of one :class:`~formation_env.vector.BatchedFormationEnv`."""
MAX_WORLD_ROBOTS = 1_048_576
"""Most robots over all worlds of one batched env (``num_worlds * n_robots``)."""


# --------------------------------------------------------------------------------------------
# raw mapping (before conversion)
# --------------------------------------------------------------------------------------------
def _length(data: Any, *keys: str) -> tuple[Any, int | None]:
    node = data
    for k in keys:
        if not isinstance(node, Mapping):
            return None, None
        node = node.get(k)
    return node, (len(node) if isinstance(node, (list, tuple)) else None)


def check_sizes(data: Mapping[str, Any]) -> None:
    """Refuse lists past the documented limits before the mapping is converted (so nothing huge is built)."""
    followers, n = _length(data, "robots", "followers")
    if isinstance(followers, Mapping):
        raise ConfigError(
            f"scenario.robots.followers must be a list of robot mappings, got a mapping {dict(followers)!r}; for N "
            "identical followers of a wedge, column or line_abreast shape use the n_followers=N override"
        )
    if n is not None and n + 1 > MAX_ROBOTS:
        raise ConfigError(
            f"scenario.robots.followers lists {n} followers ({n + 1} robots); at most {MAX_ROBOTS} robots are supported"
        )
    obstacles, n = _length(data, "obstacles")
    if n is not None:
        if n > MAX_OBSTACLES:
            raise ConfigError(f"scenario.obstacles lists {n} obstacles; at most {MAX_OBSTACLES} are supported")
        for i, ob in enumerate(obstacles):
            verts, k = _length(ob, "vertices")
            if k is not None and k > MAX_POLYGON_VERTICES:
                raise ConfigError(
                    f"scenario.obstacles[{i}].vertices has {k} points; at most {MAX_POLYGON_VERTICES} are supported"
                )


def check_count(value: int, where: str, limit: int, what: str) -> None:
    """Refuse ``value`` above ``limit`` (``what`` names the unit in the message)."""
    if value > limit:
        raise ConfigError(f"{where} must be <= {limit} {what}, got {value}")


# --------------------------------------------------------------------------------------------
# converted scenario
# --------------------------------------------------------------------------------------------
def _in_range(value: float, lo: float, hi: float, where: str, unit: str = "") -> None:
    if not lo <= value <= hi:
        raise ConfigError(f"{where} must be in [{lo:g}, {hi:g}]{unit}, got {value:g}")


def _obstacle_box(ob: ObstacleConfig) -> tuple[np.ndarray, float]:
    """(2, 2) bounding box [[x_min, y_min], [x_max, y_max]] [m] and the obstacle's size [m]."""
    if ob.type == "circle":
        c, r = np.asarray(ob.center), float(ob.radius)
        return np.stack([c - r, c + r]), r
    if ob.type == "ellipse":
        c, r = np.asarray(ob.center), float(max(ob.semi_axes))
        return np.stack([c - r, c + r]), r
    pts = np.asarray(ob.vertices if ob.type == "polygon" else (ob.start, ob.end), dtype=np.float64)
    return np.stack([pts.min(0), pts.max(0)]), 0.0


def _check_geometry(cfg: ScenarioConfig) -> None:
    a = cfg.arena
    for name in ("x_min", "x_max", "y_min", "y_max"):
        v = getattr(a, name)
        if abs(v) > MAX_ARENA_COORD:
            raise ConfigError(f"scenario.arena.{name} must be within +-{MAX_ARENA_COORD:g} m, got {v:g}")
    bounds = f"x [{a.x_min:g}, {a.x_max:g}], y [{a.y_min:g}, {a.y_max:g}] m"
    for i, ob in enumerate(cfg.obstacles):
        box, size = _obstacle_box(ob)
        where = f"scenario.obstacles[{i}]"
        if np.abs(box).max() > 2 * MAX_ARENA_COORD or size > 2 * MAX_ARENA_COORD:
            raise ConfigError(f"{where} ({ob.type}) must lie within +-{2 * MAX_ARENA_COORD:g} m, got box "
                              f"{box.tolist()}")
        if box[1, 0] < a.x_min or box[0, 0] > a.x_max or box[1, 1] < a.y_min or box[0, 1] > a.y_max:
            raise ConfigError(f"{where} ({ob.type}, bounding box {box.round(3).tolist()} m) lies wholly outside the "
                              f"arena {bounds}")
    for i, r in enumerate((cfg.robots.leader, *cfg.robots.followers)):
        where = "scenario.robots.leader" if i == 0 else f"scenario.robots.followers[{i - 1}]"
        for name in ("offset", "start"):
            v = getattr(r, name)
            if v is not None and max(abs(v[0]), abs(v[1])) > 2 * MAX_ARENA_COORD:
                raise ConfigError(f"{where}.{name} must lie within +-{2 * MAX_ARENA_COORD:g} m, got {list(v)}")
        if r.distance is not None and r.distance > 2 * MAX_ARENA_COORD:
            raise ConfigError(f"{where}.distance must be <= {2 * MAX_ARENA_COORD:g} m, got {r.distance:g}")
    goal = cfg.task.goal
    if goal is not None and not (a.x_min < goal[0] < a.x_max and a.y_min < goal[1] < a.y_max):
        raise ConfigError(f"scenario.task.goal {list(goal)} lies outside the arena {bounds} (unreachable)")


def _check_procedural(cfg: ScenarioConfig) -> None:
    """Procedural worlds sample the leader's start, the goal and obstacles: refuse the values they would replace."""
    p = cfg.procedural
    if p is None:
        return
    check_count(p.n_obstacles, "scenario.procedural.n_obstacles", MAX_PROCEDURAL_OBSTACLES, "obstacles")
    check_count(p.max_tries, "scenario.procedural.max_tries", MAX_PROCEDURAL_TRIES, "tries")
    if p.large_obstacle:  # keeps the scenario's starts and goal and places one obstacle (ProceduralConfig)
        return
    reason = "procedural worlds sample it at every reset; remove it or the procedural section"
    if cfg.task.goal is not None:
        raise ConfigError(f"scenario.task.goal {list(cfg.task.goal)} cannot be combined with scenario.procedural "
                          "(the goal is drawn from procedural.goal_distance at every reset); remove task.goal or "
                          "the procedural section")
    if cfg.task.trajectory is not None:
        raise ConfigError("scenario.task.trajectory cannot be combined with scenario.procedural (the trajectory "
                          "starts at the configured leader start, which procedural worlds replace)")
    for i, r in enumerate((cfg.robots.leader, *cfg.robots.followers)):
        where = "scenario.robots.leader" if i == 0 else f"scenario.robots.followers[{i - 1}]"
        for name in ("start", "start_heading_deg"):
            if getattr(r, name) is not None:
                raise ConfigError(f"{where}.{name} cannot be combined with scenario.procedural (starts are the "
                                  f"leader's sampled pose plus the formation slots; {reason})")
    j = cfg.start_jitter
    if j.position != 0 or j.heading_deg != 0:
        raise ConfigError("scenario.start_jitter cannot be combined with scenario.procedural (starts are sampled "
                          "at every reset already); remove start_jitter")
    a = cfg.arena
    diagonal = math.hypot(a.x_max - a.x_min, a.y_max - a.y_min)
    if p.goal_distance[0] >= diagonal:
        raise ConfigError(f"scenario.procedural.goal_distance minimum {p.goal_distance[0]:g} m is not below the arena "
                          f"diagonal {diagonal:g} m (no goal could be placed)")


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _check_odometry(cfg: ScenarioConfig) -> None:
    """Types of the ``odometry`` mapping's values (ranges and unknown keys are the odometry model's checks)."""
    from formation_env import odometry

    kinds = {f.name: f.default for f in dataclasses.fields(odometry.OdometryParams) if f.init}
    for key, value in cfg.odometry.items():
        where = f"scenario.odometry.{key}"
        default = kinds.get(key)
        if key == "pose_source" or default is None or isinstance(default, bool):
            continue  # checked with the robots' pose sources / unknown key / bool rule downstream
        if isinstance(default, tuple):
            if not isinstance(value, (list, tuple)) or not all(_is_number(v) and math.isfinite(v) for v in value):
                raise ConfigError(f"{where} must be a list of {len(default)} finite numbers, got {value!r}")
        elif not (_is_number(value) and math.isfinite(value)):
            raise ConfigError(f"{where} must be a finite number, got {type(value).__name__} {value!r}")


def _check_noise_scale(cfg: ScenarioConfig) -> None:
    """``noise_scale`` in [0, MAX_NOISE_SCALE], and no scaled odometry magnitude beyond its own bound."""
    from formation_env import odometry

    scale = cfg.noise_scale
    _in_range(scale, 0.0, MAX_NOISE_SCALE, "scenario.noise_scale")
    defaults = {f.name: f.default for f in dataclasses.fields(odometry.OdometryParams)}
    for name, upper in odometry._UPPER.items():
        value = cfg.odometry.get(name, defaults[name])
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            continue  # a bad value itself is reported by the odometry model with its own name
        if value * scale > upper:
            raise ConfigError(
                f"scenario.noise_scale={scale:g} scales odometry.{name} {value:g} to {value * scale:g}, above its "
                f"maximum {upper:g}; with these odometry values noise_scale must be <= {upper / value:g}"
            )


def _check_trajectory(cfg: ScenarioConfig) -> None:
    """Parameters of the leader's trajectory, and its reference path inside the arena for the episode."""
    from formation_env.trajectories import check_trajectory_spec, make_trajectory

    spec = cfg.task.trajectory
    if spec is None:
        return
    where = "scenario.task.trajectory"
    check_trajectory_spec(spec, where)
    leader = cfg.robots.leader
    start = np.array([*(leader.start or (0.0, 0.0)), math.radians(leader.start_heading_deg or 0.0)])
    traj = make_trajectory(spec, start, where)
    horizon = cfg.max_cycles * cfg.dt
    if cfg.task.end_with_trajectory:
        horizon = min(horizon, float(traj.duration))
    n = int(min(max(math.ceil(horizon / cfg.dt), 1), 20_000))
    pose = traj.states(np.linspace(0.0, horizon, n + 1))["pose"]
    if not np.all(np.isfinite(pose)):
        raise ConfigError(f"{where} {dict(spec)} gives a non-finite reference path")
    a = cfg.arena
    out = (pose[:, 0] < a.x_min) | (pose[:, 0] > a.x_max) | (pose[:, 1] < a.y_min) | (pose[:, 1] > a.y_max)
    if out.any():
        k = int(np.argmax(out))
        raise ConfigError(
            f"{where} {dict(spec)} leaves the arena x [{a.x_min:g}, {a.x_max:g}], y [{a.y_min:g}, {a.y_max:g}] m: "
            f"at t = {horizon * k / n:.1f} s its reference is at {pose[k, :2].round(3).tolist()} m"
        )


def check_scenario(cfg: ScenarioConfig) -> None:
    """Every cross-field rule and documented limit of a converted, range-checked scenario."""
    _in_range(cfg.dt, *DT_RANGE, "scenario.dt", " s")
    check_count(cfg.max_cycles, "scenario.max_cycles", MAX_CYCLES, "steps")
    check_count(cfg.sonar.n_rays, "scenario.sonar.n_rays", MAX_SONAR_RAYS, "rays")
    if cfg.observation.position_scale is not None:
        _in_range(cfg.observation.position_scale, *POSITION_SCALE_RANGE, "scenario.observation.position_scale", " m")
    for f in dataclasses.fields(cfg.reward):
        value = getattr(cfg.reward, f.name)
        if isinstance(value, float) and value > MAX_WEIGHT:
            raise ConfigError(f"scenario.reward.{f.name} must be <= {MAX_WEIGHT:g}, got {value:g}")
    _check_odometry(cfg)
    _check_noise_scale(cfg)
    _check_geometry(cfg)
    _check_procedural(cfg)
    _check_trajectory(cfg)
