"""The AEC view of the parallel env: PettingZoo's ``parallel_to_aec`` with clear errors at the end.

PettingZoo's conversion answers an action for a finished agent with an empty ``AssertionError``
(after dropping that agent's queued action) and a step after every agent left with a ``KeyError``;
its order-enforcing wrapper only warns about the latter. :class:`FormationAECEnv` and
:class:`FormationOrderEnforcingWrapper` check first and raise an error that names the rule.
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils.conversions import parallel_to_aec_wrapper
from pettingzoo.utils.wrappers import OrderEnforcingWrapper

from formation_env.errors import InvalidActionError, ResetNeededError


class FormationAECEnv(parallel_to_aec_wrapper):
    """``parallel_to_aec`` of :class:`~formation_env.pettingzoo_env.FormationParallelEnv` with checked ``step``."""

    def step(self, action: Any) -> None:
        """Act for ``agent_selection``; a finished agent takes only ``None`` (PettingZoo's dead step).

        Raises:
            ResetNeededError: before ``reset`` or after every agent has left (``env.agents`` is empty).
            InvalidActionError: an action other than ``None`` for a terminated or truncated agent.
        """
        agent = getattr(self, "agent_selection", None)
        if not getattr(self, "agents", None) or agent not in self.terminations:
            raise ResetNeededError("step() called before reset() or after every agent finished; call reset()")
        if (self.terminations[agent] or self.truncations[agent]) and action is not None:
            state = "terminated" if self.terminations[agent] else "truncated"
            raise InvalidActionError(
                f"{agent} is {state}: its only valid action is None (call env.step(None) to remove it, as in "
                f"`for agent in env.agent_iter(): ... action = None if termination or truncation else ...`)"
            )
        super().step(action)


class FormationOrderEnforcingWrapper(OrderEnforcingWrapper):
    """PettingZoo's order-enforcing wrapper, raising (not warning) on a step after every agent finished."""

    def step(self, action: Any) -> None:
        """Step the wrapped env; raises ResetNeededError after the end instead of PettingZoo's warning."""
        if getattr(self, "_has_reset", False) and not self.agents:
            raise ResetNeededError("step() called after every agent finished; call reset()")
        super().step(action)
