"""Goal seeking with reactive avoidance for the formation leader (policy ``navigator-leader``).

[S0] gives only that L travels from its start to the goal (6, 0) m at v0 and avoids the obstacle;
the leader law is our reconstruction [RECON]: N-mode = head for the goal at v0 with a proportional
heading loop; A-mode = the same eight sub-modes as the followers (all sonars watch for obstacles,
there is no leader to track); N-s Keep Command after A-mode; F-mode = linear deceleration inside
``final_radius`` and a stop inside ``final_stop``. Units: m, rad, s.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from formation_env.kinematics import wrap_angle
from formation_env.policies.navigator import avoidance
from formation_env.policies.navigator.config import (
    A_FLAGS,
    FLAG_FINAL,
    FLAG_NF,
    FLAG_NS,
    MODE_NAMES,
    NavigatorConfig,
)
from formation_env.policies.navigator.leader_map import SonarGrid
from formation_env.types import SensorPacket


class LeaderNavigator:
    """State machine of the leader; ``step(packet)`` returns (v [m/s], omega [rad/s]).

    [RECON] The leader drives a formation whose followers sit a few centimetres behind it (the
    Triangle leaves 3.5 cm between L's rear and F2's front), so it avoids without braking and turns
    gently: in A-mode it keeps v0 and turns at ``leader_omega`` towards the side chosen on entering
    A-mode (the freer one, held until the obstacle is passed so that it does not dither); it reverses
    only when a front reading is below ``back_distance``. Its thresholds are longer than the
    followers' (nothing of the formation is in front of it): the distance needed to side-step a
    ``leader_clearance`` wide obstacle at turn radius v0 / leader_omega.
    """

    def __init__(self, config: NavigatorConfig) -> None:
        self.cfg = config
        self.team: frozenset[str] | None = None  # agents of the episode (``NavigatorLeaderPolicy.set_team``)

    def reset(self, packet: SensorPacket) -> None:
        cfg = self.cfg
        self.angles = np.asarray(packet.sonar_angles, dtype=np.float64)
        self.groups = avoidance.sonar_groups(self.angles)
        a = np.abs(self.angles)
        self.thresholds = np.where(
            a < np.radians(20.0), cfg.leader_detect_front,
            np.where(a < np.radians(70.0), cfg.leader_detect_diagonal, cfg.leader_detect_side),
        )
        self.flag = FLAG_NF
        self.command = (0.0, 0.0)
        self.a_command = (0.0, 0.0)
        self.keep_until = -math.inf
        self.back_until = -math.inf
        self.side = 0.0
        self.shape_code = int(packet.shape_code)
        self.goal_distance = math.nan
        self.arrived = False
        self.positions = np.asarray(packet.sonar_positions, dtype=np.float64).reshape(-1, 2)
        self._front = np.abs(self.angles) < np.radians(20.0)
        self.track_heading: float | None = None  # modelled heading of the followers [rad] (``leader_track_heading``)
        self.track_time = -math.inf
        self.corridor_side = 0.0  # +1 / -1 while side-stepping an obstacle in the corridor, 0 otherwise
        self.a_since = -math.inf  # when the leader last entered A-mode [s] (``leader_ramp_time``)
        # formation pass (``leader_pass``): the line frame (start -> goal), the sonar map, the chosen side
        self.start = np.asarray(packet.pose_estimate, dtype=np.float64)[:2].copy()
        self.half_cone = 0.5 * float(packet.cone_width)
        self.range_max = float(packet.range_max)
        self.grid: SonarGrid | None = None
        self.pass_side = 0.0  # +1: passing the obstacle on its left (the formation moves to +b), -1 right, 0 none
        self.pass_since = -math.inf
        self.lane = 0.0
        self.scale = 1.0  # 1: the formation's corridor is planned, 0: only L's own (no room for the formation)
        self.pass_end = -math.inf
        self.passed = False  # after a pass the goal is sought turning at up to ``leader_pass_omega``
        self.extent: tuple[float, float, float] | None = None  # (left, right, rear) of the formation [m]

    def step(self, packet: SensorPacket) -> tuple[float, float]:
        """The leader's command (v [m/s], omega [rad/s]) for this packet."""
        v, w = self._command(packet)
        if self.cfg.leader_track_heading > 0.0:
            v, w = self._track_cap(float(packet.time), float(np.asarray(packet.pose_estimate)[2]), v, w)
            self.command = (v, w)
        return v, w

    def _track_cap(self, t: float, theta: float, v: float, w: float) -> tuple[float, float]:
        """Turn no faster than the followers can follow [RECON] (``leader_track_heading`` > 0): L models its
        followers' heading as a first-order lag of its own, time constant T = ``_estimate_lag`` + d / v (the
        followers' heading-estimate lag, from their ``heading_window`` and ``speed_gain``, plus the time a
        follower d = ``leader_track_distance`` [m] behind needs to reach the point where L turned, at L's
        speed v), and caps omega so that its heading stays within ``leader_track_heading`` [rad] of that model."""
        cfg = self.cfg
        dt = t - self.track_time if math.isfinite(self.track_time) else 0.0
        self.track_time = t
        if self.track_heading is None:
            self.track_heading = theta
        if dt > 0.0:
            lag = self._estimate_lag(dt) + cfg.leader_track_distance / max(abs(v), 0.5 * cfg.v0)
            err = float(wrap_angle(theta - self.track_heading))
            self.track_heading = float(wrap_angle(self.track_heading + err * min(1.0, dt / lag)))
            lo = (float(wrap_angle(self.track_heading - theta)) - cfg.leader_track_heading) / dt
            hi = (float(wrap_angle(self.track_heading - theta)) + cfg.leader_track_heading) / dt
            w = float(np.clip(w, min(lo, 0.0), max(hi, 0.0)))
        return v, w

    def _estimate_lag(self, ts: float) -> float:
        """[s] the followers' heading-estimate lag at control period ``ts`` [s] (``LeaderEstimate``: the
        heading is differenced over ``heading_window`` samples and low-passed: window / 2 x Ts + Ts / speed_gain,
        1.5 s with the defaults)."""
        return 0.5 * self.cfg.heading_window * ts + ts / self.cfg.speed_gain

    def _command(self, packet: SensorPacket) -> tuple[float, float]:
        cfg = self.cfg
        t = float(packet.time)
        pose = np.asarray(packet.pose_estimate, dtype=np.float64)
        ranges = np.asarray(packet.sonar_ranges, dtype=np.float64)
        self.shape_code = int(packet.shape_code)
        goal = packet.goal
        if goal is not None and float(np.hypot(*(np.asarray(goal) - pose[:2]))) < cfg.final_stop:
            self.arrived = True
        if self.arrived:  # at the goal: stay stopped (no more avoidance manoeuvres)
            self.flag = FLAG_FINAL
            self.command = (0.0, 0.0)
            return 0.0, 0.0
        detected = avoidance.detect_obstacles(ranges, self.thresholds)
        if goal is not None:  # nothing beyond the goal matters (the followers stop there too)
            detected &= ranges < float(np.hypot(*(np.asarray(goal) - pose[:2]))) + cfg.final_radius
        if cfg.leader_corridor > 0.0:
            return self._corridor_step(t, pose, ranges, goal)
        if cfg.leader_pass and goal is not None:
            command = self._pass_step(t, pose, ranges, np.asarray(packet.sonar_fired, dtype=bool), goal)
            if command is not None:
                self.command = command
                return command
        flag = avoidance.classify(detected, self.groups, ranges, cfg.back_distance)
        if cfg.leader_no_back and (flag == avoidance.FLAG_BACK or t < self.back_until):
            flag = avoidance.FLAG_FRONT  # never reverse into the followers: turn on the spot (below)
        if t < self.back_until:
            flag = avoidance.FLAG_BACK
        elif flag == avoidance.FLAG_BACK:
            self.back_until = t + cfg.back_time
        previous = self.flag
        if flag is not None:
            if previous not in A_FLAGS and previous != FLAG_NS:
                self.side = self._free_side(detected, ranges, pose, goal)
                self.a_since = t
            command = self._avoid(flag, detected, ranges)
            if cfg.leader_ramp_time > 0.0 and flag != avoidance.FLAG_BACK:  # start gently: let the followers open
                command = (command[0], command[1] * min(1.0, (t - self.a_since) / cfg.leader_ramp_time))
            self.a_command = command
            self.flag = flag
        elif cfg.use_keep_command and (previous in A_FLAGS or (previous == FLAG_NS and t < self.keep_until)):
            if previous in A_FLAGS:
                self.keep_until = t + cfg.keep_time
            command = self.a_command
            self.flag = FLAG_NS
        else:
            command = self._seek(pose, goal, t)
        v, w = command
        if cfg.leader_no_back and flag is not None and bool(np.any(self._front & (ranges < cfg.back_distance))):
            v = 0.0  # too close ahead and no reversing: turn on the spot towards the chosen side
        if cfg.leader_open_speed > 0.0 and not cfg.leader_open_pass_only and self.flag != FLAG_NF \
                and self.flag != FLAG_FINAL and v > 0.0:
            v = max(v, cfg.leader_open_speed)  # avoiding: faster than the followers' estimate (they drop back)
        v = float(np.clip(v, -cfg.v_max, cfg.v_max))
        w = float(np.clip(w, -cfg.omega_max, cfg.omega_max))
        self.command = (v, w)
        return v, w

    def _corridor_step(self, t: float, pose: np.ndarray, ranges: np.ndarray,
                       goal: np.ndarray | None) -> tuple[float, float]:
        """Planned side-step [RECON] (``leader_corridor`` > 0): echoes of the forward sonars (|phi| <= 60 deg)
        within ``leader_lookahead`` [m] are placed in the leader's frame; while one lies ahead inside the
        corridor |y| < ``leader_corridor`` [m] the leader turns at ``leader_omega`` to the side chosen when it
        first saw it (away from the blocking echoes' mean lateral offset), at v0; once the corridor is free it
        holds its heading while a sonar on the obstacle's side still reads within ``leader_lookahead``, then
        seeks the goal again. A reading below ``back_distance`` straight ahead still stops it."""
        cfg = self.cfg
        dist_goal = math.inf if goal is None else float(np.hypot(*(np.asarray(goal) - pose[:2])))
        fwd = np.abs(self.angles) <= np.radians(60.0)
        valid = (ranges < cfg.leader_lookahead) & (ranges < dist_goal)
        px = self.positions[:, 0] + ranges * np.cos(self.angles)
        py = self.positions[:, 1] + ranges * np.sin(self.angles)
        block = fwd & valid & (px > 0.0) & (np.abs(py) < cfg.leader_corridor)
        front = np.abs(self.angles) < np.radians(20.0)
        if bool(np.any(front & (ranges < cfg.back_distance))):
            self.flag = avoidance.FLAG_BACK
            self.command = (0.0, 0.0)
            return 0.0, 0.0
        if block.any():
            if self.corridor_side == 0.0:  # the side that needs the shorter side-step (echoes seen so far)
                seen = valid & fwd & (px > 0.0)
                left_need, right_need = float(np.max(py[seen])), float(-np.min(py[seen]))
                self.corridor_side = 1.0 if left_need < right_need else -1.0
            self.flag = avoidance.FLAG_FRONT
            omega = self.corridor_side * cfg.leader_omega
            if goal is not None:  # never more than 60 deg off the goal bearing
                err = float(wrap_angle(pose[2] - math.atan2(goal[1] - pose[1], goal[0] - pose[0])))
                if err * self.corridor_side > np.radians(60.0):
                    omega = 0.0
            command = (cfg.v0, omega)
        elif self.corridor_side != 0.0 and bool(np.any(valid & (np.sign(self.angles) == -self.corridor_side))):
            self.flag = FLAG_NS
            command = (cfg.v0, 0.0)  # beside the obstacle: hold the heading until it is passed
        else:
            self.corridor_side = 0.0
            command = self._seek(pose, goal, t)
        self.command = command
        return command

    # ------------------------------------------------------------ formation pass [RECON]
    def _formation_extent(self) -> tuple[float, float, float]:
        """(left, right, rear) [m]: how far the formation's bodies reach left of, right of and behind L's
        centre line / centre in the design (slots of the episode's agents + ``leader_pass_body``)."""
        if self.extent is None:
            cfg = self.cfg
            slots = cfg.slots()
            if self.team is not None:
                slots = {a: xy for a, xy in slots.items() if a in self.team}
            # an opened follower (``open_distance``) keeps its bearing reference: every slot moves out along
            # its line to the leader by open_distance
            pts = []
            for xy in slots.values():
                r = math.hypot(xy[0], xy[1])
                k = (r + cfg.open_distance) / r if r > 1e-9 else 1.0
                pts.append((k * xy[0], k * xy[1]))
            ys = [xy[1] for xy in pts]
            xs = [xy[0] for xy in pts]
            body = cfg.leader_pass_body
            self.extent = (max(ys) + body, -min(ys) + body, -min(xs) + body)
        return self.extent

    def _line_frame(self, goal: np.ndarray) -> tuple[np.ndarray, float]:
        d = np.asarray(goal, dtype=np.float64) - self.start
        return self.start, float(math.atan2(d[1], d[0]))

    def _update_map(self, pose: np.ndarray, ranges: np.ndarray, fired: np.ndarray, goal: np.ndarray) -> None:
        cfg = self.cfg
        if self.grid is None:
            g = np.asarray(goal, dtype=np.float64)
            lo = np.minimum(self.start, g) - cfg.leader_pass_lookahead - 1.0
            hi = np.maximum(self.start, g) + cfg.leader_pass_lookahead + 1.0
            self.grid = SonarGrid((lo[0], hi[0]), (lo[1], hi[1]), cfg.leader_map_cell, cfg.leader_pass_lookahead,
                                  cfg.leader_map_cell)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        for i in np.flatnonzero(fired):
            px, py = self.positions[i]
            origin = pose[:2] + np.array([c * px - s * py, s * px + c * py])
            self.grid.update(origin, float(pose[2] + self.angles[i]), float(ranges[i]), self.half_cone,
                             self.range_max)

    def _push(self, cells: np.ndarray, side: float, lane: float) -> float:
        """The lane (lateral offset b [m] of L's centre in the line frame) nearest ``lane`` towards ``side`` at
        which the formation's corridor (its extent + ``leader_pass_margin``) holds no occupied cell."""
        left, right, _ = self._formation_extent()
        if self.scale <= 0.0:  # no room for the formation: L's own body only (its followers Form Change)
            own = self.cfg.leader_pass_body
            left, right = own, own
        m = self.cfg.leader_pass_margin * self.scale + 0.5 * self.cfg.leader_map_cell
        for _ in range(100):
            inside = (cells[:, 1] > lane - right - m) & (cells[:, 1] < lane + left + m)
            if not inside.any():
                return lane
            lane = (float(np.max(cells[inside, 1])) + right + m if side > 0
                    else float(np.min(cells[inside, 1])) - left - m)
            if abs(lane) > self.cfg.leader_pass_max_lane:
                return math.copysign(math.inf, side)
        return lane

    def _goal_corridor_clear(self, occ: np.ndarray, pose: np.ndarray, goal: np.ndarray) -> bool:
        """Whether no occupied cell lies in the formation's corridor (extent + ``leader_pass_margin``) along
        the straight line from L to its goal, from the formation's depth behind L up to the goal."""
        if occ.size == 0:
            return True
        left, right, rear = self._formation_extent()
        m = self.cfg.leader_pass_margin + 0.5 * self.cfg.leader_map_cell
        frame = _goal_frame(occ, pose, goal)
        if frame is None:
            return True
        along, lateral, dist = frame
        hit = (along > -rear) & (along < dist) & (lateral > -right - m) & (lateral < left + m)
        return not bool(hit.any())

    def _pass_scales(self) -> tuple[float, ...]:
        """Corridors a pass plans, first choice first: 1 = the formation's, 0 = L's own body only
        (``leader_pass_own``: L leaves the obstacle to its followers, which Form Change as in [S0]); a scale
        between scales the formation's margin (``leader_pass_tight``)."""
        if self.cfg.leader_pass_own:
            return (0.0,)
        # ``leader_pass_tight``: before giving up the formation's corridor, try it with half the margin
        return (1.0, 0.5, 0.0) if self.cfg.leader_pass_tight else (1.0, 0.0)

    def _own_strip_blocked(self, occ: np.ndarray, pose: np.ndarray, goal: np.ndarray) -> bool:
        """Whether an occupied map cell lies in L's own swept strip (half width ``leader_pass_body`` [m]) along
        the straight line from L to its goal, within ``leader_pass_trigger`` [m] ahead (``leader_pass_confirm``):
        the front sonars' cones are 30 deg wide, so both reading short says only that something lies within
        +-15 deg, not that it is in L's way."""
        if occ.size == 0:
            return False
        frame = _goal_frame(occ, pose, goal)
        if frame is None:
            return False
        along, lateral, dist = frame
        ahead = min(self.cfg.leader_pass_trigger, dist)
        return bool(np.any((along > 0.0) & (along < ahead) & (np.abs(lateral) < self.cfg.leader_pass_body)))

    def _pass_step(self, t: float, pose: np.ndarray, ranges: np.ndarray, fired: np.ndarray,
                   goal: np.ndarray) -> tuple[float, float] | None:
        """Formation pass [RECON] (``leader_pass``): when both front sonars see an obstacle within
        ``leader_pass_trigger`` [m] (nearer than the goal), the leader plans a lane beside it from its sonar map
        wide enough for the whole formation (design extent + ``leader_pass_margin``) on the side needing the
        shorter step, and pursues it at v0 turning at most ``leader_pass_omega``; it keeps the lane while map
        cells within the formation's depth behind it and ``leader_pass_lookahead`` ahead need it, then returns
        to the start-goal line. None: no pass (the reactive leader below acts)."""
        cfg = self.cfg
        self._update_map(pose, ranges, fired, goal)
        origin, phi = self._line_frame(goal)
        cp, sp = math.cos(phi), math.sin(phi)
        rel = pose[:2] - origin
        a_l, b_l = float(rel[0] * cp + rel[1] * sp), float(-rel[0] * sp + rel[1] * cp)
        a_goal = float(np.dot(np.asarray(goal) - origin, [cp, sp]))
        dist_goal = float(np.hypot(*(np.asarray(goal) - pose[:2])))
        _, _, rear = self._formation_extent()
        occ = self.grid.occupied(cfg.leader_map_threshold)
        if occ.size:
            d = occ - origin
            cells = np.stack([d[:, 0] * cp + d[:, 1] * sp, -d[:, 0] * sp + d[:, 1] * cp], axis=-1)
            window = (cells[:, 0] > a_l - rear) & (cells[:, 0] < a_l + cfg.leader_pass_lookahead)
            cells = cells[window & (cells[:, 0] < a_goal + cfg.final_radius)]
        else:
            cells = np.zeros((0, 2))
        if self.pass_side == 0.0:
            front = np.abs(self.angles) < np.radians(20.0)
            near = (ranges < cfg.leader_pass_trigger) & (ranges < dist_goal)
            if not (front.any() and bool(np.all(near[front]))):
                return None
            if cfg.leader_pass_confirm and not self._own_strip_blocked(occ, pose, goal):
                return None
            if cfg.leader_pass_cone and not self._cones_block_strip(pose, ranges, goal):
                return None
            chosen = self._choose_pass(cells)
            if chosen is None:
                return None
            self.pass_side, self.pass_since, self.lane = chosen[0], t, chosen[1]
        elif cfg.leader_pass_replan and t - self.pass_since < cfg.leader_pass_delay:
            chosen = self._choose_pass(cells)  # still holding the heading: the map has filled in, choose again
            if chosen is not None:
                self.pass_side, self.lane = chosen
        for scale in self._pass_scales():  # what the map needs now (phantom echoes clear up): the formation's first
            self.scale = scale
            lane = self._push(cells, self.pass_side, 0.0)
            if math.isfinite(lane):
                self.lane = lane
                break
        clear = self.lane == 0.0 or self._goal_corridor_clear(occ, pose, goal)
        if clear and t - self.pass_since >= cfg.leader_pass_delay:
            # passed (the straight way to the goal is wide enough for the formation): head for the goal
            self.pass_side = 0.0
            self.passed = True
            self.pass_end = t
            return None
        front = np.abs(self.angles) < np.radians(20.0)
        if bool(np.any(front & (ranges < cfg.back_distance))):  # too close: turn on the spot towards the lane
            self.flag = avoidance.FLAG_BACK
            return 0.0, self.pass_side * cfg.leader_pass_omega
        cap = cfg.leader_pass_max_heading
        delaying = t - self.pass_since < cfg.leader_pass_delay
        if delaying and cfg.leader_pass_clear and not self._heading_clear(occ, pose, float(pose[2])):
            delaying = False  # the obstacle is within the pursuit distance in L's own way: turn now
        if delaying:  # straight on at half speed while the followers open up
            cap = 0.0
        psi = float(np.clip(math.atan2(self.lane - b_l, cfg.leader_pass_pursuit), -cap, cap))
        if cfg.leader_pass_clear and not delaying:
            psi = self._clear_psi(occ, pose, phi, psi)
        err = float(wrap_angle(phi + psi - pose[2]))
        omega = float(np.clip(cfg.leader_heading_gain * err, -cfg.leader_pass_omega, cfg.leader_pass_omega))
        self.flag = avoidance.FLAG_FRONT if self.lane != 0.0 else FLAG_NS
        v = (cfg.leader_open_speed if cfg.leader_open_speed > 0.0 else cfg.v0) * max(0.0, math.cos(err))
        if occ.size:  # slow down before a cell in L's own way (a tighter turn at the same turn rate)
            u = np.array([math.cos(pose[2]), math.sin(pose[2])])
            dd = occ - pose[:2]
            along = dd @ u
            lateral = np.abs(dd[:, 0] * u[1] - dd[:, 1] * u[0])
            mine = (along > 0.0) & (lateral < cfg.leader_pass_body + 0.05)
            if mine.any():
                free = float(np.min(along[mine]))
                v *= float(np.clip((free - cfg.leader_pass_stop) / cfg.leader_pass_slow, 0.2, 1.0))
        if dist_goal < cfg.final_radius:
            v *= float(np.clip((dist_goal - cfg.final_stop) / (cfg.final_radius - cfg.final_stop), 0.0, 1.0))
        return v, omega

    def _choose_pass(self, cells: np.ndarray) -> tuple[float, float] | None:
        """(side, lane [m]) of a pass: the formation's corridor where it fits, else L's own (``_pass_scales``); the
        side needing the shorter step (or ``leader_pass_side`` where feasible); ``self.scale`` is left at the
        corridor chosen. None: no lane on either side."""
        cfg = self.cfg
        for scale in self._pass_scales():  # the formation's corridor; where there is no room for it, L's own
            self.scale = scale
            lanes = {side: self._push(cells, side, 0.0) for side in (1.0, -1.0)}
            side = 1.0 if abs(lanes[1.0]) <= abs(lanes[-1.0]) else -1.0
            if cfg.leader_pass_side != 0.0 and math.isfinite(lanes[math.copysign(1.0, cfg.leader_pass_side)]):
                side = math.copysign(1.0, cfg.leader_pass_side)
            if math.isfinite(lanes[side]):
                break
        if not math.isfinite(lanes[side]):
            return None
        return side, lanes[side]

    # ------------------------------------------------------------ navpassL: the pass clears the obstacle [RECON]
    def _heading_clear(self, occ: np.ndarray, pose: np.ndarray, heading: float) -> bool:
        """Whether no occupied map cell lies in L's own strip (half width ``leader_pass_body`` + half a cell [m])
        along ``heading`` [rad] from L, between L and ``leader_pass_pursuit`` [m] ahead (``leader_pass_clear``)."""
        if occ.size == 0:
            return True
        cfg = self.cfg
        u = np.array([math.cos(heading), math.sin(heading)])
        d = occ - pose[:2]
        along = d @ u
        lateral = np.abs(d[:, 0] * u[1] - d[:, 1] * u[0])
        half = cfg.leader_pass_body + 0.5 * cfg.leader_map_cell
        return not bool(np.any((along > 0.0) & (along < cfg.leader_pass_pursuit) & (lateral < half)))

    def _clear_psi(self, occ: np.ndarray, pose: np.ndarray, phi: float, psi: float) -> float:
        """The pursuit heading ``psi`` [rad] (off the start-goal line ``phi``) turned in 5 deg steps towards the pass
        side until L's own strip along it is free over the pursuit distance (``_heading_clear``), at most 90 deg off
        the line; the most turned heading where none is free."""
        step = math.radians(5.0) * self.pass_side
        limit = 0.5 * math.pi
        h = psi
        while abs(h) <= limit + 1e-9:
            if self._heading_clear(occ, pose, phi + h):
                return h
            h += step
        return math.copysign(limit, self.pass_side)

    def _cones_block_strip(self, pose: np.ndarray, ranges: np.ndarray, goal: np.ndarray) -> bool:
        """Whether the latest readings prove an obstacle in L's own strip (``leader_pass_cone``): half width
        ``leader_pass_body`` [m] along the straight line from L to its goal, from L to ``leader_pass_trigger`` [m]
        ahead (at most the goal). A reading r < range_max puts the echo somewhere on its cone's arc at r; the arc's
        points that another transducer's cone contains nearer than that transducer's reading by more than
        ``leader_pass_cone_tol`` [m] are free, the rest are the echo's candidates. Blocked: one front cone's
        candidates all lie in the strip, or the two front cones' candidates cannot both lie on one side of it (the
        segment between two echoes of one convex obstacle then crosses the strip)."""
        cfg = self.cfg
        g = np.asarray(goal, dtype=np.float64) - pose[:2]
        dist = float(np.hypot(g[0], g[1]))
        if dist < 1e-6:
            return False
        u = g / dist
        ahead = min(cfg.leader_pass_trigger, dist)
        body = cfg.leader_pass_body
        c, s = math.cos(pose[2]), math.sin(pose[2])
        origins = pose[:2] + self.positions @ np.array([[c, s], [-s, c]])
        dirs = pose[2] + self.angles
        offsets = np.linspace(-self.half_cone, self.half_cone, 31)
        sides: list[tuple[bool, bool]] = []
        for i in np.flatnonzero(self._front):
            r = float(ranges[i])
            if not (r < self.range_max and r < ahead):
                return False  # a front cone without an echo in reach: the pair test cannot hold
            b = dirs[i] + offsets
            pts = origins[i] + r * np.stack([np.cos(b), np.sin(b)], axis=-1)
            keep = np.ones(len(pts), dtype=bool)
            for j in range(len(self.angles)):
                if j == i:
                    continue
                d = pts - origins[j]
                off = np.abs(np.arctan2(d[:, 1], d[:, 0]) - dirs[j])
                off = np.abs((off + math.pi) % (2.0 * math.pi) - math.pi)
                nearer = np.hypot(d[:, 0], d[:, 1]) < float(ranges[j]) - cfg.leader_pass_cone_tol
                keep &= ~((off <= self.half_cone) & nearer)
            pts = pts[keep]
            if pts.size == 0:
                return False  # the readings contradict each other (a specular echo): no proof
            d = pts - pose[:2]
            along = d @ u
            lateral = -d[:, 0] * u[1] + d[:, 1] * u[0]
            if not bool(np.all((along > 0.0) & (along < ahead))):
                return False
            if bool(np.all(np.abs(lateral) < body)):
                return True
            sides.append((bool(np.any(lateral >= body)), bool(np.any(lateral <= -body))))
        if len(sides) != 2:
            return False
        return not ((sides[0][0] and sides[1][0]) or (sides[0][1] and sides[1][1]))

    def _free_side(self, detected: np.ndarray, ranges: np.ndarray, pose: np.ndarray, goal: np.ndarray | None) -> float:
        """+1 turn left / -1 right: away from the detections' mean bearing (towards the goal on a tie)."""
        mean = float(np.mean(self.angles[detected])) if detected.any() else 0.0
        if abs(mean) > np.radians(5.0):
            return -1.0 if mean > 0 else 1.0
        if goal is not None:
            err = float(wrap_angle(math.atan2(goal[1] - pose[1], goal[0] - pose[0]) - pose[2]))
            if abs(err) > np.radians(5.0):
                return 1.0 if err > 0 else -1.0
        left = float(np.max(ranges[self.groups.left])) if self.groups.left.any() else 0.0
        right = float(np.max(ranges[self.groups.right])) if self.groups.right.any() else 0.0
        return 1.0 if left >= right else -1.0

    def _avoid(self, flag: int, detected: np.ndarray, ranges: np.ndarray) -> tuple[float, float]:
        cfg = self.cfg
        if flag == avoidance.FLAG_BACK:
            return -cfg.v_back, 0.0
        if flag == avoidance.FLAG_LEFT_RIGHT:
            return avoidance.avoidance_command(flag, ranges, self.groups, self.thresholds, cfg, detected)
        if flag in (avoidance.FLAG_LEFT, avoidance.FLAG_RIGHT):  # beside it: turn away by the intrusion only
            side = np.abs(self.angles) >= np.radians(70.0)  # only what it would brush turns it
            group = (self.groups.left if flag == avoidance.FLAG_LEFT else self.groups.right) & side
            if not group.any():
                return cfg.v0, 0.0
            intrusion = float(np.max(np.where(detected, self.thresholds - ranges, 0.0)[group]))
            turn = min(cfg.leader_omega, cfg.k_side * cfg.leader_omega * max(intrusion, 0.0) / 0.1)
            return cfg.v0, -turn if flag == avoidance.FLAG_LEFT else turn
        return cfg.v0, self.side * cfg.leader_omega

    def _seek(self, pose: np.ndarray, goal: np.ndarray | None, t: float = 0.0) -> tuple[float, float]:
        cfg = self.cfg
        self.flag = FLAG_NF
        if goal is None:
            return cfg.v0, 0.0
        dx, dy = float(goal[0] - pose[0]), float(goal[1] - pose[1])
        dist = math.hypot(dx, dy)
        self.goal_distance = dist
        aim = math.atan2(dy, dx)
        if self.passed:  # back onto the start-goal line (the formation arrives straight), at most to the goal
            origin, phi = self._line_frame(goal)
            cp, sp = math.cos(phi), math.sin(phi)
            rel = pose[:2] - origin
            a_l, b_l = float(rel[0] * cp + rel[1] * sp), float(-rel[0] * sp + rel[1] * cp)
            a_goal = float(np.dot(np.asarray(goal) - origin, [cp, sp]))
            ahead = min(cfg.leader_pass_pursuit, a_goal - a_l)
            if ahead > 0.05:
                aim = phi + math.atan2(-b_l, ahead)
        err = float(wrap_angle(aim - pose[2]))
        cap = max(cfg.leader_omega, cfg.leader_pass_omega) if self.passed else cfg.leader_omega
        omega = float(np.clip(cfg.leader_heading_gain * err, -cap, cap))
        v = cfg.v0 * max(0.0, math.cos(err))
        if self.passed and t - self.pass_end < cfg.leader_settle_time:
            v *= cfg.leader_settle_speed  # the followers close up after a pass: give them the way to do it
        if dist < cfg.final_radius:
            self.flag = FLAG_FINAL
            v *= float(np.clip((dist - cfg.final_stop) / (cfg.final_radius - cfg.final_stop), 0.0, 1.0))
            if dist < cfg.final_stop:
                return 0.0, 0.0
        return v, omega

    def status(self) -> dict[str, Any]:
        return {
            "mode_flag": int(self.flag),
            "mode": MODE_NAMES.get(self.flag, str(self.flag)),
            "shape_code": int(self.shape_code),
            "leader": None,
            "goal_distance": float(self.goal_distance),
            "v_cmd": float(self.command[0]),
            "omega_cmd": float(self.command[1]),
        }


def _goal_frame(occ: np.ndarray, pose: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray, float] | None:
    """Map cells ``occ`` (K, 2) [m] in the frame of the straight line from L (``pose``) to its goal: distance
    along it and to its left [m], with the goal's distance [m]; ``None`` when L is at its goal."""
    g = np.asarray(goal, dtype=np.float64) - pose[:2]
    dist = float(np.hypot(g[0], g[1]))
    if dist < 1e-6:
        return None
    u = g / dist
    d = occ - pose[:2]
    return d[:, 0] * u[0] + d[:, 1] * u[1], -d[:, 0] * u[1] + d[:, 1] * u[0], dist
