"""Name -> factory registry of scripted policies: ``formation_env.policies.make(name, **params)``."""

from __future__ import annotations

import difflib
from collections.abc import Callable
from typing import Any

from formation_env.errors import ConfigError
from formation_env.policies.base import Policy

_REGISTRY: dict[str, Callable[..., Policy]] = {}
_DESCRIPTIONS: dict[str, str] = {}


def register(name: str, factory: Callable[..., Policy], description: str = "") -> None:
    """Register ``factory`` (a class or function returning a :class:`Policy`) under ``name``."""
    if name in _REGISTRY and _REGISTRY[name] is not factory:
        raise ConfigError(f"policy name {name!r} is already registered")
    _REGISTRY[name] = factory
    _DESCRIPTIONS[name] = description


def make(name: str, **params: Any) -> Policy:
    """Build the policy registered as ``name`` with keyword ``params``."""
    if not isinstance(name, str) or name not in _REGISTRY:
        close = difflib.get_close_matches(str(name), _REGISTRY, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ConfigError(f"unknown policy {name!r}{hint} (registered: {sorted(_REGISTRY)})")
    try:
        return _REGISTRY[name](**params)
    except TypeError as exc:
        raise ConfigError(f"policy {name!r}: bad parameters {sorted(params)}: {exc}") from exc


def list_policies() -> dict[str, str]:
    """Registered policy names with one-line descriptions."""
    return dict(sorted(_DESCRIPTIONS.items()))
