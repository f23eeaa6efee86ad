"""Helpers shared by the RL views: scenario/policy type aliases, learning-agent selection, success."""


from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from formation_env.config import ScenarioConfig
from formation_env.errors import ConfigError
from formation_env.policies import Policy

ScenarioLike = str | Path | Mapping[str, Any] | ScenarioConfig
PolicySpec = str | Policy

# --------------------------------------------------------------------------------------------
# shared helpers
# --------------------------------------------------------------------------------------------
def episode_success(summary: Mapping[str, Any], has_goal: bool) -> bool:
    """Success of one episode: no collision and, where the scenario has a goal, the leader reached it."""
    return int(summary["collisions"]) == 0 and (bool(summary["goal_reached"]) or not has_goal)


def resolve_learning_agents(agents: Sequence[str], learning_agents: str | Sequence[str]) -> list[str]:
    """Agent ids that learn: ``"followers"`` (every follower), ``"all"``, one id, or a list of ids."""
    agents = list(agents)
    if isinstance(learning_agents, str):
        if learning_agents == "followers":
            return agents[1:]
        if learning_agents == "all":
            return agents
        learning_agents = [learning_agents]
    chosen = list(learning_agents)
    unknown = [a for a in chosen if a not in agents]
    if unknown or not chosen or len(set(chosen)) != len(chosen):
        raise ConfigError(
            f"learning_agents must be 'followers', 'all' or distinct agent ids from {agents}, "
            f"got {learning_agents!r}"
        )
    return [a for a in agents if a in chosen]  # robot order

