"""Headless rendering of one formation_env world.

The renderer reads a :class:`RenderView` (plain arrays, SI units: metres, radians, seconds) and
never changes it. :class:`Renderer` draws with matplotlib's Agg canvas (``FigureCanvasAgg``) on a
single reused :class:`~matplotlib.figure.Figure`; it never imports :mod:`matplotlib.pyplot` and
never opens a window, so it works on headless machines and in subprocess vector envs.

The figure holds one fixed set of artists; per frame each is overwritten from the view with
vectorised collections (``PolyCollection`` / ``LineCollection`` / scatter), so the cost does not grow with
the number of frames and no figure is created per frame. Agent labels (glyph rasterisation is the
costliest part of a frame) are rendered once per (name, colour) by Agg and alpha-blended into each
frame.

:class:`HumanWindow` shows frames in a window for ``render_mode="human"``; it imports pyplot lazily
and only when a display exists. :func:`write_animation` writes GIF/MP4 files and
:func:`plot_trajectories` writes a static figure of whole trajectories.

matplotlib and imageio are imported lazily, so ``import formation_env.render`` is cheap.
"""

from __future__ import annotations

import contextlib
import importlib.util
import math
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from formation_env.errors import ConfigError, DependencyNotInstalled
from formation_env.files import atomic_path

__all__ = [
    "LEADER_COLOR",
    "FOLLOWER_COLORS",
    "RenderView",
    "Renderer",
    "HumanWindow",
    "agent_colors",
    "write_animation",
    "plot_trajectories",
]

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

_LABEL_FONTSIZE = 7.0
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


# ----------------------------------------------------------------------------------------------
# RenderView
# ----------------------------------------------------------------------------------------------


def _as_array(name: str, value: Any, shape: tuple[int | None, ...], dtype: Any = float) -> np.ndarray:
    """Convert ``value`` to an array of ``shape`` (None = any length); raise ConfigError naming the field."""
    try:
        arr = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"RenderView.{name} must be a numeric array, got {type(value).__name__}") from exc
    target = tuple(0 if s is None else s for s in shape)
    if arr.size == 0 and arr.ndim != len(shape) and math.prod(target) == 0:
        arr = arr.reshape(target)
    ok = arr.ndim == len(shape) and all(s is None or a == s for a, s in zip(arr.shape, shape, strict=True))
    if not ok:
        want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
        raise ConfigError(f"RenderView.{name} must have shape {want}, got {arr.shape}")
    return arr


def _require_finite(name: str, arr: np.ndarray) -> None:
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"RenderView.{name} must be finite, got non-finite values in {arr.tolist()!r}")


@dataclass(frozen=True)
class RenderView:
    """Everything needed to draw one world at one instant (metres, radians, seconds).

    Array fields are converted to numpy arrays on construction (a conversion, never an in-place
    change of the caller's data) and their shapes are checked; a mismatch raises
    :class:`~formation_env.errors.ConfigError` naming the field. Empty obstacle arrays may be given
    as any empty array (e.g. ``np.zeros((0, 3))`` or ``[]``).

    Attributes:
        arena: (x_min, x_max, y_min, y_max) of the rectangular arena [m].
        circles: (Kc, 3) circular obstacles: centre x, centre y, radius [m].
        ellipses: (Ke, 5) elliptic obstacles: centre x, centre y, semi-axis a, semi-axis b [m],
            angle of the a axis [rad].
        polygons: (Kp, V, 2) convex CCW polygon obstacles [m]; shorter polygons may be padded by
            repeating their last vertex or by rows of NaN.
        segments: (Ks, 4) interior walls x0, y0, x1, y1 [m] (arena bounds are drawn from ``arena``).
        agents: (N,) agent names, e.g. ``("leader_0", "follower_0", ...)``.
        boxes: (N, 5) robot bodies: centre x, centre y, heading theta [rad], half length, half width [m].
        poses: (N, 3) true poses x, y [m], theta [rad].
        estimated_poses: (N, 3) what each robot believes (drawn as a faint ghost marker), or None.
        sonar_origins: (N, S, 2) world positions of the transducers [m].
        sonar_angles: (N, S) world-frame boresight angles [rad].
        sonar_ranges: (N, S) readings [m]; non-finite readings are drawn as no echo (range_max).
        sonar_fired: (N, S) bool, transducers fired this step (drawn brighter).
        sonar_valid: (N, S) bool, False for padding (not drawn).
        range_max: (N,) maximum sonar range of each robot [m].
        cone_width: full opening angle of a sonar cone [rad].
        goal: (2,) goal position [m], or None.
        goal_tolerance: radius of the goal region [m] (>= 0).
        formation_targets: (N, 2) where each follower should be now [m]; NaN rows for none.
        leader_of: (N,) index of each robot's current leader, -1 for the formation leader.
        trails: (T, N, 2) past true positions [m] (T may be 0; NaN entries are gaps).
        time: simulation time [s].
        text: extra lines (metrics) drawn in the top-left corner below the time stamp.
        reference_path: (P, 2) the leader's desired path [m], drawn dashed, or None.
    """

    arena: tuple[float, float, float, float]
    circles: np.ndarray
    ellipses: np.ndarray
    polygons: np.ndarray
    segments: np.ndarray
    agents: tuple[str, ...]
    boxes: np.ndarray
    poses: np.ndarray
    estimated_poses: np.ndarray | None
    sonar_origins: np.ndarray
    sonar_angles: np.ndarray
    sonar_ranges: np.ndarray
    sonar_fired: np.ndarray
    sonar_valid: np.ndarray
    range_max: np.ndarray
    cone_width: float
    goal: np.ndarray | None
    goal_tolerance: float
    formation_targets: np.ndarray
    leader_of: np.ndarray
    trails: np.ndarray
    time: float
    text: tuple[str, ...] = ()
    reference_path: np.ndarray | None = None

    def __post_init__(self) -> None:
        def put(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        # arena
        try:
            arena = tuple(float(v) for v in self.arena)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"RenderView.arena must be 4 numbers, got {self.arena!r}") from exc
        if len(arena) != 4 or not all(math.isfinite(v) for v in arena):
            raise ConfigError(f"RenderView.arena must be 4 finite numbers, got {self.arena!r}")
        if not (arena[0] < arena[1] and arena[2] < arena[3]):
            raise ConfigError(f"RenderView.arena must satisfy x_min < x_max and y_min < y_max, got {arena!r}")
        put("arena", arena)

        # obstacles
        put("circles", _as_array("circles", self.circles, (None, 3)))
        put("ellipses", _as_array("ellipses", self.ellipses, (None, 5)))
        put("polygons", _as_array("polygons", self.polygons, (None, None, 2)))
        put("segments", _as_array("segments", self.segments, (None, 4)))
        for name in ("circles", "ellipses", "segments"):
            _require_finite(name, getattr(self, name))

        # robots
        if isinstance(self.agents, str) or not all(isinstance(a, str) for a in self.agents):
            raise ConfigError(f"RenderView.agents must be a sequence of str, got {self.agents!r}")
        put("agents", tuple(self.agents))
        n = len(self.agents)
        put("boxes", _as_array("boxes", self.boxes, (n, 5)))
        put("poses", _as_array("poses", self.poses, (n, 3)))
        _require_finite("boxes", self.boxes)
        _require_finite("poses", self.poses)
        if self.estimated_poses is not None:
            put("estimated_poses", _as_array("estimated_poses", self.estimated_poses, (n, 3)))
        origins = _as_array("sonar_origins", self.sonar_origins, (n, None, 2))
        s = origins.shape[1]
        put("sonar_origins", origins)
        put("sonar_angles", _as_array("sonar_angles", self.sonar_angles, (n, s)))
        put("sonar_ranges", _as_array("sonar_ranges", self.sonar_ranges, (n, s)))
        put("sonar_fired", _as_array("sonar_fired", self.sonar_fired, (n, s), dtype=bool))
        put("sonar_valid", _as_array("sonar_valid", self.sonar_valid, (n, s), dtype=bool))
        put("range_max", _as_array("range_max", self.range_max, (n,)))
        if np.any(~(self.range_max > 0)) or not np.all(np.isfinite(self.range_max)):
            raise ConfigError(f"RenderView.range_max must be finite and > 0, got {self.range_max.tolist()!r}")
        cone = float(self.cone_width)
        if not (math.isfinite(cone) and 0.0 <= cone <= 2.0 * math.pi):
            raise ConfigError(f"RenderView.cone_width must be in [0, 2*pi] rad, got {self.cone_width!r}")
        put("cone_width", cone)

        # task
        if self.goal is not None:
            put("goal", _as_array("goal", self.goal, (2,)))
            _require_finite("goal", self.goal)
        tol = float(self.goal_tolerance)
        if not (math.isfinite(tol) and tol >= 0.0):
            raise ConfigError(f"RenderView.goal_tolerance must be finite and >= 0 m, got {self.goal_tolerance!r}")
        put("goal_tolerance", tol)
        put("formation_targets", _as_array("formation_targets", self.formation_targets, (n, 2)))
        try:
            leader_of = np.asarray(self.leader_of)
            ok_int = leader_of.size == 0 or np.issubdtype(leader_of.dtype, np.integer)
        except (TypeError, ValueError):
            ok_int = False
        if not ok_int:
            raise ConfigError(f"RenderView.leader_of must be an integer array, got {self.leader_of!r}")
        leader_of = _as_array("leader_of", leader_of, (n,), dtype=np.int64)
        if np.any((leader_of < -1) | (leader_of >= n)) or np.any(leader_of == np.arange(n)):
            raise ConfigError(
                f"RenderView.leader_of entries must be -1 or another robot's index in [0, {n}), "
                f"got {leader_of.tolist()!r}"
            )
        put("leader_of", leader_of)
        put("trails", _as_array("trails", self.trails, (None, n, 2)))
        t = float(self.time)
        if not math.isfinite(t):
            raise ConfigError(f"RenderView.time must be finite, got {self.time!r}")
        put("time", t)
        if isinstance(self.text, str) or not all(isinstance(line, str) for line in self.text):
            raise ConfigError(f"RenderView.text must be a sequence of str, got {self.text!r}")
        put("text", tuple(self.text))
        if self.reference_path is not None:
            put("reference_path", _as_array("reference_path", self.reference_path, (None, 2)))


# ----------------------------------------------------------------------------------------------
# Vectorised geometry for the collections
# ----------------------------------------------------------------------------------------------


def _box_corners(boxes: np.ndarray) -> np.ndarray:
    """(N, 4, 2) corners (CCW) of oriented rectangles (cx, cy, theta, half_length, half_width)."""
    c, s = np.cos(boxes[:, 2]), np.sin(boxes[:, 2])
    hl, hw = boxes[:, 3], boxes[:, 4]
    sx = np.array([1.0, -1.0, -1.0, 1.0])
    sy = np.array([1.0, 1.0, -1.0, -1.0])
    lx = sx[None, :] * hl[:, None]
    ly = sy[None, :] * hw[:, None]
    x = boxes[:, 0:1] + c[:, None] * lx - s[:, None] * ly
    y = boxes[:, 1:2] + s[:, None] * lx + c[:, None] * ly
    return np.stack([x, y], axis=-1)


def _ellipse_vertices(cx: np.ndarray, cy: np.ndarray, a: np.ndarray, b: np.ndarray, ang: np.ndarray) -> np.ndarray:
    """(K, M, 2) polygon approximations of ellipses (circles when a == b, ang == 0)."""
    t = np.linspace(0.0, 2.0 * np.pi, _CIRCLE_VERTICES, endpoint=False)
    ex = a[:, None] * np.cos(t)[None, :]
    ey = b[:, None] * np.sin(t)[None, :]
    c, s = np.cos(ang)[:, None], np.sin(ang)[:, None]
    return np.stack([cx[:, None] + c * ex - s * ey, cy[:, None] + s * ex + c * ey], axis=-1)


def _wedge_vertices(origins: np.ndarray, angles: np.ndarray, radii: np.ndarray, width: float) -> np.ndarray:
    """(K, 2 + A, 2) closed sonar wedges: apex, arc of A points out to ``radii``."""
    u = np.linspace(-0.5, 0.5, _ARC_VERTICES)
    phi = angles[:, None] + width * u[None, :]
    arc = origins[:, None, :] + radii[:, None, None] * np.stack([np.cos(phi), np.sin(phi)], axis=-1)
    apex = origins[:, None, :]
    return np.concatenate([apex, arc, apex], axis=1)


def _obstacle_polygons(view: RenderView) -> list[np.ndarray]:
    """Every obstacle of ``view`` as a list of (M, 2) vertex arrays."""
    polys: list[np.ndarray] = []
    ci = view.circles
    if len(ci):
        polys.extend(_ellipse_vertices(ci[:, 0], ci[:, 1], ci[:, 2], ci[:, 2], np.zeros(len(ci))))
    el = view.ellipses
    if len(el):
        polys.extend(_ellipse_vertices(el[:, 0], el[:, 1], el[:, 2], el[:, 3], el[:, 4]))
    pg = view.polygons
    if len(pg):
        if np.all(np.isfinite(pg)):
            polys.extend(pg)
        else:  # NaN-padded polygons of different vertex counts (loop over obstacles, not robots)
            for poly in pg:
                keep = poly[np.all(np.isfinite(poly), axis=1)]
                if len(keep) >= 3:
                    polys.append(keep)
    return polys


def _view_limits(arena: tuple[float, float, float, float], aspect: float) -> tuple[float, float, float, float]:
    """Data limits around ``arena`` (5 % margin) whose width/height ratio equals the pixel ``aspect``."""
    x0, x1, y0, y1 = arena
    margin = 0.05 * max(x1 - x0, y1 - y0)
    x0, x1, y0, y1 = x0 - margin, x1 + margin, y0 - margin, y1 + margin
    w, h = x1 - x0, y1 - y0
    if w / h < aspect:
        extra = (aspect * h - w) / 2.0
        x0, x1 = x0 - extra, x1 + extra
    else:
        extra = (w / aspect - h) / 2.0
        y0, y1 = y0 - extra, y1 + extra
    return x0, x1, y0, y1


# ----------------------------------------------------------------------------------------------
# Renderer
# ----------------------------------------------------------------------------------------------


class Renderer:
    """Draws :class:`RenderView` objects into RGB arrays with matplotlib's Agg canvas.

    One :class:`~matplotlib.figure.Figure`, one ``FigureCanvasAgg`` and one fixed set of
    collections (``PolyCollection`` / ``LineCollection`` / scatter ``PathCollection``) are created
    lazily on the first :meth:`draw` and reused: each draw overwrites every collection's geometry
    and colours from the view, so a frame depends only on its view (never on earlier frames),
    nothing accumulates over many frames and no figure is created per frame. pyplot is never
    imported and no figure manager is registered, so nothing is shown.

    Args:
        width: frame width [pixels], 16..8192.
        height: frame height [pixels], 16..8192.
        show_sonar: draw the sonar cones.
        show_trails: draw the trails of past positions.
    """

    _DPI = 100.0

    def __init__(self, width: int = 640, height: int = 480, show_sonar: bool = True, show_trails: bool = True) -> None:
        for name, value in (("width", width), ("height", height)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 16 <= value <= 8192:
                raise ConfigError(f"Renderer {name} must be an int in [16, 8192] pixels, got {value!r}")
        self.width = int(width)
        self.height = int(height)
        self.show_sonar = bool(show_sonar)
        self.show_trails = bool(show_trails)
        self._fig: Any = None
        self._canvas: Any = None
        self._ax: Any = None
        self._a: dict[str, Any] = {}
        self._sprites: dict[tuple[str, str], np.ndarray] = {}

    # -- lifecycle ---------------------------------------------------------------------------

    def _ensure_figure(self) -> None:
        if self._fig is not None:
            return
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import LineCollection, PolyCollection
        from matplotlib.figure import Figure

        # the tiny epsilon keeps int() truncation in the Agg renderer from losing a pixel
        fig = Figure(
            figsize=((self.width + 1e-3) / self._DPI, (self.height + 1e-3) / self._DPI),
            dpi=self._DPI,
            facecolor=_OUTSIDE_FACE,
        )
        canvas = FigureCanvasAgg(fig)
        ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
        ax.set_axis_off()
        ax.set_aspect("auto")
        ax.set_autoscale_on(False)

        def poly(z: float, **kw: Any) -> Any:
            coll = PolyCollection([], zorder=z, **kw)
            ax.add_collection(coll, autolim=False)
            return coll

        def lines(z: float, **kw: Any) -> Any:
            coll = LineCollection([], zorder=z, **kw)
            ax.add_collection(coll, autolim=False)
            return coll

        empty = np.zeros((0, 2))
        a: dict[str, Any] = {}
        a["floor"] = poly(0, facecolors=_ARENA_FACE, edgecolors=_WALL_COLOR, linewidths=2.0)
        a["reference"] = lines(1, colors=[(0.33, 0.33, 0.33, 0.7)], linewidths=1.0, linestyles="--")
        a["goal_ring"] = poly(
            1, facecolors=[(0.17, 0.63, 0.17, 0.12)], edgecolors=_GOAL_COLOR, linewidths=1.2, linestyles="--"
        )
        a["obstacles"] = poly(2, facecolors=_OBSTACLE_FACE, edgecolors=_OBSTACLE_EDGE, linewidths=1.0)
        a["walls"] = lines(2, colors=_WALL_COLOR, linewidths=2.5)
        a["trails"] = lines(3, linewidths=1.2)
        a["sonar"] = poly(4, linewidths=0.6)
        a["leader_links"] = lines(5, colors=[(0.3, 0.3, 0.3, 0.45)], linewidths=0.8)
        a["target_links"] = lines(6, linewidths=0.8, linestyles=":")
        a["targets"] = ax.scatter(empty[:, 0], empty[:, 1], s=36, marker="x", linewidths=1.5, zorder=6)
        a["ghosts"] = poly(7, facecolors="none", linewidths=1.0, linestyles="--")
        a["bodies"] = poly(8, edgecolors="k", linewidths=0.8)
        a["headings"] = lines(9, colors="k", linewidths=1.6)
        a["goal"] = ax.scatter(
            empty[:, 0],
            empty[:, 1],
            s=110,
            marker="*",
            c=_GOAL_COLOR,
            edgecolors="k",
            linewidths=0.5,
            zorder=9,
        )
        a["corner"] = ax.text(
            0.01,
            0.99,
            "",
            transform=ax.transAxes,
            fontsize=8,
            family="monospace",
            ha="left",
            va="top",
            zorder=11,
            bbox={"boxstyle": "round,pad=0.3", "facecolor": "white", "alpha": 0.75, "edgecolor": "0.6"},
        )
        self._fig, self._canvas, self._ax, self._a = fig, canvas, ax, a

    def close(self) -> None:
        """Release the figure (idempotent). A later :meth:`draw` creates a fresh one."""
        if self._fig is not None:
            self._fig.clear()
        self._fig = self._canvas = self._ax = None
        self._a = {}
        self._sprites = {}

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort
        with contextlib.suppress(Exception):
            self.close()

    # -- drawing -----------------------------------------------------------------------------

    def _label_sprite(self, text: str, color: str) -> np.ndarray:
        """(h, w, 4) float RGBA image of one agent label, rendered once by Agg and cached.

        Glyph rasterisation is the most expensive part of a frame, and agent labels never change,
        so they are rendered once and alpha-blended into each frame.
        """
        key = (text, color)
        sprite = self._sprites.get(key)
        if sprite is not None:
            return sprite
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        width_px = 20 + 12 * len(text)
        fig = Figure(figsize=(width_px / self._DPI, 0.4), dpi=self._DPI)
        fig.patch.set_alpha(0.0)
        canvas = FigureCanvasAgg(fig)
        fig.text(0.5, 0.5, text, fontsize=_LABEL_FONTSIZE, color=color, ha="center", va="center")
        canvas.draw()
        img = np.asarray(canvas.buffer_rgba()).astype(float) / 255.0
        ink = img[:, :, 3] > 0
        if ink.any():
            rows, cols = np.flatnonzero(ink.any(axis=1)), np.flatnonzero(ink.any(axis=0))
            img = img[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
        else:
            img = np.zeros((0, 0, 4))
        fig.clear()
        if len(self._sprites) >= 256:  # bounded cache
            self._sprites.clear()
        self._sprites[key] = img
        return img

    def _blend_labels(
        self, frame: np.ndarray, anchors_px: np.ndarray, texts: Sequence[str], colors: Sequence[str]
    ) -> None:
        """Alpha-blend label sprites into ``frame`` (in place), bottom-centre at each (row, col) anchor."""
        h, w = frame.shape[:2]
        for (row, col), text, color in zip(anchors_px, texts, colors, strict=True):  # one per robot
            sprite = self._label_sprite(text, color)
            sh, sw = sprite.shape[:2]
            if sh == 0 or not (np.isfinite(row) and np.isfinite(col)):
                continue
            r1 = int(round(row))
            r0, c0 = r1 - sh, int(round(col)) - sw // 2
            rr0, rr1, cc0, cc1 = max(r0, 0), min(r1, h), max(c0, 0), min(c0 + sw, w)
            if rr0 >= rr1 or cc0 >= cc1:
                continue
            spr = sprite[rr0 - r0 : rr1 - r0, cc0 - c0 : cc1 - c0]
            alpha = spr[:, :, 3:4]
            dst = frame[rr0:rr1, cc0:cc1].astype(float)
            frame[rr0:rr1, cc0:cc1] = np.rint(dst * (1.0 - alpha) + 255.0 * spr[:, :, :3] * alpha).astype(np.uint8)

    def draw(self, view: RenderView) -> np.ndarray:
        """Draw ``view`` and return the frame.

        Args:
            view: the world to draw (read only).

        Returns:
            (height, width, 3) uint8 RGB array (a fresh copy, safe to keep).
        """
        if not isinstance(view, RenderView):
            raise ConfigError(f"Renderer.draw needs a RenderView, got {type(view).__name__}")
        self._ensure_figure()
        ax, a = self._ax, self._a
        empty_segs = np.zeros((0, 2, 2))

        x0, x1, y0, y1 = _view_limits(view.arena, self.width / self.height)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        px_per_m = self.width / (x1 - x0)
        n = len(view.agents)
        colors = agent_colors(view.agents, view.leader_of)
        rgba = _rgba(colors)
        xy = view.poses[:, :2]

        # arena floor and bounds
        bx0, bx1, by0, by1 = view.arena
        a["floor"].set_verts([np.array([[bx0, by0], [bx1, by0], [bx1, by1], [bx0, by1]])])

        # leader's reference path
        ref = view.reference_path
        a["reference"].set_segments([ref] if ref is not None and len(ref) >= 2 else [])

        # goal and its tolerance
        g = view.goal
        if g is not None and view.goal_tolerance > 0:
            tol = np.array([view.goal_tolerance])
            a["goal_ring"].set_verts(list(_ellipse_vertices(g[:1], g[1:], tol, tol, np.zeros(1))))
        else:
            a["goal_ring"].set_verts([])
        a["goal"].set_offsets(np.zeros((0, 2)) if g is None else g[None, :])

        # obstacles and walls
        a["obstacles"].set_verts(_obstacle_polygons(view))
        a["walls"].set_segments(view.segments.reshape(-1, 2, 2))

        # trails (NaN entries are gaps)
        if self.show_trails and n and len(view.trails) >= 2:
            tr_rgba = rgba.copy()
            tr_rgba[:, 3] = 0.55
            a["trails"].set_segments(np.swapaxes(view.trails, 0, 1))
            a["trails"].set_color(tr_rgba)
        else:
            a["trails"].set_segments(empty_segs)

        # sonar cones out to each reading (fired brighter, no-echo readings faint grey)
        valid = view.sonar_valid
        if self.show_sonar and n and valid.any():
            rmax = np.broadcast_to(view.range_max[:, None], valid.shape)[valid]
            rng = view.sonar_ranges[valid]
            rng = np.where(np.isfinite(rng), rng, rmax)
            miss = rng >= rmax * (1.0 - 1e-9)
            rng = np.clip(rng, 0.0, rmax)
            fired = view.sonar_fired[valid]
            verts = _wedge_vertices(view.sonar_origins[valid], view.sonar_angles[valid], rng, view.cone_width)
            face = np.empty((len(rng), 4))
            face[:, :3] = np.where(miss[:, None], _MISS_RGB, _SONAR_RGB)
            face[:, 3] = np.where(miss, np.where(fired, 0.07, 0.035), np.where(fired, 0.40, 0.14))
            edge = face.copy()
            edge[:, 3] = np.where(miss, 0.0, np.where(fired, 0.9, 0.3))
            a["sonar"].set_verts(verts)
            a["sonar"].set_facecolor(face)
            a["sonar"].set_edgecolor(edge)
        else:
            a["sonar"].set_verts([])

        # follower -> leader links
        has_leader = view.leader_of >= 0
        if has_leader.any():
            a["leader_links"].set_segments(np.stack([xy[has_leader], xy[view.leader_of[has_leader]]], axis=1))
        else:
            a["leader_links"].set_segments(empty_segs)

        # formation targets: crosses linked to their robot
        tgt = view.formation_targets
        has_tgt = np.all(np.isfinite(tgt), axis=1)
        if has_tgt.any():
            link_rgba = rgba[has_tgt].copy()
            link_rgba[:, 3] = 0.6
            a["target_links"].set_segments(np.stack([xy[has_tgt], tgt[has_tgt]], axis=1))
            a["target_links"].set_color(link_rgba)
            a["targets"].set_offsets(tgt[has_tgt])
            a["targets"].set_color(rgba[has_tgt])
        else:
            a["target_links"].set_segments(empty_segs)
            a["targets"].set_offsets(np.zeros((0, 2)))

        # estimated poses: faint hollow ghost triangles
        est = view.estimated_poses
        ok = np.zeros(n, bool) if est is None else np.all(np.isfinite(est), axis=1)
        if est is not None and ok.any():
            e = est[ok]
            size = np.maximum(view.boxes[ok, 3], view.boxes[ok, 4])
            local = np.array([[1.0, 0.0], [-0.7, 0.6], [-0.7, -0.6]])
            c, s = np.cos(e[:, 2])[:, None], np.sin(e[:, 2])[:, None]
            lx, ly = local[None, :, 0] * size[:, None], local[None, :, 1] * size[:, None]
            ghost = rgba[ok].copy()
            ghost[:, 3] = 0.7
            a["ghosts"].set_verts(np.stack([e[:, 0:1] + c * lx - s * ly, e[:, 1:2] + s * lx + c * ly], axis=-1))
            a["ghosts"].set_edgecolor(ghost)
        else:
            a["ghosts"].set_verts([])

        # robot bodies, heading ticks and labels
        b = view.boxes
        if n:
            a["bodies"].set_verts(_box_corners(b))
            a["bodies"].set_facecolor(rgba)
            tip = b[:, :2] + (1.35 * b[:, 3])[:, None] * np.stack([np.cos(b[:, 2]), np.sin(b[:, 2])], axis=-1)
            a["headings"].set_segments(np.stack([b[:, :2], tip], axis=1))
        else:
            a["bodies"].set_verts([])
            a["headings"].set_segments(empty_segs)
        # labels: anchor (bottom centre) just above each body, in pixels (rows grow downwards)
        offset = 1.3 * np.maximum(b[:, 3], b[:, 4]) + 4.0 / px_per_m
        anchors = np.column_stack([self.height - (b[:, 1] + offset - y0) * px_per_m, (b[:, 0] - x0) * px_per_m])

        # time stamp and metric lines
        a["corner"].set_text("\n".join([f"t = {view.time:7.2f} s", *view.text]))

        self._canvas.draw()
        buf = np.asarray(self._canvas.buffer_rgba())
        if buf.shape[:2] != (self.height, self.width):  # pragma: no cover - guarded by the epsilon above
            raise RuntimeError(f"Agg canvas is {buf.shape[:2]}, expected {(self.height, self.width)}")
        frame = buf[:, :, :3].copy()
        if n:
            self._blend_labels(frame, anchors, view.agents, colors)
        return frame


# ----------------------------------------------------------------------------------------------
# Human window
# ----------------------------------------------------------------------------------------------


def _display_available() -> bool:
    """True when a window can be shown: DISPLAY / WAYLAND_DISPLAY set, or MPLBACKEND interactive."""
    backend = os.environ.get("MPLBACKEND", "").strip()
    if backend:
        return backend.lower() not in _NON_INTERACTIVE_BACKENDS
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _validate_frame(frame: np.ndarray, where: str) -> np.ndarray:
    arr = np.asarray(frame)
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.dtype != np.uint8:
        raise ConfigError(f"{where} frame must be a (H, W, 3) uint8 array, got shape {arr.shape} dtype {arr.dtype}")
    return arr


class HumanWindow:
    """Shows frames in a window for ``render_mode="human"``.

    pyplot is imported lazily on the first :meth:`show`, and only when a display exists
    (``DISPLAY`` / ``WAYLAND_DISPLAY`` set, or ``MPLBACKEND`` names an interactive backend).
    Without one — or when pyplot ends up on a non-interactive backend — it warns once and every
    call does nothing. If the user closes the window, the next :meth:`show` opens a new one.
    """

    def __init__(self, title: str = "formation_env") -> None:
        self.title = str(title)
        self._disabled = False
        self._warned = False
        self._plt: Any = None
        self._fig: Any = None
        self._image: Any = None

    def _disable(self, reason: str) -> None:
        self._disabled = True
        if not self._warned:
            self._warned = True
            warnings.warn(f"render_mode='human': {reason}; frames are not shown", UserWarning, stacklevel=3)

    def show(self, frame: np.ndarray) -> None:
        """Show one (H, W, 3) uint8 frame (no-op, after one warning, when there is no display)."""
        frame = _validate_frame(frame, "HumanWindow.show")
        if self._disabled:
            return
        if self._plt is None:
            if not _display_available():
                self._disable("no display found (DISPLAY / WAYLAND_DISPLAY unset, MPLBACKEND not interactive)")
                return
            import matplotlib
            import matplotlib.pyplot as plt

            if matplotlib.get_backend().lower() in _NON_INTERACTIVE_BACKENDS:
                self._disable(f"matplotlib backend {matplotlib.get_backend()!r} is not interactive")
                return
            self._plt = plt
        plt = self._plt
        if self._fig is None or not plt.fignum_exists(self._fig.number):
            self._fig = plt.figure(self.title)
            self._fig.clear()
            ax = self._fig.add_axes((0.0, 0.0, 1.0, 1.0))
            ax.set_axis_off()
            self._image = ax.imshow(frame, interpolation="nearest")
            plt.show(block=False)
        else:
            self._image.set_data(frame)
        self._fig.canvas.draw_idle()
        plt.pause(0.001)

    def close(self) -> None:
        """Close the window if one was opened (idempotent)."""
        if self._plt is not None and self._fig is not None:
            with contextlib.suppress(Exception):
                self._plt.close(self._fig)
        self._fig = None
        self._image = None


# ----------------------------------------------------------------------------------------------
# Files
# ----------------------------------------------------------------------------------------------

_ANIMATION_SUFFIXES = (".gif", ".mp4")
_PLOT_SUFFIXES = (".png", ".pdf", ".svg")


def write_animation(frames: Sequence[np.ndarray], path: str | Path, fps: float = 10.0) -> Path:
    """Write frames to an animation file.

    ``.gif`` is written with imageio's pillow plugin (loops forever; note that Pillow merges
    consecutive identical frames into one longer frame). ``.mp4`` (H.264, yuv420p) needs
    imageio-ffmpeg; without it :class:`~formation_env.errors.DependencyNotInstalled` is raised with
    an install hint. Parent directories are created. The file is written to a temporary file in
    the same directory and renamed into place, so a failure leaves no half-written file.

    Args:
        frames: one or more (H, W, 3) uint8 frames, all of the same shape.
        path: target file; its suffix picks the format (``.gif`` or ``.mp4``).
        fps: frames per second (> 0).

    Returns:
        The path written.

    Raises:
        ValueError: unsupported suffix (the message names the supported ones).
        ConfigError: no frames, frames of mixed shapes or wrong dtype, fps not > 0.
        DependencyNotInstalled: ``.mp4`` without imageio-ffmpeg.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in _ANIMATION_SUFFIXES:
        raise ValueError(
            f"write_animation: unsupported file suffix {path.suffix!r} for {str(path)!r}; "
            f"supported: {', '.join(_ANIMATION_SUFFIXES)}"
        )
    fps = float(fps)
    if not (math.isfinite(fps) and fps > 0):
        raise ConfigError(f"write_animation fps must be finite and > 0, got {fps!r}")
    frames = list(frames)
    if not frames:
        raise ConfigError("write_animation frames must hold at least one frame, got 0")
    arrays = [_validate_frame(f, "write_animation") for f in frames]
    shape0 = arrays[0].shape
    for i, a in enumerate(arrays):
        if a.shape != shape0:
            raise ConfigError(
                f"write_animation frames must share one shape; frame 0 is {shape0}, frame {i} is {a.shape}"
            )

    if suffix == ".mp4" and importlib.util.find_spec("imageio_ffmpeg") is None:
        raise DependencyNotInstalled(
            "write_animation: writing .mp4 needs imageio-ffmpeg; "
            "install it with `pip install imageio-ffmpeg` (or write a .gif instead)"
        )

    with atomic_path(path) as tmp:
        if suffix == ".gif":
            import imageio.v3 as iio

            iio.imwrite(tmp, np.stack(arrays), extension=".gif", plugin="pillow", duration=1000.0 / fps, loop=0)
        else:
            import imageio.v2 as iio2

            # H.264 / yuv420p needs even sizes: pad odd frames by one edge row / column (no resampling)
            pad = ((0, shape0[0] % 2), (0, shape0[1] % 2), (0, 0))
            if pad[0][1] or pad[1][1]:
                arrays = [np.pad(a, pad, mode="edge") for a in arrays]
            writer = iio2.get_writer(
                tmp,
                format="FFMPEG",
                mode="I",
                fps=fps,
                codec="libx264",
                pixelformat="yuv420p",
                macro_block_size=1,
            )
            try:
                for a in arrays:
                    writer.append_data(a)
            finally:
                writer.close()
    return path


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
    reference path come from ``view`` when given. The axes have equal aspect and are in metres.

    Args:
        true_xy: (T, N, 2) true positions [m] (NaN entries are gaps).
        agents: N agent names (legend labels; the one starting with ``"leader"`` is drawn red,
            or the -1 entry of ``view.leader_of`` when ``view`` is given).
        path: target file; parent directories are created; written atomically.
        estimated_xy: (T, N, 2) estimated positions [m], or None.
        view: a :class:`RenderView` giving the static scene, or None.
        markers: ``(time_index, label, matplotlib_marker)`` triples; each marker is drawn on every
            robot's trace at that index (negative indices count from the end) and labelled once
            in the legend.
        title: figure title.

    Returns:
        The path written.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in _PLOT_SUFFIXES:
        raise ValueError(
            f"plot_trajectories: unsupported file suffix {path.suffix!r} for {str(path)!r}; "
            f"supported: {', '.join(_PLOT_SUFFIXES)}"
        )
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
    fig = Figure(figsize=(7.0, 6.0), dpi=120)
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
                ax.scatter([g[0]], [g[1]], marker="*", s=160, c=_GOAL_COLOR, edgecolors="k", label="goal", zorder=6)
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
        ax.legend(loc="best", fontsize=8, framealpha=0.8)
        fig.tight_layout()
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=suffix[1:])
    finally:
        fig.clear()
    return path
