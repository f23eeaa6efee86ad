"""Sonar measurement of the leader (Eq. 3), Adaptive Sonar Assignment and Sonar Prediction (Eqs. 4-5).

Sonar index convention (Table I of [S0]): index 0 is the left side (+90 deg) and the mounting
angles phi_i strictly decrease with the index. A leader-tracking set is the contiguous index range
n_l..n_u (n_l <= n_u). All angles in radians, ranges in metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation_env.errors import ConfigError
from formation_env.kernels import navigator_sonar as _k
from formation_env.policies.navigator import fastpath

_F64 = np.dtype(np.float64)


def _reference():  # noqa: ANN202 - the reference module, imported on first use (it imports this one)
    from formation_env.policies.navigator import reference

    return reference


def _plain(a: object) -> bool:
    """``a`` is a 1-D float64 ndarray (the fast path takes it as it is)."""
    return type(a) is np.ndarray and a.dtype == _F64 and a.ndim == 1


def _check_angles(angles: np.ndarray) -> np.ndarray:
    if _plain(angles) and angles.size and _k.strictly_decreasing(angles):
        return angles  # type: ignore[return-value]
    return _reference()._check_angles(angles)  # any other input: the reference's conversion and errors


def centre_ranges(
    ranges: np.ndarray, angles: np.ndarray, positions: np.ndarray, echo_depth: float
) -> np.ndarray:
    """Centre-to-centre range to an echoing robot per sonar [m].

    A reading s_i is measured from the transducer to the echo point on the target's surface. The
    follower's formation references are centre-to-centre, so Eq. 3 is fed with
    s_i + (transducer position projected on the beam) + ``echo_depth`` (echo point to target centre).

    Args:
        ranges: (S,) raw readings [m].
        angles: (S,) mounting angles phi_i [rad].
        positions: (S, 2) transducer positions in the body frame [m].
        echo_depth: echo point to target centre [m].
    """
    if fastpath.REFERENCE:
        return _reference().centre_ranges(ranges, angles, positions, echo_depth)
    angles = np.asarray(angles, dtype=np.float64)
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    ranges = np.asarray(ranges, dtype=np.float64)
    if angles.ndim != 1 or ranges.shape != angles.shape or positions.shape[0] != angles.size:
        return _reference().centre_ranges(ranges, angles, positions, echo_depth)  # NumPy's broadcasting / error
    out = np.empty(angles.size)
    _k.centre_ranges_kernel(ranges, angles, positions, float(echo_depth), out)
    return out


@dataclass(frozen=True)
class LeaderMeasurement:
    """Result of Eq. 3: d_f [m], gamma_f [rad], the weights used and how many sonars counted."""

    distance: float
    bearing: float
    weights: np.ndarray
    count: int


def eq3_weights(
    ranges: np.ndarray,
    fired: np.ndarray,
    n_l: int,
    n_u: int,
    predicted_distance: float | None = None,
    gate: float = np.inf,
    base_weights: np.ndarray | None = None,
) -> np.ndarray:
    """Weights w_i of Eq. 3 [RECON, seed_facts 2.3].

    w_i = base_i if sonar i is in n_l..n_u, fired this step, and (when a prediction is given) its
    range is within ``gate`` of ``predicted_distance``; otherwise 0.
    """
    if fastpath.REFERENCE:
        return _reference().eq3_weights(ranges, fired, n_l, n_u, predicted_distance, gate, base_weights)
    ranges = np.asarray(ranges, dtype=np.float64)
    fired = np.asarray(fired, dtype=bool)
    base = np.ones(ranges.size) if base_weights is None else np.asarray(base_weights, dtype=np.float64)
    if ranges.ndim != 1 or fired.shape != ranges.shape or base.shape != ranges.shape:
        return _reference().eq3_weights(ranges, fired, n_l, n_u, predicted_distance, gate, base_weights)
    out = np.empty(ranges.size)
    use_gate = predicted_distance is not None
    _k.eq3_weights_kernel(ranges, fired, int(n_l), int(n_u), float(predicted_distance) if use_gate else 0.0,
                          use_gate, float(gate), base, out)
    return out


def measure_leader(ranges: np.ndarray, angles: np.ndarray, weights: np.ndarray) -> LeaderMeasurement | None:
    """Eq. 3 of [S0]: d_f = sum(w s)/sum(w), gamma_f = sum(w phi)/sum(w).

    Args:
        ranges: (S,) ranges s_i [m] (centre-to-centre ones from :func:`centre_ranges` in the navigator).
        angles: (S,) mounting angles phi_i [rad].
        weights: (S,) w_i (zero for sonars outside the set, not fired, or gated out).

    Returns:
        The measurement, or ``None`` when every weight is zero (leader not seen this step).
    """
    if fastpath.REFERENCE:
        return _reference().measure_leader(ranges, angles, weights)
    weights = np.asarray(weights, dtype=np.float64)
    ranges = np.asarray(ranges, dtype=np.float64)
    angles = np.asarray(angles, dtype=np.float64)
    if weights.ndim != 1 or ranges.shape != weights.shape or angles.shape != weights.shape:
        return _reference().measure_leader(ranges, angles, weights)
    total, d, g, count = _k.weighted_means_kernel(weights, ranges, angles)
    if total <= 0.0:
        return None
    return LeaderMeasurement(distance=d, bearing=g, weights=weights, count=count)


def assign_sonars(angles: np.ndarray, bearing: float, half_width: float) -> tuple[int, int]:
    """Adaptive Sonar Assignment [RECON, seed_facts 2.3]: the tracking set for a predicted bearing.

    The set is every sonar with |phi_i - bearing| <= ``half_width``; when none qualifies, the
    single nearest sonar. Returns (n_l, n_u).
    """
    if fastpath.REFERENCE:
        return _reference().assign_sonars(angles, bearing, half_width)
    angles = _check_angles(angles)
    return _k.assign_kernel(angles, float(bearing), float(half_width))


def prediction_shift(delta_theta: float, angles: np.ndarray) -> int:
    """Index shift c of the Sonar Prediction rule for a heading change delta_theta [rad].

    [S0]'s Pioneer-1 rule shifts by +1, +2, +3 when delta_theta reaches phi_2 = 15, phi_1 = 30,
    phi_0 = 90 deg, and by -1, -2, -3 at phi_4 = -15, phi_5 = -30, phi_6 = -90 deg; i.e. c is the
    number of non-zero mounting angles between 0 and delta_theta (inclusive). The same count gives
    the Pioneer-2 rule (thresholds 10, 30, 50, 90 deg). A positive (CCW) turn moves the leader
    towards higher indices (clockwise), hence c > 0.
    """
    angles = _check_angles(angles)
    if delta_theta > 0:
        return int(np.count_nonzero((angles > 0) & (angles <= delta_theta)))
    if delta_theta < 0:
        return -int(np.count_nonzero((angles < 0) & (angles >= delta_theta)))
    return 0


def sonar_prediction(n_l_k1: int, n_u_k1: int, delta_theta: float, angles: np.ndarray) -> tuple[int, int]:
    """Sonar Prediction (Eqs. 4-5 + shift rule of [S0]) with the seed_facts F2 fix.

    The shift is applied to the set held at the mode switch t_k1, not accumulated every step:
    n_u = n_u(t_k1) + c (c >= 0) then n_l = n_u - dn; or n_l = n_l(t_k1) + c (c < 0) then
    n_u = n_l + dn, with dn = n_u(t_k1) - n_l(t_k1) (Eq. 4). The set is clamped to the valid
    indices keeping its width.

    Args:
        n_l_k1, n_u_k1: tracking set at t_k1.
        delta_theta: theta_f(t_k) - theta_f(t_k1 - 1) (Eq. 5) [rad], wrapped to (-pi, pi].
        angles: (S,) mounting angles [rad].
    """
    angles = _check_angles(angles)
    count = angles.size
    dn = n_u_k1 - n_l_k1
    if dn < 0 or n_l_k1 < 0 or n_u_k1 >= count:
        raise ConfigError(f"sonar set ({n_l_k1}, {n_u_k1}): need 0 <= n_l <= n_u < {count}")
    c = prediction_shift(delta_theta, angles)
    if c >= 0:
        n_u = n_u_k1 + c
        n_l = n_u - dn
    else:
        n_l = n_l_k1 + c
        n_u = n_l + dn
    if n_u > count - 1:
        n_u = count - 1
        n_l = n_u - dn
    if n_l < 0:
        n_l = 0
        n_u = min(count - 1, dn)
    return int(n_l), int(n_u)


def visibility_bearing(
    centre: np.ndarray,
    angles: np.ndarray,
    candidates: np.ndarray,
    predicted_distance: float,
    gate: float,
    half_visibility: float,
    predicted_bearing: float,
    clear_gate: float | None = None,
) -> tuple[float, np.ndarray] | None:
    """Leader bearing from *which* sonars see it [RECON; part of the Leader Estimate].

    A robot at distance d is seen by sonar i when |gamma - phi_i| <= h, with h = half cone +
    the body's angular half size (``half_visibility``). With the contiguous run i_a..i_b of candidate
    sonars whose centre range agrees with the prediction (within ``gate``), and the neighbours
    just outside the run that see *nothing* at that range, the bearing lies in
    [max(phi_{i_a} - h, phi_{i_b+1} + h), min(phi_{i_b} + h, phi_{i_a-1} - h)]; the midpoint is
    returned. This removes the dead zone of the plain weighted mean of Eq. 3 (which reports
    phi_i for every bearing while only sonar i sees the leader).

    Args:
        centre: (S,) latest centre-to-centre ranges [m] (stale readings allowed).
        angles: (S,) mounting angles [rad], decreasing with the index.
        candidates: (S,) bool, the tracking set.
        predicted_distance, gate: leader distance prediction and tolerance [m].
        half_visibility: h [rad].
        predicted_bearing: used to pick the run when several are seen [rad].
        clear_gate: a neighbour "sees nothing" only when its centre range exceeds the prediction by
            more than this [m] (default ``gate``); readings in between are a partial view: no constraint.

    Returns:
        (bearing [rad], (S,) bool mask of the run) or ``None`` if no candidate sees the leader.
    """
    if fastpath.REFERENCE:
        return _reference().visibility_bearing(centre, angles, candidates, predicted_distance, gate, half_visibility,
                                               predicted_bearing, clear_gate)
    angles = _check_angles(angles)
    centre = np.asarray(centre, dtype=np.float64)
    cand = np.asarray(candidates, dtype=bool)
    if centre.shape != angles.shape or cand.shape != angles.shape:
        return _reference().visibility_bearing(centre, angles, candidates, predicted_distance, gate, half_visibility,
                                               predicted_bearing, clear_gate)
    i_a, i_b, bearing = _k.visibility_kernel(centre, angles, cand,
                                             float(predicted_distance), float(gate), float(half_visibility),
                                             float(predicted_bearing),
                                             float(gate if clear_gate is None else clear_gate))
    if i_a < 0:
        return None
    run = np.zeros(angles.size, dtype=bool)
    run[i_a:i_b + 1] = True
    return bearing, run


def predicted_readings(
    distance: float,
    bearing: float,
    angles: np.ndarray,
    positions: np.ndarray,
    half_cone: float,
    body_radius: float,
) -> np.ndarray:
    """Raw reading [m] each sonar would give of a robot (a disc of ``body_radius``) at (distance, bearing).

    The echo comes from the nearest point of the disc inside the cone: on the beam's side of the
    disc when the disc centre is within ``half_cone`` of the axis, else along the cone's edge ray
    (infinite when the edge ray misses the disc). Used to tell an obstacle in front of the leader
    (a reading clearly shorter than this) from the leader itself [RECON].

    Args:
        distance, bearing: predicted centre-to-centre distance [m] and bearing [rad] (own frame).
        angles: (S,) mounting angles [rad]; positions: (S, 2) transducer positions [m].
        half_cone: half the cone width [rad]; body_radius: effective radius of the robot [m].
    """
    if fastpath.REFERENCE:
        return _reference().predicted_readings(distance, bearing, angles, positions, half_cone, body_radius)
    angles = np.asarray(angles, dtype=np.float64)
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    if angles.ndim != 1 or positions.shape[0] != angles.size:
        return _reference().predicted_readings(distance, bearing, angles, positions, half_cone, body_radius)
    out = np.empty(angles.size)
    radius = float(body_radius)
    _k.predicted_readings_kernel(float(distance), float(bearing), angles, positions, float(half_cone), radius,
                                 radius**2, out)
    return out
