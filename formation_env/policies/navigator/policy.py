"""Policy classes of the navigator.

Registered as ``navigator``, ``navigator-previous`` and ``navigator-leader``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from formation_env.errors import ConfigError
from formation_env.policies.base import BasePolicy, normalise_command
from formation_env.policies.navigator import fastpath
from formation_env.policies.navigator.config import NavigatorConfig
from formation_env.policies.navigator.leader import LeaderNavigator
from formation_env.policies.navigator.modes import FollowerNavigator
from formation_env.types import FormationChange, SensorPacket


def _action(v: float, omega: float, packet: SensorPacket) -> np.ndarray:
    """:func:`~formation_env.policies.base.normalise_command` in scalar form (the same float32 action): the
    normalised command clipped to [-1, 1]; a non-finite command goes to ``normalise_command``, which refuses it."""
    if fastpath.REFERENCE or not (math.isfinite(v) and math.isfinite(omega)):
        return normalise_command(v, omega, packet)
    a = v / packet.v_max
    b = omega / packet.omega_max
    return np.array([min(max(a, -1.0), 1.0), min(max(b, -1.0), 1.0)], dtype=np.float32)


def _build_config(
    config: NavigatorConfig | dict[str, Any] | None, previous: bool, overrides: dict[str, Any]
) -> NavigatorConfig:
    if config is None:
        config = NavigatorConfig.previous() if previous else NavigatorConfig()
    elif isinstance(config, dict):
        config = NavigatorConfig.previous(**config) if previous else NavigatorConfig(**config)
    elif not isinstance(config, NavigatorConfig):
        raise ConfigError(f"navigator config = {config!r}: expected a NavigatorConfig, a dict or None")
    return config.with_overrides(**overrides) if overrides else config


class NavigatorPolicy(BasePolicy):
    """Fujimori et al. (2018) follower navigator from own sonars and dead reckoning only.

    Args:
        config: a :class:`NavigatorConfig` (or a dict of its fields); ``None`` = defaults.
        previous: True builds the previous algorithm of [12] (Fig. 3) by switching off Keep Command,
            Form Change / N-r, Sonar Prediction and Move Prediction.
        **overrides: individual NavigatorConfig fields.
    """

    name = "navigator"

    def __init__(
        self, config: NavigatorConfig | dict[str, Any] | None = None, previous: bool = False, **overrides: Any
    ) -> None:
        self.config = _build_config(config, previous, overrides)
        self.name = "navigator-previous" if previous else "navigator"
        self.core = FollowerNavigator(self.config)
        self._pose: np.ndarray | None = None
        self._started = False

    def reset(self, packet: SensorPacket, rng: np.random.Generator) -> None:
        super().reset(packet, rng)
        if packet.leader_broadcast is not None:
            # The method uses no communication; ignore it rather than fail, but never read it.
            pass
        self.core.reset(packet)
        self._pose = np.asarray(packet.pose_estimate, dtype=np.float64)
        self._started = True

    def set_team(self, agents: tuple[str, ...] | list[str]) -> None:
        """The agents of the episode (design knowledge, like the formation table): Form Change only
        picks a new leader among them. Without it every robot of the design is a candidate."""
        self.core.team = frozenset(agents)

    def act(self, packet: SensorPacket) -> np.ndarray:
        if not self._started:
            raise ConfigError(f"{self.name}: act() before reset()")
        v, omega = self.core.step(packet)
        self._pose = np.asarray(packet.pose_estimate, dtype=np.float64)
        return _action(v, omega, packet)

    def status(self) -> dict[str, Any]:
        if not self._started:
            return {}
        return self.core.status(self._pose)

    def formation_request(self) -> FormationChange | None:
        return self.core.pop_request() if self._started else None

    @property
    def events(self) -> list[tuple[float, str]]:
        """(time [s], text) of Form Change, N-r start and reconstruction done."""
        return list(self.core.events)


class NavigatorLeaderPolicy(BasePolicy):
    """Goal seeking with reactive avoidance and final deceleration for the formation leader."""

    name = "navigator-leader"

    def __init__(self, config: NavigatorConfig | dict[str, Any] | None = None, **overrides: Any) -> None:
        self.config = _build_config(config, False, overrides)
        self.core = LeaderNavigator(self.config)
        self._started = False

    def reset(self, packet: SensorPacket, rng: np.random.Generator) -> None:
        super().reset(packet, rng)
        self.core.reset(packet)
        self._started = True

    def set_team(self, agents: tuple[str, ...] | list[str]) -> None:
        """The agents of the episode (design knowledge): the formation pass clears their slots only."""
        self.core.team = frozenset(agents)
        self.core.extent = None

    def act(self, packet: SensorPacket) -> np.ndarray:
        if not self._started:
            raise ConfigError(f"{self.name}: act() before reset()")
        v, omega = self.core.step(packet)
        return _action(v, omega, packet)

    def status(self) -> dict[str, Any]:
        return self.core.status() if self._started else {}


def make_previous(
    config: NavigatorConfig | dict[str, Any] | None = None, **overrides: Any
) -> NavigatorPolicy:
    """Factory of ``navigator-previous``: the previous algorithm of [12] (Fig. 3)."""
    return NavigatorPolicy(config, previous=True, **overrides)
