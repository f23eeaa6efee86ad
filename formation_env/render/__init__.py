"""Headless rendering of formation_env worlds: frames, animations and static plots.

* :mod:`~formation_env.render.view` — :class:`RenderView`, the renderer's input (plain arrays, SI units);
* :mod:`~formation_env.render.frame` — :class:`Renderer`, the frame renderer (matplotlib Agg, no pyplot);
* :mod:`~formation_env.render.window` — :class:`HumanWindow` for ``render_mode="human"``;
* :mod:`~formation_env.render.animation` — :func:`write_animation` (GIF / MP4);
* :mod:`~formation_env.render.plots` — :func:`plot_trajectories` (static figure of whole runs);
* :mod:`~formation_env.render.style` — colours shared by all of them.

Every public name is importable from ``formation_env.render`` as before the split.
matplotlib and imageio are imported lazily, so ``import formation_env.render`` is cheap.
"""

from __future__ import annotations

import importlib  # noqa: F401 - kept: tests patch formation_env.render.importlib.util

from formation_env.render.animation import write_animation
from formation_env.render.frame import Renderer
from formation_env.render.plots import EVENT_MARKERS, GOAL_MARKER, event_marker, plot_trajectories
from formation_env.render.style import (
    _GOAL_COLOR,
    _OBSTACLE_FACE,
    _OUTSIDE_FACE,
    FOLLOWER_COLORS,
    LEADER_COLOR,
    agent_colors,
)
from formation_env.render.view import RenderView
from formation_env.render.window import HumanWindow

__all__ = [
    "LEADER_COLOR",
    "FOLLOWER_COLORS",
    "RenderView",
    "Renderer",
    "HumanWindow",
    "agent_colors",
    "write_animation",
    "plot_trajectories",
    "event_marker",
    "EVENT_MARKERS",
    "GOAL_MARKER",
    "_GOAL_COLOR",
    "_OBSTACLE_FACE",
    "_OUTSIDE_FACE",
]
