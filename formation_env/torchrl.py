"""``formation_env.torchrl``: the native TorchRL env (:mod:`formation_env.wrappers.torchrl`) under a short name."""

from formation_env.wrappers.torchrl import INFO_FIELDS, TorchRLFormationEnv

__all__ = ["INFO_FIELDS", "TorchRLFormationEnv"]
