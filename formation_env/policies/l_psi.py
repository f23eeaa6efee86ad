"""l-psi (separation-bearing) formation control of Desai et al., Recker et al. 2020 Eq. 2-5, corrected.

Registered as ``l-psi`` (followers).

Geometry (seed facts 4.1, R6, R7). The follower controls its **offset point**
q_f = p_f + d e(theta_f), d > 0 ahead of its axle centre. Seen from the leader (p_l, theta_l):

    l   = |q_f - p_l|,    psi = wrap(atan2(q_f - p_l) - theta_l)     (leader frame)
    gamma = theta_l + psi - theta_f

Kinematics: l' = v_f cos(gamma) - v_l cos(psi) + d omega_f sin(gamma),
psi' = [v_l sin(psi) - v_f sin(gamma) + d omega_f cos(gamma) - l omega_l] / l.

Exact linearisation (Eq. 2-4 with the computed omega in Eq. 3):

    rho     = [alpha1 (l~ - l) + v_l cos(psi)] / cos(gamma)
    omega_f = (cos(gamma)/d) [alpha2 l wrap(psi~ - psi) - v_l sin(psi) + l omega_l + rho sin(gamma)]
    v_f     = rho - d omega_f tan(gamma)

gives the closed loop l' = alpha1 (l~ - l), psi' = alpha2 (psi~ - psi) for the offset point.

Target (the paper's: from the rigid transform, no target heading, hence no reversal logic): the
desired (l~, psi~) are constant, from the follower's reference offset r = (a, b) in the leader frame.

* ``point="center"`` (default, the paper's Eq. 12/21 as in the authors' code, corrected to the
  leader frame, R6): l, psi are those of the follower's **centre**; l~ = |r|, psi~ = atan2(b, a).
  The law still uses d (Eq. 2-4), so the linearisation is inexact: the centre obeys
  l' = alpha1 (l~ - l) - d omega_f sin(gamma) (and the like for psi), i.e. errors of order
  d omega / alpha in turns. This is the configuration behind the paper's numbers.
* ``point="offset"`` (Desai's exact form): l, psi of the offset point q_f, and the target offset
  point is the rigid transform of r + (d, 0), i.e. the slot moved d along the leader heading (the
  formation's relative yaw is 0). Exact linearisation; the centre then sits on its slot only when
  the follower's heading equals the leader's.

Guards: |cos gamma| >= ``cos_min`` (sign kept), l >= 1e-3 m, output clamped to the robot's
(v_max, omega_max). Gains alpha1, alpha2 [1/s]; d [m]. Presets (:data:`LPSI_GAIN_PRESETS`):
``paper2020`` alpha1 = 2, alpha2 = 7 (MiR200_Formation in April 2020, the paper's era; default),
``mf_head`` alpha1 = 1, alpha2 = 4 (the repository's later HEAD); d = 0.3 m in both.

The leader's (v, omega) enter unfiltered by default (the paper: "the l-psi control is far less
susceptible to noise"; the authors' l-psi branch has no filter). Heading is internal dynamics.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from formation_env.errors import ConfigError
from formation_env.kinematics import wrap_angle
from formation_env.policies.base import BasePolicy
from formation_env.policies.registry import register
from formation_env.policies.target_state import Source, TargetStateGenerator, wrap_scalar
from formation_env.types import SensorPacket

LPSI_GAIN_PRESETS: dict[str, tuple[float, float]] = {"paper2020": (2.0, 7.0), "mf_head": (1.0, 4.0)}
"""(alpha1, alpha2) [1/s] by preset: the paper's era (MiR200_Formation 303ad8e/9ee6530) and HEAD."""

LPSI_POINTS = ("center", "offset")


def offset_point(pose: np.ndarray, d: float) -> np.ndarray:
    """q = p + d e(theta), (..., 2) [m]."""
    pose = np.asarray(pose, dtype=np.float64)
    return pose[..., :2] + d * np.stack([np.cos(pose[..., 2]), np.sin(pose[..., 2])], axis=-1)


def lpsi_command(
    l: np.ndarray,
    psi: np.ndarray,
    l_ref: np.ndarray,
    psi_ref: np.ndarray,
    gamma: np.ndarray,
    v_l: np.ndarray,
    omega_l: np.ndarray,
    alpha1: float = 1.0,
    alpha2: float = 4.0,
    d: float = 0.3,
    cos_min: float = 0.2,
) -> np.ndarray:
    """Desai's l-psi law, vectorised: returns (..., 2) (v_f [m/s], omega_f [rad/s]) before limits.

    Args:
        l, psi: current distance [m] and leader-frame bearing [rad] of the follower's offset point.
        l_ref, psi_ref: targets [m], [rad].
        gamma: theta_l + psi - theta_f [rad].
        v_l, omega_l: leader speed [m/s] and angular rate [rad/s].
        alpha1, alpha2: gains [1/s]; d: offset [m] (> 0).
        cos_min: guard, |cos gamma| is raised to at least this (sign kept).
    """
    l = np.maximum(np.asarray(l, dtype=np.float64), 1e-3)
    cg = np.cos(gamma)
    sign = np.where(cg >= 0.0, 1.0, -1.0)
    cg = sign * np.maximum(np.abs(cg), cos_min)
    sg = np.sin(gamma)
    rho = (alpha1 * (l_ref - l) + v_l * np.cos(psi)) / cg
    omega = (cg / d) * (alpha2 * l * wrap_angle(psi_ref - psi) - v_l * np.sin(psi) + l * omega_l + rho * sg)
    v = rho - d * omega * sg / cg
    return np.stack([v, omega], axis=-1)


class LPsiPolicy(BasePolicy):
    """Follower: Desai l-psi control (Recker Eq. 2-5, corrected), from the leader broadcast.

    Blocks (Fig. 2): leader state (pose and (v, omega) from the broadcast, source I/II, optional
    input filter) -> state transformation to (l, psi) -> l-psi law -> limits. The target (l~, psi~)
    comes from the rigid transform of the reference offset (module docstring).

    Args:
        alpha1: distance gain [1/s]; ``None`` = the preset's.
        alpha2: bearing gain [1/s]; ``None`` = the preset's.
        gains_preset: a key of :data:`LPSI_GAIN_PRESETS` (default ``paper2020``); not together with
            explicit gains.
        d: offset of the controlled point ahead of the axle [m] (default 0.3, > 0).
        point: ``center`` (the paper's, default) or ``offset`` (Desai's exact linearisation).
        source: ``actual`` (case I) or ``reference`` (case II).
        filter_window_s: moving average over the leader's (v, omega) [s] (0 = none, default).
        cos_min: singularity guard on |cos gamma| (default 0.2).

    Without a leader broadcast the follower stops (action 0).
    """

    name = "l-psi"

    def __init__(
        self,
        alpha1: float | None = None,
        alpha2: float | None = None,
        gains_preset: str | None = None,
        d: float = 0.3,
        point: str = "center",
        source: Source = "actual",
        filter_window_s: float = 0.0,
        cos_min: float = 0.2,
    ) -> None:
        if gains_preset is not None and (alpha1 is not None or alpha2 is not None):
            raise ConfigError(
                f"l-psi: give gains_preset ({gains_preset!r}) or alpha1/alpha2 ({alpha1!r}, {alpha2!r}), not both"
            )
        preset = "paper2020" if gains_preset is None else gains_preset
        if preset not in LPSI_GAIN_PRESETS:
            raise ConfigError(f"l-psi gains_preset must be one of {sorted(LPSI_GAIN_PRESETS)}, got {preset!r}")
        a1, a2 = LPSI_GAIN_PRESETS[preset]
        alpha1 = a1 if alpha1 is None else alpha1
        alpha2 = a2 if alpha2 is None else alpha2
        for name, value in (("alpha1", alpha1), ("alpha2", alpha2)):
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value >= 0):
                raise ConfigError(f"l-psi {name} must be a finite number >= 0, got {value!r}")
        if not (isinstance(d, (int, float)) and np.isfinite(d) and d > 0):
            raise ConfigError(f"l-psi d must be a finite number > 0 (exact linearisation needs d != 0), got {d!r}")
        if not (isinstance(cos_min, (int, float)) and 0 < cos_min <= 1):
            raise ConfigError(f"l-psi cos_min must be in (0, 1], got {cos_min!r}")
        if point not in LPSI_POINTS:
            raise ConfigError(f"l-psi point must be one of {LPSI_POINTS}, got {point!r}")
        self.alpha1, self.alpha2, self.d, self.cos_min = float(alpha1), float(alpha2), float(d), float(cos_min)
        self.point = point
        self.target = TargetStateGenerator(source, "closed_form", filter_window_s)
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
        lx, ly, lth = (float(q) for q in ts.leader_pose)
        a, b = float(packet.reference_offset[0]), float(packet.reference_offset[1])
        if self.point == "center":
            qx, qy = x, y
            rx, ry = float(ts.position[0]), float(ts.position[1])
        else:
            qx, qy = x + self.d * math.cos(th), y + self.d * math.sin(th)
            c, s_ = math.cos(lth), math.sin(lth)
            rx, ry = lx + c * (a + self.d) - s_ * b, ly + s_ * (a + self.d) + c * b
        # lpsi_coordinates / lpsi_command, scalar
        l, psi = math.hypot(qx - lx, qy - ly), wrap_scalar(math.atan2(qy - ly, qx - lx) - lth)
        l_ref, psi_ref = math.hypot(rx - lx, ry - ly), wrap_scalar(math.atan2(ry - ly, rx - lx) - lth)
        gamma = wrap_scalar(lth + psi - th)
        v_l, omega_l = float(ts.leader_velocity[0]), float(ts.leader_velocity[1])
        lc = max(l, 1e-3)
        cg = math.cos(gamma)
        cg = math.copysign(max(abs(cg), self.cos_min), 1.0 if cg >= 0.0 else -1.0)
        sg = math.sin(gamma)
        rho = (self.alpha1 * (l_ref - lc) + v_l * math.cos(psi)) / cg
        bearing = self.alpha2 * lc * wrap_scalar(psi_ref - psi)
        w = (cg / self.d) * (bearing - v_l * math.sin(psi) + lc * omega_l + rho * sg)
        v = rho - self.d * w * sg / cg
        v = min(max(v, -packet.v_max), packet.v_max) if math.isfinite(v) else 0.0
        w = min(max(w, -packet.omega_max), packet.omega_max) if math.isfinite(w) else 0.0
        self._status = {
            "mode": "track",
            "l": float(l),
            "psi": float(psi),
            "l_ref": float(l_ref),
            "psi_ref": float(psi_ref),
            "gamma": float(gamma),
            "guarded": bool(abs(math.cos(gamma)) < self.cos_min),
            "target_source": self.target.status()["target_source"],
        }
        return self.command(v, w, packet)

    def status(self) -> dict[str, Any]:
        return dict(self._status)


register(
    "l-psi",
    LPsiPolicy,
    "Recker et al. 2020 / Desai l-psi follower: offset point d, exact linearisation, "
    "|cos gamma| guard, target from the target-state block",
)
