"""Compiled ``navigator-leader`` over B worlds: goal seeking with reactive avoidance (issue 14).

One kernel, :func:`leader_step`, advances every (world, leader robot) pair of a batch by one control
step. It is the array form of the readable per-world reference
:class:`formation_env.policies.navigator.leader.LeaderNavigator` on its **default** path (no planned
corridor, no formation pass, no no-back / open-speed / ramp / heading-track switches: the caller,
:class:`formation_env.policies.navigator.batched_leader.BatchedLeaderNavigator`, refuses or routes
around those) and must stay equal to it (tests/test_navigator_leader_batched.py):

* the goal check (``arrived`` inside ``final_stop``, then F-mode at rest for good);
* obstacle detection (reading below the per-sonar threshold and nearer than the goal + ``final_radius``);
* the sub-mode classification (``avoidance.classify``: Left / Front / Right groups, Back below
  ``back_distance`` on a detecting front sonar) and the Back timer (``back_time``);
* the side chosen on entering A-mode (``LeaderNavigator._free_side``: away from the detections' mean
  bearing, else towards the goal, else the longer side group);
* the A-mode commands (``LeaderNavigator._avoid``, with ``avoidance.avoidance_command`` for Left-Right);
* N-s Keep Command (``use_keep_command``, ``keep_time``);
* N-f goal seeking with F-mode deceleration (``LeaderNavigator._seek``) and the final clip to
  ``v_max`` / ``omega_max``.

The scalar arithmetic follows the reference operation by operation (same order, same guards). One
difference is known: the reference's ``_seek`` takes the goal distance from CPython's ``math.hypot``,
this kernel from libm's ``hypot`` (as NumPy's ``np.hypot``, which the reference uses for its other two
goal distances); the two differ in the last bit for about 0.6 % of arguments, so the goal distance and
the F-mode speed agree to an ulp, not always bit for bit. The mean of the detecting sonars' angles is
summed in NumPy's pairwise order (:func:`numpy_sum`), so it is bit-equal to ``np.mean``.
Per-robot settings come in one float row (:data:`CFG_FIELDS`), per-(world, robot) memory in arrays
the caller owns. The loop over worlds is a ``prange`` (serial build by default, see
:mod:`formation_env.kernels`); call the kernel through this module (``navigator_leader.leader_step``).
Units: m, rad, s.
"""

from __future__ import annotations

import math

import numpy as np

from formation_env.kernels import jit, parallel_jit, prange
from formation_env.kernels.navigator_sonar import classify_kernel, wrap
from formation_env.policies.navigator.config import (  # the mode flags' one home
    FLAG_BACK,
    FLAG_FINAL,
    FLAG_FRONT,
    FLAG_FRONT_LEFT,
    FLAG_FRONT_RIGHT,
    FLAG_LEFT,
    FLAG_LEFT_FRONT_RIGHT,
    FLAG_LEFT_RIGHT,
    FLAG_NF,
    FLAG_NS,
    FLAG_RIGHT,
)

CFG_FIELDS = (
    "v0",  # normal speed [m/s]
    "v_max",  # command clip [m/s] (the config's, not the robot's)
    "omega_max",  # command clip [rad/s]
    "back_distance",  # a detecting front sonar below this: Back [m]
    "back_time",  # Back lasts this long [s]
    "keep_time",  # N-s Keep Command lasts this long [s]
    "use_keep_command",  # 1: N-s after A-mode, 0: straight back to N-f
    "final_radius",  # F-mode deceleration radius [m]
    "final_stop",  # stop radius [m]
    "leader_heading_gain",  # [1/s]
    "leader_omega",  # A-mode turn rate and N-f cap [rad/s]
    "k_side",  # Left / Right intrusion gain
    "k_centre",  # Left-Right centring gain [1/(m s)]
    "omega_side_max",  # Left-Right cap [rad/s]
    "v_back",  # Back speed [m/s]
    "side_tie",  # |mean detection bearing| / goal error above which the free side is decided [rad] (5 deg)
)
"""Columns of the per-robot configuration row passed to :func:`leader_step`."""

GROUP_LEFT, GROUP_FRONT, GROUP_RIGHT = 4, 2, 1
"""Bits of the per-sonar group code (``avoidance.sonar_groups``)."""


@jit
def numpy_sum(a: np.ndarray, n: int) -> float:
    """Sum of ``a[:n]`` in NumPy's pairwise order for a contiguous float64 reduction of n <= 128 elements
    (``np.add.reduce``: a plain loop below 8 elements, else eight running sums combined as a tree)."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[0], a[1], a[2], a[3]
    r4, r5, r6, r7 = a[4], a[5], a[6], a[7]
    i = 8
    while i < n - (n % 8):
        r0 += a[i]
        r1 += a[i + 1]
        r2 += a[i + 2]
        r3 += a[i + 3]
        r4 += a[i + 4]
        r5 += a[i + 5]
        r6 += a[i + 6]
        r7 += a[i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[i]
        i += 1
    return res


_CODE_FLAG = np.array([FLAG_LEFT_RIGHT, FLAG_RIGHT, FLAG_FRONT, FLAG_FRONT_RIGHT, FLAG_LEFT, FLAG_LEFT_RIGHT,
                       FLAG_FRONT_LEFT, FLAG_LEFT_FRONT_RIGHT, FLAG_BACK], dtype=np.int64)
"""``classify_kernel``'s code (4 left + 2 front + 1 right, 8 = Back) -> sub-mode flag (``avoidance._CLASSES``)."""


@jit
def _classify(detected: np.ndarray, groups: np.ndarray, ranges: np.ndarray, n: int, back_distance: float) -> int:
    """The sub-mode flag of ``avoidance.classify`` (-1: nothing detected), through the followers' own
    :func:`~formation_env.kernels.navigator_sonar.classify_kernel` on the group bits."""
    g = groups[:n]
    code = classify_kernel(detected[:n], (g & GROUP_LEFT) != 0, (g & GROUP_FRONT) != 0, (g & GROUP_RIGHT) != 0,
                           ranges[:n], back_distance)
    return -1 if code < 0 else _CODE_FLAG[code]


@jit
def _free_side(detected: np.ndarray, angles: np.ndarray, groups: np.ndarray, ranges: np.ndarray, n: int,
               has_goal: bool, gx: float, gy: float, x: float, y: float, theta: float, tie: float,
               scratch: np.ndarray) -> float:
    """``LeaderNavigator._free_side``: +1 turn left / -1 right."""
    m = 0
    for s in range(n):
        if detected[s]:
            scratch[m] = angles[s]
            m += 1
    mean = numpy_sum(scratch, m) / m if m > 0 else 0.0
    if abs(mean) > tie:
        return -1.0 if mean > 0 else 1.0
    if has_goal:
        err = wrap(math.atan2(gy - y, gx - x) - theta)
        if abs(err) > tie:
            return 1.0 if err > 0 else -1.0
    left = -math.inf
    right = -math.inf
    for s in range(n):
        if groups[s] & GROUP_LEFT:
            left = max(left, ranges[s])
        if groups[s] & GROUP_RIGHT:
            right = max(right, ranges[s])
    if left == -math.inf:
        left = 0.0
    if right == -math.inf:
        right = 0.0
    return 1.0 if left >= right else -1.0


@jit
def _avoid(flag: int, detected: np.ndarray, groups: np.ndarray, side70: np.ndarray, thr: np.ndarray,
           ranges: np.ndarray, n: int, side: float, cfg: np.ndarray) -> tuple[float, float]:
    """``LeaderNavigator._avoid``: the A-mode command (v [m/s], omega [rad/s])."""
    v0, leader_omega = cfg[0], cfg[10]
    if flag == FLAG_BACK:
        return -cfg[14], 0.0
    if flag == FLAG_LEFT_RIGHT:  # avoidance.avoidance_command: centre between the nearest left / right detections
        s_l = math.inf
        s_r = math.inf
        for s in range(n):
            r = ranges[s] if detected[s] else math.inf
            if groups[s] & GROUP_LEFT:
                s_l = min(s_l, r)
            if groups[s] & GROUP_RIGHT:
                s_r = min(s_r, r)
        s_l, s_r = min(s_l, 10.0), min(s_r, 10.0)
        lim = cfg[13]
        return v0, min(max(cfg[12] * (s_l - s_r), -lim), lim)
    if flag == FLAG_LEFT or flag == FLAG_RIGHT:  # beside it: turn away by the intrusion of the side sonars only
        bit = GROUP_LEFT if flag == FLAG_LEFT else GROUP_RIGHT
        found = False
        intrusion = -math.inf
        for s in range(n):
            if (groups[s] & bit) and side70[s]:
                found = True
                intrusion = max(intrusion, thr[s] - ranges[s] if detected[s] else 0.0)
        if not found:
            return v0, 0.0
        turn = min(leader_omega, cfg[11] * leader_omega * max(intrusion, 0.0) / 0.1)
        return v0, -turn if flag == FLAG_LEFT else turn
    return v0, side * leader_omega


@jit
def _seek(has_goal: bool, gx: float, gy: float, x: float, y: float, theta: float,
          cfg: np.ndarray) -> tuple[float, float, int, float]:
    """``LeaderNavigator._seek`` (no pass): (v, omega, flag, goal distance or NaN when there is no goal)."""
    v0 = cfg[0]
    if not has_goal:
        return v0, 0.0, FLAG_NF, math.nan
    dx = gx - x
    dy = gy - y
    dist = np.hypot(dx, dy)  # the reference: math.hypot (may differ in the last bit)
    aim = math.atan2(dy, dx)
    err = wrap(aim - theta)
    cap = cfg[10]
    omega = min(max(cfg[9] * err, -cap), cap)
    v = v0 * max(0.0, math.cos(err))
    flag = FLAG_NF
    final_radius, final_stop = cfg[7], cfg[8]
    if dist < final_radius:
        flag = FLAG_FINAL
        v *= min(max((dist - final_stop) / (final_radius - final_stop), 0.0), 1.0)
        if dist < final_stop:
            return 0.0, 0.0, flag, dist
    return v, omega, flag, dist


@parallel_jit
def leader_step(est: np.ndarray, sonar_ranges: np.ndarray, step: np.ndarray, dt: float, goal: np.ndarray,
                shape_code: np.ndarray, robots: np.ndarray, n_sonars: np.ndarray, angles: np.ndarray,
                groups: np.ndarray, side70: np.ndarray, thresholds: np.ndarray, cfg: np.ndarray,
                robot_v_max: np.ndarray, robot_omega_max: np.ndarray, flag: np.ndarray, cmd: np.ndarray,
                a_cmd: np.ndarray, keep_until: np.ndarray, back_until: np.ndarray, side: np.ndarray,
                goal_distance: np.ndarray, arrived: np.ndarray, shape: np.ndarray, out: np.ndarray) -> None:
    """One control step of the K leader robots ``robots`` in each of B worlds.

    Args:
        est: (B, N, 3) pose estimates [m, rad]; sonar_ranges: (B, N, S) latest readings [m];
        step: (B,) step counters (time = step x dt [s]); goal: (B, 2) goal [m] (NaN: none);
        shape_code: (B, N) the formation's shape codes.
        robots: (K,) robot indices; n_sonars: (K,) transducers per robot; angles, thresholds: (K, S)
            mounting angles [rad] and obstacle thresholds [m]; groups: (K, S) int64 group bits
            (:data:`GROUP_LEFT` ...); side70: (K, S) bool |phi| >= 70 deg; cfg: (K, len(CFG_FIELDS)).
        robot_v_max, robot_omega_max: (N,) the robots' limits that normalise the action.
        flag, keep_until, back_until, side, goal_distance, arrived, shape: (B, K) memory; cmd, a_cmd:
            (B, K, 2) last command and last A-mode command (read and written).
        out: (B, K, 2) float32 normalised actions (written).
    """
    n_worlds = est.shape[0]
    n_robots = robots.size
    width = angles.shape[1]
    for b in prange(n_worlds):
        detected = np.zeros(width, dtype=np.bool_)
        scratch = np.zeros(width)
        t = step[b] * dt
        gx = goal[b, 0]
        gy = goal[b, 1]
        has_goal = np.isfinite(gx) and np.isfinite(gy)
        for k in range(n_robots):
            i = robots[k]
            c = cfg[k]
            n = n_sonars[k]
            x = est[b, i, 0]
            y = est[b, i, 1]
            theta = est[b, i, 2]
            ranges = sonar_ranges[b, i]
            shape[b, k] = shape_code[b, i]
            if has_goal and np.hypot(gx - x, gy - y) < c[8]:
                arrived[b, k] = True
            if arrived[b, k]:  # at the goal: stay stopped
                flag[b, k] = FLAG_FINAL
                v = 0.0
                w = 0.0
            else:
                reach = np.hypot(gx - x, gy - y) + c[7] if has_goal else math.inf
                for s in range(n):
                    r = ranges[s]
                    detected[s] = r < thresholds[k, s] and (not has_goal or r < reach)
                sub = _classify(detected, groups[k], ranges, n, c[3])
                if t < back_until[b, k]:
                    sub = FLAG_BACK
                elif sub == FLAG_BACK:
                    back_until[b, k] = t + c[4]
                previous = flag[b, k]
                in_a = previous >= FLAG_RIGHT and previous <= FLAG_BACK
                if sub >= 0:
                    if not in_a and previous != FLAG_NS:
                        side[b, k] = _free_side(detected, angles[k], groups[k], ranges, n, has_goal, gx, gy, x, y,
                                                theta, c[15], scratch)
                    v, w = _avoid(sub, detected, groups[k], side70[k], thresholds[k], ranges, n, side[b, k], c)
                    a_cmd[b, k, 0] = v
                    a_cmd[b, k, 1] = w
                    flag[b, k] = sub
                elif c[6] > 0.5 and (in_a or (previous == FLAG_NS and t < keep_until[b, k])):
                    if in_a:
                        keep_until[b, k] = t + c[5]
                    v = a_cmd[b, k, 0]
                    w = a_cmd[b, k, 1]
                    flag[b, k] = FLAG_NS
                else:
                    v, w, f, dist = _seek(has_goal, gx, gy, x, y, theta, c)
                    flag[b, k] = f
                    if has_goal:
                        goal_distance[b, k] = dist
                v = min(max(v, -c[1]), c[1])
                w = min(max(w, -c[2]), c[2])
            cmd[b, k, 0] = v
            cmd[b, k, 1] = w
            out[b, k, 0] = np.float32(min(max(v / robot_v_max[i], -1.0), 1.0))
            out[b, k, 1] = np.float32(min(max(w / robot_omega_max[i], -1.0), 1.0))
