"""Recker et al. (2020) laws over B worlds at once: :class:`BatchedReckerLaws`.

The per-world classes :class:`~formation_env.policies.cartesian.CartesianPolicy` and
:class:`~formation_env.policies.l_psi.LPsiPolicy` (with their
:class:`~formation_env.policies.target_state.TargetStateGenerator`) and the leader that goes with
them, :class:`~formation_env.policies.trajectory_leader.TrajectoryLeaderPolicy`, are the readable
reference. :class:`BatchedReckerLaws` runs the same laws for K robots in each of B worlds from the world
state arrays, with the per-(world, follower) memory (filter window, previous filtered velocity,
previous time, target heading, forward/reverse mode) in arrays, through one compiled kernel
(:func:`formation_env.kernels.recker_laws.recker_step`). The settings are read from validated
per-world policy objects, so every option the per-world policies accept (gain presets, explicit
gains, ``source``, ``feedforward``, ``filter_window_s``, ``v_min``, hysteresis angles,
``scale_heading_gain``, l-psi ``point``, ``d``, ``cos_min``) means the same here, and a bad option
raises the same error. One implementation serves B = 1 (``run_episode``) and B = 4096 (training
partners); the commands equal the per-world policies' on the same packets (tested to 1e-9).

What the robots read is what their sensor packets hold (no ground truth): their own pose
estimate, the leader's broadcast (its estimated pose and measured velocity, or its reference
trajectory state for case II), their reference offset, and for the trajectory leader its own
reference trajectory state.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from formation_env.errors import ConfigError
from formation_env.kernels import recker_laws
from formation_env.policies.base import Policy
from formation_env.policies.cartesian import CartesianPolicy
from formation_env.policies.l_psi import LPsiPolicy
from formation_env.policies.target_state import TargetStateGenerator
from formation_env.policies.trajectory_leader import TrajectoryLeaderPolicy

BATCHED_POLICY_NAMES = ("cartesian", "l-psi", "trajectory-leader")
"""Registered names that :class:`BatchedReckerLaws` runs."""

_SOURCES = {recker_laws.USED_NONE: "none", recker_laws.USED_ACTUAL: "actual", recker_laws.USED_REFERENCE: "reference"}
_CARTESIAN_KEYS = ("x_e", "y_e", "phi_e", "v_ff", "omega_ff")
_LPSI_KEYS = ("l", "psi", "l_ref", "psi_ref", "gamma")


def is_batchable(policy: Any) -> bool:
    """True for exact :class:`CartesianPolicy` / :class:`LPsiPolicy` / :class:`TrajectoryLeaderPolicy`
    instances (not subclasses, whose ``act`` may differ)."""
    return type(policy) in (CartesianPolicy, LPsiPolicy, TrajectoryLeaderPolicy)


def batched_robots(owner: str, params: Any, policies: Mapping[int, Any], num_worlds: int
                   ) -> tuple[np.ndarray, list[str], int]:
    """The sorted robot indices, their agent names and the world count of a batched scripted policy.

    Raises:
        ConfigError: a robot index outside the scenario or ``num_worlds`` < 1 (the message names ``owner``).
    """
    for i in policies:
        if not 0 <= int(i) < params.n_robots:
            raise ConfigError(f"{owner}: robot index {i} outside 0..{params.n_robots - 1}")
    if int(num_worlds) < 1:
        raise ConfigError(f"{owner} num_worlds must be >= 1, got {num_worlds!r}")
    robots = np.array(sorted(int(i) for i in policies), dtype=np.int64)
    return robots, [params.agents[i] for i in robots], int(num_worlds)


def _config_row(policy: CartesianPolicy | LPsiPolicy | TrajectoryLeaderPolicy, dt: float) -> np.ndarray:
    """The kernel's settings row (:data:`~formation_env.kernels.recker_laws.CFG_FIELDS`) of a policy."""
    row = np.zeros(len(recker_laws.CFG_FIELDS))
    if isinstance(policy, TrajectoryLeaderPolicy):
        row[0] = recker_laws.LAW_TRACK
        row[4] = 1.0
        row[8:11] = policy.gains
        row[11] = 1.0 if policy.scale_heading_gain else 0.0
        return row
    target: TargetStateGenerator = policy.target
    row[1] = 1.0 if target.source == "reference" else 0.0
    row[2] = 1.0 if target.feedforward == "closed_form" else 0.0
    row[3] = 1.0 if target.filter_reference else 0.0
    row[4] = target.window_samples(dt if dt > 0 else 1.0)
    row[5], row[6], row[7] = target.v_min, target.reverse_enter, target.reverse_exit
    if isinstance(policy, CartesianPolicy):
        row[0] = recker_laws.LAW_CARTESIAN
        row[8:11] = policy.gains
        row[11] = 1.0 if policy.scale_heading_gain else 0.0
    else:
        row[0] = recker_laws.LAW_LPSI
        row[8:12] = policy.alpha1, policy.alpha2, policy.d, policy.cos_min
        row[12] = 1.0 if policy.point == "offset" else 0.0
    return row


class BatchedReckerLaws:
    """Cartesian / l-psi followers and trajectory leaders of one scenario in B worlds, one kernel call.

    Args:
        params: the compiled scenario (:class:`formation_env.world.WorldParams`).
        policies: robot index -> a validated :class:`CartesianPolicy`, :class:`LPsiPolicy` or
            :class:`TrajectoryLeaderPolicy` (only its settings are read; it is not stepped).
        num_worlds: B.

    Memory per (world, robot): ``buf`` (window, 2) filter samples ((v [m/s], omega [rad/s]) for the
    closed-form feed-forward, the target velocity [m/s] for the numerical one), ``prev_filt`` the
    previous filtered value, ``prev_time`` [s], ``heading`` the last target heading [rad],
    ``reversing`` the forward/reverse mode, ``used`` the source used (0 none, 1 actual,
    2 reference); :meth:`reset` clears a world's.

    Raises:
        ConfigError: a policy that is not an exact Cartesian / l-psi / trajectory-leader policy, a
            robot index outside the scenario, or num_worlds < 1.
    """

    def __init__(self, params: Any, policies: Mapping[int, Policy], num_worlds: int) -> None:
        for i, pol in policies.items():
            if not is_batchable(pol):
                raise ConfigError(
                    f"BatchedReckerLaws runs {BATCHED_POLICY_NAMES} policies; robot {i} has {type(pol).__name__}"
                )
        self.robots, self.agents, self.num_worlds = batched_robots("BatchedReckerLaws", params, policies, num_worlds)
        self.params = params
        self.laws = [policies[int(i)].name for i in self.robots]
        self.cfg = np.ascontiguousarray(np.stack([_config_row(policies[int(i)], params.dt) for i in self.robots])
                                        if len(self.robots) else np.zeros((0, len(recker_laws.CFG_FIELDS))))
        wants = (self.cfg[:, 1] > 0.5) | (self.cfg[:, 0] == recker_laws.LAW_TRACK)
        self.needs_reference = bool(np.any(wants)) and params.trajectory is not None
        self.v_max = np.ascontiguousarray(params.v_max, dtype=np.float64)
        self.omega_max = np.ascontiguousarray(params.omega_max, dtype=np.float64)
        b, k = self.num_worlds, len(self.robots)
        window = int(self.cfg[:, 4].max()) if k else 1
        self.buf = np.zeros((b, k, window, 2))
        self.buf_head = np.zeros((b, k), dtype=np.int64)
        self.buf_count = np.zeros((b, k), dtype=np.int64)
        self.prev_filt = np.zeros((b, k, 2))
        self.has_prev_filt = np.zeros((b, k), dtype=np.bool_)
        self.prev_time = np.zeros((b, k))
        self.has_prev_time = np.zeros((b, k), dtype=np.bool_)
        self.heading = np.zeros((b, k))
        self.has_heading = np.zeros((b, k), dtype=np.bool_)
        self.reversing = np.zeros((b, k), dtype=np.bool_)
        self.used = np.zeros((b, k), dtype=np.int8)
        self.diag = np.zeros((b, k, recker_laws.N_DIAG))
        self.acted = np.zeros(b, dtype=np.bool_)
        self._no_ref = (np.zeros((0, 3)), np.zeros((0, 4)))

    def reset(self, worlds: np.ndarray | None = None) -> None:
        """Forget the memory of ``worlds`` (default all): a new episode starts there."""
        idx = slice(None) if worlds is None else np.asarray(worlds, dtype=np.int64)
        for arr in (self.buf, self.buf_head, self.buf_count, self.prev_filt, self.has_prev_filt, self.prev_time,
                    self.has_prev_time, self.heading, self.has_heading, self.reversing, self.used, self.diag,
                    self.acted):
            arr[idx] = 0

    def act(self, state: Any) -> np.ndarray:
        """One control step in every world: (B, K, 2) float32 normalised actions (robot order ``robots``).

        ``state`` is the batch's :class:`formation_env.world.WorldState`; each follower reads only
        what its sensor packet holds (own estimate, leader broadcast, reference offset).
        """
        from formation_env.world import reference_states

        if state.batch != self.num_worlds:
            raise ConfigError(f"BatchedReckerLaws: state has {state.batch} worlds, built for {self.num_worlds}")
        out = np.empty((self.num_worlds, len(self.robots), 2), dtype=np.float32)
        ref_pose, ref_motion = self._no_ref
        if self.needs_reference:
            ref = reference_states(self.params, state.step * self.params.dt)
            ref_pose = np.ascontiguousarray(ref["pose"])
            ref_motion = np.ascontiguousarray(np.stack([ref["speed"], ref["omega"], ref["accel"], ref["alpha"]], -1))
        est = state.estimator
        recker_laws.recker_step(
            np.ascontiguousarray(est.estimate), np.ascontiguousarray(est.velocity_estimate),
            np.ascontiguousarray(state.leader, dtype=np.int64), np.ascontiguousarray(state.offset),
            np.ascontiguousarray(state.step, dtype=np.int64), float(self.params.dt),
            bool(self.params.config.communication), ref_pose, ref_motion, self.robots, self.cfg, self.v_max,
            self.omega_max, self.buf, self.buf_head, self.buf_count, self.prev_filt, self.has_prev_filt,
            self.prev_time, self.has_prev_time, self.heading, self.has_heading, self.reversing, self.used,
            out, self.diag,
        )
        self.acted[:] = True
        return out

    def status(self, world: int = 0) -> dict[str, dict[str, Any]]:
        """agent -> the per-world policy's ``status()`` after the last :meth:`act` in ``world``
        (``{}`` before the first)."""
        if not self.acted[world]:
            return {a: {} for a in self.agents}
        out: dict[str, dict[str, Any]] = {}
        diag, used, rev = self.diag[world], self.used[world], self.reversing[world]
        for k, (agent, law) in enumerate(zip(self.agents, self.laws)):
            source = _SOURCES[int(used[k])]
            if law == "trajectory-leader":
                errors = {key: float(diag[k, q + 1]) for q, key in enumerate(_CARTESIAN_KEYS[:3])}
                out[agent] = {"mode": "no_reference"} if diag[k, 0] < 0.5 else {"mode": "track", **errors}
            elif diag[k, 0] < 0.5:
                out[agent] = {"mode": "no_leader", "target_source": source, "reversing": bool(rev[k])}
            elif law == "cartesian":
                row = {"mode": "track", **{key: float(diag[k, q + 1]) for q, key in enumerate(_CARTESIAN_KEYS)}}
                out[agent] = {**row, "target_source": source, "reversing": bool(rev[k])}
            else:
                row = {"mode": "track", **{key: float(diag[k, q + 1]) for q, key in enumerate(_LPSI_KEYS)}}
                out[agent] = {**row, "guarded": bool(diag[k, 6] > 0.5), "target_source": source}
        return out
