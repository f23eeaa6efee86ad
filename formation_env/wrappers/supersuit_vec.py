"""The standard PettingZoo route for SB3: SuperSuit's vector wrappers, with three SB3 2.x gaps patched."""


from __future__ import annotations

from typing import Any

import numpy as np

from formation_env.wrappers.common import ScenarioLike


def supersuit_vec_env(
    scenario: ScenarioLike = "recker2020_lissajous6", num_copies: int = 1, **overrides: Any
) -> Any:
    """The standard PettingZoo route: SuperSuit ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1``.

    Every agent of :func:`formation_env.parallel_env` (leader included) is one row of the SB3
    VecEnv; ``num_copies`` copies of the env are concatenated in this process (``num_cpus=0``).

    SuperSuit 3.11's SB3 wrapper has three gaps with SB3 2.x, patched in the returned object
    (a subclass of SuperSuit's ``SB3VecEnvWrapper``; nothing else changes):
    ``seed(s)`` is missing (SB3 calls it for ``PPO(..., seed=s)``; here it seeds the next reset,
    copy ``i`` with ``s + i`` as SuperSuit's own ``reset(seed)`` does), ``get_attr("render_mode")``
    fails (so every SB3 wrapper warns), and infos lack ``TimeLimit.truncated`` (so SB3 treats a
    time-limit end as a terminal state and does not bootstrap it).

    The same chain built by hand (``ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(env),
    n, base_class="stable_baselines3")``) also trains, but only without ``seed=`` on the model.
    """
    import supersuit as ss

    from formation_env import parallel_env

    vec = ss.pettingzoo_env_to_vec_env_v1(parallel_env(scenario, **overrides))
    inner = ss.concat_vec_envs_v1(vec, num_copies, num_cpus=0, base_class="stable_baselines3")
    return _supersuit_fix_class()(inner.venv)


_SS_CLASS: type | None = None


def _supersuit_fix_class() -> type:
    global _SS_CLASS
    if _SS_CLASS is not None:
        return _SS_CLASS
    from supersuit.vector.sb3_vector_wrapper import SB3VecEnvWrapper

    class SuperSuitSB3VecEnv(SB3VecEnvWrapper):
        """SuperSuit's SB3 wrapper with ``seed``, ``get_attr`` and ``TimeLimit.truncated`` (see above)."""

        _pending_seed: int | None = None

        def seed(self, seed: int | None = None) -> list[int | None]:
            self._pending_seed = seed
            return [None if seed is None else seed + i for i in range(self.num_envs)]

        def reset(self, seed: int | None = None, options: dict | None = None) -> np.ndarray:
            seed = self._pending_seed if seed is None else seed
            self._pending_seed = None
            observations, self.reset_infos = self.venv.reset(seed=seed, options=options)
            return observations

        def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict]]:
            observations, rewards, terminations, truncations, infos = self.venv.step_wait()
            terminations = np.asarray(terminations, dtype=bool)
            truncations = np.asarray(truncations, dtype=bool)
            dones = terminations | truncations
            for k in np.flatnonzero(dones):
                infos[k]["TimeLimit.truncated"] = bool(truncations[k] and not terminations[k])
            return observations, rewards, dones, infos

        def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
            n = self.num_envs if indices is None else len(np.atleast_1d(indices))
            return [getattr(self.venv, attr_name)] * n

    SuperSuitSB3VecEnv.__module__ = "formation_env.wrappers"
    _SS_CLASS = SuperSuitSB3VecEnv
    return SuperSuitSB3VecEnv


