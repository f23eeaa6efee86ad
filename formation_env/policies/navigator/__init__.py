"""Fujimori et al. (2018) navigation technique for sonar-equipped leader-follower formations.

Modules (each testable on its own):

* :mod:`.config` -- :class:`NavigatorConfig`, every parameter with its rationale; Table II flags.
* :mod:`.sonar` -- Eq. 3 measurement, Adaptive Sonar Assignment, Sonar Prediction (Eqs. 4-5).
* :mod:`.estimate` -- Leader Estimate, Move Prediction (Eq. 6), Eq. 9.
* :mod:`.smi` -- the self-made input (SMI) follower law.
* :mod:`.avoidance` -- the eight A-mode sub-modes and their commands.
* :mod:`.approach` -- N-r Position Approach (Eqs. 7-8).
* :mod:`.roles` -- run-time Form Change roles (which neighbour a blocked follower lines up behind).
* :mod:`.modes` -- Mode Decision / Nav Select state machine of a follower (Figs. 3 and 5).
* :mod:`.leader` -- the leader's goal seeking with avoidance.
* :mod:`.policy` -- the Policy classes registered as ``navigator``, ``navigator-previous`` and
  ``navigator-leader``.
* :mod:`.evaluation` -- the issue-10 success criterion, Wilson intervals and many-seed sweeps.
* :mod:`.fastpath` / :mod:`.reference` -- the switch between the compiled per-step arithmetic
  (:mod:`formation_env.kernels.navigator_sonar`) and its pure-NumPy reference (issue 14).
"""

from formation_env.policies.navigator.config import NavigatorConfig
from formation_env.policies.navigator.policy import NavigatorLeaderPolicy, NavigatorPolicy, make_previous
from formation_env.policies.registry import register

register(
    "navigator",
    NavigatorPolicy,
    "Fujimori et al. 2018 follower navigator (Fig. 5: Keep Command, Form Change, Sonar/Move Prediction, N-r)",
)
register(
    "navigator-previous",
    make_previous,
    "Fujimori et al. 2018 previous follower algorithm [12] (Fig. 3) for ablation",
)
register(
    "navigator-leader",
    NavigatorLeaderPolicy,
    "Fujimori et al. 2018 leader: goal seeking with reactive avoidance and final deceleration",
)

__all__ = ["NavigatorConfig", "NavigatorLeaderPolicy", "NavigatorPolicy", "make_previous"]
