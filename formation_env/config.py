"""Scenario configuration: typed, validated, frozen dataclasses and the YAML/mapping loader.

A scenario is given as a packaged name (see :func:`list_scenarios`), a path to a YAML file, or a
mapping with the same schema. Keyword overrides are merged into the mapping *before* validation,
so they are checked exactly like file values. Every problem raises :class:`ConfigError` naming the
dotted field, the offending value and the constraint; unknown keys come with a suggestion.

Units: lengths in metres (or millimetres when the file says ``units: mm``), angles in degrees in
fields whose name ends in ``_deg``, times in seconds. Inside the package everything is SI.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import functools
import math
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from formation_env import scenario_checks
from formation_env.errors import ConfigError
from formation_env.scenario_files import read_yaml  # noqa: F401 (public here since before the split)

SCENARIO_DIR = Path(__file__).parent / "scenarios"
LENGTH = {"length": True}  # field metadata: scaled by 0.001 when ``units: mm``

PoseSource = Literal["ground_truth", "odometry", "ekf"]
RobotModelName = Literal["pioneer1", "pioneer2", "mir200"]


# --------------------------------------------------------------------------------------------
# schema
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ArenaConfig:
    """Rectangular arena [m]; with ``walls`` its bounds are solid (seen by sonar, collide)."""

    x_min: float = field(default=-5.0, metadata=LENGTH)
    x_max: float = field(default=5.0, metadata=LENGTH)
    y_min: float = field(default=-5.0, metadata=LENGTH)
    y_max: float = field(default=5.0, metadata=LENGTH)
    walls: bool = True


@dataclass(frozen=True)
class ObstacleConfig:
    """One static obstacle.

    ``circle``: center, radius. ``ellipse``: center, semi_axes (a, b), angle_deg.
    ``polygon``: vertices (convex, any orientation). ``wall``: start, end (a thin segment).
    """

    type: Literal["circle", "ellipse", "polygon", "wall"]
    center: tuple[float, float] | None = field(default=None, metadata=LENGTH)
    radius: float | None = field(default=None, metadata=LENGTH)
    semi_axes: tuple[float, float] | None = field(default=None, metadata=LENGTH)
    angle_deg: float = 0.0
    vertices: tuple[tuple[float, float], ...] | None = field(default=None, metadata=LENGTH)
    start: tuple[float, float] | None = field(default=None, metadata=LENGTH)
    end: tuple[float, float] | None = field(default=None, metadata=LENGTH)


@dataclass(frozen=True)
class RobotConfig:
    """One robot. ``None`` fields take the robot model's or the scenario's default.

    Attributes:
        model: robot model (``pioneer1``, ``pioneer2``, ``mir200``).
        start: start position (x, y) [m]; followers without one start at their formation slot.
        start_heading_deg: start heading [deg]; followers default to the leader's.
        v_max, omega_max: command limits [m/s], [rad/s]; capped by the model's hardware limits.
        accel_max, alpha_max: acceleration limits [m/s^2], [rad/s^2]; ``accel_limits: false`` in
            the scenario disables them.
        pose_source: ``ground_truth``, ``odometry`` or ``ekf``.
        leader: (followers) agent id of this follower's leader; default from the formation shape.
        offset: (followers) Cartesian reference in the leader frame (x fwd, y left) [m].
        distance, bearing_deg: (followers) Fujimori reference (d_ref [m], gamma_ref [deg]).
    """

    model: RobotModelName = "pioneer1"
    start: tuple[float, float] | None = field(default=None, metadata=LENGTH)
    start_heading_deg: float | None = None
    v_max: float | None = field(default=None, metadata=LENGTH)
    omega_max: float | None = None
    accel_max: float | None = field(default=None, metadata=LENGTH)
    alpha_max: float | None = None
    pose_source: PoseSource | None = None
    leader: str | None = None
    offset: tuple[float, float] | None = field(default=None, metadata=LENGTH)
    distance: float | None = field(default=None, metadata=LENGTH)
    bearing_deg: float | None = None


@dataclass(frozen=True)
class RobotsConfig:
    """The formation leader and its followers (``followers`` is a list of :class:`RobotConfig` mappings;
    for N identical followers of a wedge/column/line shape use the ``n_followers`` override)."""

    leader: RobotConfig = field(default_factory=RobotConfig)
    followers: tuple[RobotConfig, ...] = (RobotConfig(), RobotConfig())


@dataclass(frozen=True)
class FormationConfig:
    """Formation shape. Named shapes set each follower's leader and reference:

    ``fujimori_triangle`` (code 73: F1 d=0.6 m gamma=+15 deg, F2 d=0.6 m gamma=-30 deg; 1 to 4
    followers: F3 / F4 take F1's / F2's reference behind F1 / F2, a Fujimori-style wedge),
    ``fujimori_line`` (71: F1 follows F2, F2 follows L, d=0.6 m, gamma=0),
    ``recker6`` (leader + 5 MiR200, paper-era offsets), ``recker4`` (2 m square),
    ``wedge``, ``column``, ``line_abreast`` (any count, ``spacing`` [m]), ``custom`` (per follower).
    """

    shape: Literal[
        "custom", "fujimori_triangle", "fujimori_line", "recker6", "recker4", "wedge", "column", "line_abreast"
    ] = "wedge"
    spacing: float = field(default=1.0, metadata=LENGTH)
    shape_code: int | None = None


@dataclass(frozen=True)
class TaskConfig:
    """What the formation must do and who drives it by default.

    Attributes:
        leader_policy: registered policy name for the leader when none is given.
        follower_policy: registered policy name for followers in ``run_episode`` when none is given.
        goal: formation goal (x, y) [m] or ``None``.
        goal_tolerance: distance at which the leader has reached the goal [m].
        terminate_on_goal: end the episode (terminate all agents) when the leader reaches the goal.
        trajectory: the leader's reference trajectory (``{type: lissajous, ...}``), or ``None``.
        end_with_trajectory: truncate when the trajectory's duration is over.
    """

    leader_policy: str = "goal-seeker"
    follower_policy: str = "cartesian"
    goal: tuple[float, float] | None = field(default=None, metadata=LENGTH)
    goal_tolerance: float = field(default=0.2, metadata=LENGTH)
    terminate_on_goal: bool = True
    trajectory: dict | None = None
    end_with_trajectory: bool = True


@dataclass(frozen=True)
class SonarConfig:
    """Sonar model (see :mod:`formation_env.sonar`). Ranges default to the robot model's."""

    cone_width_deg: float = 30.0
    n_rays: int = 5
    noise_model: Literal["none", "proportional", "cubic"] = "proportional"
    sigma_min: float = field(default=0.01, metadata=LENGTH)
    sigma_rel: float = 0.01
    cubic_coeff: float = 0.0017
    dropout_probability: float = 0.0
    dropout_critical_angle_deg: float = 20.0
    firing_mode: Literal["all", "sequential"] = "sequential"
    fire_interval: float = 0.04


@dataclass(frozen=True)
class RewardConfig:
    """Reward weights; with shaping off a follower's return is -(w_mde*MDE_sq + w_max*MAX) - penalties.

    Attributes:
        w_mde: weight of the mean-square distance error [1/m^2].
        w_max: weight of the maximum absolute distance error [1/m].
        collision_penalty: subtracted once per collision event of the agent.
        pairs: ``leader`` (the pair with the agent's current leader) or ``all`` (every pair with the agent).
        w_goal: leader: weight of goal progress (fraction of the start distance covered).
        w_tracking: leader: weight of the mean-square trajectory tracking error [1/m^2].
        w_leader_formation: leader: weight of the mean of its followers' formation terms.
        w_shaping: extra dense shaping -w_shaping*|dl|*dt for followers (0 keeps return == -metric).
    """

    w_mde: float = 1.0
    w_max: float = 1.0
    collision_penalty: float = 1.0
    pairs: Literal["leader", "all"] = "leader"
    w_goal: float = 1.0
    w_tracking: float = 1.0
    w_leader_formation: float = 0.0
    w_shaping: float = 0.0


@dataclass(frozen=True)
class ObservationConfig:
    """Optional parts of the flat observation (see the env docstring for the layout)."""

    include_pose: bool = True
    include_goal: bool = True
    include_leader_broadcast: bool = False
    position_scale: float | None = field(default=None, metadata=LENGTH)


@dataclass(frozen=True)
class ProceduralConfig:
    """Random worlds (``random`` scenario): sampled at every reset from the env's generator.

    Attributes:
        n_obstacles: number of circle obstacles.
        obstacle_radius: (min, max) radius [m].
        goal_distance: (min, max) distance from the leader's start to the goal [m].
        clearance: minimum free distance between robots, obstacles and walls at the start [m].
        max_tries: rejection-sampling budget; an infeasible request raises ScenarioError.
        large_obstacle: instead of the above, keep the scenario's starts and goal and place ONE
            large obstacle per world (``fujimori2018_large_obstacle_random``): an ellipse, circle
            or rectangle ``large_size`` [m] across (each axis), any orientation, its centre
            ``large_x`` [m] ahead of the leader's start, across the straight path of a robot chosen
            uniformly (the leader or a follower), on either side of it: the path crosses it at a
            uniform fraction of its half width.
    """

    n_obstacles: int = 3
    obstacle_radius: tuple[float, float] = field(default=(0.2, 0.6), metadata=LENGTH)
    goal_distance: tuple[float, float] = field(default=(3.0, 6.0), metadata=LENGTH)
    clearance: float = field(default=0.1, metadata=LENGTH)
    max_tries: int = 200
    large_obstacle: bool = False
    large_size: tuple[float, float] = field(default=(0.8, 2.0), metadata=LENGTH)
    large_x: tuple[float, float] = field(default=(2.0, 4.0), metadata=LENGTH)


@dataclass(frozen=True)
class StartJitterConfig:
    """Uniform random perturbation of every start pose at reset (position [m], heading [deg])."""

    position: float = field(default=0.0, metadata=LENGTH)
    heading_deg: float = 0.0


@dataclass(frozen=True)
class ScenarioConfig:
    """A complete, validated scenario.

    Attributes:
        name, description: identification.
        units: ``m`` or ``mm`` for every length in the file.
        dt: control period Ts [s].
        max_cycles: episode length limit in steps (truncation).
        accel_limits: apply the robots' acceleration limits.
        collision: ``terminate`` (end the episode for all) or ``count`` (keep going, count events).
        noise_scale: multiplies every sensor/odometry noise magnitude (0 = noiseless).
        communication: followers receive their leader's broadcast (Recker et al.); Fujimori: false.
        odometry: dead-reckoning error model parameters (``pose_source`` plus the fields of
            :class:`formation_env.odometry.OdometryParams`).
    """

    name: str = "custom"
    description: str = ""
    units: Literal["m", "mm"] = "m"
    dt: float = 0.1
    max_cycles: int = 500
    accel_limits: bool = True
    collision: Literal["terminate", "count"] = "terminate"
    noise_scale: float = 1.0
    communication: bool = False
    arena: ArenaConfig = field(default_factory=ArenaConfig)
    obstacles: tuple[ObstacleConfig, ...] = ()
    robots: RobotsConfig = field(default_factory=RobotsConfig)
    formation: FormationConfig = field(default_factory=FormationConfig)
    task: TaskConfig = field(default_factory=TaskConfig)
    sonar: SonarConfig = field(default_factory=SonarConfig)
    odometry: dict = field(default_factory=dict)
    reward: RewardConfig = field(default_factory=RewardConfig)
    observation: ObservationConfig = field(default_factory=ObservationConfig)
    start_jitter: StartJitterConfig = field(default_factory=StartJitterConfig)
    procedural: ProceduralConfig | None = None

    @property
    def n_robots(self) -> int:
        return 1 + len(self.robots.followers)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (tuples become lists) that :func:`load_scenario` accepts again."""
        return _to_plain(dataclasses.asdict(self))


# --------------------------------------------------------------------------------------------
# generic mapping -> dataclass conversion with precise errors
# --------------------------------------------------------------------------------------------
def _to_plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _to_plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_to_plain(v) for v in value]
    return value


def _describe(value: Any) -> str:
    return f"{type(value).__name__} {value!r}"


def _number(value: Any, where: str, scale: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        hint = ""
        if isinstance(value, str):
            try:
                float(value)
                hint = " (YAML 1.1 reads exponents without a dot, like 1e3, as text: write 1.0e3)"
            except ValueError:
                pass
        raise ConfigError(f"{where} must be a number, got {_describe(value)}{hint}")
    out = float(value)
    if not math.isfinite(out):
        raise ConfigError(f"{where} must be a finite number, got {out}")
    return out * scale


def _convert(tp: Any, value: Any, where: str, scale: float, unit: float = 1.0) -> Any:
    """Convert ``value`` to type ``tp``; ``scale`` multiplies numbers, ``unit`` goes to nested dataclasses."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None:
            if type(None) in args:
                return None
            raise ConfigError(f"{where} must not be null")
        options = [a for a in args if a is not type(None)]
        errors = []
        for option in options:
            try:
                return _convert(option, value, where, scale, unit)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if len(errors) == 1 else f"{where}: " + " | ".join(errors))
    if value is None:
        raise ConfigError(f"{where} must not be null")
    if origin is Literal:
        if value not in args or isinstance(value, bool) != isinstance(args[0], bool):
            raise ConfigError(f"{where} must be one of {list(args)}, got {value!r}")
        return value
    if tp is float:
        return _number(value, where, scale)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ConfigError(f"{where} must be an integer, got {_describe(value)}")
        return int(value)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where} must be true or false, got {_describe(value)}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where} must be a string, got {_describe(value)}")
        return value
    if tp is dict or origin is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where} must be a mapping, got {_describe(value)}")
        return dict(value)
    if origin is tuple:
        if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where} must be a list, got {_describe(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{where}[{i}]", scale, unit) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{where} must have {len(args)} elements, got {len(value)}: {list(value)!r}")
        return tuple(_convert(a, v, f"{where}[{i}]", scale, unit) for i, (a, v) in enumerate(zip(args, value)))
    if dataclasses.is_dataclass(tp):
        return from_mapping(tp, value, where, unit)
    raise TypeError(f"unsupported config type {tp!r} at {where}")  # pragma: no cover - schema bug


@functools.cache
def _type_hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _plain(value: Any, where: str, depth: int = 0) -> Any:
    """Copy of a user mapping with NumPy scalars and arrays as Python values (bools stay bools).

    Raises:
        ConfigError: nesting deeper than :data:`~formation_env.scenario_checks.MAX_NESTING` (also
            catches a mapping that contains itself).
    """
    if depth > scenario_checks.MAX_NESTING:
        raise ConfigError(f"{where} nests deeper than {scenario_checks.MAX_NESTING} levels")
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "biuf":
            raise ConfigError(f"{where} must hold numbers, got an array of dtype {value.dtype}")
        value = value.tolist()
    if isinstance(value, (np.bool_, np.integer, np.floating)):
        return value.item()
    if isinstance(value, np.str_):
        return str(value)
    if isinstance(value, Mapping):
        return {k: _plain(v, f"{where}.{k}", depth + 1) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v, f"{where}[{i}]", depth + 1) for i, v in enumerate(value)]
    return copy.deepcopy(value)


def from_mapping(cls: type, data: Any, where: str = "scenario", scale: float = 1.0) -> Any:
    """Build dataclass ``cls`` from a mapping, checking keys, types and finiteness.

    ``scale`` multiplies fields marked as lengths (millimetre files).
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where} must be a mapping, got {_describe(data)}")
    hints = _type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = [k for k in data if k not in fields]
    if unknown:
        key = unknown[0]
        close = difflib.get_close_matches(str(key), fields, n=1)
        hint = f"; did you mean '{close[0]}'?" if close else f"; valid keys: {sorted(fields)}"
        raise ConfigError(f"unknown key '{where}.{key}'{hint}")
    kwargs = {}
    for name, value in data.items():
        f = fields[name]
        field_scale = scale if f.metadata.get("length") else 1.0
        kwargs[name] = _convert(hints[name], value, f"{where}.{name}", field_scale, scale)
    missing = [
        n for n, f in fields.items()
        if n not in kwargs and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    ]
    if missing:
        raise ConfigError(f"{where} is missing required key(s) {missing}")
    return cls(**kwargs)


# --------------------------------------------------------------------------------------------
# semantic validation (ranges, cross-field rules)
# --------------------------------------------------------------------------------------------
def _positive(value: float | None, where: str, allow_none: bool = True) -> None:
    if value is None and allow_none:
        return
    if value is None or not value > 0:
        raise ConfigError(f"{where} must be > 0, got {value}")


#: Smallest speed/acceleration limit a robot may have (SI units); below it the 1/limit scaling of
#: actions and observations overflows float32.
MIN_ROBOT_LIMIT = 1e-3


def _validate(cfg: ScenarioConfig) -> None:
    _positive(cfg.dt, "scenario.dt")
    if cfg.max_cycles < 1:
        raise ConfigError(f"scenario.max_cycles must be >= 1, got {cfg.max_cycles}")
    if cfg.noise_scale < 0:
        raise ConfigError(f"scenario.noise_scale must be >= 0, got {cfg.noise_scale}")
    a = cfg.arena
    if not a.x_max > a.x_min or not a.y_max > a.y_min:
        raise ConfigError(
            f"scenario.arena must have x_max > x_min and y_max > y_min, got x [{a.x_min}, {a.x_max}], "
            f"y [{a.y_min}, {a.y_max}]"
        )
    for i, ob in enumerate(cfg.obstacles):
        _validate_obstacle(ob, f"scenario.obstacles[{i}]")
    robots = (cfg.robots.leader, *cfg.robots.followers)
    if len(cfg.robots.followers) < 1:
        raise ConfigError(
            "scenario.robots.followers must hold at least 1 follower (n_followers >= 1), got 0"
        )
    for i, r in enumerate(robots):
        where = "scenario.robots.leader" if i == 0 else f"scenario.robots.followers[{i - 1}]"
        for name in ("v_max", "omega_max", "accel_max", "alpha_max", "distance"):
            _positive(getattr(r, name), f"{where}.{name}")
        for name in ("v_max", "omega_max", "accel_max", "alpha_max"):
            value = getattr(r, name)
            if value is not None and value < MIN_ROBOT_LIMIT:
                raise ConfigError(f"{where}.{name} must be >= {MIN_ROBOT_LIMIT:g} (m/s, rad/s, m/s^2, rad/s^2), got "
                                  f"{value:g}: actions and observations are scaled by 1/limit, which would overflow")
        if i == 0 and any(v is not None for v in (r.leader, r.offset, r.distance, r.bearing_deg)):
            raise ConfigError(f"{where}: the formation leader takes no leader/offset/distance/bearing_deg")
        if r.offset is not None and (r.distance is not None or r.bearing_deg is not None):
            raise ConfigError(f"{where}: give either offset or distance+bearing_deg, not both")
        if (r.distance is None) != (r.bearing_deg is None):
            raise ConfigError(f"{where}: distance and bearing_deg go together (got {r.distance}, {r.bearing_deg})")
    s = cfg.sonar
    if not 0 < s.cone_width_deg < 180:
        raise ConfigError(f"scenario.sonar.cone_width_deg must be in (0, 180), got {s.cone_width_deg}")
    if s.n_rays < 1:
        raise ConfigError(f"scenario.sonar.n_rays must be >= 1, got {s.n_rays}")
    for name in ("sigma_min", "sigma_rel", "cubic_coeff"):
        if getattr(s, name) < 0:
            raise ConfigError(f"scenario.sonar.{name} must be >= 0, got {getattr(s, name)}")
    if not 0 <= s.dropout_probability <= 1:
        raise ConfigError(f"scenario.sonar.dropout_probability must be in [0, 1], got {s.dropout_probability}")
    if not 0 <= s.dropout_critical_angle_deg <= 90:
        raise ConfigError(
            f"scenario.sonar.dropout_critical_angle_deg must be in [0, 90] deg, got {s.dropout_critical_angle_deg}"
        )
    _positive(s.fire_interval, "scenario.sonar.fire_interval")
    _positive(cfg.task.goal_tolerance, "scenario.task.goal_tolerance")
    _positive(cfg.formation.spacing, "scenario.formation.spacing")
    _positive(cfg.observation.position_scale, "scenario.observation.position_scale")
    if cfg.observation.include_leader_broadcast and not cfg.communication:
        raise ConfigError(
            "scenario.observation.include_leader_broadcast needs scenario.communication: true (got false)"
        )
    r = cfg.reward
    for name in ("w_mde", "w_max", "collision_penalty", "w_goal", "w_tracking", "w_leader_formation", "w_shaping"):
        if getattr(r, name) < 0:
            raise ConfigError(f"scenario.reward.{name} must be >= 0, got {getattr(r, name)}")
    if cfg.task.trajectory is not None and "type" not in cfg.task.trajectory:
        raise ConfigError("scenario.task.trajectory needs a 'type' (e.g. lissajous, circle)")
    p = cfg.procedural
    if p is not None:
        if p.n_obstacles < 0 or p.max_tries < 1:
            raise ConfigError(
                f"scenario.procedural needs n_obstacles >= 0 and max_tries >= 1, got {p.n_obstacles}, {p.max_tries}"
            )
        for name in ("obstacle_radius", "goal_distance", "large_size", "large_x"):
            lo, hi = getattr(p, name)
            if not 0 < lo <= hi:
                raise ConfigError(f"scenario.procedural.{name} must satisfy 0 < min <= max, got {[lo, hi]}")
        if p.clearance < 0:
            raise ConfigError(f"scenario.procedural.clearance must be >= 0 m, got {p.clearance}")
    j = cfg.start_jitter
    if j.position < 0 or j.heading_deg < 0:
        raise ConfigError(f"scenario.start_jitter values must be >= 0, got {j.position}, {j.heading_deg}")
    scenario_checks.check_scenario(cfg)


def _validate_obstacle(ob: ObstacleConfig, where: str) -> None:
    needed = {
        "circle": ("center", "radius"),
        "ellipse": ("center", "semi_axes"),
        "polygon": ("vertices",),
        "wall": ("start", "end"),
    }[ob.type]
    for name in needed:
        if getattr(ob, name) is None:
            raise ConfigError(f"{where} of type {ob.type} needs '{name}'")
    if ob.type == "circle":
        _positive(ob.radius, f"{where}.radius")
    if ob.type == "ellipse":
        for k, v in enumerate(ob.semi_axes):
            _positive(v, f"{where}.semi_axes[{k}]")
    if ob.type == "polygon":
        verts = ob.vertices
        if len(verts) < 3:
            raise ConfigError(f"{where}.vertices needs >= 3 points, got {len(verts)}")
        n = len(verts)
        crosses = []
        for k in range(n):
            (x0, y0), (x1, y1), (x2, y2) = verts[k], verts[(k + 1) % n], verts[(k + 2) % n]
            crosses.append((x1 - x0) * (y2 - y1) - (y1 - y0) * (x2 - x1))
        if not (all(c > 0 for c in crosses) or all(c < 0 for c in crosses)):
            raise ConfigError(f"{where}.vertices must form a strictly convex polygon, got {list(verts)}")
    if ob.type == "wall" and tuple(ob.start) == tuple(ob.end):
        raise ConfigError(f"{where}: wall start and end coincide at {list(ob.start)}")


# --------------------------------------------------------------------------------------------
# packaged scenarios and loading (YAML reading: formation_env.scenario_files)
# --------------------------------------------------------------------------------------------
def list_scenarios() -> list[str]:
    """Names of the packaged scenarios."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def _deep_merge(base: dict, extra: Mapping) -> dict:
    """``base`` with ``extra`` merged in key by key; a mapping whose ``type`` changes is replaced whole
    (switching a Lissajous trajectory to a circle must not keep the Lissajous parameters)."""
    out = copy.deepcopy(base)
    for key, value in extra.items():
        old = out.get(key)
        if isinstance(value, Mapping) and isinstance(old, Mapping) and value.get("type", old.get("type")) == old.get(
                "type"):
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


# keyword overrides that are not top-level schema keys
_SHORTCUTS = ("n_followers", "pose_source", "seed_obstacles")


def _apply_shortcuts(data: dict, overrides: dict) -> dict:
    overrides = dict(overrides)
    if "n_followers" in overrides:
        n = overrides.pop("n_followers")
        if isinstance(n, bool) or not isinstance(n, int):
            raise ConfigError(f"n_followers must be an integer, got {_describe(n)}")
        if n < 1:
            raise ConfigError(f"n_followers must be >= 1, got {n}")
        if n + 1 > scenario_checks.MAX_ROBOTS:
            raise ConfigError(
                f"n_followers={n} gives {n + 1} robots; at most {scenario_checks.MAX_ROBOTS} robots are supported"
            )
        robots = dict(data.get("robots", {}))
        followers = robots.get("followers", [{}, {}])
        followers = list(followers) if isinstance(followers, (list, tuple)) else [{}]
        formation = overrides.get("formation") if isinstance(overrides.get("formation"), Mapping) else {}
        shape = formation.get("shape", data.get("formation", {}).get("shape", "wedge"))
        if shape not in ("wedge", "column", "line_abreast") and n != len(followers):
            raise ConfigError(
                f"n_followers={n} does not fit formation.shape '{shape}' with {len(followers)} followers; "
                "use a wedge, column or line_abreast shape to change the robot count"
            )
        first = followers[0] if followers and isinstance(followers[0], Mapping) else {}
        template = {k: v for k, v in first.items() if k not in ("start", "offset")}
        robots["followers"] = [dict(template) for _ in range(n)]
        data = {**data, "robots": robots}
    if "pose_source" in overrides:
        src = overrides.pop("pose_source")
        odo = dict(data.get("odometry", {}))
        odo["pose_source"] = src
        robots = dict(data.get("robots", {}))
        if "leader" in robots:
            robots["leader"] = {k: v for k, v in robots["leader"].items() if k != "pose_source"}
        robots["followers"] = [
            {k: v for k, v in f.items() if k != "pose_source"} for f in robots.get("followers", [])
        ]
        data = {**data, "odometry": odo, "robots": robots}
    return _deep_merge(data, overrides)


def load_scenario(scenario: str | Path | Mapping[str, Any] | ScenarioConfig = "fujimori2018_large_obstacle",
                  **overrides: Any) -> ScenarioConfig:
    """Load and validate a scenario.

    Args:
        scenario: a packaged name (:func:`list_scenarios`), a path to a YAML file, a mapping with
            the same schema, or an existing :class:`ScenarioConfig`.
        **overrides: top-level schema keys (nested mappings are merged), plus the shortcuts
            ``n_followers`` (robot count for wedge/column/line shapes) and ``pose_source``
            (``ground_truth``/``odometry``/``ekf`` for every robot).

    Raises:
        ConfigError: any invalid value, naming the field, the value and the constraint.
        ScenarioFileError: unreadable file, YAML syntax error, duplicate key, empty file.
    """
    if isinstance(scenario, ScenarioConfig):
        data = scenario.to_dict()
    elif isinstance(scenario, Mapping):
        data = _plain(scenario, "scenario")
    elif isinstance(scenario, (str, Path)):
        text = str(scenario)
        if text.strip() == "":
            raise ConfigError("scenario must be a packaged name or a YAML path, got an empty string")
        if text in list_scenarios():
            data = read_yaml(SCENARIO_DIR / f"{text}.yaml")
        elif text.endswith((".yaml", ".yml")) or Path(text).exists():
            data = _plain(read_yaml(text), "scenario")
        else:
            close = difflib.get_close_matches(text, list_scenarios(), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ConfigError(f"unknown scenario {text!r}{hint} (packaged: {list_scenarios()})")
    else:
        raise ConfigError(f"scenario must be a name, a path or a mapping, got {_describe(scenario)}")
    data = _apply_shortcuts(data, _plain(overrides, "override"))
    scenario_checks.check_sizes(data)
    units = data.get("units", "m")
    if units not in ("m", "mm"):
        raise ConfigError(f"scenario.units must be one of ['m', 'mm'], got {units!r}")
    cfg = from_mapping(ScenarioConfig, data, "scenario", 0.001 if units == "mm" else 1.0)
    if cfg.units == "mm":
        cfg = dataclasses.replace(cfg, units="m")  # values are now in metres
    _validate(cfg)
    return cfg
