"""Exception hierarchy of formation_env.

Every exception also inherits from the matching builtin so callers may catch either
(``except ValueError`` catches a :class:`ConfigError`).
"""

from __future__ import annotations


class FormationEnvError(Exception):
    """Base class of every error raised by formation_env."""


class ConfigError(FormationEnvError, ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of range."""


class ScenarioFileError(ConfigError):
    """A scenario YAML file cannot be read (syntax error, duplicate key, empty file...)."""


class ScenarioError(ConfigError):
    """A scenario is geometrically infeasible (overlapping starts, start inside an obstacle...)."""


class InvalidActionError(FormationEnvError, ValueError):
    """An action passed to ``step`` is malformed (NaN/inf, wrong shape, missing agent...)."""


class UnknownAgentError(FormationEnvError, KeyError):
    """An agent name is not one of the environment's live agents."""

    def __str__(self) -> str:  # KeyError quotes its message; keep it readable
        return str(self.args[0]) if self.args else ""


class ResetNeededError(FormationEnvError, RuntimeError):
    """``step`` was called before ``reset`` or after the episode ended."""


class DependencyNotInstalled(FormationEnvError, ImportError):
    """An optional dependency (an extra) is needed for this feature."""


class UnexpectedKeywordError(ConfigError, TypeError):
    """A keyword argument is neither a parameter of the constructor nor a scenario override key.

    It is a :class:`TypeError`, as Python raises for an unexpected keyword (frameworks such as
    TorchRL's ``GymEnv`` probe optional keywords and catch exactly that), and a
    :class:`ConfigError` like every other bad scenario input.
    """
