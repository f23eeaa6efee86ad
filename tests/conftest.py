"""Test configuration: headless plotting, no display."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")


import pytest  # noqa: E402

from formation_env import kernels  # noqa: E402


@pytest.fixture(params=[1, 2], ids=["1-thread", "2-threads"])
def kernel_threads(request: pytest.FixtureRequest) -> object:
    """Run a test with the serial (1) and with the parallel (2 threads) build of the compiled kernels."""
    kernels.set_num_threads(request.param)
    yield request.param
    kernels.set_num_threads(None)
