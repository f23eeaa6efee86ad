"""Safety readings of the follower's own sonars: the guard against a neighbour closing in, the gap to the
Line leader, a far obstacle the formation heads for and static echoes (mixed into
:class:`~formation_env.policies.navigator.modes.FollowerNavigator`). All [RECON]: the paper is silent on
them (docs/policies_navigator.md). Units: m, rad, s.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from formation_env.policies.navigator import echoes, sonar
from formation_env.policies.navigator.config import FLAG_FINAL

if TYPE_CHECKING:
    from formation_env.policies.navigator.avoidance import SonarGroups
    from formation_env.policies.navigator.config import NavigatorConfig
    from formation_env.policies.navigator.estimate import LeaderEstimate


class GuardMixin:
    """Speed caps and obstacle flags from the own sonars; mixed into ``FollowerNavigator``, which owns the
    attributes used here (set in its ``reset``)."""

    cfg: NavigatorConfig
    est: LeaderEstimate
    angles: np.ndarray
    positions: np.ndarray
    groups: SonarGroups
    _chain: bool
    half_cone: float
    _sweep_mem: list[tuple[float, np.ndarray]]

    def _static_echoes(self, t: float, pose: np.ndarray, ranges: np.ndarray, fired: np.ndarray,
                       previous_flag: int) -> np.ndarray:
        """(S,) bool: echoes that stayed put in the world frame for ``static_echo_age`` [s] while the leader
        estimate moves (speed >= v0 / 2, not in F-mode, before Form Change unless ``static_in_line``); all False
        otherwise [RECON]."""
        none = np.zeros(self.angles.size, dtype=bool)
        if self._echoes is None:
            return none
        points = echoes.echo_points(pose, ranges, fired, self.angles, self.positions, self._range_max)
        static = self._echoes.update(t, points)
        moving = self.est.speed >= 0.5 * self.cfg.v0 and previous_flag != FLAG_FINAL
        in_line_ok = self.cfg.static_in_line or not self.state.form_changed
        return static if moving and in_line_ok else none

    def _far_obstacle(self, ranges: np.ndarray, leader_cone: np.ndarray, leader_raw: np.ndarray) -> np.ndarray:
        """Forward sonars (|phi| <= ``open_half_angle``) that see something other than the leader within
        ``open_lookahead`` [m] (outside the cones that may see the leader, or clearly shorter than the
        leader's predicted reading): an obstacle the formation is heading for, which the leader will turn for."""
        cfg = self.cfg
        ahead = np.abs(self.angles) <= cfg.open_half_angle
        other = ~leader_cone | (ranges < leader_raw - cfg.shadow_margin)
        return ahead & (ranges < cfg.open_lookahead) & other

    def _in_leader_way(self, pose: np.ndarray, ranges: np.ndarray, far: np.ndarray) -> np.ndarray:
        """(S,) bool: the sonars of ``far`` whose echo, placed on the sonar axis with the own dead-reckoned pose,
        lies ahead of the leader estimate (along its estimated heading, beyond ``open_leader_ahead`` [m]) and less
        than ``open_leader_strip`` [m] beside its centre line: an obstacle in the *leader's* way, which the leader
        will swerve round, not one beside it in the follower's own way (Form Change) [RECON, navfollow]."""
        cfg = self.cfg
        pts = echoes.echo_points(pose, ranges, far, self.angles, self.positions, math.inf)
        rel = pts - self.est.position
        c, s = math.cos(self.est.theta), math.sin(self.est.theta)
        ahead = rel[:, 0] * c + rel[:, 1] * s
        beside = -rel[:, 0] * s + rel[:, 1] * c
        with np.errstate(invalid="ignore"):
            return far & (ahead > cfg.open_leader_ahead) & (np.abs(beside) < cfg.open_leader_strip)

    def _yield_speed(self, t: float, ranges: np.ndarray, fired: np.ndarray, pose: np.ndarray) -> float:
        """Speed cap [m/s] of a follower whose neighbour in front brakes or reverses (``yield_speed`` > 0) [RECON,
        navfollow].

        Each guard sonar (:meth:`_guard_watch`, |phi| <= ``yield_half_angle``) keeps its last three readings and the
        own dead-reckoned pose at each. When the oldest was at formation distance (below its start reading +
        ``yield_window`` [m]: it saw the neighbour, not an obstacle approaching from afar) and the own heading turned
        by at most ``yield_turn_max`` [rad] over the window (a turning follower sweeps its cones over the body), the
        range change plus the own travel along the beam gives the speed of what it sees: v_seen = (own travel along
        the beam + dr) / dt / cos(phi). Below ``yield_speed`` [m/s] the follower matches it (down to
        -``guard_reverse``) for ``yield_hold`` [s] after the last such reading: a leader that stops at an obstacle
        and backs away closes the Triangle's 3.5 cm corner gap in 0.3 s, long before the Leader Estimate's 2 s
        window sees it slow. inf = no cap."""
        cfg = self.cfg
        if cfg.yield_speed <= 0.0:
            return math.inf
        hist, times, poses = self._yield_hist, self._yield_times, self._yield_pose
        new = fired & np.isfinite(ranges)
        hist[1:, new] = hist[:-1, new]
        hist[0, new] = ranges[new]
        times[1:, new] = times[:-1, new]
        times[0, new] = t
        poses[1:, new] = poses[:-1, new]
        poses[0, new] = np.asarray(pose, dtype=np.float64)[:3]
        if self._in_line() or t <= self._calibrate_until:
            return math.inf
        watch = self._guard_watch() & (np.abs(self.angles) <= cfg.yield_half_angle) & new
        span = times[0] - times[2]
        with np.errstate(invalid="ignore", divide="ignore"):
            ok = watch & (span > 0.0) & (hist[2] < self._start_min + cfg.yield_window)
            # a turning follower sweeps its cones over the neighbour's body: that range rate is no speed
            ok &= np.abs(np.angle(np.exp(1j * (poses[0, :, 2] - poses[2, :, 2])))) <= cfg.yield_turn_max
            # own dead-reckoned travel along each beam over the window (a static echo closes by exactly that)
            beam = poses[0, :, 2] + self.angles
            own = (poses[0, :, 0] - poses[2, :, 0]) * np.cos(beam) + (poses[0, :, 1] - poses[2, :, 1]) * np.sin(beam)
            seen = (own + hist[0] - hist[2]) / span / np.cos(self.angles)
        slow = ok & (seen < cfg.yield_speed)
        if slow.any():
            self._yield_until = t + cfg.yield_hold
            self._yield_v = float(np.clip(np.min(seen[slow]), -cfg.guard_reverse, cfg.v0))
        elif (ok & (seen >= cfg.yield_speed)).any():  # the neighbour moves again
            self._yield_v = min(cfg.v0, max(self._yield_v, float(np.min(seen[ok]))))
        return self._yield_v if t < self._yield_until else math.inf

    def _guard_watch(self) -> np.ndarray:
        """Forward sonars (|phi| < 70 deg) that saw a neighbour closer than ``guard_watch`` at the start."""
        return (np.abs(self.angles) < np.radians(70.0)) & (self._start_min < self.cfg.guard_watch)

    def _guard_short(self, ranges: np.ndarray) -> np.ndarray:
        """Guard sonars reading more than ``guard_margin`` + ``guard_band`` shorter than at the start."""
        cfg = self.cfg
        return self._guard_watch() & (ranges < self._start_min - cfg.guard_margin - cfg.guard_band)

    def _guard_speed(self, ranges: np.ndarray) -> float:
        """Speed cap [m/s] that keeps a follower off the robot in front of it [RECON].

        A forward sonar (|phi| < 70 deg) that saw a neighbour at the start and now reads more than
        ``guard_margin`` [m] shorter than then means that neighbour came closer than the formation
        puts it (the leader turning towards the follower, say): the speed is ramped from v0 down to
        0 over a further ``guard_band`` [m]. Nothing is capped while every such reading is normal.
        """
        cfg = self.cfg
        if self._in_line():  # in Line the start readings are not the formation; _line_gap_speed caps instead
            return math.inf
        watch = self._guard_watch()
        if not watch.any():
            return math.inf
        excess = float(np.max((self._start_min - cfg.guard_margin - ranges)[watch]))
        if excess <= 0.0:
            return math.inf
        # navfollow: with guard_reverse > 0 the ramp goes on below 0: the follower backs away (yields)
        return cfg.v0 * max(-cfg.guard_reverse / cfg.v0, 1.0 - excess / cfg.guard_band)

    def _in_line(self) -> bool:
        """Whether the follower is in Line behind its Form Change leader (after Form Change, before N-r)."""
        st = self.state
        return st.form_changed and not self._reconstructed and st.reconstruction is None

    def _line_gap(self, ranges: np.ndarray) -> float | None:
        """Centre-to-centre distance [m] to the Line leader measured by the own front sonars, or None.

        In Line the follower sits straight behind its Line leader, so its front group (|phi| < 20 deg
        for a Pioneer-1) measures the gap directly (s_i + along_i + ``echo_depth``), without the lag
        of the leader estimate when that leader slows down (F-mode near the goal) [RECON].
        """
        if not self._in_line() or not self.groups.front.any():
            return None
        centre = sonar.centre_ranges(ranges, self.angles, self.positions, self.cfg.echo_depth)
        d = float(np.min(centre[self.groups.front]))
        return d if d < self.state.d_ref + self.cfg.gate_max else None

    def _line_gap_speed(self, ranges: np.ndarray) -> float:
        """Forward speed cap [m/s] of a follower in Line, in every mode [RECON]:
        v0 (d - ``line_gap_stop``) / (d_ref - ``line_gap_stop``) with d = :meth:`_line_gap` -- the
        formation speed at the reference distance, 0 at ``line_gap_stop`` (centre to centre, in the
        same units). No cap outside Line or when the front sonars see nothing.
        """
        d = self._line_gap(ranges)
        if d is None:
            return math.inf
        stop = self.cfg.line_gap_stop + (self.cfg.chain_line_extra if self._chain else 0.0)  # navmulti2
        span = max(self.state.d_ref - stop, 1e-6)
        return self.cfg.v0 * max(0.0, (d - stop) / span)

    def _sweep_clear(self, points: np.ndarray, v: float, w: float) -> bool:
        """Whether the own body (``sweep_half_length`` x ``sweep_half_width`` [m] half sizes about the pose, grown by
        ``sweep_margin`` [m]) stays off every point of ``points`` ((P, 2), body frame [m], taken as static) along the
        arc of (v [m/s], omega [rad/s]) over ``sweep_time`` [s], checked at four instants; a point already within the
        margin is checked against the bare body (the follower may still move away from it) [RECON, navpassF]."""
        cfg = self.cfg
        hl, hw = cfg.sweep_half_length + cfg.sweep_margin, cfg.sweep_half_width + cfg.sweep_margin
        inside = (np.abs(points[:, 0]) < hl) & (np.abs(points[:, 1]) < hw)  # within the margin already: bare body
        hl = np.where(inside, cfg.sweep_half_length, hl)
        hw = np.where(inside, cfg.sweep_half_width, hw)
        for frac in (0.25, 0.5, 0.75, 1.0):
            tau = frac * cfg.sweep_time
            th = w * tau
            if abs(w) > 1e-9:
                x, y = v / w * math.sin(th), v / w * (1.0 - math.cos(th))
            else:
                x, y = v * tau, 0.0
            c, s = math.cos(th), math.sin(th)
            dx, dy = points[:, 0] - x, points[:, 1] - y
            px, py = c * dx + s * dy, -s * dx + c * dy
            if np.any((np.abs(px) < hl) & (np.abs(py) < hw)):
                return False
        return True

    def _sweep_remember(self, t: float, pose: np.ndarray, ranges: np.ndarray, fired: np.ndarray) -> None:
        """Keep the side sonars' (|phi| > 60 deg) fresh echoes nearer than ``sweep_range`` [m] for ``sweep_memory`` [s],
        on the sonar axis in the dead-reckoned world frame: a turn carries a neighbour seen beside into the blind
        sector between the side and the 30 deg sonars (45-75 deg of a Pioneer-1) [RECON, navpassF]."""
        cfg = self.cfg
        if cfg.sweep_memory <= 0.0:
            return
        side = fired & (np.abs(self.angles) > math.radians(60.0)) & np.isfinite(ranges) & (ranges < cfg.sweep_range)
        pts = echoes.echo_points(pose, ranges, side, self.angles, self.positions, math.inf)
        self._sweep_mem = [(tk, p) for tk, p in self._sweep_mem if t - tk <= cfg.sweep_memory]
        if side.any():
            self._sweep_mem.append((t, pts[side]))

    def _sweep_memory_points(self, pose: np.ndarray) -> np.ndarray:
        """(P, 2) the remembered side echoes (:meth:`_sweep_remember`) in the body frame of ``pose`` [m]."""
        if not self._sweep_mem:
            return np.zeros((0, 2))
        world = np.concatenate([p for _, p in self._sweep_mem]) - np.asarray(pose, dtype=np.float64)[:2]
        c, s = math.cos(float(pose[2])), math.sin(float(pose[2]))
        return np.stack([c * world[:, 0] + s * world[:, 1], -s * world[:, 0] + c * world[:, 1]], axis=1)

    def _sweep_filter(self, v: float, w: float, ranges: np.ndarray,
                      skip: np.ndarray | None = None, pose: np.ndarray | None = None) -> tuple[float, float]:
        """The swept-body guard (``sweep_time`` > 0) [RECON, navpassF]: (v [m/s], omega [rad/s]) when the arc it drives
        over ``sweep_time`` keeps the body off every echo nearer than ``sweep_range`` [m] (on its sonar's axis and, with
        ``sweep_spread`` > 0, at that fraction of the half cone either side; sonars in ``skip`` left out; with ``pose``
        also the remembered side echoes of :meth:`_sweep_remember`; taken as static: a neighbour that stops or a robot
        beside that the turn would sweep a corner into); otherwise the nearest command with v and omega scaled by 1,
        1/2, 1/4 or 0 whose arc is clear (least total scaling first, a kept turn before a kept speed), (0, 0) when none
        is. Unchanged when the guard is off or nothing is near."""
        cfg = self.cfg
        if cfg.sweep_time <= 0.0:
            return v, w
        near = np.isfinite(ranges) & (ranges < cfg.sweep_range)
        if skip is not None:
            near &= ~skip
        mem = self._sweep_memory_points(pose) if pose is not None else np.zeros((0, 2))
        if not near.any() and mem.shape[0] == 0:
            return v, w
        r = ranges[near]
        spread = cfg.sweep_spread * self.half_cone
        offsets = (0.0,) if spread <= 0.0 else (0.0, -spread, spread)
        ang = np.concatenate([self.angles[near] + k for k in offsets])
        pos = np.concatenate([self.positions[near]] * len(offsets))
        rr = np.concatenate([r] * len(offsets))
        points = np.concatenate([pos + rr[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1), mem])
        if self._sweep_clear(points, v, w):
            return v, w
        for sv, sw in _SWEEP_SCALES:
            if self._sweep_clear(points, sv * v, sw * w):
                return sv * v, sw * w
        return 0.0, 0.0


# (speed scale, turn scale) of the swept-body guard's fall-backs, least total scaling first, a kept turn first
_SWEEP_SCALES = sorted(
    ((sv, sw) for sv in (1.0, 0.5, 0.25, 0.0) for sw in (1.0, 0.5, 0.25, 0.0) if (sv, sw) != (1.0, 1.0)),
    key=lambda p: (2.0 - p[0] - p[1], -p[1]),
)
