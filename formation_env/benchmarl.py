"""BenchMARL tasks for the packaged scenarios, on the native batched TorchRL env.

:class:`FormationTask` lists one BenchMARL task per packaged scenario
(``FormationTask.RECKER2020_LISSAJOUS6``, ...); each builds a
:class:`~formation_env.wrappers.torchrl.TorchRLFormationEnv` with BenchMARL's ``num_envs`` as its
number of worlds B, so collection runs B worlds per array call (no ``SerialEnv`` of copies).
Groups: ``leader`` (``leader_0``) and ``followers`` (parameter sharing within a group, as
BenchMARL does by default). Actions are continuous; there is no global state (MAPPO's critic uses
the group's observations) and no rendering during evaluation.

Usage (BenchMARL installed, see docs/rl.md)::

    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig
    from formation_env.benchmarl import FormationTask

    task = FormationTask.RECKER2020_LISSAJOUS6.get_task()          # or get_task(config={"max_cycles": 200})
    Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(),
               model_config=MlpConfig.get_from_yaml(), critic_model_config=MlpConfig.get_from_yaml(),
               seed=0, config=ExperimentConfig.get_from_yaml()).run()

Task config keys (``get_task(config=...)``): ``max_cycles`` (episode length in steps; default the
scenario's own) and ``overrides`` (a mapping of further validated scenario overrides).

BenchMARL 1.5 pins TorchRL 0.11 / tensordict 0.11; the env works with that and with TorchRL 0.14.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

from formation_env.config import load_scenario
from formation_env.errors import ConfigError, DependencyNotInstalled

try:
    from benchmarl.environments.common import Task, TaskClass
    from torchrl.data import Composite
    from torchrl.envs import EnvBase
except ImportError as exc:  # pragma: no cover - exercised without the extra
    raise DependencyNotInstalled(
        f"formation_env.benchmarl needs BenchMARL ({exc}); it pins torchrl 0.11, so install it in its own venv: "
        'pip install torch==2.13.0 torchvision==0.28.0 && pip install -e ".[benchmarl]"  (docs/rl.md)'
    ) from exc

from formation_env.wrappers.torchrl import TorchRLFormationEnv

__all__ = ["FormationTask", "FormationTaskClass", "TASK_CONFIG_KEYS"]

TASK_CONFIG_KEYS: tuple[str, ...] = ("max_cycles", "overrides")
"""Keys of a task config."""


class FormationTaskClass(TaskClass):
    """One packaged scenario as a BenchMARL task (``name`` is the scenario name in upper case)."""

    def __init__(self, name: str, config: dict[str, Any] | None) -> None:
        super().__init__(name, config)
        unknown = sorted(set(self.config) - set(TASK_CONFIG_KEYS))
        if unknown:
            raise ConfigError(f"FormationTask config: unknown key {unknown[0]!r}; valid keys: {list(TASK_CONFIG_KEYS)}")
        self.scenario = name.lower()
        self._overrides = dict(self.config.get("overrides") or {})
        if self.config.get("max_cycles") is not None:
            self._overrides["max_cycles"] = self.config["max_cycles"]
        self._max_cycles = int(load_scenario(self.scenario, **self._overrides).max_cycles)

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: int | None,
                    device: Any) -> Callable[[], EnvBase]:
        if not continuous_actions:
            raise ConfigError("formation_env tasks have continuous actions only (continuous_actions=False given)")
        overrides = copy.deepcopy(self._overrides)
        scenario = self.scenario
        return lambda: TorchRLFormationEnv(scenario, num_worlds=num_envs, device=device, seed=seed, **overrides)

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return self._max_cycles

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return dict(env.group_map)

    def observation_spec(self, env: EnvBase) -> Composite:
        spec = env.full_observation_spec_unbatched.clone()
        for group in self.group_map(env):
            if "info" in spec[group].keys():
                del spec[(group, "info")]
        return spec

    def info_spec(self, env: EnvBase) -> Composite | None:
        spec = env.full_observation_spec_unbatched.clone()
        for group in self.group_map(env):
            del spec[(group, "observation")]
        return spec

    def state_spec(self, env: EnvBase) -> Composite | None:
        return None

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec_unbatched

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return None

    @staticmethod
    def env_name() -> str:
        return "formation_env"


class FormationTask(Task):
    """The packaged scenarios as BenchMARL tasks; ``get_task()`` uses the scenario's own settings."""

    FUJIMORI2018_LARGE_OBSTACLE = None
    RECKER2020_LISSAJOUS6 = None
    RECKER2020_PATH4 = None
    RANDOM = None

    @staticmethod
    def associated_class() -> type[FormationTaskClass]:
        return FormationTaskClass

    def get_from_yaml(self, path: str | None = None) -> FormationTaskClass:
        """The default task (no YAML ships in BenchMARL for these tasks; ``path`` reads one if given)."""
        if path is None:
            return self.associated_class()(name=self.name, config={})
        from benchmarl.utils import _read_yaml_config

        return self.associated_class()(name=self.name, config=_read_yaml_config(path))
