"""Target-state generation for leader-follower control (Recker et al. 2020, Sec. 3.1-3.2, Fig. 2).

A follower with reference offset r = (a, b) (its desired position in its leader's body frame, x
forward, y left, [m]) gets its target state from a leader state (p_l, phi_l, v_l, omega_l):

* Rigid transform with the locking matrix (Eq. 9-10, corrected): the target position is
  p~ = p_l + R(phi_l) r; the locking matrix S = diag(1, 1, 0) discards the leader's heading and the
  constraint vector puts in the heading of the **target velocity** (seed fact R5), not of the
  follower's own velocity, using atan2 and continuity.
* Target velocity (Eq. 14): p~' = v_l e(phi_l) + omega_l J R(phi_l) r, i.e. (v_l - omega_l b, omega_l a)
  in the leader frame, J = [[0, -1], [1, 0]].
* Feed-forward (Eq. 15, corrected R1): v~ = |p~'|, omega~ = (x~' y~'' - y~' x~'') / (x~'^2 + y~'^2).
  ``numerical`` (default, the paper's route): the curvature formula on the moving-average-filtered
  target velocity and its backward difference (MiR200_Formation at the paper's time).
  ``closed_form`` evaluates omega~ = omega_l + (u w' - w u') / v~^2 with u = v_l - omega_l b,
  w = omega_l a, u' = a_l - alpha_l b, w' = alpha_l a (a_l, alpha_l: leader tangential and angular
  acceleration; exact for a reference, the backward difference of the filtered (v_l, omega_l) for a
  measured leader).
* Filter window in **seconds** (``filter_window_s``, default :data:`FILTER_WINDOW_S` = 0.4 s): the
  authors' code averages the last N = 20 leader-odometry messages, and the leader pose the Recker
  followers read (``base_pose_ground_truth``, gazebo p3d plugin) is published at 50 Hz: 20 / 50 Hz =
  0.4 s (seed_facts.md Sec. 1.2, 1.6). The block turns it into N = max(1, round(window / dt))
  samples of the control step it sees; 0 disables the filter (the paper's case III).
* Direction (forward or reverse), decided **every step from the current geometry** with hysteresis:
  alpha = |angle between p~' and the leader's direction of travel| (its heading, turned by pi while
  the leader reverses). A forward follower switches to reverse when alpha > ``reverse_enter_deg``
  (default 150 deg: only a slot that moves almost against its leader, i.e. one near or beyond the
  leader's instantaneous centre of rotation), a reversing one back to forward when
  alpha < ``reverse_exit_deg`` (default 90 deg). Reverse gives heading atan2(p~') + pi and a
  negative signed speed v~. The decision never depends on the previous target heading alone, so a
  follower that reversed once (e.g. while its leader turned in place) drives forward again as soon
  as its slot moves forward. ``reverse_enter_deg = 180`` disables reversing (the authors' code
  always heads along p~'; seed_facts.md Sec. 1.2 step 5). When |p~'| < ``v_min`` the heading and
  direction are held and omega~ = 0 (follower at the leader's instantaneous centre of rotation).

Sources (Recker et al. Fig. 7): ``actual`` (case I) uses the leader's broadcast estimated pose and
measured velocity; ``reference`` (case II) uses the leader's desired trajectory state known in
advance (``packet.leader_broadcast.reference``). If a reference is asked for but missing, the
block falls back to the actual pose and says so in :meth:`TargetStateGenerator.status`.

All functions are vectorised over leading dimensions. Units: m, rad, s.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from formation_env.errors import ConfigError
from formation_env.kinematics import wrap_angle
from formation_env.types import SensorPacket

Source = Literal["actual", "reference"]


def wrap_scalar(angle: float) -> float:
    """Scalar angle wrapped to [-pi, pi) like :func:`formation_env.kinematics.wrap_angle` [rad]."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi
FeedForward = Literal["closed_form", "numerical"]

FILTER_WINDOW_S = 0.4
"""Default moving-average window [s]: N = 20 leader messages at 50 Hz in MiR200_Formation."""


# --------------------------------------------------------------------------------------------
# pure, vectorised pieces
# --------------------------------------------------------------------------------------------
def rotate(vec: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotate (..., 2) vectors by ``angle`` [rad] (counter-clockwise)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([c * vec[..., 0] - s * vec[..., 1], s * vec[..., 0] + c * vec[..., 1]], axis=-1)


def rigid_target_position(leader_pose: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """Eq. 9 with S = diag(1, 1, 0): p~ = p_l + R(phi_l) r, (..., 2) [m]."""
    leader_pose = np.asarray(leader_pose, dtype=np.float64)
    return leader_pose[..., :2] + rotate(np.asarray(offset, dtype=np.float64), leader_pose[..., 2])


def target_velocity(leader_heading: np.ndarray, v: np.ndarray, omega: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """Eq. 14: world-frame velocity of the point rigidly attached at ``offset``, (..., 2) [m/s]."""
    offset = np.asarray(offset, dtype=np.float64)
    local = np.stack([v - omega * offset[..., 1], omega * offset[..., 0]], axis=-1)
    return rotate(local, leader_heading)


def closed_form_feedforward(
    v: np.ndarray, omega: np.ndarray, accel: np.ndarray, alpha: np.ndarray, offset: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closed-form speed, relative heading and angular rate of the attached point.

    Args:
        v, omega: leader speed [m/s] and angular rate [rad/s].
        accel, alpha: leader tangential [m/s^2] and angular [rad/s^2] acceleration.
        offset: (..., 2) point in the leader frame (a forward, b left) [m].

    Returns:
        (speed |p~'| [m/s], delta = heading of p~' relative to phi_l [rad],
        omega~ = omega_l + d(delta)/dt [rad/s]); omega~ is finite (it uses max(|p~'|^2, 1e-12)).
    """
    offset = np.asarray(offset, dtype=np.float64)
    a, b = offset[..., 0], offset[..., 1]
    u = v - omega * b
    w = omega * a
    du = accel - alpha * b
    dw = alpha * a
    speed2 = u * u + w * w
    speed = np.sqrt(speed2)
    delta = np.arctan2(w, u)
    omega_t = omega + (u * dw - w * du) / np.maximum(speed2, 1e-12)
    return speed, delta, omega_t


def curvature_rate(velocity: np.ndarray, acceleration: np.ndarray) -> np.ndarray:
    """Corrected Eq. 15: (x' y'' - y' x'') / (x'^2 + y'^2) [rad/s], finite for zero velocity."""
    cross = velocity[..., 0] * acceleration[..., 1] - velocity[..., 1] * acceleration[..., 0]
    return cross / np.maximum(np.sum(velocity * velocity, axis=-1), 1e-12)


def continuous_heading(
    velocity: np.ndarray, previous_heading: np.ndarray, v_min: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Heading of a velocity with reversal handling.

    Chooses between atan2(velocity) and its opposite the one closer to ``previous_heading``.

    Returns:
        (heading [rad], signed speed [m/s], held: bool where |velocity| < v_min and the previous
        heading was kept; the signed speed there is the projection on the held heading).
    """
    velocity = np.asarray(velocity, dtype=np.float64)
    speed = np.linalg.norm(velocity, axis=-1)
    raw = np.arctan2(velocity[..., 1], velocity[..., 0])
    flip = np.abs(wrap_angle(raw - previous_heading)) > 0.5 * np.pi
    heading = wrap_angle(np.where(flip, raw + np.pi, raw))
    signed = np.where(flip, -speed, speed)
    held = speed < v_min
    heading = np.where(held, previous_heading, heading)
    proj = velocity[..., 0] * np.cos(previous_heading) + velocity[..., 1] * np.sin(previous_heading)
    signed = np.where(held, proj, signed)
    return heading, signed, held


def travel_direction(
    velocity: np.ndarray,
    travel_heading: np.ndarray,
    reversing: np.ndarray,
    enter: float,
    exit_: float,
) -> np.ndarray:
    """Forward/reverse decision with hysteresis from the current geometry (vectorised).

    Args:
        velocity: (..., 2) target velocity p~' [m/s].
        travel_heading: leader's direction of travel [rad] (heading, + pi while it reverses).
        reversing: bool, the follower's current mode (True = reverse).
        enter: switch forward -> reverse when the angle exceeds this [rad].
        exit_: switch reverse -> forward when the angle falls below this [rad] (<= ``enter``).

    Returns:
        bool array, the new mode (True = reverse).
    """
    velocity = np.asarray(velocity, dtype=np.float64)
    raw = np.arctan2(velocity[..., 1], velocity[..., 0])
    angle = np.abs(wrap_angle(raw - travel_heading))
    return np.where(reversing, angle >= exit_, angle > enter)


def lpsi_coordinates(leader_pose: np.ndarray, point: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Desai's (l, psi) of a world point seen from the leader: distance [m], bearing in the leader frame [rad].

    This is the corrected Eq. 12/21 (seed fact R6): psi = atan2(q - p_l) - phi_l, wrapped.
    """
    leader_pose = np.asarray(leader_pose, dtype=np.float64)
    rel = np.asarray(point, dtype=np.float64) - leader_pose[..., :2]
    dist = np.linalg.norm(rel, axis=-1)
    psi = wrap_angle(np.arctan2(rel[..., 1], rel[..., 0]) - leader_pose[..., 2])
    return dist, psi


# --------------------------------------------------------------------------------------------
# the block
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TargetState:
    """Output of the target-state block (world frame).

    Attributes:
        position: (2,) target position p~ [m].
        heading: target heading phi~ [rad].
        speed: signed feed-forward speed v~ [m/s] (negative: drive backwards).
        omega: feed-forward angular rate omega~ [rad/s].
        leader_pose: (3,) the leader pose the target was built from (estimate or reference).
        leader_velocity: (2,) the leader (v, omega) used (after the input filter) [m/s, rad/s].
        source: ``actual`` or ``reference`` (what was actually used).
        held: True when the heading was held (|p~'| < v_min).
    """

    position: np.ndarray
    heading: float
    speed: float
    omega: float
    leader_pose: np.ndarray
    leader_velocity: np.ndarray
    source: str
    held: bool


class TargetStateGenerator:
    """Recker et al.'s target-state block g/h (Eq. 9-17) with an input moving-average filter.

    Args:
        source: ``actual`` (case I: leader's estimated pose and measured velocity) or
            ``reference`` (case II: leader's desired trajectory state).
        feedforward: ``numerical`` (curvature of the filtered target velocity with a
            backward-difference acceleration, the paper's route; default) or ``closed_form``.
        filter_window_s: moving-average window over the leader's velocity input [s] (``numerical``:
            over the target-velocity vectors; ``closed_form``: over (v_l, omega_l)); 0 = no filter
            (the paper's case III). Default :data:`FILTER_WINDOW_S` (0.4 s, the authors' code).
        v_min: below this target speed [m/s] the heading is held and omega~ = 0.
        filter_reference: also filter a reference (case II). Default False: the filter is an input
            filter for *measured* leader data; a trajectory known in advance is exact and comes
            with exact derivatives, which is the advantage of case II.
        reverse_enter_deg, reverse_exit_deg: hysteresis of the forward/reverse decision [deg]
            (module docstring); 0 < exit <= enter <= 180.

    Raises:
        ConfigError: a bad parameter, named with its value and rule.
    """

    def __init__(
        self,
        source: Source = "actual",
        feedforward: FeedForward = "numerical",
        filter_window_s: float = FILTER_WINDOW_S,
        v_min: float = 0.02,
        filter_reference: bool = False,
        reverse_enter_deg: float = 150.0,
        reverse_exit_deg: float = 90.0,
    ) -> None:
        if source not in ("actual", "reference"):
            raise ConfigError(f"target source must be 'actual' or 'reference', got {source!r}")
        if feedforward not in ("closed_form", "numerical"):
            raise ConfigError(f"feedforward must be 'closed_form' or 'numerical', got {feedforward!r}")
        if (
            isinstance(filter_window_s, (bool, np.bool_))
            or not isinstance(filter_window_s, (int, float, np.integer, np.floating))
            or not (np.isfinite(filter_window_s) and filter_window_s >= 0)
        ):
            raise ConfigError(f"filter_window_s must be a finite number of seconds >= 0, got {filter_window_s!r}")
        if not (isinstance(v_min, (int, float)) and np.isfinite(v_min) and v_min >= 0):
            raise ConfigError(f"v_min must be a finite number >= 0, got {v_min!r}")
        for name, value in (("reverse_enter_deg", reverse_enter_deg), ("reverse_exit_deg", reverse_exit_deg)):
            if not (isinstance(value, (int, float)) and np.isfinite(value) and 0 < value <= 180):
                raise ConfigError(f"{name} must be a number in (0, 180] deg, got {value!r}")
        if reverse_exit_deg > reverse_enter_deg:
            raise ConfigError(
                f"reverse_exit_deg ({reverse_exit_deg!r}) must be <= reverse_enter_deg ({reverse_enter_deg!r})"
            )
        self.source = source
        self.feedforward = feedforward
        self.filter_window_s = float(filter_window_s)
        self.v_min = float(v_min)
        self.filter_reference = bool(filter_reference)
        self.reverse_enter = float(np.deg2rad(reverse_enter_deg))
        self.reverse_exit = float(np.deg2rad(reverse_exit_deg))
        self.reset()

    def window_samples(self, dt: float) -> int:
        """Moving-average length N [samples] for control step ``dt`` [s]: max(1, round(window / dt))."""
        return max(1, int(round(self.filter_window_s / dt))) if dt > 0 else 1

    def reset(self) -> None:
        """Forget the filter history, the previous heading and the direction mode."""
        self._buffer: deque[np.ndarray] | None = None
        self._prev_filtered: np.ndarray | None = None
        self._prev_time: float | None = None
        self._heading: float | None = None
        self._reversing = False
        self._used_source = "none"

    def _leader_state(self, packet: SensorPacket) -> tuple[np.ndarray, float, float, float, float, str] | None:
        lb = packet.leader_broadcast
        if lb is None:
            return None
        if self.source == "reference" and lb.reference is not None:
            ref = lb.reference
            return (
                np.asarray(ref.pose, dtype=np.float64),
                float(ref.speed),
                float(ref.omega),
                float(ref.accel),
                float(ref.alpha),
                "reference",
            )
        vel = np.asarray(lb.velocity, dtype=np.float64)
        return np.asarray(lb.pose, dtype=np.float64), float(vel[0]), float(vel[1]), 0.0, 0.0, "actual"

    def update(self, packet: SensorPacket) -> TargetState | None:
        """Advance one control step and return the target state, or ``None`` without a leader broadcast.

        Scalar arithmetic (``math``) of the vectorised functions above; one follower per call.
        """
        state = self._leader_state(packet)
        if state is None:
            self._used_source = "none"
            return None
        pose, v, omega, accel, alpha, used = state
        self._used_source = used
        filtering = used == "actual" or self.filter_reference
        a, b = float(packet.reference_offset[0]), float(packet.reference_offset[1])
        if not np.all(np.isfinite(pose)) or not all(math.isfinite(x) for x in (v, omega, accel, alpha)):
            pose = np.nan_to_num(pose)
            v, omega, accel, alpha = (float(np.nan_to_num(x)) for x in (v, omega, accel, alpha))
        th = float(pose[2])
        c, s = math.cos(th), math.sin(th)
        position = np.array([pose[0] + c * a - s * b, pose[1] + s * a + c * b])
        prev_heading = self._heading if self._heading is not None else th
        dt = float(packet.dt) if packet.dt > 0 else 1.0
        if self._buffer is None:
            self._buffer = deque(maxlen=self.window_samples(dt))
        if self._prev_time is not None and packet.time > self._prev_time:
            dt = float(packet.time - self._prev_time)
        self._prev_time = float(packet.time)
        buf = self._buffer

        if self.feedforward == "closed_form":
            buf.append((v, omega))
            if filtering:
                v_f = sum(x[0] for x in buf) / len(buf)
                omega_f = sum(x[1] for x in buf) / len(buf)
            else:
                v_f, omega_f = v, omega
            if used == "actual":
                # a measured leader reports no accelerations: backward difference of the filtered input
                if self._prev_filtered is not None:
                    accel = (v_f - self._prev_filtered[0]) / dt
                    alpha = (omega_f - self._prev_filtered[1]) / dt
                self._prev_filtered = (v_f, omega_f)
            u, w = v_f - omega_f * b, omega_f * a
            du, dw = accel - alpha * b, alpha * a
            speed2 = u * u + w * w
            omega_t = omega_f + (u * dw - w * du) / max(speed2, 1e-12)
            vx, vy = c * u - s * w, s * u + c * w
            leader_velocity = np.array([v_f, omega_f])
        else:
            u, w = v - omega * b, omega * a
            buf.append((c * u - s * w, s * u + c * w))
            if filtering:
                vx = sum(x[0] for x in buf) / len(buf)
                vy = sum(x[1] for x in buf) / len(buf)
            else:
                vx, vy = buf[-1]
            if self._prev_filtered is None:
                ax = ay = 0.0
            else:
                ax, ay = (vx - self._prev_filtered[0]) / dt, (vy - self._prev_filtered[1]) / dt
            self._prev_filtered = (vx, vy)
            omega_t = (vx * ay - vy * ax) / max(vx * vx + vy * vy, 1e-12)
            leader_velocity = np.array([v, omega])
        speed = math.hypot(vx, vy)
        held = speed < self.v_min
        if not held:
            travel = th + (math.pi if leader_velocity[0] < -self.v_min else 0.0)
            raw = math.atan2(vy, vx)
            angle = abs(wrap_scalar(raw - travel))
            self._reversing = angle >= self.reverse_exit if self._reversing else angle > self.reverse_enter
            heading = wrap_scalar(raw + math.pi) if self._reversing else raw
            signed = -speed if self._reversing else speed
        else:
            heading = float(prev_heading)
            signed = vx * math.cos(heading) + vy * math.sin(heading)
        omega_t = 0.0 if held else float(omega_t)
        self._heading = heading
        return TargetState(
            position=position,
            heading=heading,
            speed=float(signed),
            omega=omega_t,
            leader_pose=pose,
            leader_velocity=leader_velocity,
            source=used,
            held=bool(held),
        )

    def status(self) -> dict[str, Any]:
        """Diagnostics: the source actually used (``actual``, ``reference`` or ``none``), the direction mode."""
        return {"target_source": self._used_source, "reversing": self._reversing}
