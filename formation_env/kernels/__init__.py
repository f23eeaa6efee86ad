"""Compiled (numba) inner loops of the simulation core.

The core modules (:mod:`formation_env.geometry`, :mod:`formation_env.sonar`,
:mod:`formation_env.odometry`, :mod:`formation_env.world`) keep their array-level APIs, input
checks and documentation; the per-world, per-robot, per-ray arithmetic they need runs here as
plain loops compiled by numba. There is one implementation of each computation: these kernels
serve every batch size, B = 1 (the PettingZoo shell) as well as B = 4096 (vectorised training).

Conventions for every kernel module in this package:

* Kernels are decorated with :data:`jit` (``numba.njit`` with an on-disk cache, ``nogil`` and
  NumPy's floating-point error model, so a division by zero gives inf/NaN as in NumPy instead of
  raising). ``fastmath`` stays off: results are reproducible and match the plain-Python
  references in the tests to rounding.
* Inputs are C-contiguous float64 / int64 / bool arrays; kernels write into output arrays that the
  caller allocates, and they never draw random numbers (the caller draws them from the env's
  ``np.random.Generator`` and passes them in, so the random stream does not depend on numba).
* Loops over worlds use ``numba.prange``; the serial build (the default) runs them as plain
  loops. :func:`set_num_threads` selects the parallel build for large batches.
"""

from __future__ import annotations

import os
import types
from collections.abc import Callable
from typing import Any

import numba

from formation_env.errors import ConfigError

__all__ = ["jit", "parallel_jit", "num_threads", "set_num_threads", "prange"]

prange = numba.prange


def jit(func: Callable[..., Any]) -> Callable[..., Any]:
    """Compile ``func`` in the serial build (cached on disk, GIL released)."""
    return numba.njit(cache=True, nogil=True, error_model="numpy")(func)


class _Builds:
    """The serial and the (lazily created) parallel dispatcher of one :func:`parallel_jit` kernel."""

    def __init__(self, func: Callable[..., Any]) -> None:
        self.func = func
        self.serial = numba.njit(cache=True, nogil=True, error_model="numpy")(func)
        self._parallel: Any = None

    def current(self) -> Any:
        """The build that :func:`num_threads` asks for (numba compiles either on its first call)."""
        if _THREADS[0] == 1:
            return self.serial
        if self._parallel is None:
            self._parallel = numba.njit(cache=True, nogil=True, error_model="numpy", parallel=True)(
                _renamed(self.func))
        return self._parallel


_PARALLEL_KERNELS: list[_Builds] = []


def parallel_jit(func: Callable[..., Any]) -> Callable[..., Any]:
    """Compile ``func`` twice: serial (used by default) and parallel (``prange`` over threads).

    The module-level name of the kernel is bound to the build that :func:`num_threads` selects, and
    :func:`set_num_threads` rebinds it, so a call costs no Python wrapper. Call these kernels
    through their module (``rays.sense_kernel(...)``), never through a name imported from it.
    """
    builds = _Builds(func)
    _PARALLEL_KERNELS.append(builds)
    return builds.current()


def _bind_builds() -> None:
    """Rebind the module-level names of the :func:`parallel_jit` kernels to the selected builds."""
    for builds in _PARALLEL_KERNELS:
        builds.func.__globals__[builds.func.__name__] = builds.current()


def _renamed(func: Callable[..., Any]) -> Callable[..., Any]:
    """A copy of ``func`` under another qualified name: numba's disk cache is keyed by the function's
    name and source location, not by the ``parallel`` flag, so the parallel build needs its own key
    (otherwise it would load the cached serial machine code)."""
    clone = types.FunctionType(func.__code__, func.__globals__, func.__name__, func.__defaults__, func.__closure__)
    clone.__qualname__ = func.__qualname__ + "__parallel"
    clone.__doc__ = func.__doc__
    return clone


def _default_threads() -> int:
    env = os.environ.get("FORMATION_ENV_THREADS") or os.environ.get("FORMATION_ENV_GEOMETRY_THREADS")
    if env:
        try:
            value = int(env)
        except ValueError as exc:
            raise ConfigError(f"FORMATION_ENV_THREADS: {env!r} must be an integer >= 1") from exc
        if value < 1:
            raise ConfigError(f"FORMATION_ENV_THREADS: {env!r} must be an integer >= 1")
        return value
    return 1


_THREADS = [_default_threads()]


def num_threads() -> int:
    """Threads the parallel kernels use (1: serial build)."""
    return _THREADS[0]


def set_num_threads(n: int | None) -> None:
    """Threads for the world loop of the parallel kernels.

    ``None`` restores the default: the ``FORMATION_ENV_THREADS`` environment variable, else 1
    (serial: safe when several environments or processes already share the cores). Results do not
    depend on the thread count.
    """
    if n is None:
        n = _default_threads()
    elif isinstance(n, bool) or int(n) != n or n < 1:
        raise ConfigError(f"num_threads: {n!r} must be an integer >= 1 (or None)")
    n = int(n)
    if n > 1:
        numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))
    _THREADS[0] = n
    _bind_builds()
