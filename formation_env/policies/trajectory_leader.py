"""Trajectory-tracking formation leader (Recker et al. 2020: the master tracks a planned trajectory).

Registered as ``trajectory-leader``. The leader's desired state is ``packet.reference`` (a
:class:`~formation_env.types.TrajectoryState` from the scenario's ``task.trajectory``); the leader
tracks it with the same Kanayama law as the Cartesian followers
(:func:`formation_env.policies.cartesian.kanayama_command`), using its own pose estimate
``packet.pose_estimate``. Feed-forward: the reference's signed speed and angular rate.
Without a reference it stops.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from formation_env.policies.base import BasePolicy
from formation_env.policies.cartesian import body_frame_error, kanayama_command, resolve_gains
from formation_env.policies.registry import register
from formation_env.types import SensorPacket


class TrajectoryLeaderPolicy(BasePolicy):
    """Kanayama tracking of the leader's own reference trajectory.

    Args:
        gains: (k_x [1/s], k_y [1/m^2], k_phi [1/s]); ``None`` = the preset's, as the followers.
        gains_preset: a key of ``CARTESIAN_GAIN_PRESETS`` (default ``paper2020``, (7, 12, 2)).
        scale_heading_gain: original Kanayama omega law (k_phi multiplied by v_ref).
    """

    name = "trajectory-leader"

    def __init__(
        self, gains: Sequence[float] | None = None, gains_preset: str | None = None, scale_heading_gain: bool = False
    ) -> None:
        self.gains = resolve_gains(gains, gains_preset, "trajectory-leader")
        self.scale_heading_gain = bool(scale_heading_gain)
        self._status: dict[str, Any] = {}

    def reset(self, packet: SensorPacket, rng: np.random.Generator) -> None:
        super().reset(packet, rng)
        self._status = {}

    def act(self, packet: SensorPacket) -> np.ndarray:
        ref = packet.reference
        if ref is None:
            self._status = {"mode": "no_reference"}
            return self.command(0.0, 0.0, packet)
        err = body_frame_error(np.asarray(packet.pose_estimate, dtype=np.float64), np.asarray(ref.pose))
        cmd = kanayama_command(err, float(ref.speed), float(ref.omega), self.gains, self.scale_heading_gain)
        v = float(np.clip(np.nan_to_num(cmd[0]), -packet.v_max, packet.v_max))
        w = float(np.clip(np.nan_to_num(cmd[1]), -packet.omega_max, packet.omega_max))
        self._status = {"mode": "track", "x_e": float(err[0]), "y_e": float(err[1]), "phi_e": float(err[2])}
        return self.command(v, w, packet)

    def status(self) -> dict[str, Any]:
        return dict(self._status)


register(
    "trajectory-leader",
    TrajectoryLeaderPolicy,
    "Leader tracking its reference trajectory (packet.reference) with the Kanayama law",
)
