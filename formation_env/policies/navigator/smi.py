"""Self-made input (SMI) follower law [RECON, seed_facts 2.2].

[S0] (after [9]) says only that the follower commands are computed from the follower's own state
and the estimates of the leader, without communication. With gamma the leader's bearing in the
follower frame and beta = theta_l - theta_f - gamma, the relative kinematics are [DERIV]

    d_dot     = v_l cos(beta) - v_f cos(gamma)
    gamma_dot = (v_l sin(beta) + v_f sin(gamma)) / d - omega_f

Imposing d_dot = k_d (d_ref - d) and gamma_dot = k_gamma (gamma_ref - gamma) with the *estimated*
(v_l, theta_l) gives the self-made input

    v_f     = (v_l cos(beta) - k_d (d_ref - d)) / cos(gamma)
    omega_f = (v_l sin(beta) + v_f sin(gamma)) / d - k_gamma (gamma_ref - gamma)

Singular at |gamma| = 90 deg: 1/cos(gamma) uses |cos(gamma)| >= ``min_cos`` (sign kept). Units: m, rad, s.
"""

from __future__ import annotations

import math

from formation_env.policies.navigator import fastpath


def smi_command(
    d: float,
    gamma: float,
    d_ref: float,
    gamma_ref: float,
    v_leader: float,
    theta_leader: float,
    theta_follower: float,
    k_d: float,
    k_gamma: float,
    min_cos: float = 0.3,
    d_min: float = 0.05,
) -> tuple[float, float]:
    """The SMI command (v_f [m/s], omega_f [rad/s]) before saturation.

    Args:
        d, gamma: current distance [m] and bearing [rad] of the (estimated) leader.
        d_ref, gamma_ref: references [m], [rad].
        v_leader, theta_leader: estimated leader speed [m/s] and heading [rad].
        theta_follower: own heading [rad].
        k_d, k_gamma: gains [1/s].
        min_cos: floor of |cos(gamma)|.
        d_min: floor of d in the 1/d term [m].
    """
    if fastpath.REFERENCE:
        from formation_env.policies.navigator import reference

        return reference.smi_command(d, gamma, d_ref, gamma_ref, v_leader, theta_leader, theta_follower, k_d, k_gamma,
                                     min_cos, d_min)
    wrap = fastpath.wrap
    beta = wrap(theta_leader - theta_follower - gamma)
    c = math.cos(gamma)
    if abs(c) < min_cos:
        c = math.copysign(min_cos, c if c != 0.0 else 1.0)
    v = (v_leader * math.cos(beta) - k_d * (d_ref - d)) / c
    e_gamma = wrap(gamma_ref - gamma)
    omega = (v_leader * math.sin(beta) + v * math.sin(gamma)) / max(d, d_min) - k_gamma * e_gamma
    return v, omega
