"""Form Change and Position Approach of [S0]: the follower's shape changes (mixed into
:class:`~formation_env.policies.navigator.modes.FollowerNavigator`).

* **Form Change** (A-mode entry, judged by :meth:`FormChangeMixin._judge_form_change`): the blocked
  follower picks at run time the free neighbour it lines up behind (``roles``), re-assigns its leader
  estimate to that neighbour and asks the env for the Line references.
* **N-r-mode / Position Approach** (Eqs. 7-9): once clear of obstacles, drive to the reconstruction
  point P (drifting with the formation, Eq. 8), then hand the estimate back to the original leader
  (Eq. 9) and ask the env for the original references.
* The env's answer to every request is read from the next packet (:meth:`FormChangeMixin._answer`):
  a refused Form Change is undone, a refused N-r request is asked again after ``RETRY_TIME``.

Units: m, rad, s.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from formation_env.kinematics import wrap_angle
from formation_env.policies.navigator import approach, roles, sonar
from formation_env.policies.navigator.config import (
    FLAG_BACK,
    FLAG_FRONT,
    FLAG_FRONT_LEFT,
    FLAG_FRONT_RIGHT,
    FLAG_LEFT_FRONT_RIGHT,
    FLAG_NR,
)
from formation_env.policies.navigator.estimate import eq9_leader_position, fix_from_measurement
from formation_env.types import FormationChange, SensorPacket

if TYPE_CHECKING:
    from formation_env.policies.navigator.config import NavigatorConfig
    from formation_env.policies.navigator.estimate import LeaderEstimate

RETRY_TIME = 1.0  # [s] a refused N-r request (back to the original slot) is asked again after this

_FRONT_FLAGS = frozenset({FLAG_FRONT, FLAG_FRONT_LEFT, FLAG_FRONT_RIGHT, FLAG_LEFT_FRONT_RIGHT, FLAG_BACK})


@dataclass
class Reconstruction:
    """The N-r-mode's target P and what moves with it (world frame, m / rad / s)."""

    target: np.ndarray
    theta_p: float
    start: float
    drift_left: float = math.inf  # [m] Eq. 8 drift still to go (P stops where L would be at its goal)
    line_leader: np.ndarray | None = None  # (x, y, theta) Move-Predicted estimate of the Line leader
    via_offset: np.ndarray | None = None  # [m] Q = P + this: first leg (a side step), None once reached


def settle_fraction(start: np.ndarray, end: np.ndarray, heading: float, angle: float) -> float:
    """0..1 (navmirror4): the course made good from ``start`` to ``end`` [m] against ``heading`` [rad]: 0 while it is
    within ``angle`` [rad] of it (the follower drove straight in its Line leader's track), rising linearly to 1 at
    2 ``angle``; 1 when it has not moved (no course to judge by). Side-free: only |course - heading| enters.
    Measured at N-r start from the tail: the unmirrored 4-wedge's F1 (behind F4) was still 17-27 deg off over the
    last 5 s (it had just driven sideways into F4's track; the tail estimate's heading then 2-9 deg off, P 0.05-0.22 m
    towards F2), the mirrored 3-wedge's F2 (behind F3 for 10 s) within 7 deg (P within 0.1 m, either way)."""
    d = np.asarray(end, dtype=np.float64)[:2] - np.asarray(start, dtype=np.float64)[:2]
    if float(np.hypot(*d)) < 1e-3 or angle <= 0.0:
        return 1.0
    dev = abs(float(wrap_angle(math.atan2(d[1], d[0]) - heading)))
    return float(np.clip(dev / angle - 1.0, 0.0, 1.0))


def _segment_distance(point: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance [m] from ``point`` to the segment from ``a`` to ``b``."""
    ab = np.asarray(b, dtype=np.float64) - a
    n2 = float(ab @ ab)
    k = 0.0 if n2 <= 0.0 else float(np.clip((np.asarray(point) - a) @ ab / n2, 0.0, 1.0))
    return float(np.hypot(*(np.asarray(point) - (a + k * ab))))


def tail_via_offset(position: np.ndarray, target: np.ndarray, theta_p: float, tail: np.ndarray, via: float,
                    clearance: float, step: float = 0.05) -> np.ndarray:
    """Q - P [m] for N-r from the tail of a column (navmirror4): Q lies ``via`` [m] straight behind P along the
    drift ``theta_p`` [rad], or farther back, as little as needed for the straight line from ``position`` to Q to
    pass the tail's estimate ``tail`` at least ``clearance`` [m] away (``nr_pass_clearance``: two half widths and a
    margin), and never behind the follower's own place along the drift (there Q is a pure side step). The same rule
    for either side: only the geometry enters. In the unmirrored 4-wedge (F1 behind F4) Q 0.6 m behind P clears F4 by
    0.55 m; in the mirrored 3-wedge (F2 behind F3) P is 0.64 m ahead of the tail, Q 0.6 m behind it lies abreast of F3
    and the line to it passes 0.47 m from F3's centre: F2's side met F3's rear corner (7 of seeds 0-9)."""
    u = np.array([math.cos(theta_p), math.sin(theta_p)])
    pos = np.asarray(position, dtype=np.float64)[:2]
    target = np.asarray(target, dtype=np.float64)[:2]
    s_max = max(via, float((target - pos) @ u))  # Q level with the follower: a side step
    s = via
    while s < s_max and _segment_distance(np.asarray(tail, dtype=np.float64)[:2], pos, target - s * u) < clearance:
        s = min(s + step, s_max)
    return -s * u


class FormChangeMixin:
    """Form Change, Position Approach and the request/answer exchange with the env.

    Mixed into ``FollowerNavigator``, which owns the attributes used here (set in its ``reset``).
    """

    cfg: NavigatorConfig
    est: LeaderEstimate
    agent: str
    team: frozenset[str] | None
    events: list[tuple[float, str]]
    refusals: int

    # ------------------------------------------------------------ Form Change
    def _judge_form_change(self, flag: int) -> bool:
        cfg = self.cfg
        ahead = bool(np.any(self._detected & (np.abs(self.angles) < np.radians(70.0))))
        return (
            cfg.use_form_change
            and not self.state.form_changed
            and (flag in _FRONT_FLAGS or ahead)
            and self.agent in self.slots
            # only a follower of the formation leader changes shape; F3 / F4 of the wedge keep
            # following their (first-rank) leader, whose Line slot behind a neighbour they would
            # otherwise request too (the env refuses two followers in one slot) [RECON]
            and (not self._second_rank() or cfg.chain_form_change)
        )

    def _judge_chain_stall(self) -> bool:
        """Whether a second-rank follower held at standstill by its guard (its leader stopped in front of
        it: the blocked leader's Wait) changes to Line behind that leader now (``chain_stall_time``)."""
        cfg = self.cfg
        own = self.original[0]
        return (cfg.use_form_change and cfg.chain_form_change and not self.state.form_changed
                and self.agent in self.slots and own in self.slots and self._second_rank())

    def _root(self) -> str | None:
        """The formation leader of the design (its slot is the origin)."""
        return next((k for k, xy in self.slots.items() if abs(xy[0]) < 1e-9 and abs(xy[1]) < 1e-9), None)

    def _second_rank(self) -> bool:
        """Whether my own leader is not the formation leader of the design (F3 / F4 of the wedge)."""
        return self._root() not in (None, self.original[0])

    def _choose_new_leader(self) -> tuple[str, np.ndarray]:
        """Run-time Form Change role (``roles``): new leader and its design position relative to me."""
        cfg = self.cfg
        side = roles.free_side(self._detected, self.angles, self._ranges, self.groups)
        self._free_side = side

        def sees(rel: np.ndarray) -> bool:
            return roles.sees_robot(rel, self._ranges, self.angles, self.positions, self.half_cone,
                                    cfg.visibility_radius, cfg.echo_depth, cfg.gate_max)

        slots = self.slots if self.team is None else {a: xy for a, xy in self.slots.items() if a in self.team}
        own = self.original[0]
        self._tail_extra = 0.0
        self._tail_line = False
        if self._second_rank() and own in slots:  # second rank (chain): Line behind the own leader
            if cfg.chain_side_of_leader:  # it drives in its leader's track: the way past is that leader's side
                self._free_side = roles.chain_side(self.agent, own, slots, side)
            return own, np.asarray(slots[own], dtype=np.float64) - np.asarray(slots[self.agent], dtype=np.float64)
        leader, rel = roles.choose_new_leader(self.agent, slots, self.original[0], side, sees,
                                              cfg.neighbour_behind, cfg.neighbour_radius)
        # a chosen neighbour only: the fallback behind the own leader (no neighbour seen) stays [S0]'s rule
        # and only with the episode's team known (``set_team``): the design's other slots may be absent robots
        if (cfg.line_slot_clearance > 0.0 and self.team is not None and leader != own and leader in slots
                and self.agent in slots):
            tail = roles.line_tail(leader, self.agent, slots, cfg.line_distance, cfg.line_slot_clearance)
            if tail != leader:  # the Line slot behind the first choice is taken: the tail of its column
                self._tail_extra = max(0.0, (slots[leader][0] - slots[tail][0]) / cfg.v0)
                leader = tail
                self._tail_line = True
                rel = np.asarray(slots[tail], dtype=np.float64) - np.asarray(slots[self.agent], dtype=np.float64)
        return leader, rel

    def _form_change(self, t: float, pose: np.ndarray, flag: int) -> None:
        cfg = self.cfg
        st = self.state
        undo_state = copy.deepcopy(st)
        undo_state.flag = flag  # undone next step: already in A-mode, not entering it again
        self._undo = (undo_state, copy.deepcopy(self.est), self._line_rel.copy(), self._free_side)
        new_leader, rel = self._choose_new_leader()
        # chain (F3 behind its own leader F1): the same leader, only the references change [RECON]
        self._chain = new_leader == self.original[0] and self._second_rank()
        if not (self._chain and cfg.chain_keep_estimate):
            c, s = math.cos(pose[2]), math.sin(pose[2])
            guess = pose[:2] + np.array([c * rel[0] - s * rel[1], s * rel[0] + c * rel[1]])
            self.est.reassign(guess, float(pose[2]))
        self._line_rel = rel
        # a chain keeps room for its leader's turn at that leader's N-r start (navmulti2)
        distance = cfg.line_distance + (cfg.chain_line_extra if self._chain else 0.0)
        st.leader, st.d_ref, st.gamma_ref, st.shape_code = (
            new_leader,
            distance,
            cfg.line_bearing,
            cfg.line_shape_code,
        )
        st.form_changed = True
        st.form_change_time = t
        _, g = self._leader_geometry(pose)
        st.n_l, st.n_u = sonar.assign_sonars(self.angles, g, cfg.assign_half_width)
        st.anchor_theta = float(pose[2])
        st.anchor_set = (st.n_l, st.n_u)
        if self._chain and cfg.chain_keep_estimate:  # its leader is already ahead: no Wait, the estimate goes on
            st.timers.wait_until = t
        else:
            st.timers.wait_until = t + cfg.wait_time + self._tail_extra  # a tail's Line slot is farther behind
            st.timers.last_fix = t
        self._request = FormationChange(
            follower=self.agent,
            leader=new_leader,
            distance=distance,
            bearing=cfg.line_bearing,
            shape_code=cfg.line_shape_code,
        )
        self._log(t, f"Form Change: {self.agent} -> Line behind {new_leader}")

    def _reconstruction_target(self, pose: np.ndarray, d_f: float) -> np.ndarray:
        """P(t_k3): Eq. 7 when the original slot is beside the Line leader ([S0]'s case, either side),
        else the original slot relative to the Line leader's estimate (design position)."""
        rel = -np.asarray(self._line_rel)  # my original slot relative to the Line leader's slot
        if self.cfg.nr_target_eq7 and abs(rel[1]) >= abs(rel[0]):
            return approach.approach_target(pose, d_f, side=-1.0 if rel[1] < 0 else 1.0)  # Eq. 7
        # beside the Line leader, nr_design_slot False: Eq. 7's lateral distance d_f1, the design's
        if abs(rel[1]) >= abs(rel[0]) and not self.cfg.nr_design_slot:
            rel = np.array([rel[0], math.copysign(max(abs(rel[1]), d_f), rel[1])])  # longitudinal offset
        c, s = math.cos(self._design_heading(pose)), math.sin(self._design_heading(pose))
        self._tail_shift, self._tail_kept = None, 0.0
        if self._tail_line and self.cfg.nr_tail_margin > 0.0 and abs(rel[1]) > 1e-6:  # P farther out (navmulti2):
            # the tail's own tracking error (F4 beside F2) adds to the 5.5 cm design gap between me and F2;
            # navmirror4: as much of the margin as the Line is not settled in the tail's track
            margin = self.cfg.nr_tail_margin * self._tail_unsettled(pose)
            out = math.copysign(1.0, rel[1])
            rel = np.array([rel[0], rel[1] + out * margin])
            self._tail_shift = np.array([-s * out, c * out])  # outwards, world frame (_tail_fit gives it back)
            self._tail_kept = margin
        return self.est.position + np.array([c * rel[0] - s * rel[1], s * rel[0] + c * rel[1]])

    def _track_course(self, t: float, pose: np.ndarray) -> None:
        """Keep the own dead-reckoned positions of the last ``nr_tail_settle_time`` [s] (navmirror4)."""
        window = self.cfg.nr_tail_settle_time
        if window <= 0.0:
            return
        self._course.append((t, float(pose[0]), float(pose[1])))
        while self._course and self._course[0][0] < t - window - 1e-9:
            self._course.popleft()

    def _tail_unsettled(self, pose: np.ndarray) -> float:
        """0..1: how far the follower in Line behind the tail is from settled in the tail's track at t_k3
        (:func:`settle_fraction` of its course made good over ``nr_tail_settle_time`` against the tail estimate's
        heading); 1 without a course window (``nr_tail_settle_time`` = 0, the margin as in navmulti2) [RECON]."""
        cfg = self.cfg
        if cfg.nr_tail_settle_time <= 0.0 or len(self._course) < 2:
            return 1.0
        t0, x0, y0 = self._course[0]
        if self._course[-1][0] - t0 < 0.5 * cfg.nr_tail_settle_time:
            return 1.0
        return settle_fraction(np.array([x0, y0]), pose[:2], float(self.est.theta), cfg.nr_tail_settle_angle)

    def _design_heading(self, pose: np.ndarray) -> float:
        """Heading [rad] of the formation frame in which the design's slot offsets are laid out at t_k3:
        the Line leader's estimated heading (``nr_design_frame_line``), else the follower's own heading.
        The follower may still be turned out of its avoidance when N-r starts (in the mirrored world F2
        was at -57 deg to the formation, which put P 0.4 m beside L instead of in F2's slot) [RECON]."""
        return float(self.est.theta) if self.cfg.nr_design_frame_line else float(pose[2])

    def _design_leader(self, pose: np.ndarray) -> np.ndarray:
        """Where the design puts the original leader: the Line leader's estimate + the slot offset
        between them (rotated by :meth:`_design_heading`) [m]."""
        own = self.original[0]
        line = self.state.leader
        if own not in self.slots or line not in self.slots:
            return self.est.position.copy()
        rel = np.asarray(self.slots[own]) - np.asarray(self.slots[line])
        c, s = math.cos(self._design_heading(pose)), math.sin(self._design_heading(pose))
        return self.est.position + np.array([c * rel[0] - s * rel[1], s * rel[0] + c * rel[1]])

    def _start_reconstruction(self, t: float, pose: np.ndarray, goal: np.ndarray | None) -> None:
        cfg = self.cfg
        st = self.state
        d_f, _ = self._leader_geometry(pose)
        target = self._reconstruction_target(pose, d_f)  # Eq. 7
        leader, d_ref, gamma_ref, shape = self.original
        theta_p = float(pose[2])
        if goal is not None and cfg.eq8_literal:  # Eq. 8: bearing from P to L's goal, as printed
            theta_p = approach.target_heading(target, goal)
        elif cfg.nr_drift_line_heading:  # P moves as the formation does: along the Line leader's heading [RECON]
            theta_p = float(self.est.theta)
        elif goal is not None:  # L's bearing to its goal from where the design puts L relative to the Line leader
            theta_p = approach.target_heading(self._design_leader(pose), goal)
        line_leader = np.array([*self.est.position, self.est.theta])
        # Eq. 8 assumes L drives to its goal at v0; L stops there, so P stops where L would be at the goal
        drift_left = math.inf
        if goal is not None:
            drift_left = max(0.0, float(np.dot(np.asarray(goal) - self._design_leader(pose),
                                               [math.cos(theta_p), math.sin(theta_p)])))
        if st.leader != leader:  # Eq. 9 (nothing to re-assign when the Line leader was the own leader)
            base = self.est.position if cfg.eq9_literal else target
            self.est.reassign(eq9_leader_position(base, theta_p, d_ref, gamma_ref), theta_p, cfg.v0)
        st.leader, st.d_ref, st.gamma_ref, st.shape_code = leader, d_ref, gamma_ref, shape
        via = None
        seg = target - pose[:2]
        if float(np.hypot(*seg)) > 0:
            u = seg / float(np.hypot(*seg))
            off = line_leader[:2] - pose[:2]
            lateral = abs(float(u[0] * off[1] - u[1] * off[0]))  # Line leader's distance from the segment
            if lateral < cfg.nr_pass_clearance and 0.0 < float(np.dot(off, u)) < float(np.hypot(*seg)):
                via = pose[:2] - line_leader[:2]  # Q = P + (F1 - F2): beside F1 as P is beside F2
        if self._tail_line and cfg.nr_tail_via > 0.0 and float(np.hypot(*seg)) > 0:  # (navmulti2)
            # from the tail of the other column: first to Q straight behind P, then up P's drift line (as from Line
            # behind the neighbour beside P); the straight line crosses that neighbour's rear. navmirror4: Q farther
            # back where the line to it would graze the tail itself (P far ahead of the tail: the mirrored 3-wedge)
            tail = line_leader[:2].copy()
            gap = self._line_gap(self._ranges)  # the front sonars measure the tail's range straight ahead
            span = float(np.hypot(*(tail - pose[:2])))
            if gap is not None and 0.0 < gap < span:
                tail = pose[:2] + (tail - pose[:2]) * gap / span
            via = tail_via_offset(pose[:2], target, theta_p, tail, cfg.nr_tail_via, cfg.nr_tail_via_clear)
        st.reconstruction = Reconstruction(target=target, theta_p=theta_p, start=t, drift_left=drift_left,
                                           line_leader=line_leader, via_offset=via)
        st.timers.last_fix = t
        self._undo = None  # this request is the way back, not a Form Change
        self._request = FormationChange(
            follower=self.agent, leader=leader, distance=d_ref, bearing=gamma_ref, shape_code=shape
        )
        self._log(t, f"N-r start: {self.agent} reconstructs the formation behind {leader}")

    def _answer(self, packet: SensorPacket, t: float, pose: np.ndarray) -> None:
        """Read from the packet whether the env granted the last request; undo a refused Form Change."""
        req, self._pending = self._pending, None
        if self._retry is not None and t >= self._retry[1] and self._request is None:
            self._request, self._retry = self._retry[0], None
        if req is None:
            return
        if roles.request_granted(packet, req):
            self._undo = None
            return
        self.refusals += 1
        if self._undo is not None:  # the request was a Form Change
            self.state, self.est, self._line_rel, self._free_side = self._undo
            self._chain = False
            self._undo = None
            self._predict_outside_nf(pose)  # the step the undone Form Change took
            self._log(t, f"Form Change refused: {self.agent} keeps following {self.state.leader}")
        else:  # back to the original slot (N-r): the env keeps the Line slot for now; ask again
            self._retry = (req, t + RETRY_TIME)
            self._log(t, f"N-r request refused: {self.agent} asks again in {RETRY_TIME:g} s")

    # --------------------------------------------------- N-r: Position Approach
    def _approach_step(self, t: float, pose: np.ndarray, previous_flag: int) -> tuple[float, float] | None:
        """One N-r-mode step (Eqs. 7-9, drift by Eq. 8): (v [m/s], omega [rad/s]) towards P, or None once
        P is reached (the follower tracks its original leader again; N-f takes this step)."""
        cfg = self.cfg
        st = self.state
        rec = st.reconstruction
        # L (and with it P and the old Line leader) slows down in F-mode and stops at its goal
        v_drift = cfg.v0 * float(np.clip(rec.drift_left / cfg.final_radius, 0.0, 1.0))
        if previous_flag == FLAG_NR and v_drift > 0.0:
            rec.target = approach.drift_target(rec.target, rec.theta_p, v_drift, self.dt)  # Eq. 8
        rec.drift_left -= v_drift * self.dt
        if rec.line_leader is not None:  # Move Prediction of the old Line leader (Eq. 6)
            x, y, th = rec.line_leader
            rec.line_leader = np.array([x + v_drift * self.dt * math.cos(th), y + v_drift * self.dt * math.sin(th),
                                        th])
        if cfg.use_move_prediction:
            self.est.move_predict()
        dist = float(np.hypot(*(rec.target - pose[:2])))
        along = float(np.dot(rec.target - pose[:2], [math.cos(rec.theta_p), math.sin(rec.theta_p)]))
        reach = cfg.nr_abreast_reach
        if self._tail_shift is not None and cfg.nr_tail_side_see > 0.0:  # (navmulti3) the margin given back by
            reach += cfg.nr_tail_margin - self._tail_kept  # the side sonar: closed if the drive up the line allows
        abreast = rec.via_offset is None and along <= cfg.nr_reach_distance and dist <= reach
        if dist <= cfg.nr_reach_distance or abreast or t - rec.start >= cfg.nr_timeout:
            st.reconstruction = None
            self._reconstructed = True
            self._log(t, f"Reconstruction done: {self.agent} tracks {st.leader} again")
            # at P the follower is in its slot: its leader is where its references put it (as at
            # the start, [S0] IV); the Eq. 9 estimate only bridged the approach [RECON]
            if not (self._chain and cfg.chain_keep_estimate):  # a chain tracked the same leader all along
                self.est.reassign(fix_from_measurement(pose, st.d_ref, st.gamma_ref), self.est.theta, cfg.v0)
            _, g = self._leader_geometry(pose)
            st.n_l, st.n_u = sonar.assign_sonars(self.angles, g, cfg.assign_half_width)
        else:
            st.flag = FLAG_NR
            aim = rec.target
            if rec.via_offset is not None:  # side step first: the straight line to P grazes the Line leader
                aim = rec.target + rec.via_offset
                c_p, s_p = math.cos(rec.theta_p), math.sin(rec.theta_p)
                side_off = float(c_p * (aim[1] - pose[1]) - s_p * (aim[0] - pose[0]))  # Q's sideways offset [m]
                reach = cfg.nr_via_lateral
                if cfg.nr_via_anticipate:  # the sideways distance covered while turning back to the drift [RECON]
                    dev = abs(float(wrap_angle(pose[2] - rec.theta_p)))
                    reach = max(reach, st.command[0] / cfg.omega_avoid * (1.0 - math.cos(min(dev, math.pi / 2))))
                lateral_done = cfg.nr_approach_angle > 0.0 and abs(side_off) <= reach
                if float(np.hypot(*(aim - pose[:2]))) <= cfg.nr_via_reach or lateral_done:
                    rec.via_offset = None
                    aim = rec.target
            bearing = None
            if cfg.nr_approach_angle > 0.0 and rec.via_offset is None:  # last leg: join P's drift line [RECON]
                bearing = approach.line_bearing(pose, aim, rec.theta_p, cfg.nr_lookahead, cfg.nr_approach_angle)
            u = np.array([math.cos(rec.theta_p), math.sin(rec.theta_p)])
            cut = cfg.nr_cut_angle
            if self._tail_fit(pose, rec):  # (navmulti3) P re-laid by the side sonar: a wider cut towards it
                cut = max(cut, cfg.nr_tail_fit_cut)
                aim = rec.target
                bearing = approach.line_bearing(pose, aim, rec.theta_p, cfg.nr_lookahead, cfg.nr_approach_angle)
            if rec.via_offset is None and rec.line_leader is not None and cfg.nr_cut_angle > 0.0:
                # last leg: never cut towards the old Line leader by more than nr_cut_angle [RECON]
                off = rec.line_leader[:2] - pose[:2]
                side = 1.0 if float(u[0] * off[1] - u[1] * off[0]) > 0 else -1.0
                if bearing is None:
                    bearing = math.atan2(aim[1] - pose[1], aim[0] - pose[0])
                bearing = approach.clamped_bearing(bearing, rec.theta_p, side, cut)
            v, w = approach.approach_command(pose, aim, cfg.v_max, cfg.nr_gain_heading, bearing)
            if rec.via_offset is None:  # arrive at P at its own speed, not at v_max [RECON]
                drift = cfg.v0 * float(np.clip(rec.drift_left / cfg.final_radius, 0.0, 1.0))
                v = min(v, drift + cfg.nr_arrive_gain * max(0.0, float(np.dot(rec.target - pose[:2], u))))
            if rec.via_offset is not None and rec.line_leader is not None and cfg.nr_pass_width > 0.0:
                # while not yet beside the old Line leader, stay a Line distance behind it along the drift:
                # a sideways step from right behind it swings the front corner into its rear [RECON]
                rel = rec.line_leader[:2] - pose[:2]
                lat = abs(float(u[0] * rel[1] - u[1] * rel[0]))
                if lat < cfg.nr_pass_width:
                    c_u = math.cos(float(wrap_angle(pose[2] - rec.theta_p)))
                    ahead = float(rel @ u) - cfg.line_distance
                    v_along = max(0.0, v_drift + cfg.nr_arrive_gain * ahead)
                    if c_u > 0.1:
                        v = min(v, v_along / c_u)
            if rec.line_leader is not None:  # do not close on the Line leader while passing it [RECON]
                rel = rec.line_leader[:2] - pose[:2]
                c = math.cos(float(wrap_angle(math.atan2(rel[1], rel[0]) - pose[2])))
                if float(np.hypot(rel[0], rel[1])) < cfg.line_distance + cfg.gate and c > 0.1:
                    v = min(v, cfg.v0 / c)
            if (self._tail_line and cfg.nr_tail_side_clear > 0.0 and rec.via_offset is None
                    and rec.line_leader is not None):  # (navmulti2) last leg from the tail, the first choice beside:
                # the estimate's heading error (4-10 deg towards the column) turns the front corner into its side
                off = rec.line_leader[:2] - pose[:2]
                side = 1.0 if float(u[0] * off[1] - u[1] * off[0]) > 0 else -1.0
                beside = side * self.angles > math.radians(20.0)
                if beside.any() and float(np.min(self._ranges[beside])) < cfg.nr_tail_side_clear:
                    turn = 0.5 * cfg.omega_avoid
                    w = min(w, -turn) if side > 0 else max(w, turn)
            if self._tail_line and cfg.nr_tail_gap_stop > 0.0:  # (navmulti2) the robots ahead brake for the goal
                # while the Move-Predicted Line leader drives on: the raw readings (|phi| <= 30 deg) cap the speed,
                # v0 at a Line's reading (line_distance - along - echo_depth, 0.20 m), 0 at nr_tail_gap_stop [m]
                front = np.abs(self.angles) <= math.radians(30.0) + 1e-9
                if front.any():
                    r = float(np.min(self._ranges[front]))
                    line_reading = cfg.line_distance - float(np.max(self.along[front])) - cfg.echo_depth
                    span = max(line_reading - cfg.nr_tail_gap_stop, 1e-6)
                    if r < line_reading + 0.05:
                        v = min(v, cfg.v0 * max(0.0, (r - cfg.nr_tail_gap_stop) / span))
            return v, float(np.clip(w, -cfg.omega_avoid, cfg.omega_avoid))
        return None

    def _tail_fit(self, pose: np.ndarray, rec: Reconstruction) -> bool:
        """(navmulti3) On the last N-r leg from the tail, while the side sonar towards the column (|phi| >= 60 deg,
        the 90 deg transducer) sees the first choice beside me (reading r < ``nr_tail_side_see``), P's margin
        is re-laid from that reading: P lies r - ``nr_tail_side_clear`` [m] towards the column from me, kept
        between the design slot and the slot + ``nr_tail_margin`` (either way: an oblique echo of the first
        choice's rear corner reads long, the side beside me reads true). True while less than the whole margin
        is kept (the cut towards the column may then be ``nr_tail_fit_cut``, and N-r counts P as reached by
        that much sooner)."""
        cfg = self.cfg
        shift = self._tail_shift
        if shift is None or cfg.nr_tail_side_see <= 0.0 or rec.via_offset is not None:
            return False
        inward = -shift
        side = 1.0 if float(np.cos(rec.theta_p) * inward[1] - np.sin(rec.theta_p) * inward[0]) > 0 else -1.0
        beside = side * self.angles >= math.radians(60.0)
        if beside.any():
            r = float(np.min(self._ranges[beside]))
            if r < cfg.nr_tail_side_see:
                spare = r - cfg.nr_tail_side_clear - float(np.dot(rec.target - pose[:2], inward))
                kept = float(np.clip(self._tail_kept - spare, 0.0, cfg.nr_tail_margin))
                rec.target = rec.target + (self._tail_kept - kept) * inward
                self._tail_kept = kept
        return self._tail_kept < cfg.nr_tail_margin - 1e-9

    # ------------------------------------------------------------- requests
    def pop_request(self) -> FormationChange | None:
        """The request made this step (the runner passes it to the env), or None; the next packet
        says whether it was granted."""
        req, self._request = self._request, None
        if req is not None:
            self._pending = req
        return req
