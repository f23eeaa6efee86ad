"""Per-step bookkeeping of the world state: formation errors, contacts and collision events, goal.

Called by :func:`formation_env.world.step_world` after the clearances are known; the metric
definitions are those of :mod:`formation_env.metrics` (Recker et al. Eq. 25-26, ground truth).
"""

from __future__ import annotations

import math

import numpy as np

from formation_env.kernels import jit


@jit
def pair_errors(pose: np.ndarray, nominal: np.ndarray, out: np.ndarray) -> None:
    """out (B, N, N) = nominal - |p_i - p_j| [m] (true centre distances)."""
    n = pose.shape[1]
    for b in range(pose.shape[0]):
        for i in range(n):
            for j in range(n):
                dx = pose[b, i, 0] - pose[b, j, 0]
                dy = pose[b, i, 1] - pose[b, j, 1]
                out[b, i, j] = nominal[b, i, j] - math.sqrt(dx * dx + dy * dy)


@jit
def bookkeep(step: np.ndarray, pose: np.ndarray, nominal: np.ndarray, sq_error_sum: np.ndarray,
             max_error: np.ndarray, obstacle_gap: np.ndarray, robot_gap: np.ndarray, obstacle_hit: np.ndarray,
             robot_hit: np.ndarray, contact: np.ndarray, collisions: np.ndarray, robot_events: np.ndarray,
             obstacle_events: np.ndarray, min_clearance: np.ndarray, goal: np.ndarray, goal_distance: np.ndarray,
             goal_time: np.ndarray, goal_reached: np.ndarray, dt: float, tolerance: float, end_rules: np.ndarray,
             out_pair_error: np.ndarray, out_sq_error_sum: np.ndarray, out_max_error: np.ndarray,
             out_contact: np.ndarray, out_collisions: np.ndarray, out_new_collisions: np.ndarray,
             out_robot_events: np.ndarray, out_obstacle_events: np.ndarray, out_min_clearance: np.ndarray,
             out_goal_distance: np.ndarray, out_goal_time: np.ndarray, out_goal_reached: np.ndarray,
             out_terminated: np.ndarray, out_truncated: np.ndarray) -> None:
    """Update the accumulators of B worlds after one step (the ``out_*`` arrays receive the new values).

    step (B,) int: steps taken after this one; pose (B, N, 3) new true poses; nominal (B, N, N);
    sq_error_sum [m^2 s], max_error [m] (B, N, N) before the step; obstacle_gap (B, N) [m],
    robot_gap (B, N, N) [m], obstacle_hit (B, N) bool, robot_hit (B, N, N) bool: clearances of the
    new poses; contact (B, N, N+1) bool before the step (last column: obstacle contact);
    collisions (B, N) int; robot_events, obstacle_events (B,) int; min_clearance (B,) [m];
    goal (B, 2) [m] (NaN: the world has no goal); goal_distance [m], goal_time [s] (NaN: not yet),
    goal_reached (B,); dt [s]; tolerance [m] around the goal; end_rules (4,): terminate on a
    collision event (1/0), terminate on reaching the goal (1/0), max_cycles, end time [s] (the
    trajectory's duration, inf if none). An episode is truncated at max_cycles steps or at the end
    time (-1e-9 s), unless it terminated in the same step.

    A collision event is a contact onset (contact now, none the step before); a robot pair counts
    once per world. The goal time is the first step time at which the leader is within tolerance.
    """
    pair_errors(pose, nominal, out_pair_error)
    n = pose.shape[1]
    for b in range(pose.shape[0]):
        lowest = min_clearance[b]
        onsets_robot = 0
        onsets_obstacle = 0
        for i in range(n):
            new_i = 0
            for j in range(n):
                e = out_pair_error[b, i, j]
                out_sq_error_sum[b, i, j] = sq_error_sum[b, i, j] + e * e * dt
                out_max_error[b, i, j] = max(max_error[b, i, j], abs(e))
                hit = robot_hit[b, i, j]
                out_contact[b, i, j] = hit
                if hit and not contact[b, i, j]:
                    new_i += 1
                    onsets_robot += 1
                lowest = min(lowest, robot_gap[b, i, j])
            hit = obstacle_hit[b, i]
            out_contact[b, i, n] = hit
            if hit and not contact[b, i, n]:
                new_i += 1
                onsets_obstacle += 1
            lowest = min(lowest, obstacle_gap[b, i])
            out_new_collisions[b, i] = new_i
            out_collisions[b, i] = collisions[b, i] + new_i
        out_robot_events[b] = robot_events[b] + onsets_robot // 2
        out_obstacle_events[b] = obstacle_events[b] + onsets_obstacle
        out_min_clearance[b] = lowest
        out_goal_distance[b] = goal_distance[b]
        out_goal_time[b] = goal_time[b]
        out_goal_reached[b] = goal_reached[b]
        if np.isfinite(goal[b, 0]) and np.isfinite(goal[b, 1]):
            distance = math.hypot(pose[b, 0, 0] - goal[b, 0], pose[b, 0, 1] - goal[b, 1])
            out_goal_distance[b] = distance
            if distance <= tolerance and not goal_reached[b]:
                out_goal_time[b] = step[b] * dt
                out_goal_reached[b] = True
        collided = False
        for i in range(n):
            if out_new_collisions[b, i] > 0:
                collided = True
        terminated = (collided and end_rules[0] != 0.0) or (out_goal_reached[b] and end_rules[1] != 0.0)
        time = step[b] * dt
        out_terminated[b] = terminated
        out_truncated[b] = (step[b] >= end_rules[2] or time >= end_rules[3] - 1e-9) and not terminated


@jit
def running_metrics(step: np.ndarray, pair_error: np.ndarray, sq_error_sum: np.ndarray, max_error: np.ndarray,
                    dt: float, out: np.ndarray) -> None:
    """out (3, B): worst |Delta l| now [m], mean over pairs i < j of the running RMS error [m] and the
    running MAX over pairs [m] (elapsed time max(step, 1) * dt; N < 2: zeros)."""
    n = pair_error.shape[1]
    pairs = n * (n - 1) // 2
    for b in range(pair_error.shape[0]):
        elapsed = max(step[b], 1) * dt
        worst = 0.0
        rms = 0.0
        mx = 0.0
        first = True
        for i in range(n):
            for j in range(i + 1, n):
                e = abs(pair_error[b, i, j])
                m = max_error[b, i, j]
                if first:
                    worst, mx, first = e, m, False
                else:
                    worst, mx = max(worst, e), max(mx, m)
                rms += math.sqrt(sq_error_sum[b, i, j] / elapsed)
        out[0, b] = worst
        out[1, b] = rms / pairs if pairs > 0 else 0.0
        out[2, b] = mx
