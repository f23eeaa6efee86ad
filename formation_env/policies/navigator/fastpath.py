"""Switch between the navigator's compiled fast path and its readable pure-NumPy reference (issue 14).

The navigator modules ``sonar``, ``estimate``, ``echoes``, ``avoidance`` and ``smi`` run their per-step
arithmetic through :mod:`formation_env.kernels.navigator_sonar` (Numba, ``fastmath`` off) or scalar
``math`` code; :mod:`formation_env.policies.navigator.reference` keeps the original NumPy
implementations. With :func:`use_reference` on, every public function of those modules calls its
reference instead, so one process can run both and compare them (``tests/test_navigator_fastpath.py``).
The switch is read on every call: set it before an episode and leave it for the whole episode.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator
from contextlib import contextmanager

from formation_env.errors import ConfigError

ENV_VAR = "FORMATION_ENV_NAVIGATOR_REFERENCE"
"""Environment variable read at import: ``1`` starts a process (and the sweep's spawned workers) on the
reference, ``0`` or unset on the fast path."""


def reference_from_env(value: str | None) -> bool:
    """The switch's start value from the environment variable's text (``None``, ``""``, ``"0"`` or ``"1"``).

    Raises:
        ConfigError: any other text.
    """
    if value in (None, "", "0"):
        return False
    if value == "1":
        return True
    raise ConfigError(f"{ENV_VAR} = {value!r}: must be '0' (fast path, default) or '1' (pure-NumPy reference)")


REFERENCE = reference_from_env(os.environ.get(ENV_VAR))
"""True: the navigator modules call :mod:`~formation_env.policies.navigator.reference` (slow, readable)."""


@contextmanager
def use_reference(on: bool = True) -> Iterator[None]:
    """Run the navigator on its pure-NumPy reference (``on``) or on the fast path inside the block (this
    process only: spawned workers read :data:`ENV_VAR`)."""
    global REFERENCE
    before = REFERENCE
    REFERENCE = bool(on)
    try:
        yield
    finally:
        REFERENCE = before


_TWO_PI = 2.0 * math.pi


def wrap(angle: float) -> float:
    """A scalar angle [rad] wrapped to [-pi, pi) with the same float operations (and result) as
    ``formation_env.kinematics.wrap_angle``, without NumPy's per-call overhead."""
    return (angle + math.pi) % _TWO_PI - math.pi
