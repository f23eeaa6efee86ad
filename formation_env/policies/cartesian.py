"""Cartesian (Kanayama) formation control, Recker et al. 2020 Eq. 6-8 in corrected form.

Registered as ``cartesian`` (followers). The law itself (:func:`kanayama_command`) is shared with
the trajectory-tracking leader (``trajectory-leader``).

Law (Kanayama et al. 1990; seed facts R2-R4, R10). With the target pose (x~, y~, phi~) and the
feed-forward velocity (v~, omega~) from the target-state block, the error is taken in the
**follower's body frame**:

    x_e =  cos(phi) (x~ - x) + sin(phi) (y~ - y)
    y_e = -sin(phi) (x~ - x) + cos(phi) (y~ - y)
    phi_e = wrap(phi~ - phi)                      (wrapped to (-pi, pi])

    v     = v~ cos(phi_e) + k_x x_e
    omega = omega~ + k_y v~ y_e + k_phi sin(phi_e)           (repo variant, default)
    omega = omega~ + v~ (k_y y_e + k_phi sin(phi_e))         (original Kanayama, ``scale_heading_gain``)

Gains k_x [1/s], k_y [1/m^2], k_phi [1/s] (repo variant) or [1/m] (original). Presets
(:data:`CARTESIAN_GAIN_PRESETS`): ``paper2020`` (7, 12, 2), MiR200_Formation from April to June
2020, the paper's era (default); ``mf_head`` (7, 12, 1), the repository's later HEAD.
The command is clamped to the robot's (v_max, omega_max).
The repo variant keeps heading correction at v~ = 0; its lateral loop is s^2 + k_phi s + k_y v~^2.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from formation_env.errors import ConfigError
from formation_env.kinematics import wrap_angle
from formation_env.policies.base import BasePolicy
from formation_env.policies.registry import register
from formation_env.policies.target_state import FILTER_WINDOW_S, FeedForward, Source, TargetStateGenerator
from formation_env.types import SensorPacket

CARTESIAN_GAIN_PRESETS: dict[str, tuple[float, float, float]] = {
    "paper2020": (7.0, 12.0, 2.0),
    "mf_head": (7.0, 12.0, 1.0),
}
"""(k_x, k_y, k_phi) by preset: the paper's era (MiR200_Formation 303ad8e-6e1c0e5) and HEAD."""


def resolve_gains(gains: Any, preset: str | None, name: str) -> tuple[float, ...]:
    """Explicit ``gains`` or the ``preset``'s (default ``paper2020``); both at once is an error."""
    if gains is not None and preset is not None:
        raise ConfigError(f"{name}: give gains_preset ({preset!r}) or gains ({gains!r}), not both")
    if gains is None:
        key = "paper2020" if preset is None else preset
        if key not in CARTESIAN_GAIN_PRESETS:
            raise ConfigError(f"{name} gains_preset must be one of {sorted(CARTESIAN_GAIN_PRESETS)}, got {key!r}")
        gains = CARTESIAN_GAIN_PRESETS[key]
    return check_gains(gains, 3, f"{name} gains (k_x, k_y, k_phi)")


def body_frame_error(pose: np.ndarray, target_pose: np.ndarray) -> np.ndarray:
    """Kanayama's error (x_e, y_e, phi_e): the target pose in the robot's body frame, (..., 3) [m, m, rad]."""
    pose = np.asarray(pose, dtype=np.float64)
    target_pose = np.asarray(target_pose, dtype=np.float64)
    dx = target_pose[..., 0] - pose[..., 0]
    dy = target_pose[..., 1] - pose[..., 1]
    c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])
    return np.stack([c * dx + s * dy, -s * dx + c * dy, wrap_angle(target_pose[..., 2] - pose[..., 2])], axis=-1)


def kanayama_command(
    error: np.ndarray,
    v_ref: np.ndarray,
    omega_ref: np.ndarray,
    gains: Sequence[float] = (7.0, 12.0, 1.0),
    scale_heading_gain: bool = False,
) -> np.ndarray:
    """Kanayama tracking law, vectorised: (..., 3) body-frame error -> (..., 2) (v [m/s], omega [rad/s]).

    Args:
        error: (x_e, y_e, phi_e) from :func:`body_frame_error`.
        v_ref, omega_ref: feed-forward speed [m/s] (signed) and angular rate [rad/s].
        gains: (k_x, k_y, k_phi).
        scale_heading_gain: multiply k_phi sin(phi_e) by v_ref (original Kanayama) instead of the
            repo variant.
    """
    k_x, k_y, k_phi = (float(g) for g in gains)
    x_e, y_e, phi_e = error[..., 0], error[..., 1], error[..., 2]
    v = v_ref * np.cos(phi_e) + k_x * x_e
    heading_term = k_phi * np.sin(phi_e) * (v_ref if scale_heading_gain else 1.0)
    omega = omega_ref + k_y * v_ref * y_e + heading_term
    return np.stack([v, omega], axis=-1)


def check_gains(gains: Any, n: int, name: str) -> tuple[float, ...]:
    """Validate a gain vector: ``n`` finite numbers >= 0."""
    try:
        out = tuple(float(g) for g in gains)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name} must be {n} numbers, got {gains!r}") from exc
    if len(out) != n or not all(np.isfinite(g) and g >= 0 for g in out):
        raise ConfigError(f"{name} must be {n} finite numbers >= 0, got {gains!r}")
    return out


class CartesianPolicy(BasePolicy):
    """Follower: Kanayama Cartesian control on a target from the target-state block (Recker Eq. 6-17).

    Blocks (Fig. 2): target-state generation (:class:`TargetStateGenerator`, source I/II,
    closed-form or numerical feed-forward, input filter) -> control law
    (:func:`kanayama_command`) -> limits. The follower's own pose is ``packet.pose_estimate``
    (ground truth, odometry or EKF, set by the scenario's ``pose_source``).

    Args:
        gains: (k_x [1/s], k_y [1/m^2], k_phi [1/s]); ``None`` = the preset's.
        gains_preset: a key of :data:`CARTESIAN_GAIN_PRESETS` (default ``paper2020``, (7, 12, 2));
            not together with ``gains``.
        source: ``actual`` (case I) or ``reference`` (case II).
        feedforward: ``numerical`` (the paper's, default) or ``closed_form``.
        filter_window_s: input moving-average window [s] (default 0.4 s, the authors' code;
            0 = no filter, case III).
        reverse_enter_deg, reverse_exit_deg: forward/reverse hysteresis of the target-state block [deg].
        v_min: target speed below which the target heading is held [m/s].
        scale_heading_gain: original Kanayama omega law (k_phi multiplied by v~).

    Without a leader broadcast (no communication) the follower stops (action 0).
    """

    name = "cartesian"

    def __init__(
        self,
        gains: Sequence[float] | None = None,
        gains_preset: str | None = None,
        source: Source = "actual",
        feedforward: FeedForward = "numerical",
        filter_window_s: float = FILTER_WINDOW_S,
        v_min: float = 0.02,
        scale_heading_gain: bool = False,
        reverse_enter_deg: float = 150.0,
        reverse_exit_deg: float = 90.0,
    ) -> None:
        self.gains = resolve_gains(gains, gains_preset, "cartesian")
        self.scale_heading_gain = bool(scale_heading_gain)
        self.target = TargetStateGenerator(
            source,
            feedforward,
            filter_window_s,
            v_min,
            reverse_enter_deg=reverse_enter_deg,
            reverse_exit_deg=reverse_exit_deg,
        )
        self._status: dict[str, Any] = {}

    def reset(self, packet: SensorPacket, rng: np.random.Generator) -> None:
        super().reset(packet, rng)
        self.target.reset()
        self._status = {}

    def act(self, packet: SensorPacket) -> np.ndarray:
        ts = self.target.update(packet)
        if ts is None:
            self._status = {"mode": "no_leader", **self.target.status()}
            return self.command(0.0, 0.0, packet)
        x, y, th = (float(q) for q in packet.pose_estimate)
        c, s = math.cos(th), math.sin(th)
        dx, dy = float(ts.position[0]) - x, float(ts.position[1]) - y
        x_e, y_e = c * dx + s * dy, -s * dx + c * dy
        phi_e = (ts.heading - th + math.pi) % (2.0 * math.pi) - math.pi
        k_x, k_y, k_phi = self.gains
        v = ts.speed * math.cos(phi_e) + k_x * x_e  # kanayama_command, scalar
        heading_term = k_phi * math.sin(phi_e) * (ts.speed if self.scale_heading_gain else 1.0)
        w = ts.omega + k_y * ts.speed * y_e + heading_term
        v = min(max(v, -packet.v_max), packet.v_max) if math.isfinite(v) else 0.0
        w = min(max(w, -packet.omega_max), packet.omega_max) if math.isfinite(w) else 0.0
        self._status = {
            "mode": "track",
            "x_e": x_e,
            "y_e": y_e,
            "phi_e": phi_e,
            "v_ff": ts.speed,
            "omega_ff": ts.omega,
            **self.target.status(),
        }
        return self.command(v, w, packet)

    def status(self) -> dict[str, Any]:
        return dict(self._status)


register(
    "cartesian",
    CartesianPolicy,
    "Recker et al. 2020 Cartesian (Kanayama) follower: body-frame errors, feed-forward from the "
    "target-state block (source actual/reference, filtered numerical or closed-form)",
)
