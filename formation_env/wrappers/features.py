"""A parameter-free geometric SB3 feature layer (torch imported on first use)."""


from __future__ import annotations

from typing import Any

from gymnasium import spaces

from formation_env.config import load_scenario
from formation_env.errors import ConfigError
from formation_env.wrappers.common import ScenarioLike

# --------------------------------------------------------------------------------------------
# a parameter-free geometric feature layer for policies (torch, optional)
# --------------------------------------------------------------------------------------------
_FEAT_CLASS: type | None = None
N_FORMATION_FEATURES = 10


def formation_policy_kwargs(
    scenario: ScenarioLike, error_scale: float = 0.05, **overrides: Any
) -> dict[str, Any]:
    """SB3 ``policy_kwargs`` entries that put :class:`FormationFeaturesExtractor` in front of the MLP.

    The observation layout of ``scenario`` (with ``overrides``) must include the leader block
    (``observation.include_leader_broadcast``); the slices and scales are read from it.
    """
    from formation_env.observations import observation_layout
    from formation_env.world import compile_world

    params = compile_world(load_scenario(scenario, **overrides))
    layout = observation_layout(params)
    if "leader" not in layout.slices:
        raise ConfigError(
            "formation features need observation.include_leader_broadcast: true (the leader block)"
        )
    lead = int(params.formation.leader[1]) if params.n_robots > 1 else 0
    lead = max(lead, 0)
    sl = layout.slices
    return {
        "features_extractor_class": _features_class(),
        "features_extractor_kwargs": {
            "reference_start": sl["reference"].start,
            "leader_start": sl["leader"].start,
            "position_scale": float(layout.position_scale),
            "v_scale": float(params.v_max[lead]),
            "omega_scale": float(params.omega_max[lead]),
            "error_scale": float(error_scale),
        },
    }


def _features_class() -> type:
    """Build (once) the SB3 features extractor (torch imported here)."""
    global _FEAT_CLASS
    if _FEAT_CLASS is not None:
        return _FEAT_CLASS
    import torch
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    class FormationFeaturesExtractor(BaseFeaturesExtractor):
        """The observation plus 10 formation features computed from it (no parameters, no new information).

        From the leader block (leader position in the own frame, relative heading, leader v and
        omega) and the reference block (offset in the leader frame) of the same observation it
        computes the own-frame target error e = leader_rel + R(dtheta) offset [m] and the target's
        feed-forward velocity u = R(dtheta) (v_l - omega_l b, omega_l a) [m/s] (Recker Eq. 9-14)
        and appends, each multiplied by the leader-block flag:
        ``tanh(e / error_scale)`` (2, fine), ``tanh(e / (10 error_scale))`` (2, coarse),
        ``u / speed_scale`` (2), the direction of u (2), ``|u| / speed_scale`` (1) and
        ``omega_l / omega_feature_scale`` (1). The Cartesian law is nearly linear in these; from the
        raw observation it needs products of inputs, which a small MLP learns poorly (docs/rl.md).

        Args:
            observation_space: the env's Box.
            reference_start, leader_start: start indices of the ``reference`` and ``leader`` blocks.
            position_scale: L [m] of the observation layout.
            v_scale, omega_scale: the leader's v_max [m/s] and omega_max [rad/s] (leader-block units).
            error_scale: error [m] mapped to tanh(1) by the fine error features (default 0.05 m).
            speed_scale: speed [m/s] mapped to 1 (default 0.3 m/s).
            omega_feature_scale: leader rate [rad/s] mapped to 1 (default 0.3 rad/s).
        """

        def __init__(
            self,
            observation_space: spaces.Box,
            reference_start: int,
            leader_start: int,
            position_scale: float,
            v_scale: float,
            omega_scale: float,
            error_scale: float = 0.05,
            speed_scale: float = 0.3,
            omega_feature_scale: float = 0.3,
        ) -> None:
            super().__init__(observation_space, int(observation_space.shape[0]) + N_FORMATION_FEATURES)
            self.ref0, self.lead0 = int(reference_start), int(leader_start)
            self.L, self.v_scale, self.w_scale = float(position_scale), float(v_scale), float(omega_scale)
            self.error_scale, self.speed_scale = float(error_scale), float(speed_scale)
            self.omega_feature_scale = float(omega_feature_scale)

        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            r, q, L = self.ref0, self.lead0, self.L
            ox, oy = obs[:, r] * L, obs[:, r + 1] * L
            dx, dy = obs[:, q] * L, obs[:, q + 1] * L
            c, s = obs[:, q + 2], obs[:, q + 3]
            vl, wl, flag = obs[:, q + 4] * self.v_scale, obs[:, q + 5] * self.w_scale, obs[:, q + 6]
            xe, ye = dx + c * ox - s * oy, dy + s * ox + c * oy
            ux, uy = vl - wl * oy, wl * ox
            fx, fy = c * ux - s * uy, s * ux + c * uy
            sp = torch.sqrt(fx * fx + fy * fy + 1e-8)
            es, vs = self.error_scale, self.speed_scale
            feats = torch.stack(
                [
                    torch.tanh(xe / es),
                    torch.tanh(ye / es),
                    torch.tanh(xe / (10.0 * es)),
                    torch.tanh(ye / (10.0 * es)),
                    fx / vs,
                    fy / vs,
                    fx / sp,
                    fy / sp,
                    sp / vs,
                    wl / self.omega_feature_scale,
                ],
                -1,
            )
            return torch.cat([obs, feats * flag[:, None]], -1)

    FormationFeaturesExtractor.__module__ = "formation_env.wrappers"
    FormationFeaturesExtractor.__qualname__ = "FormationFeaturesExtractor"
    _FEAT_CLASS = FormationFeaturesExtractor
    return FormationFeaturesExtractor


