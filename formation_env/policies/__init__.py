"""Scripted policies that act from sensor packets, and their registry.

``make(name, **params)`` builds one; ``list_policies()`` lists the names.
"""

from formation_env.policies.base import BasePolicy, Policy, normalise_command
from formation_env.policies.registry import list_policies, make, register

__all__ = ["BasePolicy", "Policy", "list_policies", "make", "normalise_command", "register"]


def _import_builtin_policies() -> None:
    """Import every module and sub-package of this package; each registers its policies."""
    import importlib
    import pkgutil

    for info in pkgutil.iter_modules(__path__):
        if info.name not in {"base", "registry"} and not info.name.startswith("_"):
            importlib.import_module(f"{__name__}.{info.name}")


_import_builtin_policies()
