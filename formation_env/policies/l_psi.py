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

gives the closed loop l' = alpha1 (l~ - l), psi' = alpha2 (psi~ - psi). The target (l~, psi~) is
the target offset point q~ = p~ + d e(phi~) from the target-state block (rigid transform of the
reference offset, heading of the target velocity), so that in steady motion the follower's
*centre* sits at its reference offset. Guards: |cos gamma| >= ``cos_min`` (sign kept), l >= 1e-3 m,
output clamped to the robot's (v_max, omega_max). Gains alpha1, alpha2 [1/s]; d [m]. Defaults
alpha1 = 1, alpha2 = 4, d = 0.3 m (MiR200_Formation HEAD).

Heading is internal dynamics (bounded for v_l > 0 and moderate omega_l).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from formation_env.errors import ConfigError
from formation_env.kinematics import wrap_angle
from formation_env.policies.base import BasePolicy
from formation_env.policies.registry import register
from formation_env.policies.target_state import Source, TargetStateGenerator, lpsi_coordinates
from formation_env.types import SensorPacket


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

    Blocks (Fig. 2): target-state generation (:class:`TargetStateGenerator`: source I/II; its
    heading and filtered leader velocity are used) -> state transformation to (l, psi) of the
    offset point -> l-psi law -> limits. No input filter by default (paper: "the l-psi control is
    far less susceptible to noise").

    Args:
        alpha1: distance gain [1/s] (default 1).
        alpha2: bearing gain [1/s] (default 4).
        d: offset of the controlled point ahead of the axle [m] (default 0.3, > 0).
        source: ``actual`` (case I) or ``reference`` (case II).
        filter_window: moving average over the leader's (v, omega) (1 = none).
        cos_min: singularity guard on |cos gamma| (default 0.2).

    Without a leader broadcast the follower stops (action 0).
    """

    name = "l-psi"

    def __init__(
        self,
        alpha1: float = 1.0,
        alpha2: float = 4.0,
        d: float = 0.3,
        source: Source = "actual",
        filter_window: int = 1,
        cos_min: float = 0.2,
    ) -> None:
        for name, value, low in (("alpha1", alpha1, 0.0), ("alpha2", alpha2, 0.0)):
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value >= low):
                raise ConfigError(f"l-psi {name} must be a finite number >= 0, got {value!r}")
        if not (isinstance(d, (int, float)) and np.isfinite(d) and d > 0):
            raise ConfigError(f"l-psi d must be a finite number > 0 (exact linearisation needs d != 0), got {d!r}")
        if not (isinstance(cos_min, (int, float)) and 0 < cos_min <= 1):
            raise ConfigError(f"l-psi cos_min must be in (0, 1], got {cos_min!r}")
        self.alpha1, self.alpha2, self.d, self.cos_min = float(alpha1), float(alpha2), float(d), float(cos_min)
        self.target = TargetStateGenerator(source, "closed_form", filter_window)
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
        pose = np.asarray(packet.pose_estimate, dtype=np.float64)
        leader = ts.leader_pose
        q = offset_point(pose, self.d)
        q_ref = ts.position + self.d * np.array([np.cos(ts.heading), np.sin(ts.heading)])
        l, psi = lpsi_coordinates(leader, q)
        l_ref, psi_ref = lpsi_coordinates(leader, q_ref)
        gamma = wrap_angle(leader[2] + psi - pose[2])
        v_l, omega_l = float(ts.leader_velocity[0]), float(ts.leader_velocity[1])
        cmd = lpsi_command(l, psi, l_ref, psi_ref, gamma, v_l, omega_l, self.alpha1, self.alpha2, self.d, self.cos_min)
        v = float(np.clip(np.nan_to_num(cmd[0]), -packet.v_max, packet.v_max))
        w = float(np.clip(np.nan_to_num(cmd[1]), -packet.omega_max, packet.omega_max))
        self._status = {
            "mode": "track",
            "l": float(l),
            "psi": float(psi),
            "l_ref": float(l_ref),
            "psi_ref": float(psi_ref),
            "gamma": float(gamma),
            "guarded": bool(abs(np.cos(gamma)) < self.cos_min),
            **self.target.status(),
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
