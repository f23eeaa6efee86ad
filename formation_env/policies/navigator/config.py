"""Every tunable number of the Fujimori et al. (2018) navigator, in one validated dataclass.

Fujimori, Hosono, Takahashi, Oh-hara, "A Modified Navigation Technique for Formation Control of
Sonar-Equipped Mobile Robots with Large Obstacle Avoidance", IJMER 8(11), 2018 ([S0]).

[S0] publishes the structure of the algorithm (Fig. 3 = previous algorithm of [12], Fig. 5 = the
proposed one), Eqs. 3-9, Table I (sonar angles), Table II (mode flags), the formation references
and v0 / v_max / omega_max / Ts. It does **not** publish the SMI law, the Leader Estimate, the sonar
weights w_i, the avoidance sub-mode commands or any threshold or duration. Those are our
reconstruction (seed_facts.md section 2, tag [RECON]); every such number is a field below with its
rationale. Units: metres, radians, seconds (angles in radians even where the comment says deg).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from formation_env.errors import ConfigError

# ---- Table II of [S0]: mode flag numbers (plus our own code for F-mode, which [S0] omits) ----
FLAG_NR = 18  # N-r-mode (re-construction, Position Approach)
FLAG_NS = 19  # N-s-mode (Keep Command)
FLAG_NF = 20  # N-f-mode (Leader Estimate + SMI)
FLAG_RIGHT = 21
FLAG_FRONT = 22
FLAG_FRONT_RIGHT = 23
FLAG_LEFT = 24
FLAG_LEFT_RIGHT = 25
FLAG_FRONT_LEFT = 26
FLAG_LEFT_FRONT_RIGHT = 27
FLAG_BACK = 28
FLAG_FINAL = 29  # F-mode: not in Table II ([S0] omits F-mode); our code

SHAPE_TRIANGLE = 73
SHAPE_LINE = 71

MODE_NAMES: dict[int, str] = {
    FLAG_NR: "N-r",
    FLAG_NS: "N-s",
    FLAG_NF: "N-f",
    FLAG_RIGHT: "A-Right",
    FLAG_FRONT: "A-Front",
    FLAG_FRONT_RIGHT: "A-Front-Right",
    FLAG_LEFT: "A-Left",
    FLAG_LEFT_RIGHT: "A-Left-Right",
    FLAG_FRONT_LEFT: "A-Front-Left",
    FLAG_LEFT_FRONT_RIGHT: "A-Left-Front-Right",
    FLAG_BACK: "A-Back",
    FLAG_FINAL: "F",
}
A_FLAGS = frozenset(range(FLAG_RIGHT, FLAG_BACK + 1))


@dataclass(frozen=True)
class NavigatorConfig:
    """Parameters of the navigator (followers and leader). [S0] = published; [RECON] = ours.

    Switches (the ablation "previous algorithm" of Fig. 3 turns all four off):
        use_keep_command: N-s-mode / Keep Command after leaving A-mode. [S0 Fig. 5]
        use_form_change: Form Change (+ Wait) at A-mode entry and N-r re-construction. [S0 Fig. 5]
        use_sonar_prediction: shift the tracking set n_l..n_u by the heading change (Eqs. 4-5).
        use_move_prediction: predict the leader by Eq. 6 outside N-f (else the estimate is frozen).
        use_position_approach: N-r drives to P (Eqs. 7-8); off (ablation), N-r only switches the
            leader and references back (Eq. 9) and N-f's SMI alone re-forms the Triangle.

    Formation speeds [S0 Sec. IV]:
        v0: normal formation speed [m/s] (100 mm/s).
        v_max: command limit [m/s] (200 mm/s); also the Position Approach speed ("maximum velocity").
        omega_max: command limit [rad/s]; [S0] says 6 rad/s, the env additionally applies the
            Pioneer hardware cap (~1.75 rad/s, seed_facts F4).

    Form Change [S0 Sec. III.B.2 and IV; the trigger and durations are RECON]:
        formation_slots: nominal position (x fwd, y left) [m] of every robot of the formation in the
            formation leader's frame (design knowledge, like [S0]'s Triangle table); ``None`` = the
            Fujimori Triangle / wedge of ``formation.fujimori_slots(4)``. Form Change decides at run
            time [RECON]: the blocked follower lines up behind the neighbour whose slot lies farthest
            towards the free side (the side without the detection), among those ahead of or abreast
            of it (slot at most ``neighbour_behind`` [m] behind) within ``neighbour_radius`` [m] that
            its sonars see where the design puts them; with none, behind its own leader. [S0]'s
            experiment is the case F1 -> F2. The new leader's estimate starts at the neighbour's design
            position seen from the follower's own dead-reckoned pose (its own heading, not the
            leader's estimated heading, which obstacle echoes corrupt just before Form Change).
        wait_time: Wait duration at Form Change [s]. [RECON] About the time F2 needs at v0 to get
            0.6 m ahead of F1 (they start almost abreast): 0.6 m / 0.1 m/s = 6 s, less a margin.
        nr_clear_distance: N-r starts when no non-tracking sonar has seen anything closer than this
            [m] for ``nr_clear_time`` [s] ([S0]: "distance to the obstacle longer than a threshold").
        nr_min_line_time: earliest N-r start after the Form Change [s] (the obstacle must have been
            passed, not merely not yet seen). [RECON]
        nr_reach_distance: N-r ends (re-construction done) when F1 is this close to P [m]. [RECON]
        nr_pass_clearance, nr_via_reach: when the straight line from F1 to P passes the Line
            leader's estimate closer than ``nr_pass_clearance`` [m] (two half widths, 0.4 m, plus a
            margin: with [S0]'s P it passes 0.42 m from F2's centre, so a 0.4 m wide Pioneer's corner
            meets F2's), F1 first side-steps to Q = P + (F1 - F2)(t_k3), the point beside
            its own place as P is beside F2, then drives to P; Q counts as reached within
            ``nr_via_reach`` [m]. [RECON]
        nr_arrive_gain: on the last leg F1 drives at v_max but at most at P's own speed plus
            this gain [1/s] times its distance to P, so that it arrives at P instead of
            overshooting into L (P is 3.5 cm behind L's rear in the Triangle). [RECON]
        nr_target_eq7: True: P(t_k3) by Eq. 7 (P d_f1 to the side of F2, mirrored for a follower
            whose slot is left of its Line leader). False (default): P by ``nr_design_slot``; with
            that off, P keeps Eq. 7's lateral distance d_f1 from the Line leader but the design's
            longitudinal offset (for [S0]'s F1: 0.06 m behind F2). With the env's 0.44 m Pioneer-2
            body Eq. 7's P is only 3.5 cm behind L's rear corner. [RECON]
        nr_design_slot: True (default): P is the follower's design slot relative to the Line
            leader's estimate (for [S0]'s F1: 0.455 m beside F2, 0.06 m behind), no longer Eq. 7's
            lateral distance d_f1 (0.6 m), which left F1 0.145 m outside its slot when L stopped at
            the goal, and N-f (which regulates distance and bearing, not the follower's heading)
            turned F1 about the stopped L instead of closing it: final pair errors > 0.2 m at twice
            the noise. The approach is made safe by ``nr_cut_angle``. [RECON]
        nr_drift_line_heading: True (default, unless ``eq8_literal``): P drifts along the Line
            leader's estimated heading at t_k3, the direction the formation actually drives; the
            bearing to L's goal from a dead-reckoned design place differs from it by up to ~10 deg
            at twice the noise and drifted P onto F2's track. [RECON]
        nr_cut_angle: on the last leg to P the follower's course may point towards the old Line
            leader's side by at most this [rad] from P's drift direction (the Pioneers' design gap
            is 5.5 cm: a 12 deg cut swings the front corner 5 cm sideways). 0 = no limit. [RECON]
        nr_abreast_reach: the follower also counts as at P once it is no longer behind P (within
            ``nr_reach_distance`` along the drift) and within this [m] of it: the remaining
            sideways step cannot be driven by a unicycle without moving forward into L, and N-f
            closes it. [RECON]
        nr_gain_heading: heading gain of Position Approach [1/s]. [RECON]
        nr_timeout: give up N-r (and go to N-f) after this long [s]. [RECON]
        eq9_literal: True: Eq. 9 exactly as printed (base point = the old leader (F2) estimate);
            False: base point = the target P (puts L where it is once F1 reaches P). seed_facts F3
            says implement literally; the literal form is the default.

        eq8_literal: True: theta_p = atan2 from P(t_k3) to L's goal, as printed. False (default):
            from L's place as the design puts it relative to the Line leader's estimate, to L's goal.
            [S0] drifts P "supposing that L moves toward the goal with v0": P should move as L does.
            The printed bearing steers P onto the goal itself, the spot where L will stop (P is
            0.3-0.6 m beside L's path), which over a late N-r brings P onto F2's track. Over [S0]'s
            9.4 s the two differ by < 0.1 m. Either way P stops drifting once L would be at its goal.

    Line following [RECON]:
        line_gap_stop: in Line the follower sits straight behind its Line leader, and its own front
            sonars (|phi| < 20 deg) measure the gap: the centre-to-centre range s_i + along_i +
            ``echo_depth`` caps the forward speed in every mode at v0 (d - line_gap_stop) /
            (d_ref - line_gap_stop) [m]: v0 at the reference distance, 0 at 0.52 m (the bodies
            0.45 m long are then ~4 cm apart; ``echo_depth`` over-reads a straight rear face by
            ~3.5 cm). The leader estimate lags by seconds when the Line leader brakes for the goal.
        line_gap_detect: the same measured gap replaces the estimated distance in the prediction of
            what each sonar reads of the Line leader, so that the leader's rear corners seen by the
            +-30 deg sonars when it is closer than estimated are not taken for an obstacle (that
            A-mode turned F1 at 0.4 rad/s into F2).
        line_front_free_side: in Line, A-mode Front turns to the Form Change's free side (where the
            Line leader went) instead of the side with the longer readings (in the mirrored world
            F2's left sonars read longer, away from F1, and F2 stalled at the ellipse). In Line the
            Triangle's start-calibrated Guard is off: ``line_gap_stop`` caps the speed instead.
        chain_form_change: a second-rank follower (F3 / F4 of the wedge) may Form Change too, to Line
            behind its own leader (on by default since the navmulti round, with ``chain_side_of_leader``
            and ``final_leader_slot``; off, F3 keeps its wedge reference and meets the obstacle F1
            avoided). Only matters with 3-4 followers.

    Mirrored world and start jitter (issue 10, branch navmirror; docs section "Mirrored world and start
    jitter") [RECON]:
        nr_design_frame_line: True (default): the design's slot offsets that place P and L at t_k3 are laid out
            in the Line leader's estimated heading (the formation's), not in the follower's own heading: in the
            mirrored world F2 is still turned out of its avoidance (up to -57 deg) when N-r starts, which put P
            0.4 m beside L instead of in F2's slot.
        nr_approach_angle, nr_lookahead: > 0: on the last leg to P the course joins the line through P along
            the drift direction (``approach.line_bearing``): theta_p + atan2(e, max(a, nr_lookahead)), at most
            nr_approach_angle off theta_p, so that the sideways offset e [m] is gone before the follower is
            abreast of P (a unicycle cannot step sideways there; the pure pursuit of P left F2 0.1-0.15 m
            beside its slot, 3.5 cm behind L's rear corner). Rule: 45 deg = the angle of Eq. 7's own approach
            (P at theta_f1 - pi/4); 0.3 m = half the Line distance (sideways time constant 1.5-3 s at 0.1-0.2
            m/s, well inside N-r's ~10 s). 0 = the straight bearing to P (the earlier default).
        nr_via_lateral: with nr_approach_angle > 0, Q also counts as reached once the follower is within this
            [m] of Q's drift line (the side step is done; the rest is the along-track distance to P). Rule:
            half the 5.5 cm design gap between F1 and F2.
        nr_pass_width: > 0 (off by default): on the via leg, while the follower is less than this [m] beside
            the old Line leader, its speed along the drift is capped at the drift speed + nr_arrive_gain x
            (its distance behind the Line leader - line_distance). Measured worse (it holds the follower
            behind a Line leader that stops at the goal); kept for the record.
        calibrate_design: True (default): the start calibration of the thresholds and the guard also takes
            the readings the design formation would give (``FollowerNavigator._design_readings``; neighbours in
            their design slots, a disc of ``echo_depth``): a neighbour that starts farther than designed
            comes closer as the formation settles and must not count as an obstacle.
        nr_via_anticipate: True (off by default): the side step to Q also ends once the sideways offset left is
            what the follower covers while turning back to the drift at ``omega_avoid``. Measured worse on the
            packaged world (3/10 on seeds 0-9): F1 then lands on P's line, 0.455 m beside its *estimate* of F2,
            and the estimate's few cm of error close the 5.5 cm design gap; kept for the record.
        design_radius: radius [m] of the disc a neighbour is modelled as in ``calibrate_design``: the bounding
            disc of a Pioneer body seen from its pose point (rear face 0.26 m behind it with the Pioneer-2's
            4 cm box offset, half width 0.19-0.2 m: hypot = 0.32 m). With ``echo_depth`` (0.26 m) the disc
            missed L's rear corner in F1's -15 deg cone, which then read 0.2 m against a threshold of 0.2 m
            after the formation settled: Form Change at 5-14 s in 3 of 50 jittered starts.
        start_omega_max: > 0: while the start settles (``calibration_time``) N-f turns at most this fast
            [rad/s]. Rule: ``leader_omega`` (0.05 rad/s), the formation's own turn rate: a jittered start may
            leave 1-2 cm between F1 and F2 (design gap 5.5 cm), and a Pioneer turning at 0.12 rad/s swings its
            corners 2 cm in 0.8 s.
        start_heading_goal, start_heading_max: True (default): the initial leader estimate is laid out in the
            formation's heading, the leader's bearing to its goal from where the references put it (the
            leader heads for its goal), instead of the follower's own heading, when the two differ by at most
            start_heading_max [rad] (20 deg: twice the largest jitter measured). With jittered starts the own
            heading is up to the jitter off the formation's.

    Keep Command (N-s) [RECON duration]:
        keep_time: how long the last A-mode command is held after leaving A-mode [s].

    Sonar / Leader Estimate [RECON, seed_facts 2.1, 2.3] (``shadow_margin``: a tracking sonar
    reading shorter than the predicted leader reading by more than this [m] sees an obstacle):
        echo_depth: distance from the echo point on the leader's body to its centre [m]
            (a Pioneer's half length ~0.22 m). Eq. 3's s_i is the reading converted to a
            centre-to-centre range: s_i + (transducer position along the beam) + echo_depth.
        assign_half_width: a sonar belongs to the tracking set when |phi_i - gamma_hat| is below
            this [rad]: half cone 15 deg + ~25 deg, the angular half size of a Pioneer at 0.6 m
            (a 30 deg cone sees a 0.45 x 0.40 m body up to ~35-40 deg off its axis).
        visibility_radius: effective body radius [m] of the visibility-interval bearing
            (``sonar.visibility_bearing``): h = half cone + atan(radius / d).
        clear_gate: a sonar next to the seen run constrains the bearing ("sees nothing there") only
            when its centre range exceeds the prediction by more than this [m].
        fix_with_stale: also make a fix on steps where no tracking sonar fired (from the latest,
            possibly stale readings).
        exclude_half_width: sonars within this of the predicted bearing [rad] may see the leader's
            body (15 deg half cone + ~20 deg half the body's angular size at 0.6 m); they count as
            obstacle detectors only when clearly shorter than the leader prediction.
        gate: a fired tracking sonar counts (w_i = 1) only when its centre range is within this of
            the predicted leader distance [m]; it grows by ``gate_growth`` [m/s] while the leader
            is not seen, up to ``gate_max`` [m].
        estimate_gain: weight of a new Eq. 3 fix in the leader position filter (0..1).
        heading_window: samples over which the leader heading/speed are differenced (m, 2.1).
        heading_min_travel: fraction of v0 * m * Ts the estimate must travel to update its heading.
        speed_gain: low-pass weight of a new leader heading / speed sample (0..1); the speed
            sample is the windowed displacement projected on the estimated heading (capped at v_max).
        estimate_turn_rate: the estimated leader heading turns by at most this [rad/s] (the leader's
            own turns are <= ``leader_omega``; quantisation noise and obstacle echoes must not spin it).

    Guard [RECON]: guard_margin, guard_band, guard_watch: in N-f a forward sonar that saw a
        neighbour closer than ``guard_watch`` [m] at the start and now reads more than
        ``guard_margin`` [m] shorter caps the speed, ramping it to 0 over ``guard_band`` [m]
        (2 sigma of the doubled sonar noise at 0.2 m is 0.04 m).

    SMI law [RECON, seed_facts 2.2]:
        k_d: distance gain [1/s]; k_gamma: bearing gain [1/s].
        min_cos_gamma: |cos gamma| floor of the SMI's 1/cos(gamma) [-].
        omega_follow_max: |omega| cap of the SMI command [rad/s]: in the Triangle F1 and F2 are only
            ~6 cm apart and a Pioneer's corners sweep 0.30 m when it turns, so N-f turns gently.

    Obstacle detection and sub-modes [RECON, seed_facts 2.4]. Detection thresholds are on the raw
    sonar reading (transducer to echo) [m]; a sonar that may see the leader counts as an obstacle
    detector only when its reading is shorter than what it would read of the leader
    (``sonar.predicted_readings``) by more than ``shadow_margin``:
        detect_front: cap of every threshold, scaled by |cos phi| (same forward warning distance for
            every sonar); detect_side: the floor of that cap for the side sonars.
        calibration_time, calibration_margin, detect_floor: each follower lowers a sonar's threshold
            to (its shortest reading during the first ``calibration_time`` [s]; 4 s: a start off the design
            formation settles within ~3 time constants of the SMI, 1 / k_d = 1.25 s; [S0] IV says "a few
            initial seconds"; 1 s left jittered starts with a Form Change in the first seconds)
            - ``calibration_margin`` [m], not below ``detect_floor`` [m]. [S0] IV: the robots start in
            formation and "an object
            detected by F1 and F2 during a few initial seconds was L"; so whatever is seen then is the
            formation (L's corners enter the diagonal cones as L pulls away), and the
            formation's own robots never count as obstacles. The one rule replaces the one-seed
            ``detect_diagonal`` and holds for any formation the robots start in.
        back_distance: any front reading below this -> Back [m].
        v_slow: forward speed in Front / Front-Left / Front-Right [m/s].
        omega_avoid: turn rate in Front / Front-Left / Front-Right / Left-Front-Right [rad/s].
        k_side: Left / Right turn gain [rad/s per m of intrusion]; omega_side_max its cap [rad/s].
        k_centre: Left-Right centring gain [rad/s/m].
        v_back: reversing speed in Back [m/s]; back_time: how long Back lasts [s].
        lfr_back_time: Left-Front-Right lasting this long turns into Back [s].

    F-mode (final approach) [RECON; [S0] omits it]:
        final_radius: the leader decelerates linearly inside this distance of the goal [m];
            followers enter F-mode when their leader estimate is this close to the goal.
        final_stop: the leader stops inside this distance [m] (<= the scenario goal tolerance).

    Leader goal seeking (policy ``navigator-leader``) [RECON]:
        leader_heading_gain: omega = gain * (goal bearing error) [1/s].
        leader_omega: the leader's turn rate in avoidance and its cap when heading for the goal
            [rad/s]: gentle, because its followers are a few cm behind it (see ``leader.py``).
        leader_detect_front / _diagonal / _side: the leader's obstacle thresholds on the raw reading
            [m]. Only its side sonars (|phi| >= 70 deg) turn it in Left / Right; a diagonal detection
            alone holds the course (the obstacle is beside the path, not in it).
            Rule for leader_omega: the followers' heading estimate lags the leader by ~1.5 s and the
            Triangle leaves 3.5 cm between L's rear corner and F2, which a heading difference of
            ~5 deg closes; 0.05 rad/s x 1.5 s = 4.3 deg. ``estimate_turn_rate`` is the same bound on
            the estimate (no follower believes the leader turns faster than it can).

    Leader avoidance and turning-leader tracking (issue 10, docs section "Leader avoidance and
    turning-leader tracking"; every one is OFF by default (0), measured but not reaching the random-family
    target, so the defaults keep the packaged-world behaviour) [RECON]:
        leader_corridor: > 0 switches the leader to a planned side-step: echoes of its forward sonars
            (|phi| <= 60 deg) within ``leader_lookahead`` [m] that lie ahead inside |y| < leader_corridor
            [m] turn it at ``leader_omega`` to the side needing the shorter step (at most 60 deg off the
            goal bearing), then it holds its heading while the obstacle is beside it. Rule: 0.6 m = the
            formation's half width (F2's slot 0.30 m + a Pioneer's half width 0.20 m) + 0.1 m, so that the
            whole Triangle passes. leader_lookahead: 2.0 m, the forward distance of a 1.2 m side-step at
            turn radius v0 / 0.1 rad/s = 1 m (a 60 deg arc is 0.87 m forward, 0.5 m sideways; the 60 deg
            course then 0.58 m forward per 1 m sideways).
        open_distance: > 0: a follower in N-f adds this to d_ref [m] ("opens up", drops back) while it
            sees an obstacle ahead or its estimate of the leader turns, and for ``open_hold`` [s] after,
            not in F-mode. Rule: 0.3 m = half the Triangle's 0.6 m; it makes the F1-F2 gap
            0.46 x 1.5 - 0.40 = 0.28 m and L-F2 about 0.3 m, more than the forward shift of the inside
            follower in a turn of radius 1-3 m (0.1 m, see the docs). open_hold: 10 s, the time to pass a
            1 m obstacle at v0. open_lookahead: 3.0 m, the leader's 2 m look-ahead plus the follower's
            0.9 m behind it (the Pioneer-1 reads up to 3.5 m). open_half_angle: 20 deg, the sonars that
            look along the path (Pioneer-1: 0, +-15 deg); a sonar that may see the leader counts only when
            clearly shorter than the leader's predicted reading. open_turn_rate: 0.04 rad/s, above the
            noise of the windowed turn rate of the estimate (~0.03 rad/s) and below the leader's turns.
        heading_lead: > 0: the SMI uses the leader heading extrapolated this far [s] at the estimate's
            windowed turn rate (``LeaderEstimate.predicted_heading``). Rule: the estimate's lag,
            (heading_window / 2) Ts + Ts / speed_gain = 1.0 + 0.5 = 1.5 s.
        fix_gate_extra: > 0: a Leader Estimate fix farther than (range gate + this) [m] from the
            prediction in 2-D is dropped (an echo beside the leader). Rule: 0.15 m, the lateral error of
            one 15 deg bearing quantum at 0.6 m (0.6 sin 15 deg = 0.16 m).
        guard_stall_time: > 0: a follower held at standstill by the guard for this long [s] takes the
            guard's short readings outside the leader's cone for an obstacle (A-mode, Form Change) instead
            of waiting behind it for ever. Rule: 2 s, as ``nr_clear_time``.
        static_echo_age: > 0: a follower places its echoes in the world frame (dead reckoning) and calls
            an echo *static* when one seen at least this long ago [s] lies within 0.5 v0 x this [m] of it
            (half the leader's travel in that time; ``echoes.StaticEchoMemory``, kept 2 x this). While the
            leader estimate moves (speed >= v0 / 2, not in F-mode, before Form Change) static echoes are
            no Leader Estimate fix and, below the detection threshold, count as an obstacle even in the
            leader's cones. Rule: 1.5 s, the estimate's lag (0.15 m of leader travel, well above the
            1 cm sonar noise and the cm of dead-reckoning drift in 1.5 s).
        leader_ramp_time: > 0: the leader's A-mode turn rate ramps from 0 to ``leader_omega`` over this
            long [s] after it enters A-mode, so that its followers can open before it turns away. Rule:
            open_distance / v0 = 3 s, the time a follower needs to drop back by ``open_distance``
            when it stops.
        close_in_line: True: no opening (``open_distance``) while the follower is in Line behind its Form Change
            leader: it drives in that leader's track, so a turn needs no extra gap, and an opened Line
            only delays N-r (the follower falls 0.3 m further behind).
        static_in_line: True: ``static_echo_age`` also works after Form Change (in Line and N-r), where the
            Line leader is the tracked robot.

    3-4 followers, the Fujimori wedge (issue 10; docs section "3-4 followers") [RECON]:
        line_slot_clearance: a Form Change lines up behind the chosen neighbour only when the Line slot
            straight behind it is at least this [m] from every other design slot; else behind the robot
            whose slot is there, to the tail of that column (``roles.line_tail``: in the 4-wedge F4 sits
            0.31 m from the Line slot behind F2, so F1 lines up behind F4), and the Wait is longer by the
            longitudinal distance between the first choice and the tail at v0. Rule: 0.45 m, a Pioneer's
            length: two slots closer than that overlap in some heading. Only for a chosen neighbour, not for
            the fallback behind the own leader (no neighbour seen), and only when the episode's team is
            known (``NavigatorPolicy.set_team``; the runners set it): a design slot may be an absent robot.
            0 = off.
        chain_side_of_leader: a second-rank follower (F3 / F4, ``chain_form_change``) that Form Changes
            lines up behind its own leader and takes that leader's side (seen from its own slot) as its
            free side: it drives in its leader's track, and what it sees at that moment may be its own
            leader standing in its Wait (F3 closes on F1 while the estimate lags), not the obstacle.
        chain_keep_estimate: such a chain Form Change keeps the leader estimate (the same robot, only the
            references change) and has no Wait: the leader is already ahead (the Line slot straight behind
            F1 is 2 cm behind F3's wedge slot). With the Wait and the estimate re-seeded at the design
            position, Move Prediction (Eq. 6) carried F3's estimate of F1, which stood in its own Wait,
            0.5 m ahead, and the grown range gate then took the obstacle for F1. In Line (A-mode, N-s) the
            chain also holds that estimate instead of Move Prediction: its leader is the blocked robot that
            stands in its Wait or creeps at ``v_slow``, and the follower sees it with its front sonars.
        chain_seen_obstacle: after such a chain Form Change, N-r starts only once the follower has seen
            an obstacle (closer than ``nr_clear_distance``) after its Wait, and then the usual
            ``nr_clear_time``: the Form Change may have come from closing on the standing leader before
            the obstacle was in view (``nr_min_line_time`` then elapsed in front of the obstacle).
        chain_clear_side: after a chain Form Change only the sonars on the wedge side (away from the own
            leader's side, where the step back into the wedge slot goes) count for the N-r clearance
            (``nr_clear_distance``): the neighbours on the other side (F2 beside F3 in the 3-wedge) are
            always within 0.8 m and kept F3 in Line to the end.
        chain_reconstruct: False (default): a chain follower stays in Line behind its own leader to the end
            (no N-r): its Line slot is 0.155 m from its wedge slot (F3: 0.6 m straight behind F1 instead of
            0.6 m at 15 deg), which changes no final pairwise distance of the wedge by more than 0.09 m, and
            its step back at the goal, 0.5 m behind a stopping leader, ended in F1-F3 contacts (packaged,
            3 followers, seeds 0-19: 6/20 with it, 10/20 without).
        chain_stall_time: a second-rank follower held at standstill by its guard for this long [s] (its
            leader stopped right in front of it: the blocked leader's Wait) makes the chain Form Change
            without waiting for an obstacle detection. Rule: 1 s = ``keep_time``, well inside the leader's
            5 s Wait, so that the follower is in its leader's track when that leader moves off sideways.
            0 = off.
        chain_turn_radius: a chain follower in Line turns no tighter than this radius [m]
            (|omega| <= |v| / r): turning in place sweeps a Pioneer's corners 0.30 m from its centre, into
            its leader 0.55 m away. Rule: 0.5 m, the Line's centre distance less 0.1 m. 0 = off. (The same
            limit on F1's N-r, which has F3 behind it, removed the F1-F3 contacts right after N-r start but
            made F1 arrive later: 5/20 against 10/20 on seeds 0-19; not kept.)
        chain_calibration_time, chain_calibrate_design: the start calibration of a second-rank follower
            (F3 / F4): 1 s on its own readings, without the design readings (``calibrate_design``), as
            before branch navmirror. Measured at the merge: the 4 s design calibration of the first rank
            (jittered starts) took the packaged world with 3 followers from 10/20 to 1/20 (F1-F3 x10,
            F3-obstacle x9, seeds 0-19); each part alone did not, both together did. Which of F3's
            sonars it blinds was not isolated [RECON].
        final_leader_slot: F-mode starts when the leader estimate is within ``final_radius`` of where the
            design puts that leader when L is at its goal (L's goal + the leader's slot, rotated by the
            estimated heading), not of L's goal itself: a second-rank leader (F1 for F3) or a Line leader
            stops 0.6 m or more short of L's goal, so its follower never braked with it.
    3-4 followers, round 2 (issue 10, branch navmulti2; docs "3-4 followers, round 2") [RECON]:
        chain_stall_slow: the chain Form Change by standstill (``chain_stall_time``) also counts a second-rank
            follower whose own N-f command is at standstill (v <= 0.1 v0; not in F-mode, not while the start
            settles), not only one held by its guard: F3 behind F1 standing in its Wait is stopped by the SMI
            (its leader estimate stopped 0.6 m ahead), its guard never capped it, and it met the obstacle F1
            had avoided 10 s later (3 followers, seeds 0-19: F3-obstacle x4, chain Form Change at 35.6 s).
        chain_line_extra: [m] a chain follower's Line reference is ``line_distance`` + this, and its Line gap
            stop (``line_gap_stop``) is moved back by as much: at its N-r start its leader (F1) turns on the
            spot, which sweeps a Pioneer's corners 0.30 m from its centre, and a chain 0.52-0.58 m behind it
            was hit (F1-F3 x5 of seeds 0-19). Rule: 0.1 m = 0.30 + 0.30 (both corner radii) + 0.1 margin - the
            0.6 m Line. It stays in Line to the end (``chain_reconstruct`` off): 0.7 m straight behind F1 moves
            the wedge's final pair distances by at most 0.1 m.
        nr_tail_margin: [m] a follower that lined up behind the tail of the other column (``roles.line_tail``:
            F1 behind F4) puts its N-r target P this much farther out than its design slot beside its first
            choice (F2): P is laid out from the tail's estimate, 1 m away, whose heading is 4-6 deg and position
            6-9 cm off at that moment (F1 just drove 0.85 m sideways to reach the tail's track), and the tail
            itself stands 6 cm off its own slot; the design gap beside F2 is 5.5 cm. Chosen among 0.2 / 0.25 /
            0.3 on seeds 0-19 (8 / 14 / 12 of 20 before ``nr_tail_side_clear``, 17 / 18 / - with it; 0.3 leaves
            final pair errors > 0.2 m to the tail). 0 = off.
        nr_tail_via: [m] from the tail, N-r first drives to Q = P - this along the drift (straight behind P),
            then up P's drift line, as a follower in Line beside P does: the straight line crosses the rear of
            the first choice (F2). 0 = off.
        nr_tail_gap_stop: [m] from the tail, N-r's speed is capped by the raw readings of the sonars within
            30 deg of the heading: v0 at a Line's reading (``line_distance`` - sensor offset - ``echo_depth``),
            0 at this reading: the robots ahead (F4, F2) brake for the goal while the Move-Predicted Line
            leader drives on (F1-F4 contacts at 58 s, 2-3 of 20). 0 = off.
        nr_tail_side_clear: [m] on the last N-r leg from the tail, while a sonar more than 20 deg towards the
            column's side (where F2 is) reads less than this, the follower turns away at omega_avoid / 2: it drives
            up P's drift line in the estimate's heading, 4-10 deg off towards F2, and its front corner met F2's
            side at the goal (F1-F2 x4 of seeds 0-19). Rule: 0.2 m raw = 0.5 m centre to centre sideways (sensor
            0.1 m inside the side, F2's half width 0.2 m), 0.045 m more than the design's 0.455 m. 0 = off.
    4 followers, the tail margin given back (issue 10, branch navmulti3; docs "3-4 followers, round 2") [RECON]:
        nr_tail_side_see: [m] on the last N-r leg from the tail, while the side sonar towards the column (the
            90 deg transducer) reads less than this, it sees the first choice (F2) beside me, and P's
            ``nr_tail_margin`` is re-laid from that reading: P lies reading - ``nr_tail_side_clear`` towards
            the column from me, between the design slot and the slot + the margin (either way). The margin
            is for the approach past F2 from the tail's poor estimate, not for the final slot: with it F1
            ended 0.11-0.14 m outside its slot and N-f cannot close that behind a stopped leader (final F1-F4
            pair errors 0.21-0.24 m, 9 of seeds 0-59). Rule: 0.45 m = the design's raw side reading 0.155 m
            + the margin 0.25 m + the side clear's 0.045 m. N-r counts P as reached by the part given back
            sooner (the rest may be out of reach of a unicycle that is level with P). 0 = off.
        nr_tail_fit_cut: [rad] while part of the margin is given back, the last leg may cut towards the column by
            this (not ``nr_cut_angle``). Rule: a Pioneer's front corner (0.225 m ahead) turned by it moves
            0.225 sin(0.2) = 0.045 m sideways, the side clear's room beyond the design gap.
    Mirrored world with 3-4 followers (issue 10, branch navmirror4; docs "Mirrored world with 3-4 followers")
    [RECON]. The tail return from the roles and the geometry of the run, the same code for either side:
        nr_tail_via_clear: [m] from the tail, Q (``nr_tail_via`` straight behind P) moves farther back along the drift,
            at most to the follower's own place (a side step), until the straight line from the follower to Q passes
            the tail at least this far from its centre (``reform.tail_via_offset``; the tail's position is the
            Move-Predicted estimate, brought in to the front sonars' range when they read it shorter). Rule:
            0.55 m = a Pioneer's corner radius 0.30 + its half width 0.20 + 0.05 m, the tail estimate's longitudinal
            error at N-r start (2-5 cm measured, both worlds). In the mirrored 3-wedge (F2 behind F3) P is 0.64 m
            ahead of the tail and Q 0.6 m behind it lay abreast of F3: F2's side met F3's rear corner 3-5 s after
            its N-r start (7 of seeds 0-9). 0 = Q fixed ``nr_tail_via`` behind P (navmulti2).
        nr_tail_body_gate: in N-r from the tail, the old Line leader's predicted body (what its cones may read, not an
            obstacle) is ``gate`` larger: its estimate is laid out from a Line 0.6 m behind it, up to 9 cm off
            sideways, and F2 turning out from behind F3 read F3's rear corner in its 30 deg cone, took it for an
            obstacle (A-Left) and turned right, into F3.
        nr_tail_settle_time, nr_tail_settle_angle: [s], [rad] ``nr_tail_margin`` is kept in full only when the
            follower is not yet settled in the tail's track: its course made good over the last
            ``nr_tail_settle_time`` against the tail estimate's heading, 0 of the margin within
            ``nr_tail_settle_angle``, all of it at twice that (``reform.settle_fraction``). Measured at N-r start:
            the unmirrored 4-wedge's F1 (just driven sideways into F4's track) 17-27 deg off, the tail estimate's
            heading 2-9 deg off and P 0.05-0.22 m towards F2 (the margin's reason); the mirrored 3-wedge's F2 (behind
            F3 for 10 s) within 7 deg, P within 0.1 m either way, and the whole margin left it 0.25-0.35 m outside
            its slot (final F1-F2 pair errors, the side sonar sees F1 only at the end: F2's slot is 6 cm ahead of
            F1's). Rule: 7.5 deg = half the 15 deg sonar spacing (the quantum of the estimate's bearing), 5 s =
            ``wait_time``. 0 = the whole margin always (navmulti2).
    Random family, navrand round 3 (docs "Random family, round 3: the leader passes with the formation's
    width") [RECON]. ``final_longitudinal_gain`` and ``open_close_rate`` are on by default; ``leader_pass`` is
    OFF by default since the merge: with the other branches' start rules it fired in jittered packaged starts
    (a 5 deg heading puts the ellipse in the front strip): jittered starts, seeds 0-49, 47/50 without it,
    34/50 with it (L-F2 x13 at 5-7 s), and without the opening switches (off: they cost the packaged world) it did
    not help the random family (merged defaults, worlds 0-99: 4/100 with it, 6/100 without):
        leader_pass: the leader plans a pass of a large obstacle from its own sonar map
            (``leader_map.SonarGrid``, cells ``leader_map_cell`` [m], occupied at log-odds >=
            ``leader_map_threshold``) when both front sonars read less than ``leader_pass_trigger`` [m];
            it pursues a lane (lateral offset in the start-goal frame) whose corridor (the episode's design
            slots opened by ``open_distance``, + ``leader_pass_body`` [m] + ``leader_pass_margin`` [m]) is
            free from the formation's depth behind it to ``leader_pass_lookahead`` [m] ahead; holds its
            heading for ``leader_pass_delay`` [s] first (open_distance / v0), then turns at most
            ``leader_pass_omega`` [rad/s] towards a point ``leader_pass_pursuit`` [m] ahead on the lane, at most
            ``leader_pass_max_heading`` [rad] off the line; lanes beyond ``leader_pass_max_lane`` [m] are
            infeasible (then only L's own corridor is planned); it slows (to 0.2 v0) from
            ``leader_pass_stop`` + ``leader_pass_slow`` down to ``leader_pass_stop`` [m] of a cell in its own
            way. After the pass it drives at ``leader_settle_speed`` x v0 for ``leader_settle_time`` [s].
        final_longitudinal_gain: [1/s] in F-mode a follower's speed is capped at v_l + gain x (its distance
            behind L along L's estimated heading - d_ref cos gamma_ref): it stops at its slot's distance behind
            L, not at d_ref. 0 = off.
        open_close_rate: [m/s] an opened follower closes by at most this rate. 0 = in one step.
    Random family from the leader's side, branch navleader (docs "Random family from the leader's side")
    [RECON]; every one OFF by default (measured, none lifts the random family over 100 worlds):
        leader_open_speed: > 0: L drives at this speed [m/s] in A-mode, N-s and a pass. Rule: v_max (0.2 m/s);
            the followers' estimate of L's speed is capped at v0, so each drops back by
            (v_max cos(gamma_ref) - v0) / k_d = 0.09-0.12 m, more than the 5 cm that make the closed
            Triangle's rotation about L contact-free (rigid-body check of the Pioneer bodies).
        leader_no_back: L never reverses (its followers are behind it): a front reading below ``back_distance``
            stops it and it turns on the spot to its chosen side.
        leader_track_heading: > 0: L caps its turn rate so that its heading leads a first-order model of its
            followers' heading by at most this [rad]; the model's time constant is the followers' heading-estimate
            lag (heading_window / 2 x Ts + Ts / speed_gain = 1.5 s) + ``leader_track_distance`` [m] / L's speed.
            Rule for the cap: 10 deg, under the 12.5 deg at which a left turn brings F2's front corner onto L's
            rear in the closed Triangle. leader_track_distance: 0.6 m, the followers' d_ref.
        leader_pass_side: -1 / +1: a pass goes right / left of the obstacle where that lane is feasible; 0: the
            side with the shorter step.
        leader_pass_confirm: a pass starts only when a map cell lies in L's own strip (half width
            ``leader_pass_body``) on the straight line to the goal within ``leader_pass_trigger``.
        leader_pass_own: a pass plans L's own corridor only (the obstacle is left to the followers' Form Change).
    Random family, the leader's pass, branch navpassL (docs "Random family: the leader's pass clears the obstacle")
    [RECON]; every one OFF by default (measured with ``leader_pass_delay`` 0: round 3's rule open_distance / v0
    gives 0 s for followers that do not open):
        leader_pass_replan: while a pass still holds its heading (``leader_pass_delay``), its side and corridor are
            chosen again at every step (the map fills in during the first sonar cycles; the first step's choice
            rested on one or two readings).
        leader_pass_clear: the heading a pass pursues must keep L's own strip (half width ``leader_pass_body``)
            free of map cells over ``leader_pass_pursuit`` [m]: where the pursuit heading does not, it turns
            further towards the pass side (up to 90 deg off the line); the straight hold of ``leader_pass_delay``
            ends as soon as L's own strip ahead is blocked within ``leader_pass_pursuit``.
        leader_pass_cone: the pass starts only when the cones' readings prove an obstacle in L's own strip (half
            width ``leader_pass_body``, within ``leader_pass_trigger`` on the line to the goal): an echo at range r
            lies somewhere on its cone's arc at r, less the parts another cone reads past by more than
            ``leader_pass_cone_tol`` [m]; the strip is blocked if one front cone's arc lies inside it, or if the
            echoes of the two front cones cannot both lie on one side of it (one convex obstacle between them
            crosses it). Rule for the tolerance 0.1 m: three standard deviations of the 1 % range noise at
            2.5 m (7.5 cm) + L's travel in one sonar cycle at v_max (8 x 40 ms x 0.2 m/s = 6 cm), rounded down.
        leader_pass_tight: where the formation's corridor (margin ``leader_pass_margin``) has no lane, a pass tries
            it with half the margin before it falls back to L's own corridor (the followers' Form Change).
        leader_open_pass_only: ``leader_open_speed`` applies in a pass only, not in the reactive leader's A-mode and
            N-s (in the jittered packaged starts L's brief reactive avoidance at v_max cost F1-F2 contacts).
    Random family, the followers' side (branch navfollow; docs "Random family: the followers' side") [RECON].
    Measured: 41 of the 46 leader-follower contacts of worlds 0-49 come 0.4-0.9 s after the reactive leader's
    A-Back (it stops at the obstacle and backs at 0.05 m/s); the Triangle leaves 3.5 cm between L's rear and F2's
    front, less than a follower at v0 covers while one sonar refires (7 x 40 ms) and it brakes (0.3 m/s^2):
        open_base: [m] a standing margin: in N-f (not in F-mode, not in Line) the distance reference is d_ref + this
            (closing at ``open_close_rate`` in F-mode). 0 = off.
        yield_speed, yield_window, yield_hold, yield_half_angle, yield_turn_max: the yield guard
            (``GuardMixin._yield_speed``): the speed of what a forward guard sonar (|phi| <= yield_half_angle) sees at
            formation distance (its oldest of three readings below the start reading + yield_window [m]), from the
            range change and the own dead-reckoned travel along the beam over the three readings (own heading turned
            by at most yield_turn_max [rad]); below yield_speed [m/s] the follower's speed is capped at it for
            yield_hold [s]. yield_speed 0 = off.
        guard_reverse: [m/s] the yield's cap and the start-calibrated guard's ramp (``_guard_speed``) may go down
            to -guard_reverse (the follower backs away from a leader that backs towards it; Pioneer-1s have no rear
            sonars, so only this slowly). 0 = never below 0 (the guard as before).
        follow_reverse_max: [m/s] the SMI command of N-f never backs faster than this (an opened or fallen-back
            follower slows down instead of reversing blindly into a neighbour behind it). 0 = unlimited.
        open_leader_strip, open_leader_ahead: > 0: the far-obstacle trigger of ``open_distance`` counts only echoes
            (placed on the sonar axis) more than open_leader_ahead [m] ahead of the leader estimate and less than
            open_leader_strip [m] beside its centre line: an obstacle in the leader's own way, not in the follower's.
    Random family, the followers' side, round 2 (branch navpassF; docs "Random family: swept-body guard") [RECON]:
        sweep_time: [s] > 0: the **swept-body guard** (``GuardMixin._sweep_filter``): outside the Triangle's N-f
            (A-mode, N-s, N-r, Line) each echo nearer than ``sweep_range`` [m], placed on its sonar's axis and taken
            as static, must stay outside the own body (half sizes ``sweep_half_length``, ``sweep_half_width`` [m],
            grown by ``sweep_margin`` [m]) along the arc the command (v, omega) drives over sweep_time; otherwise
            the nearest command (v and omega scaled by 1, 1/2, 1/4, 0) whose arc is clear is taken, (0, 0) if none.
            0 = off. sweep_spread: each echo also at +- this fraction of the half cone off the axis (0 = axis only).
            sweep_triangle: the guard also in the Triangle's N-f and F-mode, without the sonars that may see the
            leader (the tracking set and those near its bearing: L's rear is 3.5 cm from F2's front corner by design).
            sweep_memory: [s] > 0: the side sonars' (|phi| > 60 deg) echoes are also kept this long in the dead-reckoned
            world frame and checked (a turn carries a neighbour seen beside into the Pioneer-1's blind 45-75 deg).
            sweep_line_leader: in Line's N-f the guard leaves out the sonars that may see the Line leader (it drives
            on at up to v_max, 0.15 m ahead of the front; ``_line_gap_speed`` keeps that gap).
        Rules: sweep_time 1 s = one sonar cycle (7 x 40 ms) + braking from v_max at 0.3 m/s^2 (0.67 s), rounded up;
        sweep_margin 0.03 m = 3 sigma of the 1 cm sonar noise; sweep_range 0.6 m: nothing farther from a sonar can be
        reached in sweep_time at v_max; half sizes = the Pioneer-1 body (``robots.py``). Measured set (not defaults):
        sweep_time 1, sweep_spread 0.5 (tuned over 0 / 0.5 / 1 on random worlds 0-49), sweep_memory 1 s.
    """

    # switches
    use_keep_command: bool = True
    use_form_change: bool = True
    use_sonar_prediction: bool = True
    use_move_prediction: bool = True
    use_position_approach: bool = True
    # speeds
    v0: float = 0.1
    v_max: float = 0.2
    omega_max: float = 6.0
    # Form Change / N-r
    formation_slots: dict[str, tuple[float, float]] | None = None
    neighbour_behind: float = 0.2
    neighbour_radius: float = 1.0
    line_distance: float = 0.6
    line_bearing: float = 0.0
    line_shape_code: int = SHAPE_LINE
    triangle_shape_code: int = SHAPE_TRIANGLE
    wait_time: float = 5.0
    nr_clear_distance: float = 0.8
    nr_clear_time: float = 2.0
    nr_min_line_time: float = 12.0
    nr_reach_distance: float = 0.1
    nr_pass_clearance: float = 0.5
    nr_target_eq7: bool = False
    nr_design_slot: bool = True
    nr_drift_line_heading: bool = True
    nr_cut_angle: float = 0.05
    nr_abreast_reach: float = 0.2
    nr_arrive_gain: float = 0.5
    nr_via_reach: float = 0.15
    nr_gain_heading: float = 1.5
    line_gap_stop: float = 0.52
    line_gap_detect: bool = True
    line_front_free_side: bool = True
    chain_form_change: bool = True
    nr_timeout: float = 30.0
    eq9_literal: bool = True
    eq8_literal: bool = False
    # Keep Command
    keep_time: float = 1.0
    # sonar / leader estimate
    echo_depth: float = 0.26
    assign_half_width: float = math.radians(40.0)
    exclude_half_width: float = math.radians(40.0)
    visibility_radius: float = 0.24
    fix_with_stale: bool = False
    gate: float = 0.12
    gate_growth: float = 0.1
    shadow_margin: float = 0.1
    clear_gate: float = 0.35
    gate_max: float = 0.6
    estimate_gain: float = 0.3
    heading_window: int = 20
    heading_min_travel: float = 0.3
    speed_gain: float = 0.2
    estimate_turn_rate: float = 0.05
    open_distance: float = 0.0
    heading_lead: float = 0.0
    open_lookahead: float = 2.0
    open_half_angle: float = math.radians(20.0)
    open_hold: float = 10.0
    open_turn_rate: float = 0.04
    guard_stall_time: float = 0.0
    fix_gate_extra: float = 0.0
    static_echo_age: float = 0.0
    leader_ramp_time: float = 0.0
    close_in_line: bool = False
    static_in_line: bool = False
    # mirrored world and start jitter (navmirror) [RECON]
    nr_design_frame_line: bool = True
    nr_approach_angle: float = math.pi / 4.0
    nr_lookahead: float = 0.3
    nr_pass_width: float = 0.0
    nr_via_lateral: float = 0.03
    nr_via_anticipate: bool = False
    calibrate_design: bool = True
    start_heading_goal: bool = True
    start_heading_max: float = math.radians(20.0)
    start_omega_max: float = 0.05
    design_radius: float = 0.32
    # SMI
    k_d: float = 0.8
    k_gamma: float = 1.5
    min_cos_gamma: float = 0.3
    omega_follow_max: float = 0.8
    # avoidance
    detect_front: float = 0.45
    guard_margin: float = 0.04
    guard_band: float = 0.05
    guard_watch: float = 0.6
    calibration_time: float = 4.0
    calibration_margin: float = 0.08
    detect_floor: float = 0.05
    detect_side: float = 0.12
    back_distance: float = 0.15
    v_slow: float = 0.05
    omega_avoid: float = 0.4
    k_side: float = 3.0
    omega_side_max: float = 0.4
    k_centre: float = 2.0
    v_back: float = 0.05
    back_time: float = 1.5
    lfr_back_time: float = 3.0
    # F-mode
    final_radius: float = 0.5
    final_stop: float = 0.05
    # leader
    leader_heading_gain: float = 1.0
    leader_omega: float = 0.05
    leader_detect_front: float = 0.45
    leader_detect_diagonal: float = 0.3
    leader_detect_side: float = 0.05
    leader_corridor: float = 0.0
    leader_lookahead: float = 1.5
    # 3-4 followers: the Fujimori wedge (issue 10, branch navmulti; docs "3-4 followers")
    line_slot_clearance: float = 0.45
    chain_side_of_leader: bool = True
    final_leader_slot: bool = True
    chain_keep_estimate: bool = True
    chain_seen_obstacle: bool = True
    chain_clear_side: bool = True
    chain_reconstruct: bool = False
    chain_stall_time: float = 1.0
    chain_turn_radius: float = 0.5
    chain_calibration_time: float = 1.0
    chain_calibrate_design: bool = False
    # 3-4 followers, round 2 (issue 10, branch navmulti2; docs "3-4 followers, round 2")
    chain_stall_slow: bool = True
    chain_line_extra: float = 0.1
    nr_tail_margin: float = 0.25
    nr_tail_via: float = 0.6
    nr_tail_gap_stop: float = 0.1
    nr_tail_side_clear: float = 0.2
    # 4 followers, tail margin given back by the side sonar (issue 10, branch navmulti3; docs "3-4 followers, round 2")
    nr_tail_side_see: float = 0.45
    nr_tail_fit_cut: float = 0.2
    # mirrored world with 3-4 followers (issue 10, branch navmirror4; docs "Mirrored world with 3-4 followers")
    nr_tail_body_gate: bool = True
    nr_tail_via_clear: float = 0.55
    nr_tail_settle_time: float = 5.0
    nr_tail_settle_angle: float = math.radians(7.5)
    # ---- navrand: random family with 2 followers (formation pass of the leader, docs "Random family") ----
    leader_pass: bool = False
    leader_pass_trigger: float = 2.5
    leader_pass_lookahead: float = 3.0
    leader_pass_margin: float = 0.2
    leader_pass_body: float = 0.2
    leader_pass_omega: float = 0.1
    leader_pass_delay: float = 3.0
    leader_pass_max_heading: float = math.radians(60.0)
    leader_pass_pursuit: float = 1.0
    leader_pass_max_lane: float = 2.5
    leader_map_cell: float = 0.05
    leader_map_threshold: float = 2.0
    open_close_rate: float = 0.03
    final_longitudinal_gain: float = 0.5
    leader_settle_time: float = 20.0
    leader_pass_stop: float = 0.4
    leader_pass_slow: float = 1.0
    leader_settle_speed: float = 0.5
    # ---- navleader: random family from the leader's side (issue 10 item 3; docs "Random family, leader side") ----
    leader_open_speed: float = 0.0
    leader_no_back: bool = False
    leader_track_heading: float = 0.0
    leader_track_distance: float = 0.6
    leader_pass_side: float = 0.0
    leader_pass_confirm: bool = False
    leader_pass_own: bool = False
    # ---- navpassL: random family, the leader's pass clears the obstacle (docs "Random family: the leader's pass") ----
    leader_pass_replan: bool = False
    leader_pass_clear: bool = False
    leader_pass_cone: bool = False
    leader_pass_cone_tol: float = 0.1
    leader_pass_tight: bool = False
    leader_open_pass_only: bool = False
    # ---- navfollow: random family, 2 followers, the followers side (docs "Random family: the followers yield") ----
    guard_reverse: float = 0.0
    open_leader_strip: float = 0.0
    open_leader_ahead: float = 0.0
    yield_speed: float = 0.0
    yield_window: float = 0.1
    yield_hold: float = 1.0
    yield_half_angle: float = math.radians(45.0)
    follow_reverse_max: float = 0.0
    yield_turn_max: float = 0.05
    open_base: float = 0.0
    # ---- navpassF: random family, 2 followers, F1-F2 contacts (docs "Random family: swept-body guard") ----
    sweep_time: float = 0.0
    sweep_margin: float = 0.03
    sweep_range: float = 0.6
    sweep_half_length: float = 0.225
    sweep_half_width: float = 0.20
    sweep_spread: float = 0.0
    sweep_triangle: bool = False
    sweep_memory: float = 0.0
    sweep_line_leader: bool = False

    def __post_init__(self) -> None:
        positive = (
            "v0",
            "v_max",
            "omega_max",
            "line_distance",
            "nr_clear_distance",
            "neighbour_radius",
            "nr_reach_distance",
            "nr_pass_clearance",
            "nr_via_reach",
            "nr_arrive_gain",
            "nr_gain_heading",
            "line_gap_stop",
            "nr_timeout",
            "assign_half_width",
            "gate",
            "gate_max",
            "k_d",
            "k_gamma",
            "detect_front",
            "detect_side",
            "calibration_margin",
            "guard_band",
            "guard_watch",
            "detect_floor",
            "omega_avoid",
            "final_radius",
            "leader_heading_gain",
            "leader_omega",
            "leader_detect_front",
            "leader_detect_diagonal",
            "leader_detect_side",
            "open_lookahead",
            "leader_lookahead",
            "leader_pass_trigger", "leader_pass_lookahead", "leader_pass_omega", "leader_pass_max_heading",
            "leader_pass_pursuit", "leader_pass_max_lane", "leader_map_cell",
            "leader_map_threshold",
            "leader_track_distance",
            "open_half_angle",
            "back_time",
            "sweep_range", "sweep_half_length", "sweep_half_width",
        )
        non_negative = (
            "wait_time",
            "calibration_time",
            "guard_margin",
            "leader_corridor",
            "leader_pass_margin", "leader_pass_body", "leader_pass_delay", "open_close_rate",
            "final_longitudinal_gain", "leader_settle_time", "leader_settle_speed",
            "leader_pass_stop", "leader_pass_slow",
            "leader_open_speed", "leader_track_heading",
            "guard_reverse", "open_leader_strip", "open_leader_ahead", "yield_speed", "yield_window", "yield_hold",
            "yield_half_angle", "follow_reverse_max", "yield_turn_max",
            "open_base",
            "sweep_time", "sweep_margin", "sweep_spread", "sweep_memory",
            "fix_gate_extra",
            "static_echo_age",
            "leader_ramp_time",
            "neighbour_behind",
            "nr_clear_time",
            "nr_cut_angle",
            "nr_abreast_reach",
            "nr_approach_angle",
            "nr_lookahead",
            "nr_pass_width",
            "nr_via_lateral",
            "start_heading_max",
            "start_omega_max",
            "design_radius",
            "nr_min_line_time",
            "keep_time",
            "echo_depth",
            "gate_growth", "shadow_margin", "clear_gate",
            "heading_min_travel",
            "back_distance",
            "open_distance",
            "heading_lead",
            "open_hold",
            "open_turn_rate",
            "guard_stall_time",
            "v_slow",
            "k_side",
            "omega_side_max",
            "k_centre",
            "v_back",
            "lfr_back_time",
            "final_stop",
            "line_slot_clearance",
            "chain_stall_time",
            "chain_turn_radius",
            "chain_calibration_time",
            "chain_line_extra", "nr_tail_margin", "nr_tail_via", "nr_tail_gap_stop", "nr_tail_side_clear",
            "nr_tail_side_see", "nr_tail_fit_cut",
            "nr_tail_via_clear", "nr_tail_settle_time", "nr_tail_settle_angle",  # navmirror4
        )
        for name in positive:
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise ConfigError(f"NavigatorConfig.{name} = {value!r}: must be a finite number > 0")
        for name in non_negative:
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ConfigError(f"NavigatorConfig.{name} = {value!r}: must be a finite number >= 0")
        for name in ("estimate_gain", "speed_gain", "leader_settle_speed"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not 0.0 < value <= 1.0:
                raise ConfigError(f"NavigatorConfig.{name} = {value!r}: must be in (0, 1]")
        if self.leader_pass_side not in (-1.0, 0.0, 1.0):
            raise ConfigError(
                f"NavigatorConfig.leader_pass_side = {self.leader_pass_side!r}: must be -1 (right), 0 (shorter step) "
                "or 1 (left)"
            )
        if not isinstance(self.leader_pass_cone_tol, (int, float)) or not math.isfinite(self.leader_pass_cone_tol) \
                or self.leader_pass_cone_tol < 0:
            raise ConfigError(
                f"NavigatorConfig.leader_pass_cone_tol = {self.leader_pass_cone_tol!r}: must be a finite number >= 0"
            )
        if not isinstance(self.heading_window, int) or self.heading_window < 1:
            raise ConfigError(
                f"NavigatorConfig.heading_window = {self.heading_window!r}: must be an int >= 1"
            )
        if not 0.0 < self.min_cos_gamma <= 1.0:
            raise ConfigError(f"NavigatorConfig.min_cos_gamma = {self.min_cos_gamma!r}: must be in (0, 1]")
        if self.v0 > self.v_max:
            raise ConfigError(f"NavigatorConfig.v0 = {self.v0!r}: must be <= v_max = {self.v_max!r}")
        if self.gate > self.gate_max:
            raise ConfigError(
                f"NavigatorConfig.gate = {self.gate!r}: must be <= gate_max = {self.gate_max!r}"
            )
        if self.final_stop >= self.final_radius:
            raise ConfigError(
                f"NavigatorConfig.final_stop = {self.final_stop!r}: "
                f"must be < final_radius = {self.final_radius!r}"
            )
        if self.formation_slots is not None:
            if not isinstance(self.formation_slots, dict) or "leader_0" not in self.formation_slots:
                raise ConfigError(
                    f"NavigatorConfig.formation_slots = {self.formation_slots!r}: must be a dict agent -> (x, y) "
                    "that includes 'leader_0'"
                )
            for agent, xy in self.formation_slots.items():
                if len(tuple(xy)) != 2 or not all(math.isfinite(float(c)) for c in xy):
                    raise ConfigError(
                        f"NavigatorConfig.formation_slots[{agent!r}] = {xy!r}: must be two finite numbers"
                    )

    def slots(self) -> dict[str, tuple[float, float]]:
        """The formation design used by Form Change (``formation_slots`` or the Fujimori wedge)."""
        if self.formation_slots is not None:
            return {k: (float(v[0]), float(v[1])) for k, v in self.formation_slots.items()}
        from formation_env.formation import fujimori_slots

        return fujimori_slots(4)

    @classmethod
    def previous(cls, **overrides: Any) -> NavigatorConfig:
        """The previous algorithm of [12] (Fig. 3): no N-s, no Form Change/N-r, no predictions."""
        base = dict(
            use_keep_command=False,
            use_form_change=False,
            use_sonar_prediction=False,
            use_move_prediction=False,
        )
        base.update(overrides)
        return cls(**base)

    def with_overrides(self, **overrides: Any) -> NavigatorConfig:
        """A copy with some fields replaced (unknown names raise ConfigError)."""
        known = {f.name for f in fields(self)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise ConfigError(f"NavigatorConfig: unknown field(s) {unknown}; known: {sorted(known)}")
        return replace(self, **overrides)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict of every field (for logs and docs)."""
        return asdict(self)
