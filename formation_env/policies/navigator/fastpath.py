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
from collections.abc import Iterator
from contextlib import contextmanager

REFERENCE = False
"""True: the navigator modules call :mod:`~formation_env.policies.navigator.reference` (slow, readable)."""


@contextmanager
def use_reference(on: bool = True) -> Iterator[None]:
    """Run the navigator on its pure-NumPy reference (``on``) or on the fast path inside the block."""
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
