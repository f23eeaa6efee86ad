"""Mode Decision and the mode state machines of [S0] (Fig. 3 previous, Fig. 5 proposed).

Follower, each control step (Fig. 5):

* **Mode Decision**: an obstacle seen by a non-tracking sonar (or by a tracking sonar, closer than
  the predicted leader) -> **A-mode** with its sub-mode; otherwise **N-mode**; **F-mode** when the
  leader estimate is near the goal and nothing is detected.
* **A-mode**: on entry, *Form Change* when judged (a detection ahead -- a front sub-mode, or any
  sonar within 70 deg of the heading -- by a follower that has a Line leader configured and is
  still in its original shape): new leader, Line references, new
  tracking sonars, then *Wait* (stand still ``wait_time``). Then the sub-mode command. Leader
  estimate by *Move Prediction* (Eq. 6), tracking set by *Sonar Prediction* (Eqs. 4-5).
* **N-mode / Nav Select**: N-s-mode (*Keep Command*: hold the last A command for ``keep_time``) right
  after A-mode; N-r-mode (*Position Approach*, Eqs. 7-9) once a Form-Changed follower has been
  clear of obstacles long enough; N-f-mode (*Leader Estimate* + *Adaptive Sonar Assignment* + SMI)
  otherwise.

A request the env refuses (a leader cycle or one slot for two followers blocked at once; the env
grants the lower follower index, ``formation_change``) shows in the next packet, which still has the
old leader and shape code: a refused Form Change is undone (the follower keeps its role and its
leader estimate and goes on avoiding in A-mode, as the previous method would; it may ask again at
its next A-mode entry), a refused N-r request is asked again every ``RETRY_TIME`` while the
follower carries on with N-r.

The previous algorithm (Fig. 3) is the same machine with the four switches of
:class:`NavigatorConfig` off: no N-s, no Form Change / N-r, the tracking set and the leader estimate
frozen outside N-f. Units: m, rad, s.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from formation_env.kinematics import wrap_angle
from formation_env.policies.navigator import avoidance, echoes, sonar
from formation_env.policies.navigator.config import (
    A_FLAGS,
    FLAG_BACK,
    FLAG_FINAL,
    FLAG_FRONT,
    FLAG_LEFT_FRONT_RIGHT,
    FLAG_NF,
    FLAG_NR,
    FLAG_NS,
    MODE_NAMES,
    NavigatorConfig,
)
from formation_env.policies.navigator.estimate import (
    LeaderEstimate,
    fix_from_measurement,
)
from formation_env.policies.navigator.guards import GuardMixin
from formation_env.policies.navigator.reform import FormChangeMixin, Reconstruction
from formation_env.policies.navigator.smi import smi_command
from formation_env.types import FormationChange, SensorPacket


@dataclass
class _Timers:
    keep_until: float = -math.inf
    wait_until: float = -math.inf
    back_until: float = -math.inf
    lfr_since: float | None = None
    last_near: float = -math.inf
    last_fix: float = 0.0


@dataclass
class FollowerState:
    """Everything a follower remembers between steps (exposed for tests)."""

    leader: str
    d_ref: float
    gamma_ref: float
    shape_code: int
    flag: int = FLAG_NF
    n_l: int = 0
    n_u: int = 0
    command: tuple[float, float] = (0.0, 0.0)
    a_command: tuple[float, float] = (0.0, 0.0)
    form_changed: bool = False
    form_change_time: float = math.nan
    anchor_theta: float | None = None  # theta_f(t_k1 - 1) of Eq. 5
    anchor_set: tuple[int, int] = (0, 0)  # (n_l, n_u) at t_k1
    reconstruction: Reconstruction | None = None
    d_eq3: float = math.nan
    gamma_eq3: float = math.nan
    timers: _Timers = field(default_factory=_Timers)


class FollowerNavigator(FormChangeMixin, GuardMixin):
    """The follower side of the navigator; ``step(packet)`` returns (v [m/s], omega [rad/s]).

    Form Change and Position Approach live in :mod:`.reform`, the sonar guards in :mod:`.guards`.
    """

    def __init__(self, config: NavigatorConfig) -> None:
        self.cfg = config
        self.team: frozenset[str] | None = None  # agents of the episode (``NavigatorPolicy.set_team``)
        self.events: list[tuple[float, str]] = []
        self._request: FormationChange | None = None
        self._pending: FormationChange | None = None  # popped by the runner, not yet seen granted/refused
        self._undo: tuple[Any, ...] | None = None  # what a refused Form Change restores
        self._retry: tuple[FormationChange, float] | None = None  # refused N-r request, asked again at [s]
        self.refusals = 0
        self._event: str | None = None

    # ------------------------------------------------------------------ setup
    def reset(self, packet: SensorPacket) -> None:
        cfg = self.cfg
        self.agent = packet.agent
        self.dt = float(packet.dt)
        self.angles = np.asarray(packet.sonar_angles, dtype=np.float64)
        self.positions = np.asarray(packet.sonar_positions, dtype=np.float64).reshape(-1, 2)
        self.groups = avoidance.sonar_groups(self.angles)
        self.caps = avoidance.detection_thresholds(self.angles, cfg)
        self._start_min = np.asarray(packet.sonar_ranges, dtype=np.float64).copy()
        self._design_calibrated = False
        self._calibrate_until = float(packet.time) + cfg.calibration_time
        self.thresholds = avoidance.calibrated_thresholds(self.caps, self._start_min, cfg.calibration_margin,
                                                          cfg.detect_floor)
        self.half_cone = 0.5 * float(packet.cone_width)
        self.along = self.positions[:, 0] * np.cos(self.angles) + self.positions[:, 1] * np.sin(self.angles)
        if packet.leader is None:
            raise ValueError(f"{packet.agent}: FollowerNavigator needs a packet with a leader")
        self.original = (
            packet.leader,
            float(packet.reference_distance),
            float(packet.reference_bearing),
            int(packet.shape_code) or cfg.triangle_shape_code,
        )
        self.state = FollowerState(
            leader=self.original[0],
            d_ref=self.original[1],
            gamma_ref=self.original[2],
            shape_code=self.original[3],
        )
        self.est = LeaderEstimate(cfg.heading_window, cfg.heading_min_travel, cfg.speed_gain, cfg.v0, self.dt,
                                  max_turn_rate=cfg.estimate_turn_rate, v_cap=cfg.v0)
        pose = np.asarray(packet.pose_estimate, dtype=np.float64)
        # [S0 IV]: the robots start in formation; what they detect first is taken to be the leader.
        theta0 = self._start_heading(pose, packet.goal)
        self.est.reset(
            fix_from_measurement(np.array([pose[0], pose[1], theta0]), self.state.d_ref, self.state.gamma_ref),
            theta0, cfg.v0
        )
        self.state.n_l, self.state.n_u = sonar.assign_sonars(
            self.angles, self.state.gamma_ref, cfg.assign_half_width
        )
        self.state.timers.last_fix = float(packet.time)
        self.slots = cfg.slots()
        if self._second_rank():  # F3 / F4 of the wedge
            self._calibrate_until = float(packet.time) + cfg.chain_calibration_time
            self._design_calibrated = not cfg.chain_calibrate_design  # no design readings unless asked
        self._line_rel = np.zeros(2)
        self.prev_theta = float(pose[2])
        self.events = []
        self._request = None
        self._pending = None
        self._undo = None
        self._retry = None
        self.refusals = 0
        self._event = None
        self._reconstructed = False
        self._free_side = 1.0
        self._tail_extra = 0.0  # [s] extra Wait of a Form Change behind the tail of a column (reform)
        self._tail_line = False  # the Form Change lined up behind the tail of a column, not its first choice
        self._tail_shift: np.ndarray | None = None  # [m] N-r's tail margin in P, unit vector outwards (reform)
        self._tail_kept = 0.0  # [m] the part of that margin still in P (reform._tail_fit)
        self._chain = False  # the Form Change lined up behind the own (second-rank) leader (reform)
        self._course: deque[tuple[float, float, float]] = deque()  # (t, x, y) own dead-reckoned track (reform)
        self._ranges = np.full(self.angles.size, float(packet.range_max))
        self._detected = np.zeros(self.angles.size, dtype=bool)
        self._time = float(packet.time)
        self._far_seen = -math.inf
        self._opened = 0.0  # [m] the opening added to d_ref now (``open_close_rate`` ramps it down)
        self._stalled_since: float | None = None
        self._slow_since: float | None = None  # [s] since when N-f commands standstill (chain_stall_slow)
        self._range_max = float(packet.range_max)
        self._echoes = (None if cfg.static_echo_age <= 0.0 else
                        echoes.StaticEchoMemory(2.0 * cfg.static_echo_age, cfg.static_echo_age,
                                                0.5 * cfg.v0 * cfg.static_echo_age))
        self._static = np.zeros(self.angles.size, dtype=bool)
        self._guard_cap = math.inf  # [m/s] the guard's speed cap of the latest N-f step (status)
        self._yield_hist = np.full((3, self.angles.size), np.nan)  # last three readings per sonar [m] (guards)
        self._yield_times = np.full((3, self.angles.size), np.nan)  # their times [s]
        self._yield_pose = np.full((3, self.angles.size, 3), np.nan)  # the own (x, y, theta) then [m, rad]
        self._yield_until = -math.inf
        self._yield_v = math.inf
        self._sweep_mem: list[tuple[float, np.ndarray]] = []  # remembered side echoes (guards, navpassF)

    # ---------------------------------------------------------------- helpers
    def _start_heading(self, pose: np.ndarray, goal: Any) -> float:
        """The formation's heading [rad] at the start: the leader's bearing to its goal (the leader heads for
        it), from where the references put the leader; the own heading without a goal or with
        ``start_heading_goal`` off. [S0] IV puts the robots in formation, own heading = formation heading;
        with jittered starts the own heading is up to the jitter off, and a leader estimate rotated by it
        sits 0.05 m beside the leader per 5 deg at 0.6 m [RECON]."""
        theta = float(pose[2])
        if not self.cfg.start_heading_goal or goal is None or not np.all(np.isfinite(goal)):
            return theta
        for _ in range(3):  # the leader's place depends on the heading it is laid out in
            lead = fix_from_measurement(np.array([pose[0], pose[1], theta]), self.state.d_ref, self.state.gamma_ref)
            to_goal = np.asarray(goal, dtype=np.float64)[:2] - lead
            if float(np.hypot(*to_goal)) < 1e-6:
                return float(pose[2])
            theta = math.atan2(float(to_goal[1]), float(to_goal[0]))
        return theta if abs(float(wrap_angle(theta - pose[2]))) <= self.cfg.start_heading_max else float(pose[2])

    def _design_readings(self) -> np.ndarray:
        """(S,) raw reading [m] each sonar would give of the neighbours standing in their design slots
        (``cfg.slots()``, the episode's agents only; each a disc of ``design_radius``), the follower in its own
        slot facing the formation's heading; inf where no neighbour is in a cone [RECON].

        With jittered starts the robots do not start in formation: a neighbour that starts farther than
        designed comes closer as the formation settles, and the start readings alone would take it for an
        obstacle (threshold) or a robot closing in (guard)."""
        out = np.full(self.angles.size, np.inf)
        if self.agent not in self.slots:
            return out
        mine = np.asarray(self.slots[self.agent], dtype=np.float64)
        for other, xy in self.slots.items():
            if other == self.agent or (self.team is not None and other not in self.team):
                continue
            rel = np.asarray(xy, dtype=np.float64) - mine
            raw = sonar.predicted_readings(float(np.hypot(*rel)), math.atan2(rel[1], rel[0]), self.angles,
                                           self.positions, self.half_cone, self.cfg.design_radius)
            out = np.minimum(out, raw)
        return out

    def _leader_geometry(self, pose: np.ndarray) -> tuple[float, float]:
        rel = self.est.position - pose[:2]
        d = float(np.hypot(rel[0], rel[1]))
        g = float(wrap_angle(math.atan2(rel[1], rel[0]) - pose[2]))
        return d, g

    def _set_mask(self) -> np.ndarray:
        idx = np.arange(self.angles.size)
        return (idx >= self.state.n_l) & (idx <= self.state.n_u)

    def _exclusion_mask(self, bearing: float) -> np.ndarray:
        """Sonars that may see the leader's body: the tracking set plus those near its bearing."""
        idx = np.arange(self.angles.size)
        near = np.abs(wrap_angle(self.angles - bearing)) <= self.cfg.exclude_half_width
        return ((idx >= self.state.n_l) & (idx <= self.state.n_u)) | near

    def _gate(self, t: float) -> float:
        cfg = self.cfg
        return min(cfg.gate_max, cfg.gate + cfg.gate_growth * max(0.0, t - self.state.timers.last_fix))

    def _log(self, t: float, text: str) -> None:
        self.events.append((t, text))
        self._event = text if self._event is None else f"{self._event}; {text}"

    def _leave_nf(self) -> None:
        """Anchors of Sonar Prediction (t_k1) and Move Prediction (t_k2) when N-f is left."""
        self.state.anchor_theta = self.prev_theta
        self.state.anchor_set = (self.state.n_l, self.state.n_u)

    def _predict_outside_nf(self, pose: np.ndarray) -> None:
        cfg = self.cfg
        # a chain in Line holds its leader's estimate: that leader is the blocked one that stops (reform)
        if cfg.use_move_prediction and not (self._chain and cfg.chain_keep_estimate and self._in_line()):
            self.est.move_predict()
        if cfg.use_sonar_prediction and self.state.anchor_theta is not None:
            dtheta = float(wrap_angle(pose[2] - self.state.anchor_theta))
            self.state.n_l, self.state.n_u = sonar.sonar_prediction(
                *self.state.anchor_set, dtheta, self.angles
            )

    # ------------------------------------------------------------------- step
    def step(self, packet: SensorPacket) -> tuple[float, float]:
        cfg = self.cfg
        st = self.state
        tm = st.timers
        t = float(packet.time)
        pose = np.asarray(packet.pose_estimate, dtype=np.float64)
        ranges = np.asarray(packet.sonar_ranges, dtype=np.float64)
        fired = np.asarray(packet.sonar_fired, dtype=bool)
        self._event = None
        self._answer(packet, t, pose)
        st = self.state  # a refused Form Change restores the state from before it
        tm = st.timers
        if t <= self._calibrate_until:  # [S0] IV: what is seen in the first seconds is the formation
            self._start_min = np.minimum(self._start_min, np.where(fired, ranges, np.inf))
            if cfg.calibrate_design and not self._design_calibrated:  # the formation as designed, too [RECON]
                self._start_min = np.minimum(self._start_min, self._design_readings())
                self._design_calibrated = True
            self.thresholds = avoidance.calibrated_thresholds(self.caps, self._start_min, cfg.calibration_margin,
                                                              cfg.detect_floor)
        self._ranges = ranges
        self._time = t
        self._track_course(t, pose)  # own course made good (reform: is a tail's Line settled?)
        previous_flag = st.flag

        # --- obstacle detection (tracking sonars excluded unless clearly short of the leader)
        d_hat, g_hat = self._leader_geometry(pose)
        gap = self._line_gap(ranges) if cfg.line_gap_detect else None
        if gap is not None and gap < d_hat:  # in Line the front sonars measure the Line leader's range
            d_hat = gap
        # what each sonar would read of the leader: an obstacle in front of it reads clearly shorter
        leader_raw = sonar.predicted_readings(d_hat, g_hat, self.angles, self.positions, self.half_cone,
                                              cfg.echo_depth)
        leader_cone = np.isfinite(leader_raw)  # the cones that contain the leader's (predicted) body
        leader_raw = np.where(leader_cone, leader_raw, d_hat - self.along - cfg.echo_depth)
        tracking = self._exclusion_mask(g_hat)
        rec = st.reconstruction
        if rec is not None and rec.line_leader is not None:  # in N-r the old Line leader is no obstacle
            rel = rec.line_leader[:2] - pose[:2]
            d_o = float(np.hypot(rel[0], rel[1]))
            g_o = float(wrap_angle(math.atan2(rel[1], rel[0]) - pose[2]))
            # its estimate is only predicted; from the tail of a column it is also laid out from a Line 0.6 m behind,
            # up to a gate off sideways (navmirror4: the tail's rear corner seen in a side cone turned F2 into it)
            body = cfg.echo_depth + cfg.shadow_margin + (cfg.gate if self._tail_line and cfg.nr_tail_body_gate else 0.0)
            raw_o = sonar.predicted_readings(d_o, g_o, self.angles, self.positions, self.half_cone, body)
            near_o = np.isfinite(raw_o) | (np.abs(wrap_angle(self.angles - g_o)) <= cfg.exclude_half_width)
            raw_o = np.where(np.isfinite(raw_o), raw_o, d_o - self.along - cfg.echo_depth)
            leader_raw = np.where(near_o & tracking, np.minimum(leader_raw, raw_o), np.where(near_o, raw_o, leader_raw))
            tracking = tracking | near_o
        detected = avoidance.detect_obstacles(ranges, self.thresholds, tracking, leader_raw, cfg.shadow_margin)
        self._static = self._static_echoes(t, pose, ranges, fired, previous_flag)
        detected |= self._static & (ranges < self.thresholds)  # an echo that stays put is no leader [RECON]
        stalled = self._stalled_since is not None and t - self._stalled_since >= cfg.guard_stall_time
        if cfg.guard_stall_time > 0.0 and stalled:
            # stopped by the guard for a while although the leader is not in that cone: it is an obstacle
            detected |= self._guard_short(ranges) & ~leader_cone
        near = ranges < cfg.nr_clear_distance
        near &= ~tracking | (ranges < leader_raw - cfg.shadow_margin)
        if self._chain and cfg.chain_clear_side:  # back to the wedge = a step away from the leader's side [RECON]
            near &= self._free_side * self.angles <= 0.0
        if near.any():
            tm.last_near = t
        if cfg.open_distance > 0.0:
            far = self._far_obstacle(ranges, tracking | leader_cone, leader_raw)
            if cfg.open_leader_strip > 0.0:  # only an obstacle in the leader's own way opens (navfollow)
                far = self._in_leader_way(pose, ranges, far)
            if packet.goal is not None:  # nothing beyond the goal matters (the arena wall behind it)
                far &= ranges < float(np.hypot(*(np.asarray(packet.goal) - pose[:2])))
            far |= self._static & (np.abs(self.angles) <= cfg.open_half_angle) & (ranges < cfg.open_lookahead)
            if far.any():
                self._far_seen = t
        self._detected = detected
        flag = avoidance.classify(detected, self.groups, ranges, cfg.back_distance)
        if flag == FLAG_LEFT_FRONT_RIGHT:
            tm.lfr_since = t if tm.lfr_since is None else tm.lfr_since
            if t - tm.lfr_since >= cfg.lfr_back_time:
                flag = FLAG_BACK
        else:
            tm.lfr_since = None
        if t < tm.back_until:
            flag = FLAG_BACK
        elif flag == FLAG_BACK:
            tm.back_until = t + cfg.back_time

        if flag is not None:
            command = self._a_mode(t, pose, flag, previous_flag)
        else:
            command = self._n_mode(t, pose, ranges, fired, packet.goal, previous_flag)

        v = float(np.clip(min(command[0], self._line_gap_speed(ranges)), -cfg.v_max, cfg.v_max))
        w = float(np.clip(command[1], -cfg.omega_max, cfg.omega_max))
        self._sweep_remember(t, pose, ranges, fired)
        if cfg.sweep_time > 0.0 and (st.flag not in (FLAG_NF, FLAG_FINAL) or self._in_line()):  # not the Triangle's N-f
            # N-f in Line: not the sonars that see the Line leader (it drives on; _line_gap_speed keeps that gap)
            skip = (self._exclusion_mask(self._leader_geometry(pose)[1])
                    if cfg.sweep_line_leader and st.flag == FLAG_NF else None)
            v, w = self._sweep_filter(v, w, ranges, skip, pose)
        elif cfg.sweep_time > 0.0 and cfg.sweep_triangle:  # the Triangle: not the sonars that may see the leader
            v, w = self._sweep_filter(v, w, ranges, self._exclusion_mask(self._leader_geometry(pose)[1]), pose)
        if self._chain and cfg.chain_turn_radius > 0.0 and self._in_line():  # no turning in place [RECON]
            w = float(np.clip(w, -abs(v) / cfg.chain_turn_radius, abs(v) / cfg.chain_turn_radius))
        st.command = (v, w)
        self.prev_theta = float(pose[2])
        return v, w

    def _a_mode(self, t: float, pose: np.ndarray, flag: int, previous_flag: int) -> tuple[float, float]:
        cfg = self.cfg
        st = self.state
        entering = previous_flag not in A_FLAGS
        if entering and previous_flag in (FLAG_NF, FLAG_FINAL):
            self._leave_nf()
        if entering and self._judge_form_change(flag):
            self._form_change(t, pose, flag)
        else:
            self._predict_outside_nf(pose)
        st.flag = flag
        if t < st.timers.wait_until:
            command = (0.0, 0.0)  # Wait
        else:
            command = avoidance.avoidance_command(flag, self._ranges, self.groups, self.thresholds, cfg,
                                                  self._detected)
            if cfg.line_front_free_side and flag == FLAG_FRONT and self._in_line():
                # in Line the Form Change's free side (where the Line leader went) stays the way past [RECON]
                command = (command[0], self._free_side * abs(command[1]))
        st.a_command = command
        return command

    def _n_mode(
        self,
        t: float,
        pose: np.ndarray,
        ranges: np.ndarray,
        fired: np.ndarray,
        goal: np.ndarray | None,
        previous_flag: int,
    ) -> tuple[float, float]:
        cfg = self.cfg
        st = self.state
        tm = st.timers
        # N-s: Keep Command right after A-mode
        if cfg.use_keep_command:
            if previous_flag in A_FLAGS:
                tm.keep_until = t + cfg.keep_time
            if t < tm.keep_until and (previous_flag in A_FLAGS or previous_flag == FLAG_NS):
                self._predict_outside_nf(pose)
                st.flag = FLAG_NS
                return st.a_command if t >= tm.wait_until else (0.0, 0.0)
        if t < tm.wait_until:  # Wait continues even when the obstacle drops out of sight
            self._predict_outside_nf(pose)
            st.flag = previous_flag if previous_flag in A_FLAGS else FLAG_NS
            return 0.0, 0.0
        # N-r: Position Approach
        if (
            st.reconstruction is None
            and st.form_changed
            and cfg.use_form_change
            and previous_flag != FLAG_NR
            and t - st.form_change_time >= cfg.nr_min_line_time
            and t - tm.last_near >= cfg.nr_clear_time
            and not self._reconstructed
            # a chain Form Change (F3 closing on the standing F1) may come before the obstacle is seen [RECON]
            and (not (self._chain and cfg.chain_seen_obstacle) or tm.last_near > tm.wait_until)
            and (cfg.chain_reconstruct or not self._chain)
        ):
            self._start_reconstruction(t, pose, goal)
            if not cfg.use_position_approach:  # ablation: no drive to P, N-f re-forms the shape
                st.reconstruction = None
                self._reconstructed = True
        if st.reconstruction is not None:
            command = self._approach_step(t, pose, previous_flag)
            if command is not None:
                return command
        held = [since for since in (self._stalled_since, self._slow_since) if since is not None]
        if (cfg.chain_stall_time > 0.0 and held
                and t - min(held) >= cfg.chain_stall_time and self._judge_chain_stall()):
            self._form_change(t, pose, st.flag)  # held behind its own leader, which stopped: Line behind it
        return self._follow(t, pose, ranges, fired, goal)

    def _follow(
        self, t: float, pose: np.ndarray, ranges: np.ndarray, fired: np.ndarray, goal: np.ndarray | None
    ) -> tuple[float, float]:
        """N-f-mode: Leader Estimate (Eq. 3 fixes) + Adaptive Sonar Assignment + SMI; F-mode near the goal."""
        cfg = self.cfg
        st = self.state
        self.est.propagate()
        d_pred, g_pred = self._leader_geometry(pose)
        gate = self._gate(t)
        centre = sonar.centre_ranges(ranges, self.angles, self.positions, cfg.echo_depth)
        in_set = self._set_mask() & ~self._static  # a static echo is an obstacle, never the leader
        # Eq. 3 (literal): fired sonars of the set, gated around the prediction -- reported as d_eq3, gamma_eq3
        w = sonar.eq3_weights(centre, fired & ~self._static, st.n_l, st.n_u, d_pred, gate)
        meas = sonar.measure_leader(centre, self.angles, w)
        if meas is not None:
            st.d_eq3, st.gamma_eq3 = meas.distance, meas.bearing
        # Leader Estimate fix [RECON]: distance by Eq. 3, bearing from the visibility interval
        fix = None
        h = self.half_cone + math.atan2(cfg.visibility_radius, max(d_pred, 0.1))
        vis = sonar.visibility_bearing(centre, self.angles, in_set, d_pred, gate, h, g_pred,
                                       clear_gate=max(gate, cfg.clear_gate))
        if vis is not None and (meas is not None or cfg.fix_with_stale):
            bearing, run = vis
            if meas is not None and np.any(w[run] > 0):
                dist = float(np.dot(w[run], centre[run]) / np.sum(w[run]))
            else:
                dist = float(np.mean(centre[run]))
            fix = fix_from_measurement(pose, dist, bearing)
            if cfg.fix_gate_extra > 0.0 and float(np.hypot(*(fix - self.est.position))) > gate + cfg.fix_gate_extra:
                fix = None  # [RECON] too far from the prediction in 2-D: an echo beside the leader, not the leader
            else:
                st.timers.last_fix = t
        self.est.correct(fix, cfg.estimate_gain)
        d, g = self._leader_geometry(pose)
        st.n_l, st.n_u = sonar.assign_sonars(self.angles, g, cfg.assign_half_width)
        v_l = self.est.speed
        flag = FLAG_NF
        if goal is not None:
            stop = np.asarray(goal, dtype=np.float64)
            if cfg.final_leader_slot and st.leader in self.slots:  # where the design stops my leader [RECON]
                sx, sy = self.slots[st.leader]
                c, s = math.cos(self.est.theta), math.sin(self.est.theta)
                stop = stop + np.array([c * sx - s * sy, s * sx + c * sy])
            to_goal = float(np.hypot(*(stop - self.est.position)))
            if to_goal < cfg.final_radius:
                flag = FLAG_FINAL
                span = cfg.final_radius - cfg.final_stop
                v_l = min(v_l, cfg.v0 * float(np.clip((to_goal - cfg.final_stop) / span, 0.0, 1.0)))
        theta_l = self.est.predicted_heading(cfg.heading_lead) if cfg.heading_lead > 0.0 else self.est.theta
        d_ref = st.d_ref
        if cfg.open_distance > 0.0 and abs(self.est.rate) > cfg.open_turn_rate:  # the leader turns
            self._far_seen = t
        if flag == FLAG_FINAL:  # the leader stops at its goal: close up (the final formation is judged)
            self._far_seen = -math.inf
        if cfg.close_in_line and self._in_line():  # in Line the follower drives in its leader's track: no opening
            self._far_seen = -math.inf
        opening = cfg.open_distance if cfg.open_distance > 0.0 and t - self._far_seen <= cfg.open_hold else 0.0
        if cfg.open_base > 0.0 and flag != FLAG_FINAL and not self._in_line():  # a standing margin (navfollow)
            opening = max(opening, cfg.open_base)
        if cfg.open_close_rate > 0.0 and opening < self._opened:  # close up gently [RECON, navrand]
            opening = max(opening, self._opened - cfg.open_close_rate * self.dt)
        self._opened = opening
        d_ref += opening  # open up: the leader will turn
        v, omega = smi_command(
            d,
            g,
            d_ref,
            st.gamma_ref,
            v_l,
            theta_l,
            float(pose[2]),
            cfg.k_d,
            cfg.k_gamma,
            cfg.min_cos_gamma,
        )
        if flag == FLAG_FINAL:
            v = max(v, -cfg.v_slow)
            if cfg.final_longitudinal_gain > 0.0:  # [RECON, navrand] stop at the slot's distance *behind* L
                # (along L's estimated heading), not at d_ref: a follower wider than its slot that closed to d_ref
                # would be ahead of its slot, where the Triangle's 3.5 cm corner gap to L closes
                rel = self.est.position - pose[:2]
                lon = float(rel[0] * math.cos(theta_l) + rel[1] * math.sin(theta_l))
                lon_ref = st.d_ref * math.cos(st.gamma_ref)
                v = min(v, max(-cfg.v_slow, v_l + cfg.final_longitudinal_gain * (lon - lon_ref)))
        cap = min(self._guard_speed(ranges), self._yield_speed(t, ranges, fired, pose))
        self._guard_cap = cap
        if cfg.follow_reverse_max > 0.0:  # no rear sonars: the SMI does not back away blindly (navfollow); the guards'
            v = max(v, -cfg.follow_reverse_max)  # caps may (a neighbour closing in from the front)
        v = min(v, cap)
        if cap <= 0.1 * cfg.v0 and v <= 0.1 * cfg.v0:  # held up by the guard: a neighbour or an obstacle
            self._stalled_since = t if self._stalled_since is None else self._stalled_since
        else:
            self._stalled_since = None
        # a second rank at standstill for any reason (its leader's estimate stopped in front of it) [RECON, navmulti2]
        slow = cfg.chain_stall_slow and v <= 0.1 * cfg.v0 and flag != FLAG_FINAL and t > self._calibrate_until
        self._slow_since = (t if self._slow_since is None else self._slow_since) if slow else None
        omega_cap = cfg.omega_follow_max
        if cfg.start_omega_max > 0.0 and t <= self._calibrate_until:  # the formation settles from its start [RECON]
            omega_cap = min(omega_cap, cfg.start_omega_max)
        omega = float(np.clip(omega, -omega_cap, omega_cap))
        st.flag = flag
        return v, omega

    # ------------------------------------------------------------- reporting
    def status(self, pose: np.ndarray | None) -> dict[str, Any]:
        st = self.state
        d, g = (math.nan, math.nan) if pose is None else self._leader_geometry(pose)
        rec = st.reconstruction
        return {
            "mode_flag": int(st.flag),
            "mode": MODE_NAMES.get(st.flag, str(st.flag)),
            "shape_code": int(st.shape_code),
            "leader": st.leader,
            "leader_est_x": float(self.est.position[0]),
            "leader_est_y": float(self.est.position[1]),
            "leader_est_theta": float(self.est.theta),
            "leader_est_speed": float(self.est.speed),
            "d_est": float(d),
            "gamma_est": float(g),
            "d_eq3": float(st.d_eq3),
            "gamma_eq3": float(st.gamma_eq3),
            "n_l": int(st.n_l),
            "n_u": int(st.n_u),
            "waiting": bool(self._time < st.timers.wait_until),
            "target_x": None if rec is None else float(rec.target[0]),
            "target_y": None if rec is None else float(rec.target[1]),
            "v_cmd": float(st.command[0]),
            "omega_cmd": float(st.command[1]),
            "event": self._event,
            "guard_cap": float(self._guard_cap) if math.isfinite(self._guard_cap) else None,
            "open": bool(self.cfg.open_distance > 0.0 and self._time - self._far_seen <= self.cfg.open_hold),
        }
