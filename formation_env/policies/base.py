"""The scripted-policy protocol.

A policy acts from one robot's :class:`~formation_env.types.SensorPacket` and returns a
*normalised* action (v / v_max, omega / omega_max) in [-1, 1]^2, the same action the env's
``step`` takes. Policies never read world state; whatever they know comes from the packet.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from formation_env.errors import FormationEnvError
from formation_env.types import FormationChange, SensorPacket


class NonFiniteCommandError(FormationEnvError, ValueError):
    """A scripted policy produced a NaN or infinite command."""


@runtime_checkable
class Policy(Protocol):
    """What ``run_episode`` and the wrappers need from a scripted controller."""

    name: str

    def reset(self, packet: SensorPacket, rng: np.random.Generator) -> None:
        """Start a new episode from the first packet; ``rng`` is the only allowed randomness."""

    def act(self, packet: SensorPacket) -> np.ndarray:
        """Return the normalised action, shape (2,), float32, inside [-1, 1]."""

    def status(self) -> dict[str, Any]:
        """Per-step diagnostics for logs (mode flags, estimates); JSON-serialisable scalars."""

    def formation_request(self) -> FormationChange | None:
        """A Form Change to apply after this step, or ``None`` (polled once per step)."""


def normalise_command(v: float, omega: float, packet: SensorPacket) -> np.ndarray:
    """Turn a physical command (v [m/s], omega [rad/s]) into a clipped normalised action.

    Raises:
        NonFiniteCommandError: ``v`` or ``omega`` is NaN or infinite (a policy bug: it is reported,
            never masked as a zero or a full-scale command).
    """
    if not (np.isfinite(v) and np.isfinite(omega)):
        raise NonFiniteCommandError(
            f"{packet.agent}: policy command (v={v!r} m/s, omega={omega!r} rad/s) at t={packet.time:.2f} s "
            "is not finite; a policy must return finite commands"
        )
    action = np.array([v / packet.v_max, omega / packet.omega_max], dtype=np.float64)
    return np.clip(action, -1.0, 1.0).astype(np.float32)


class BasePolicy:
    """Convenience base: stores parameters, no-op reset, empty status, no formation requests."""

    name = "base"

    def reset(self, packet: SensorPacket, rng: np.random.Generator) -> None:
        self._rng = rng

    def act(self, packet: SensorPacket) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def status(self) -> dict[str, Any]:
        return {}

    def formation_request(self) -> FormationChange | None:
        return None

    @staticmethod
    def command(v: float, omega: float, packet: SensorPacket) -> np.ndarray:
        """Normalise a physical (v [m/s], omega [rad/s]) command for ``packet``'s robot."""
        return normalise_command(v, omega, packet)
