"""Plain data exchanged between the simulation core and the policies.

All quantities are SI: metres, radians, seconds. Angles are measured counter-clockwise; the
body frame of a robot has x forward and y to the left. World headings are wrapped to [-pi, pi).

A :class:`SensorPacket` is what one robot knows at one step. It is the single source of both the
flat observation vector given to learning agents and the input of the scripted policies. It holds
no ground truth: privileged, clearly labelled ground truth is given separately in
``infos[agent]["true_x" | "true_y" | "true_theta"]`` for logging and plots only.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from dataclasses import fields as fields_of
from typing import Any

import numpy as np

AgentID = str


@dataclass(frozen=True)
class TrajectoryState:
    """The state of a reference trajectory at one instant (world frame).

    Attributes:
        pose: (x, y, heading) [m, m, rad].
        velocity: world-frame velocity (x_dot, y_dot) [m/s].
        acceleration: world-frame acceleration (x_ddot, y_ddot) [m/s^2].
        speed: signed path speed v [m/s].
        omega: heading rate [rad/s].
        accel: tangential acceleration dv/dt [m/s^2].
        alpha: angular acceleration d(omega)/dt [rad/s^2].
    """

    pose: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    speed: float
    omega: float
    accel: float
    alpha: float


@dataclass(frozen=True)
class LeaderBroadcast:
    """What a robot's current leader broadcasts (only where the scenario enables communication).

    Recker et al. assume this communication; Fujimori et al. do not (their followers get ``None``).

    Attributes:
        agent: the leader's agent id.
        pose: the leader's *own estimate* of its pose (x, y, heading) [m, m, rad].
        velocity: the leader's measured (v, omega) [m/s, rad/s].
        command: the leader's last commanded (v, omega) [m/s, rad/s].
        reference: the leader's desired trajectory state now, when the leader tracks one
            (Recker et al.'s target-state case II), else ``None``.
    """

    agent: AgentID
    pose: np.ndarray
    velocity: np.ndarray
    command: np.ndarray
    reference: TrajectoryState | None

    @classmethod
    def trusted(cls, **fields: Any) -> LeaderBroadcast:
        """Build a broadcast from already-validated values without the frozen dataclass ``__init__``
        (one per follower per step); equals ``LeaderBroadcast(**fields)``."""
        return _trusted(cls, _NO_CONSTANTS, fields)


@dataclass(frozen=True)
class SensorPacket:
    """Everything one robot senses or knows at one control step.

    Attributes:
        agent: this robot's agent id (``leader_0``, ``follower_0`` ...).
        time: time since reset [s] at which the packet was taken.
        dt: control period [s].
        model: robot model name (``pioneer1``, ``pioneer2``, ``mir200``).
        sonar_ranges: (S,) latest range of each transducer [m], in [range_min, range_max];
            a transducer that did not fire this step keeps its previous (stale) reading.
            ``range_max`` means "no echo".
        sonar_fired: (S,) bool, True where the transducer fired this step (Fujimori Eq. 3
            averages fired sonars only).
        sonar_angles: (S,) mounting angles in the body frame [rad] (index 0 = leftmost, +90 deg).
        sonar_positions: (S, 2) transducer positions in the body frame [m].
        range_min: minimum reportable range [m].
        range_max: maximum range [m].
        cone_width: full beam width of each transducer [rad].
        pose_estimate: (3,) own pose from the robot's estimator (ground truth, odometry or EKF,
            per the scenario's ``pose_source``) [m, m, rad].
        velocity_estimate: (2,) own measured (v, omega) [m/s, rad/s].
        last_command: (2,) the (v, omega) command executed last step, after limits [m/s, rad/s].
        v_max: this robot's linear speed limit [m/s]; action 1.0 means v_max.
        omega_max: this robot's angular speed limit [rad/s]; action 1.0 means omega_max.
        leader: agent id of this robot's current leader, ``None`` for the formation leader.
        reference_offset: (2,) desired position of this robot in its leader's body frame [m]
            (Recker-style Cartesian offset). Zero for the formation leader.
        reference_distance: desired leader distance d_ref [m] (Fujimori Fig. 1).
        reference_bearing: desired bearing gamma_ref of the leader seen from this robot's
            heading [rad] (Fujimori Fig. 1); offset = -d_ref * (cos, sin)(gamma_ref).
        shape_code: formation shape code (Fujimori Table: 73 Triangle, 71 Line, 0 other).
        goal: (2,) the formation goal in the world frame [m], or ``None``.
        goal_tolerance: distance at which the goal counts as reached [m].
        reference: this robot's own desired trajectory state now (trajectory leaders), or ``None``.
        leader_broadcast: the current leader's broadcast, or ``None`` without communication.
    """

    agent: AgentID
    time: float
    dt: float
    model: str
    sonar_ranges: np.ndarray
    sonar_fired: np.ndarray
    sonar_angles: np.ndarray
    sonar_positions: np.ndarray
    range_min: float
    range_max: float
    cone_width: float
    pose_estimate: np.ndarray
    velocity_estimate: np.ndarray
    last_command: np.ndarray
    v_max: float
    omega_max: float
    leader: AgentID | None
    reference_offset: np.ndarray
    reference_distance: float
    reference_bearing: float
    shape_code: int
    goal: np.ndarray | None
    goal_tolerance: float
    reference: TrajectoryState | None
    leader_broadcast: LeaderBroadcast | None

    @classmethod
    def trusted(cls, constants: dict[str, Any], **fields: Any) -> SensorPacket:
        """Build a packet from already-validated values without the per-field cost of the frozen
        dataclass ``__init__`` (the env builds one packet per robot per step). ``constants`` and
        ``fields`` together must give every field; the result equals ``SensorPacket(**both)``."""
        return _trusted(cls, constants, fields)

    @classmethod
    def deferred(cls, constants: dict[str, Any], source: Callable[[], dict[str, Any]]) -> SensorPacket:
        """A packet whose per-step fields are filled in by ``source()`` on the first access to any
        of them (the env builds one packet per robot per step; most learning loops never read them).

        ``source`` must return the fields that ``constants`` lacks, computed from data that does not
        change afterwards (the env passes an immutable world state), so the packet reads the same
        whenever it is first looked at. Attribute access, ``==``, ``repr``, :func:`dataclasses.asdict`,
        copying and pickling all see the complete packet.
        """
        packet = object.__new__(cls)
        packet.__dict__.update(constants)
        packet.__dict__[_DEFERRED] = source
        return packet

    def __getattr__(self, name: str) -> Any:
        # called only for names missing from __dict__: the per-step fields of a deferred packet
        if name.startswith("__") or _DEFERRED not in self.__dict__:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        self._complete()
        return object.__getattribute__(self, name)

    def _complete(self) -> None:
        """Fill in the per-step fields of a deferred packet (no-op for a complete one)."""
        d = self.__dict__
        source = d.get(_DEFERRED)
        if source is None:
            return
        fields = source()
        del d[_DEFERRED]
        d.update(fields)
        if len(d) != len(_FIELD_NAMES[SensorPacket]):
            missing = sorted(n for n in _FIELD_NAMES[SensorPacket] if n not in d)
            raise TypeError(f"SensorPacket.deferred: missing or unknown fields {missing or sorted(d)}")

    def __getstate__(self) -> dict[str, Any]:
        self._complete()
        return dict(self.__dict__)


_DEFERRED = "_deferred_fields"


def _trusted(cls: type, constants: dict[str, Any], fields: dict[str, Any]) -> Any:
    """An instance of the frozen dataclass ``cls`` with the given field values, built without its
    ``__init__``; raises TypeError unless ``constants`` and ``fields`` give exactly every field."""
    obj = object.__new__(cls)
    obj.__dict__.update(constants)
    obj.__dict__.update(fields)
    names = _FIELD_NAMES[cls]
    if len(obj.__dict__) != len(names):
        missing = sorted(n for n in names if n not in obj.__dict__)
        raise TypeError(f"{cls.__name__}.trusted: missing or unknown fields {missing or sorted(obj.__dict__)}")
    return obj


_NO_CONSTANTS: dict[str, Any] = {}
_FIELD_NAMES = {cls: tuple(f.name for f in fields_of(cls)) for cls in (LeaderBroadcast, SensorPacket)}


@dataclass(frozen=True)
class FormationChange:
    """A request to give ``follower`` a new leader and reference at run time (Form Change).

    Give either ``offset`` (Cartesian, leader frame) or ``distance`` and ``bearing``
    (Fujimori Fig. 1). The nominal pairwise distances used by the metrics follow the change.

    Attributes:
        follower: the agent whose leader/reference changes.
        leader: its new leader's agent id.
        offset: (2,) new desired position in the new leader's frame [m], or ``None``.
        distance: new d_ref [m], or ``None``.
        bearing: new gamma_ref [rad], or ``None``.
        shape_code: new formation shape code reported for this follower (73, 71, ...).
    """

    follower: AgentID
    leader: AgentID
    offset: tuple[float, float] | None = None
    distance: float | None = None
    bearing: float | None = None
    shape_code: int = 0
