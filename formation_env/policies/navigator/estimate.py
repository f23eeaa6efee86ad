"""Leader Estimate (N-f-mode) and Move Prediction (Eq. 6) of [S0].

The follower knows its own pose only from dead reckoning and sees the leader only through Eq. 3.
[RECON, seed_facts 2.1] Leader Estimate: a fix p_meas = p_f + d_f (cos, sin)(theta_f + gamma_f)
is blended into the predicted position with gain ``estimate_gain``; the heading and speed come from
the displacement of the estimate over ``heading_window`` samples. Between fixes (and in every mode
when Move Prediction is off) the estimate is propagated with its own velocity (N-f) or frozen.
Units: m, rad, s.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from formation_env.kernels import navigator_sonar as _k
from formation_env.kinematics import wrap_angle
from formation_env.policies.navigator import fastpath


def _reference_estimate():  # noqa: ANN202 - the reference class, imported on first use (it imports this module)
    from formation_env.policies.navigator.reference import LeaderEstimate as Reference

    return Reference


def move_prediction(x: float, y: float, theta: float, v0: float, ts: float) -> tuple[float, float, float]:
    """Eq. 6: the leader is assumed to go straight at the normal speed v0 for one sample Ts.

    x(k) = x(k-1) + v0 Ts cos(theta(k)), y likewise with sin, theta(k) = theta(k-1).
    """
    return x + v0 * ts * float(np.cos(theta)), y + v0 * ts * float(np.sin(theta)), theta


def fix_from_measurement(pose: np.ndarray, distance: float, bearing: float) -> np.ndarray:
    """Leader position implied by (d_f, gamma_f) seen from ``pose`` = (x, y, theta) [m, rad]."""
    ang = float(pose[2]) + bearing
    return np.array([pose[0] + distance * math.cos(ang), pose[1] + distance * math.sin(ang)])


class LeaderEstimate:
    """Estimated leader state (x, y, theta, v) kept by one follower."""

    def __init__(self, window: int, min_travel: float, speed_gain: float, v0: float, ts: float,
                 max_turn_rate: float = np.inf, v_cap: float = np.inf) -> None:
        self.max_turn_rate = float(max_turn_rate)
        self.v_cap = float(v_cap)
        self.window = int(window)
        self.min_travel = float(min_travel)
        self.speed_gain = float(speed_gain)
        self.v0 = float(v0)
        self.ts = float(ts)
        self.position = np.zeros(2)
        self.theta = 0.0
        self.speed = 0.0
        self._history: deque[np.ndarray] = deque(maxlen=self.window + 1)
        self._headings: deque[float] = deque(maxlen=self.window + 1)
        self.rate = 0.0  # [rad/s] turn rate of the estimated heading over the window

    def reset(self, position: np.ndarray, theta: float, speed: float) -> None:
        """Start from a known guess (e.g. the formation the robots were placed in)."""
        self.position = np.asarray(position, dtype=np.float64).copy()
        self.theta = float(wrap_angle(theta))
        self.speed = float(speed)
        self._history.clear()
        self._history.append(self.position.copy())
        self._headings.clear()
        self.rate = 0.0

    @property
    def pose(self) -> np.ndarray:
        return np.array([self.position[0], self.position[1], self.theta])

    def propagate(self) -> None:
        """N-f prediction between fixes: constant velocity (speed, theta) for one sample."""
        if fastpath.REFERENCE:
            return _reference_estimate().propagate(self)
        step = self.speed * self.ts
        p = self.position
        self.position = np.array([p[0] + step * math.cos(self.theta), p[1] + step * math.sin(self.theta)])
        return None

    def move_predict(self) -> None:
        """Move Prediction, Eq. 6 (speed v0, heading held); also keeps the history continuous."""
        x, y, th = move_prediction(
            float(self.position[0]), float(self.position[1]), self.theta, self.v0, self.ts
        )
        self.position = np.array([x, y])
        self.theta = th
        self._history.append(self.position.copy())

    def correct(self, fix: np.ndarray | None, gain: float) -> None:
        """Blend an Eq. 3 fix (or nothing) into the position, then update heading and speed.

        Heading and speed are only re-estimated once the window is full (a short history is
        dominated by the first fixes' quantisation error); the heading then moves towards the
        windowed displacement direction by at most ``max_turn_rate * Ts`` per sample.
        """
        if fastpath.REFERENCE:
            return _reference_estimate().correct(self, fix, gain)
        if fix is not None:
            p = self.position
            self.position = np.array([p[0] + gain * (float(fix[0]) - p[0]), p[1] + gain * (float(fix[1]) - p[1])])
        self._history.append(self.position.copy())
        if len(self._history) <= self.window:
            return None
        span = len(self._history) - 1
        old = self._history[0]
        self.theta, dx, dy = _k.estimate_correct_kernel(
            float(self.position[0]), float(self.position[1]), float(old[0]), float(old[1]), float(self.theta), span,
            self.min_travel, self.v0, self.ts, self.speed_gain, self.max_turn_rate)
        self._headings.append(self.theta)
        if len(self._headings) > self.window:
            self.rate = fastpath.wrap(self.theta - self._headings[0]) / ((len(self._headings) - 1) * self.ts)
        # speed along the estimated heading (the magnitude would be biased upwards by fix noise)
        along = dx * math.cos(self.theta) + dy * math.sin(self.theta)
        sample = min(max(0.0, along) / (span * self.ts), self.v_cap)
        self.speed += self.speed_gain * (sample - self.speed)
        return None

    def predicted_heading(self, lead: float) -> float:
        """The heading [rad] extrapolated ``lead`` [s] ahead at the windowed turn rate (bounded by
        ``max_turn_rate``): the windowed displacement and the low-pass make the estimate lag the leader
        by about (window / 2) Ts + Ts / speed_gain; a leader that turns is ahead by rate x lag."""
        if fastpath.REFERENCE:
            return _reference_estimate().predicted_heading(self, lead)
        rate = min(max(self.rate, -self.max_turn_rate), self.max_turn_rate)
        return fastpath.wrap(self.theta + rate * lead)

    def reassign(self, position: np.ndarray, theta: float, speed: float | None = None) -> None:
        """Replace the estimate (Form Change / Eq. 9); the history restarts at the new point."""
        self.reset(position, theta, self.speed if speed is None else speed)


def eq9_leader_position(base: np.ndarray, theta_p: float, d_ref: float, gamma_ref: float) -> np.ndarray:
    """Eq. 9: x_l(k3) = x_base + d_ref cos(theta_p + gamma_ref), y likewise with sin.

    [S0] prints the base as x_l(t_k3 - 1), the estimate of the old leader (F2); see seed_facts F3.
    """
    return np.array(
        [base[0] + d_ref * np.cos(theta_p + gamma_ref), base[1] + d_ref * np.sin(theta_p + gamma_ref)]
    )

