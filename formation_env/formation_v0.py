"""PettingZoo-style module: ``from formation_env import formation_v0; formation_v0.parallel_env()``."""

from formation_env import env, parallel_env, raw_env

__all__ = ["env", "parallel_env", "raw_env"]
