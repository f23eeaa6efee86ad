"""The renderer's input: :class:`RenderView`, plain arrays of one world (SI units), validated."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from formation_env.errors import ConfigError

# ----------------------------------------------------------------------------------------------
# RenderView
# ----------------------------------------------------------------------------------------------


def _as_array(name: str, value: Any, shape: tuple[int | None, ...], dtype: Any = float) -> np.ndarray:
    """Convert ``value`` to an array of ``shape`` (None = any length); raise ConfigError naming the field."""
    try:
        arr = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"RenderView.{name} must be a numeric array, got {type(value).__name__}") from exc
    target = tuple(0 if s is None else s for s in shape)
    if arr.size == 0 and arr.ndim != len(shape) and math.prod(target) == 0:
        arr = arr.reshape(target)
    ok = arr.ndim == len(shape) and all(s is None or a == s for a, s in zip(arr.shape, shape, strict=True))
    if not ok:
        want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
        raise ConfigError(f"RenderView.{name} must have shape {want}, got {arr.shape}")
    return arr


def _require_finite(name: str, arr: np.ndarray) -> None:
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"RenderView.{name} must be finite, got non-finite values in {arr.tolist()!r}")


@dataclass(frozen=True)
class RenderView:
    """Everything needed to draw one world at one instant (metres, radians, seconds).

    Array fields are converted to numpy arrays on construction (a conversion, never an in-place
    change of the caller's data) and their shapes are checked; a mismatch raises
    :class:`~formation_env.errors.ConfigError` naming the field. Empty obstacle arrays may be given
    as any empty array (e.g. ``np.zeros((0, 3))`` or ``[]``).

    Attributes:
        arena: (x_min, x_max, y_min, y_max) of the rectangular arena [m].
        circles: (Kc, 3) circular obstacles: centre x, centre y, radius [m].
        ellipses: (Ke, 5) elliptic obstacles: centre x, centre y, semi-axis a, semi-axis b [m],
            angle of the a axis [rad].
        polygons: (Kp, V, 2) convex CCW polygon obstacles [m]; shorter polygons may be padded by
            repeating their last vertex or by rows of NaN.
        segments: (Ks, 4) interior walls x0, y0, x1, y1 [m] (arena bounds are drawn from ``arena``).
        agents: (N,) agent names, e.g. ``("leader_0", "follower_0", ...)``.
        boxes: (N, 5) robot bodies: centre x, centre y, heading theta [rad], half length, half width [m].
        poses: (N, 3) true poses x, y [m], theta [rad].
        estimated_poses: (N, 3) what each robot believes (drawn as a faint ghost marker), or None.
        sonar_origins: (N, S, 2) world positions of the transducers [m].
        sonar_angles: (N, S) world-frame boresight angles [rad].
        sonar_ranges: (N, S) readings [m]; non-finite readings are drawn as no echo (range_max).
        sonar_fired: (N, S) bool, transducers fired this step (drawn brighter).
        sonar_valid: (N, S) bool, False for padding (not drawn).
        range_max: (N,) maximum sonar range of each robot [m].
        cone_width: full opening angle of a sonar cone [rad].
        goal: (2,) goal position [m], or None.
        goal_tolerance: radius of the goal region [m] (>= 0).
        formation_targets: (N, 2) where each follower should be now [m]; NaN rows for none.
        leader_of: (N,) index of each robot's current leader, -1 for the formation leader.
        trails: (T, N, 2) past true positions [m] (T may be 0; NaN entries are gaps).
        time: simulation time [s].
        text: extra lines (metrics) drawn in the top-left corner below the time stamp.
        reference_path: (P, 2) the leader's desired path [m], drawn dashed, or None.
    """

    arena: tuple[float, float, float, float]
    circles: np.ndarray
    ellipses: np.ndarray
    polygons: np.ndarray
    segments: np.ndarray
    agents: tuple[str, ...]
    boxes: np.ndarray
    poses: np.ndarray
    estimated_poses: np.ndarray | None
    sonar_origins: np.ndarray
    sonar_angles: np.ndarray
    sonar_ranges: np.ndarray
    sonar_fired: np.ndarray
    sonar_valid: np.ndarray
    range_max: np.ndarray
    cone_width: float
    goal: np.ndarray | None
    goal_tolerance: float
    formation_targets: np.ndarray
    leader_of: np.ndarray
    trails: np.ndarray
    time: float
    text: tuple[str, ...] = ()
    reference_path: np.ndarray | None = None

    def __post_init__(self) -> None:
        def put(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        # arena
        try:
            arena = tuple(float(v) for v in self.arena)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"RenderView.arena must be 4 numbers, got {self.arena!r}") from exc
        if len(arena) != 4 or not all(math.isfinite(v) for v in arena):
            raise ConfigError(f"RenderView.arena must be 4 finite numbers, got {self.arena!r}")
        if not (arena[0] < arena[1] and arena[2] < arena[3]):
            raise ConfigError(f"RenderView.arena must satisfy x_min < x_max and y_min < y_max, got {arena!r}")
        put("arena", arena)

        # obstacles
        put("circles", _as_array("circles", self.circles, (None, 3)))
        put("ellipses", _as_array("ellipses", self.ellipses, (None, 5)))
        put("polygons", _as_array("polygons", self.polygons, (None, None, 2)))
        put("segments", _as_array("segments", self.segments, (None, 4)))
        for name in ("circles", "ellipses", "segments"):
            _require_finite(name, getattr(self, name))

        # robots
        if isinstance(self.agents, str) or not all(isinstance(a, str) for a in self.agents):
            raise ConfigError(f"RenderView.agents must be a sequence of str, got {self.agents!r}")
        put("agents", tuple(self.agents))
        n = len(self.agents)
        put("boxes", _as_array("boxes", self.boxes, (n, 5)))
        put("poses", _as_array("poses", self.poses, (n, 3)))
        _require_finite("boxes", self.boxes)
        _require_finite("poses", self.poses)
        if self.estimated_poses is not None:
            put("estimated_poses", _as_array("estimated_poses", self.estimated_poses, (n, 3)))
        origins = _as_array("sonar_origins", self.sonar_origins, (n, None, 2))
        s = origins.shape[1]
        put("sonar_origins", origins)
        put("sonar_angles", _as_array("sonar_angles", self.sonar_angles, (n, s)))
        put("sonar_ranges", _as_array("sonar_ranges", self.sonar_ranges, (n, s)))
        put("sonar_fired", _as_array("sonar_fired", self.sonar_fired, (n, s), dtype=bool))
        put("sonar_valid", _as_array("sonar_valid", self.sonar_valid, (n, s), dtype=bool))
        put("range_max", _as_array("range_max", self.range_max, (n,)))
        if np.any(~(self.range_max > 0)) or not np.all(np.isfinite(self.range_max)):
            raise ConfigError(f"RenderView.range_max must be finite and > 0, got {self.range_max.tolist()!r}")
        cone = float(self.cone_width)
        if not (math.isfinite(cone) and 0.0 <= cone <= 2.0 * math.pi):
            raise ConfigError(f"RenderView.cone_width must be in [0, 2*pi] rad, got {self.cone_width!r}")
        put("cone_width", cone)

        # task
        if self.goal is not None:
            put("goal", _as_array("goal", self.goal, (2,)))
            _require_finite("goal", self.goal)
        tol = float(self.goal_tolerance)
        if not (math.isfinite(tol) and tol >= 0.0):
            raise ConfigError(f"RenderView.goal_tolerance must be finite and >= 0 m, got {self.goal_tolerance!r}")
        put("goal_tolerance", tol)
        put("formation_targets", _as_array("formation_targets", self.formation_targets, (n, 2)))
        try:
            leader_of = np.asarray(self.leader_of)
            ok_int = leader_of.size == 0 or np.issubdtype(leader_of.dtype, np.integer)
        except (TypeError, ValueError):
            ok_int = False
        if not ok_int:
            raise ConfigError(f"RenderView.leader_of must be an integer array, got {self.leader_of!r}")
        leader_of = _as_array("leader_of", leader_of, (n,), dtype=np.int64)
        if np.any((leader_of < -1) | (leader_of >= n)) or np.any(leader_of == np.arange(n)):
            raise ConfigError(
                f"RenderView.leader_of entries must be -1 or another robot's index in [0, {n}), "
                f"got {leader_of.tolist()!r}"
            )
        put("leader_of", leader_of)
        put("trails", _as_array("trails", self.trails, (None, n, 2)))
        t = float(self.time)
        if not math.isfinite(t):
            raise ConfigError(f"RenderView.time must be finite, got {self.time!r}")
        put("time", t)
        if isinstance(self.text, str) or not all(isinstance(line, str) for line in self.text):
            raise ConfigError(f"RenderView.text must be a sequence of str, got {self.text!r}")
        put("text", tuple(self.text))
        if self.reference_path is not None:
            put("reference_path", _as_array("reference_path", self.reference_path, (None, 2)))


def _validate_frame(frame: np.ndarray, where: str) -> np.ndarray:
    arr = np.asarray(frame)
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.dtype != np.uint8:
        raise ConfigError(f"{where} frame must be a (H, W, 3) uint8 array, got shape {arr.shape} dtype {arr.dtype}")
    return arr


def checked_suffix(path: str | Path, allowed: tuple[str, ...], what: str) -> str:
    """The lower-case suffix of ``path``; ``ValueError`` naming ``what``, the path and ``allowed`` otherwise."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in allowed:
        raise ValueError(f"{what}: unsupported file suffix {path.suffix!r} for {str(path)!r}; "
                         f"supported: {', '.join(allowed)}")
    return suffix
