"""B worlds on the batched core with per-world auto-reset (no RL library needed).

:class:`BatchedFormationEnv` is the fast path for vectorised training and benchmarks: actions and
observations are arrays over (world, robot); finished worlds are reset in place and their final
observation and episode summary are returned in ``info``. The SB3 ``VecEnv`` view
(:mod:`formation_env.wrappers`) sits on top of it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from formation_env import metrics, rewards
from formation_env.config import ScenarioConfig, load_scenario
from formation_env.errors import InvalidActionError, ResetNeededError
from formation_env.observations import build_observations, observation_layout
from formation_env.validation import validate_seed
from formation_env.world import WorldState, compile_world, replace_worlds, reset_world, step_world


class BatchedFormationEnv:
    """``num_worlds`` independent worlds of one scenario, stepped together.

    Args:
        scenario: packaged name, YAML path, mapping or ScenarioConfig.
        num_worlds: B, the number of worlds.
        auto_reset: reset finished worlds inside :meth:`step`.
        **overrides: validated scenario overrides.

    Shapes: observations (B, N, D) float32, actions (B, N, 2) normalised, rewards (B, N),
    terminated / truncated (B,).
    """

    def __init__(self, scenario: str | Path | dict | ScenarioConfig = "fujimori2018_large_obstacle",
                 num_worlds: int = 1, auto_reset: bool = True, **overrides: Any) -> None:
        if isinstance(num_worlds, bool) or not isinstance(num_worlds, int) or num_worlds < 1:
            raise ValueError(f"num_worlds must be an integer >= 1, got {num_worlds!r}")
        self.config = load_scenario(scenario, **overrides)
        self.params = compile_world(self.config)
        self.layout = observation_layout(self.params)
        self.num_worlds = num_worlds
        self.auto_reset = auto_reset
        self.agents = tuple(self.params.agents)
        self._rng = np.random.default_rng()
        self.state: WorldState | None = None
        self._returns = np.zeros((num_worlds, self.params.n_robots))

    @property
    def n_robots(self) -> int:
        return self.params.n_robots

    @property
    def obs_size(self) -> int:
        return self.layout.size

    def seed(self, seed: int | None) -> None:
        """Re-seed the generator that every later draw comes from."""
        self._rng = np.random.default_rng(validate_seed(seed))

    def reset(self, seed: int | None = None) -> np.ndarray:
        """Reset all worlds; returns (B, N, D) observations."""
        if seed is not None:
            self.seed(seed)
        self.state = reset_world(self.params, self._rng, self.num_worlds)
        self._returns[:] = 0.0
        return build_observations(self.params, self.state, self.layout)

    def observe(self) -> np.ndarray:
        if self.state is None:
            raise ResetNeededError("reset() the batched env first")
        return build_observations(self.params, self.state, self.layout)

    def reset_worlds(self, worlds: np.ndarray) -> np.ndarray:
        """Reset only ``worlds`` (indices into B) with the next draws of the env's generator, as the
        auto-reset inside :meth:`step` does; returns the (B, N, D) observations of all worlds."""
        if self.state is None:
            raise ResetNeededError("reset() the batched env first")
        idx = np.asarray(worlds, dtype=np.intp).reshape(-1)
        if idx.size:
            fresh = reset_world(self.params, self._rng, int(idx.size))
            self.state = replace_worlds(self.state, idx, fresh)
            self._returns[idx] = 0.0
        return self.observe()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every world.

        Returns:
            obs (B, N, D) — for reset worlds, the first observation of the new episode;
            rewards (B, N); terminated (B,); truncated (B,);
            info with ``final_observation`` (B, N, D) (valid where done), ``done_worlds`` (K,),
            ``episode_metrics`` (K summaries, each with per-agent ``returns``) and ``reward_terms``.
        """
        if self.state is None:
            raise ResetNeededError("reset() the batched env first")
        actions = np.asarray(actions, dtype=np.float64)
        expected = (self.num_worlds, self.n_robots, 2)
        if actions.shape != expected:
            raise InvalidActionError(f"actions: expected shape {expected}, got {actions.shape}")
        if not np.all(np.isfinite(actions)):
            bad = np.argwhere(~np.isfinite(actions))[0]
            raise InvalidActionError(
                f"actions contain NaN/inf at world {bad[0]}, agent {self.agents[bad[1]]}: {actions[bad[0], bad[1]]}"
            )
        prev = self.state
        new = step_world(self.params, prev, actions, self._rng)
        reward, terms = rewards.compute_rewards(self.params, prev, new)
        self._returns += reward
        obs = build_observations(self.params, new, self.layout)
        terminated, truncated = new.terminated.copy(), new.truncated.copy()
        done = np.flatnonzero(terminated | truncated)
        info: dict[str, Any] = {"reward_terms": terms, "done_worlds": done, "final_observation": obs,
                                "episode_metrics": []}
        if done.size:
            ret_metric = rewards.metric_return(self.params, new)
            for b in done:
                summary = metrics.episode_summary(self.params, new, int(b))
                summary["returns"] = dict(zip(self.agents, self._returns[b].tolist()))
                summary["return_metric"] = dict(zip(self.agents, ret_metric[b].tolist()))
                info["episode_metrics"].append(summary)
            if self.auto_reset:
                fresh = reset_world(self.params, self._rng, int(done.size))
                new = replace_worlds(new, done, fresh)
                obs = obs.copy()
                obs[done] = build_observations(self.params, fresh, self.layout)
                self._returns[done] = 0.0
        self.state = new
        return obs, reward, terminated, truncated, info
