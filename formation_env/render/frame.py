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
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from formation_env.errors import ConfigError
from formation_env.render.style import (
    _ARC_VERTICES,
    _ARENA_FACE,
    _CIRCLE_VERTICES,
    _GOAL_COLOR,
    _LABEL_FONTSIZE,
    _MISS_RGB,
    _OBSTACLE_EDGE,
    _OBSTACLE_FACE,
    _OUTSIDE_FACE,
    _SONAR_RGB,
    _WALL_COLOR,
    _rgba,
    agent_colors,
)
from formation_env.render.view import RenderView

# ----------------------------------------------------------------------------------------------
# Vectorised geometry for the collections
# ----------------------------------------------------------------------------------------------


SONAR_STYLES: tuple[str, ...] = ("all", "fired")
"""Values of :class:`Renderer`'s ``sonar_style``."""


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


def _nice_length(target: float) -> float:
    """The 1-2-5 length [m] (..., 0.5, 1, 2, 5, 10, ...) closest to ``target`` [m] on a log scale."""
    if not (np.isfinite(target) and target > 0):
        return 1.0
    exp = math.floor(math.log10(target))
    candidates = [m * 10.0**e for e in (exp - 1, exp, exp + 1) for m in (1.0, 2.0, 5.0)]
    return min(candidates, key=lambda c: abs(math.log(c / target)))


def _length_text(length: float) -> str:
    """``"50 cm"``, ``"1 m"``, ``"2 km"``: the scale bar's label."""
    if length < 1.0:
        return f"{length * 100:g} cm"
    if length >= 1000.0:
        return f"{length / 1000:g} km"
    return f"{length:g} m"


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
        sonar_style: ``"fired"`` (default) — only the cones fired this step, out to their readings
            (2-3 of 7-8 per robot with sequential firing; a lighter frame, and a GIF of it is about
            half the size); ``"all"`` — every transducer's cone out to its last reading, the ones
            fired this step brighter.
        scale_bar: draw a scale bar (bottom left, a 1-2-5 length near 1/5 of the view) [m].
        show_trails: draw the trails of past positions.
    """

    _DPI = 100.0

    def __init__(self, width: int = 640, height: int = 480, show_sonar: bool = True, show_trails: bool = True,
                 sonar_style: str = "fired", scale_bar: bool = True) -> None:
        for name, value in (("width", width), ("height", height)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 16 <= value <= 8192:
                raise ConfigError(f"Renderer {name} must be an int in [16, 8192] pixels, got {value!r}")
        self.width = int(width)
        self.height = int(height)
        self.show_sonar = bool(show_sonar)
        if sonar_style not in SONAR_STYLES:
            raise ConfigError(f"Renderer sonar_style must be one of {list(SONAR_STYLES)}, got {sonar_style!r}")
        self.sonar_style = sonar_style
        self.scale_bar = bool(scale_bar)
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
        a["scalebar"] = lines(10, colors="k", linewidths=2.0)
        a["scalebar_text"] = ax.text(0.0, 0.0, "", fontsize=8, ha="center", va="bottom", zorder=11,
                                     bbox={"boxstyle": "round,pad=0.15", "facecolor": "white", "alpha": 0.75,
                                           "edgecolor": "none"})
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

        width_px = 24 + 12 * len(text)
        fig = Figure(figsize=(width_px / self._DPI, 0.45), dpi=self._DPI)
        fig.patch.set_alpha(0.0)
        canvas = FigureCanvasAgg(fig)
        # dark text of the robot's colour on a white, mostly opaque box: readable over cones and trails
        fig.text(0.5, 0.5, text, fontsize=_LABEL_FONTSIZE, color=color, ha="center", va="center", weight="bold",
                 bbox={"boxstyle": "round,pad=0.18", "facecolor": "white", "alpha": 0.85, "edgecolor": color,
                       "linewidth": 0.6})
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

    def _place_labels(self, texts: Sequence[str], colors: Sequence[str], body_px: np.ndarray) -> list[tuple[int, int]]:
        """Top-left (row, col) of each label: the first spot next to its body (above, below, right, left,
        then the diagonals and the same one label-height further out) that overlaps no body and no label
        placed before; where none is free, the spot with the least overlap (labels count 3x).

        ``body_px``: (N, 4) pixel boxes (row0, row1, col0, col1) of the bodies.
        """
        h, w = self.height, self.width
        bodies = [tuple(r) for r in body_px]
        labels: list[tuple[float, float, float, float]] = []
        out = []
        gap = 3.0

        def overlap(r: tuple[float, float, float, float], t: tuple[float, float, float, float]) -> float:
            dr = min(r[1], t[1]) - max(r[0], t[0])
            dc = min(r[3], t[3]) - max(r[2], t[2])
            return dr * dc if dr > 0 and dc > 0 else 0.0

        for i, (text, color) in enumerate(zip(texts, colors, strict=True)):
            sh, sw = self._label_sprite(text, color).shape[:2]
            r0, r1, c0, c1 = body_px[i]
            if not np.all(np.isfinite(body_px[i])):
                out.append((np.nan, np.nan))
                continue
            rm, cm = (r0 + r1) / 2.0, (c0 + c1) / 2.0
            spots = []
            for far in (0.0, sh + gap):
                spots += [(r0 - gap - sh - far, cm - sw / 2.0), (r1 + gap + far, cm - sw / 2.0),
                          (rm - sh / 2.0, c1 + gap + far), (rm - sh / 2.0, c0 - gap - sw - far),
                          (r0 - gap - sh - far, c1 + gap), (r0 - gap - sh - far, c0 - gap - sw),
                          (r1 + gap + far, c1 + gap), (r1 + gap + far, c0 - gap - sw)]
            best, best_score = None, np.inf
            for top, left in spots:
                rect = (top, top + sh, left, left + sw)
                outside = max(0.0, -rect[0]) + max(0.0, rect[1] - h) + max(0.0, -rect[2]) + max(0.0, rect[3] - w)
                score = (sum(overlap(rect, t) for t in bodies) + 3.0 * sum(overlap(rect, t) for t in labels)
                         + 1e3 * outside)
                if score < best_score:
                    best, best_score = rect, score
                if score == 0.0:
                    break
            labels.append(best)
            out.append((best[0], best[2]))
        return out

    def _blend_labels(
        self, frame: np.ndarray, corners_px: Sequence[tuple[float, float]], texts: Sequence[str],
        colors: Sequence[str]
    ) -> None:
        """Alpha-blend label sprites into ``frame`` (in place), top-left at each (row, col)."""
        h, w = frame.shape[:2]
        for (row, col), text, color in zip(corners_px, texts, colors, strict=True):  # one per robot
            sprite = self._label_sprite(text, color)
            sh, sw = sprite.shape[:2]
            if sh == 0 or not (np.isfinite(row) and np.isfinite(col)):
                continue
            r0, c0 = int(round(row)), int(round(col))
            rr0, rr1, cc0, cc1 = max(r0, 0), min(r0 + sh, h), max(c0, 0), min(c0 + sw, w)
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
        if self.sonar_style == "fired":
            valid = valid & view.sonar_fired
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
        # labels: pixel boxes of the bodies (rows grow downwards), then a free spot next to each
        if n:
            corners = _box_corners(b)
            rows = self.height - (corners[..., 1] - y0) * px_per_m
            cols = (corners[..., 0] - x0) * px_per_m
            body_px = np.stack([rows.min(1), rows.max(1), cols.min(1), cols.max(1)], axis=-1)

        # scale bar: a 1-2-5 length near 1/5 of the view width, bottom left
        if self.scale_bar:
            length = _nice_length(0.2 * (x1 - x0))
            sx, sy = x0 + 0.03 * (x1 - x0), y0 + 0.04 * (y1 - y0)
            a["scalebar"].set_segments([np.array([[sx, sy], [sx + length, sy]]),
                                        np.array([[sx, sy - 0.008 * (y1 - y0)], [sx, sy + 0.008 * (y1 - y0)]]),
                                        np.array([[sx + length, sy - 0.008 * (y1 - y0)],
                                                  [sx + length, sy + 0.008 * (y1 - y0)]])])
            a["scalebar_text"].set_position((sx + 0.5 * length, sy + 0.012 * (y1 - y0)))
            a["scalebar_text"].set_text(_length_text(length))
        else:
            a["scalebar"].set_segments(empty_segs)
            a["scalebar_text"].set_text("")

        # time stamp and metric lines
        a["corner"].set_text("\n".join([f"t = {view.time:7.2f} s", *view.text]))

        self._canvas.draw()
        buf = np.asarray(self._canvas.buffer_rgba())
        if buf.shape[:2] != (self.height, self.width):  # pragma: no cover - guarded by the epsilon above
            raise RuntimeError(f"Agg canvas is {buf.shape[:2]}, expected {(self.height, self.width)}")
        frame = buf[:, :, :3].copy()
        if n:
            self._blend_labels(frame, self._place_labels(view.agents, colors, body_px), view.agents, colors)
        return frame


