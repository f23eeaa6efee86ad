"""Colours and drawing constants shared by the frame renderer and the static plots."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

# ----------------------------------------------------------------------------------------------
# Style
# ----------------------------------------------------------------------------------------------

LEADER_COLOR = "#d62728"
"""Colour of the formation leader (red)."""

FOLLOWER_COLORS: tuple[str, ...] = (
    "#1f77b4",
    "#2ca02c",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#17becf",
    "#bcbd22",
    "#7f7f7f",
)
"""Colours of the followers, cycled in agent order (no red, no amber: those mean leader / sonar)."""

_SONAR_RGB = (1.0, 0.69, 0.0)  # amber
_MISS_RGB = (0.55, 0.55, 0.55)  # readings at range_max (no echo)
_OBSTACLE_FACE = "#6e6e6e"
_OBSTACLE_EDGE = "#3a3a3a"
_ARENA_FACE = "#ffffff"
_OUTSIDE_FACE = "#e6e6e6"
_GOAL_COLOR = "#2ca02c"
_WALL_COLOR = "#222222"

_LABEL_FONTSIZE = 7.5
_CIRCLE_VERTICES = 48
_ARC_VERTICES = 9

_NON_INTERACTIVE_BACKENDS = frozenset(
    {"agg", "cairo", "pdf", "pgf", "ps", "svg", "template", "module://matplotlib_inline.backend_inline"}
)


def agent_colors(agents: Sequence[str], leader_of: np.ndarray | None = None) -> list[str]:
    """Colour of each agent: :data:`LEADER_COLOR` for the formation leader, else a follower colour.

    Args:
        agents: agent names, e.g. ``("leader_0", "follower_0", ...)``.
        leader_of: (N,) index of each robot's leader, -1 for the formation leader. When given, a
            robot is drawn as leader iff its entry is -1; otherwise iff its name starts with
            ``"leader"``.

    Returns:
        N hex colour strings. Followers take :data:`FOLLOWER_COLORS` in order, cycling.
    """
    colors: list[str] = []
    k = 0
    for i, name in enumerate(agents):
        is_leader = bool(leader_of[i] < 0) if leader_of is not None else str(name).startswith("leader")
        if is_leader:
            colors.append(LEADER_COLOR)
        else:
            colors.append(FOLLOWER_COLORS[k % len(FOLLOWER_COLORS)])
            k += 1
    return colors


def _rgba(colors: Sequence[str]) -> np.ndarray:
    """(n, 4) float RGBA array of hex colours."""
    from matplotlib.colors import to_rgba_array

    if len(colors) == 0:
        return np.zeros((0, 4))
    return to_rgba_array(list(colors))

