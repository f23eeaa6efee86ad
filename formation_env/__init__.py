"""formation_env — leader-follower formation control of sonar-equipped unicycle robots.

Quick use::

    import formation_env
    env = formation_env.parallel_env(scenario="fujimori2018_large_obstacle", render_mode="rgb_array")
    obs, infos = env.reset(seed=0)

The simulation core (``world``, ``kinematics``, ``geometry``, ``sonar``, ``odometry``,
``formation``, ``metrics``, ``rewards``, ``observations``) imports no RL library; the env shell
uses PettingZoo/Gymnasium; SB3/torch are optional extras (``pip install formation-env[rl]``).

Submodules (:data:`SUBMODULES`: ``formation_env.vector``, ``.wrappers``, ``.formation_v0``,
``.torchrl``, ...) are attributes of the package, imported on first access, so ``import
formation_env`` itself stays light (no torch, no SB3).
"""

from __future__ import annotations

import importlib
from typing import Any

from formation_env.config import ScenarioConfig, list_scenarios, load_scenario
from formation_env.errors import (
    ConfigError,
    DependencyNotInstalled,
    FormationEnvError,
    InvalidActionError,
    ResetNeededError,
    ScenarioError,
    ScenarioFileError,
    UnknownAgentError,
)
from formation_env.robots import list_robot_models
from formation_env.types import FormationChange, LeaderBroadcast, SensorPacket, TrajectoryState

__version__ = "0.1.0"

__all__ = [
    "ConfigError",
    "DependencyNotInstalled",
    "FormationChange",
    "FormationEnvError",
    "InvalidActionError",
    "LeaderBroadcast",
    "ResetNeededError",
    "ScenarioConfig",
    "ScenarioError",
    "ScenarioFileError",
    "SensorPacket",
    "TrajectoryState",
    "UnknownAgentError",
    "env",
    "list_robot_models",
    "list_scenarios",
    "load_scenario",
    "parallel_env",
    "raw_env",
    "register_envs",
    "run_episode",
    "__version__",
]

SUBMODULES: tuple[str, ...] = (
    "bench", "benchmarl", "cli", "config", "episode", "errors", "files", "formation", "formation_v0", "geometry",
    "gym_registration", "kinematics", "metrics", "observations", "odometry", "overrides", "pettingzoo_env", "planning",
    "policies", "progress", "render", "report", "rewards", "robots", "sonar", "torchrl", "trajectories", "types",
    "validation", "vector", "world", "wrappers",
)
"""Submodules reachable as ``formation_env.<name>`` without importing them first (lazily)."""


def __getattr__(name: str) -> Any:
    """Import a submodule of :data:`SUBMODULES` on first attribute access (PEP 562)."""
    if name in SUBMODULES:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *SUBMODULES})


def parallel_env(
    scenario: Any = "fujimori2018_large_obstacle", render_mode: str | None = None, **overrides: Any
) -> Any:
    """The PettingZoo ParallelEnv (:class:`formation_env.pettingzoo_env.FormationParallelEnv`)."""
    from formation_env.pettingzoo_env import FormationParallelEnv

    return FormationParallelEnv(scenario, render_mode=render_mode, **overrides)


def raw_env(scenario: Any = "fujimori2018_large_obstacle", render_mode: str | None = None, **overrides: Any) -> Any:
    """The AEC version without wrappers (PettingZoo's parallel_to_aec conversion, with checked steps)."""
    from formation_env.aec import FormationAECEnv

    return FormationAECEnv(parallel_env(scenario, render_mode=render_mode, **overrides))


def env(scenario: Any = "fujimori2018_large_obstacle", render_mode: str | None = None, **overrides: Any) -> Any:
    """The AEC version with PettingZoo's order-enforcing wrapper (raising after the end)."""
    from formation_env.aec import FormationOrderEnforcingWrapper

    return FormationOrderEnforcingWrapper(raw_env(scenario, render_mode=render_mode, **overrides))


def run_episode(*args: Any, **kwargs: Any) -> Any:
    """Run one scripted episode; see :func:`formation_env.episode.run_episode`."""
    from formation_env.episode import run_episode as _run

    return _run(*args, **kwargs)


def register_envs() -> list[str]:
    """Register formation_env's Gymnasium ids (``formation_env/Follower-v0`` ...); idempotent."""
    from formation_env.gym_registration import register_envs as _register

    return _register()


def _register_gymnasium_ids() -> None:
    """Register the Gymnasium ids on import when Gymnasium is installed (the core works without it)."""
    try:
        import gymnasium  # noqa: F401
    except ImportError:
        return
    register_envs()


_register_gymnasium_ids()
