"""Keyword checking for the env constructors: a keyword that is neither a parameter nor a scenario
override raises :class:`~formation_env.errors.UnexpectedKeywordError` (a ``TypeError``)."""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Mapping
from typing import Any

from formation_env.config import ScenarioConfig
from formation_env.errors import UnexpectedKeywordError

OVERRIDE_SHORTCUTS: tuple[str, ...] = ("n_followers", "pose_source")
"""Override keywords of :func:`formation_env.config.load_scenario` that are not schema keys."""


def check_override_keywords(owner: str, overrides: Mapping[str, Any]) -> None:
    """Raise :class:`UnexpectedKeywordError` (a ``TypeError`` and a ``ConfigError``) for a keyword
    that is no top-level scenario key nor a shortcut of :func:`~formation_env.config.load_scenario`.

    ``owner`` names the constructor in the message (``"FollowerEnv()"``). Values are not checked
    here: :func:`~formation_env.config.load_scenario` validates them and raises ``ConfigError``.
    """
    valid = {f.name for f in dataclasses.fields(ScenarioConfig)} | set(OVERRIDE_SHORTCUTS)
    unknown = [k for k in overrides if k not in valid]
    if unknown:
        close = difflib.get_close_matches(str(unknown[0]), sorted(valid), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise UnexpectedKeywordError(
            f"{owner} got an unexpected keyword argument {unknown[0]!r}{hint} "
            f"(scenario overrides: {sorted(valid)})"
        )
