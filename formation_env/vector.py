"""B worlds on the batched core with per-world auto-reset (no RL library needed).

:class:`BatchedFormationEnv` is the fast path for vectorised training and benchmarks: actions and
observations are arrays over (world, robot); finished worlds are reset in place and their final
observation and episode summary are returned in ``info``. Without auto-reset a finished world stays
frozen until :meth:`BatchedFormationEnv.reset`: it is not stepped again, earns zero reward, keeps
its terminated/truncated flag and final observation, and its episode summary is reported once, in
the step that ended it. The SB3 ``VecEnv`` view
(:mod:`formation_env.wrappers`) sits on top of it.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from formation_env import metrics, rewards
from formation_env.config import ScenarioConfig, load_scenario
from formation_env.errors import ResetNeededError
from formation_env.observations import build_observations, observation_layout
from formation_env.scenario_checks import MAX_WORLD_ROBOTS, MAX_WORLDS
from formation_env.validation import validate_action_array, validate_seed
from formation_env.world import WorldState, compile_world, replace_worlds, reset_world, step_world


class BatchedFormationEnv:
    """``num_worlds`` independent worlds of one scenario, stepped together.

    Args:
        scenario: packaged name, YAML path, mapping or ScenarioConfig.
        num_worlds: B, the number of worlds.
        auto_reset: reset finished worlds inside :meth:`step`; with ``False`` finished worlds stay
            frozen (not stepped, zero reward, flags kept, summary reported once) until :meth:`reset`.
        **overrides: validated scenario overrides.

    Shapes: observations (B, N, D) float32, actions (B, N, 2) normalised, rewards (B, N),
    terminated / truncated (B,).
    """

    def __init__(self, scenario: str | Path | dict | ScenarioConfig = "fujimori2018_large_obstacle",
                 num_worlds: int = 1, auto_reset: bool = True, **overrides: Any) -> None:
        if isinstance(num_worlds, (bool, np.bool_)) or not isinstance(num_worlds, (int, np.integer)) or num_worlds < 1:
            raise ValueError(f"num_worlds must be an integer >= 1, got {num_worlds!r}")
        if num_worlds > MAX_WORLDS:
            raise ValueError(f"num_worlds must be <= {MAX_WORLDS}, got {num_worlds}")
        if not isinstance(auto_reset, (bool, np.bool_)):
            raise TypeError(f"auto_reset must be true or false, got {type(auto_reset).__name__} {auto_reset!r}")
        num_worlds, auto_reset = int(num_worlds), bool(auto_reset)
        self.config = load_scenario(scenario, **overrides)
        if num_worlds * self.config.n_robots > MAX_WORLD_ROBOTS:
            raise ValueError(f"num_worlds * n_robots must be <= {MAX_WORLD_ROBOTS}, got {num_worlds} x "
                             f"{self.config.n_robots}")
        self.params = compile_world(self.config)
        self.layout = observation_layout(self.params)
        self.num_worlds = num_worlds
        self.auto_reset = auto_reset
        self.agents = tuple(self.params.agents)
        self._rng = np.random.default_rng()
        self.state: WorldState | None = None
        self._returns = np.zeros((num_worlds, self.params.n_robots))
        self._frozen = np.zeros(num_worlds, dtype=bool)  # finished worlds without auto-reset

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
        self._frozen[:] = False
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
            info with ``final_observation`` (B, N, D) (valid where done), ``done_worlds`` (K,) (the
            worlds that finished in this step), ``episode_metrics`` (K summaries, each with per-agent
            ``returns``) and ``reward_terms``. Without auto-reset, worlds that finished earlier stay
            frozen: same observation and flags, zero reward, not in ``done_worlds`` again.
        """
        if self.state is None:
            raise ResetNeededError("reset() the batched env first")
        actions = validate_action_array(actions, (self.num_worlds, self.n_robots, 2), self.agents)
        prev = self.state
        new = step_world(self.params, prev, actions, self._rng)
        reward, terms = rewards.compute_rewards(self.params, prev, new)
        frozen = np.flatnonzero(self._frozen)
        if frozen.size:  # finished worlds without auto-reset: keep their final state, earn nothing
            new = replace_worlds(new, frozen, _take(prev, frozen))
            reward = reward.copy()
            reward[frozen] = 0.0
            terms = {k: _zero_rows(v, frozen) for k, v in terms.items()}
        self._returns += reward
        obs = build_observations(self.params, new, self.layout)
        terminated, truncated = new.terminated.copy(), new.truncated.copy()
        done = np.flatnonzero((terminated | truncated) & ~self._frozen)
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
            else:
                self._frozen[done] = True
        self.state = new
        return obs, reward, terminated, truncated, info


def _take(state: WorldState, index: np.ndarray) -> WorldState:
    """The worlds ``index`` (K,) of ``state`` as a K-world state (what :func:`replace_worlds` puts back)."""

    def take(cur: object) -> object:
        if dataclasses.is_dataclass(cur):
            return type(cur)(**{f.name: take(getattr(cur, f.name)) for f in dataclasses.fields(cur) if f.init})
        return np.asarray(cur)[index]

    return take(state)


def _zero_rows(value: Any, index: np.ndarray) -> Any:
    """``value`` with rows ``index`` set to 0 when it is a float array over worlds (a reward term)."""
    if isinstance(value, np.ndarray) and value.ndim >= 1 and value.dtype.kind == "f":
        value = value.copy()
        value[index] = 0.0
    return value
