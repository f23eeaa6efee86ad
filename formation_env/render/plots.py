"""Static figures of whole trajectories (the paper-style plots)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from formation_env.errors import ConfigError
from formation_env.files import atomic_path
from formation_env.render.frame import _ellipse_vertices, _obstacle_polygons
from formation_env.render.style import _GOAL_COLOR, _OBSTACLE_EDGE, _OBSTACLE_FACE, _WALL_COLOR, agent_colors
from formation_env.render.view import RenderView, checked_suffix

_PLOT_SUFFIXES = (".png", ".pdf", ".svg")

GOAL_MARKER = "*"
"""The goal's glyph in :func:`plot_trajectories` (event markers should use others)."""

EVENT_MARKERS: tuple[str, ...] = ("D", "^", "v", "P", "h", "<", ">", "p")
"""Glyphs for successive events (Form Changes ...) in trajectory plots: none is the goal's star."""


def event_marker(text: str, index: int) -> str:
    """The glyph of the ``index``-th event of an episode: ``"X"`` for a collision, else
    :data:`EVENT_MARKERS` in turn (so two Form Changes, and a Form Change and the goal, differ)."""
    if text.startswith("collision"):
        return "X"
    return EVENT_MARKERS[index % len(EVENT_MARKERS)]


def plot_trajectories(
    true_xy: np.ndarray,
    agents: Sequence[str],
    path: str | Path,
    *,
    estimated_xy: np.ndarray | None = None,
    view: RenderView | None = None,
    markers: Sequence[tuple[int, str, str]] = (),
    title: str = "",
) -> Path:
    """Write a static figure of whole trajectories (PNG; ``.pdf`` / ``.svg`` also accepted).

    True traces are solid, estimated traces dashed in the same colour; a circle marks each start
    and a square each end. Arena, obstacles, walls, the goal (with its tolerance) and the leader's
    reference path come from ``view`` when given. The axes have equal aspect and are in metres;
    the legend is placed right of the axes (outside the data).

    Args:
        true_xy: (T, N, 2) true positions [m] (NaN entries are gaps).
        agents: N agent names (legend labels; the one starting with ``"leader"`` is drawn red,
            or the -1 entry of ``view.leader_of`` when ``view`` is given).
        path: target file; parent directories are created; written atomically.
        estimated_xy: (T, N, 2) estimated positions [m], or None.
        view: a :class:`RenderView` giving the static scene, or None.
        markers: ``(time_index, label, matplotlib_marker)`` triples; each marker is drawn on every
            robot's trace at that index (negative indices count from the end) and labelled once
            in the legend. The goal is drawn with :data:`GOAL_MARKER` (``"*"``): give events other
            glyphs (:func:`event_marker`).
        title: figure title.

    Returns:
        The path written.
    """
    path = Path(path)
    suffix = checked_suffix(path, _PLOT_SUFFIXES, "plot_trajectories")
    true_xy = np.asarray(true_xy, dtype=float)
    if true_xy.ndim != 3 or true_xy.shape[2] != 2 or true_xy.shape[0] < 1:
        raise ConfigError(f"plot_trajectories true_xy must have shape (T>=1, N, 2), got {true_xy.shape}")
    t_len, n, _ = true_xy.shape
    agents = tuple(agents)
    if len(agents) != n:
        raise ConfigError(f"plot_trajectories agents must name N={n} robots, got {len(agents)}: {agents!r}")
    if estimated_xy is not None:
        estimated_xy = np.asarray(estimated_xy, dtype=float)
        if estimated_xy.shape != true_xy.shape:
            raise ConfigError(
                f"plot_trajectories estimated_xy must have the shape of true_xy {true_xy.shape}, "
                f"got {estimated_xy.shape}"
            )
    if view is not None and not isinstance(view, RenderView):
        raise ConfigError(f"plot_trajectories view must be a RenderView or None, got {type(view).__name__}")
    marks = []
    for m in markers:
        if len(m) != 3:
            raise ConfigError(f"plot_trajectories markers must be (time_index, label, marker) triples, got {m!r}")
        idx, label, marker = m
        if isinstance(idx, bool) or not isinstance(idx, (int, np.integer)) or not -t_len <= idx < t_len:
            raise ConfigError(f"plot_trajectories marker time_index must be an int in [{-t_len}, {t_len}), got {idx!r}")
        marks.append((int(idx) % t_len, str(label), str(marker)))

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection, PolyCollection
    from matplotlib.figure import Figure

    leader_of = view.leader_of if (view is not None and len(view.agents) == n) else None
    colors = agent_colors(agents, leader_of)
    fig = Figure(figsize=(8.0, 5.0), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    try:
        if view is not None:
            x0, x1, y0, y1 = view.arena
            ax.add_collection(
                PolyCollection(
                    [[[x0, y0], [x1, y0], [x1, y1], [x0, y1]]],
                    facecolors="none",
                    edgecolors=_WALL_COLOR,
                    linewidths=1.5,
                    zorder=1,
                )
            )
            polys = _obstacle_polygons(view)
            if polys:
                ax.add_collection(
                    PolyCollection(
                        polys,
                        facecolors=_OBSTACLE_FACE,
                        edgecolors=_OBSTACLE_EDGE,
                        linewidths=0.8,
                        alpha=0.8,
                        zorder=1,
                    )
                )
            if len(view.segments):
                ax.add_collection(LineCollection(view.segments.reshape(-1, 2, 2), colors=_WALL_COLOR, linewidths=2.0))
            if view.reference_path is not None and len(view.reference_path) >= 2:
                ax.plot(
                    view.reference_path[:, 0],
                    view.reference_path[:, 1],
                    ls="--",
                    color="#555555",
                    lw=1.0,
                    label="reference path",
                    zorder=2,
                )
            if view.goal is not None:
                g = view.goal
                if view.goal_tolerance > 0:
                    ring = _ellipse_vertices(
                        g[:1],
                        g[1:],
                        np.array([view.goal_tolerance]),
                        np.array([view.goal_tolerance]),
                        np.zeros(1),
                    )
                    ax.add_collection(
                        PolyCollection(
                            ring,
                            facecolors=(0.17, 0.63, 0.17, 0.12),
                            edgecolors=_GOAL_COLOR,
                            linestyles="--",
                            zorder=2,
                        )
                    )
                ax.scatter([g[0]], [g[1]], marker=GOAL_MARKER, s=160, c=_GOAL_COLOR, edgecolors="k", label="goal",
                           zorder=6)
            # limits: the arena, widened to every finite trace point
            pts = (
                true_xy.reshape(-1, 2)
                if estimated_xy is None
                else np.concatenate([true_xy, estimated_xy]).reshape(-1, 2)
            )
            pts = pts[np.all(np.isfinite(pts), axis=1)]
            if len(pts):
                x0, y0 = min(x0, float(pts[:, 0].min())), min(y0, float(pts[:, 1].min()))
                x1, y1 = max(x1, float(pts[:, 0].max())), max(y1, float(pts[:, 1].max()))
            pad = 0.03 * max(x1 - x0, y1 - y0)
            ax.set_xlim(x0 - pad, x1 + pad)
            ax.set_ylim(y0 - pad, y1 + pad)

        for i in range(n):  # one line per robot trace (offline plot, not called per step)
            ax.plot(true_xy[:, i, 0], true_xy[:, i, 1], color=colors[i], lw=1.6, label=agents[i], zorder=4)
            if estimated_xy is not None:
                ax.plot(
                    estimated_xy[:, i, 0],
                    estimated_xy[:, i, 1],
                    color=colors[i],
                    lw=1.0,
                    ls="--",
                    alpha=0.8,
                    zorder=3,
                )
        points = [(0, "start", "o", 30.0), (t_len - 1, "end", "s", 30.0)] if t_len > 1 else [(0, "start", "o", 30.0)]
        points += [(idx, label, marker, 60.0) for idx, label, marker in marks]
        for idx, label, marker, size in points:
            ax.scatter(
                true_xy[idx, :, 0],
                true_xy[idx, :, 1],
                c=colors,
                marker=marker,
                s=size,
                edgecolors="k",
                linewidths=0.6,
                zorder=7,
            )
            # neutral legend proxy (the drawn markers take each robot's colour)
            ax.scatter([], [], c="white", marker=marker, s=size, edgecolors="k", linewidths=0.6, label=label)
        if estimated_xy is not None:
            ax.plot([], [], color="k", lw=1.0, ls="--", label="estimated")
        if view is None:
            ax.autoscale_view()
            ax.set_aspect("equal", adjustable="datalim")
        else:
            ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.grid(True, alpha=0.3)
        if title:
            ax.set_title(title)
        # the legend sits right of the axes, never over the data; the saved figure grows to hold it
        ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, fontsize=8, frameon=False)
        fig.tight_layout()
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=suffix[1:], bbox_inches="tight")
    finally:
        fig.clear()
    return path
