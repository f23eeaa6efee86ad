"""TorchRL throughput: the native batched env next to the PettingZooWrapper route.

Every case runs ``env.rollout(T, break_when_any_done=False)`` with TorchRL's random policy (the
action spec's ``rand``), so TorchRL's own per-step work (tensordict building, spec checks, partial
resets) is in every figure; episodes are ``--max-cycles`` steps long, so resets are included.

* ``PettingZooWrapper, B=1`` — ``PettingZooWrapper(formation_env.parallel_env(...))``;
* ``SerialEnv(B) x PettingZooWrapper`` — TorchRL's standard way to batch a non-vectorised env;
* ``TorchRLFormationEnv, B`` — :class:`formation_env.wrappers.torchrl.TorchRLFormationEnv`, B worlds
  in one array call of the batched core.

Figures: world-steps/s (one step of one world = N robot-steps) and robot-steps/s, the median of
``--repeats`` timed rollouts after one warm-up rollout. Usage::

    python baselines/bench_torchrl.py                      # recker2020_lissajous6 (6 robots)
    python baselines/bench_torchrl.py --scenario fujimori2018_large_obstacle --sizes 1,16,256
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
from collections.abc import Callable
from typing import Any

import torch


def _time_rollout(env: Any, steps: int, repeats: int) -> float:
    """Median seconds of ``repeats`` rollouts of ``steps`` steps (after one warm-up rollout)."""
    env.set_seed(0)
    env.rollout(min(steps, 20), break_when_any_done=False)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        env.rollout(steps, break_when_any_done=False)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def cases(scenario: str, max_cycles: int, sizes: list[int], serial_sizes: list[int]) -> list[tuple[str, int, Callable]]:
    """(name, B, constructor) of every case."""
    from torchrl.envs import SerialEnv
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    import formation_env
    from formation_env.torchrl import TorchRLFormationEnv

    def pz() -> Any:
        return PettingZooWrapper(formation_env.parallel_env(scenario, max_cycles=max_cycles), use_mask=True)

    out: list[tuple[str, int, Callable]] = [("PettingZooWrapper", 1, pz)]
    out += [(f"SerialEnv({b}) x PettingZooWrapper", b, lambda b=b: SerialEnv(b, pz)) for b in serial_sizes]
    out += [("TorchRLFormationEnv", b, lambda b=b: TorchRLFormationEnv(scenario, num_worlds=b, max_cycles=max_cycles))
            for b in sizes]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="recker2020_lissajous6")
    ap.add_argument("--max-cycles", type=int, default=100, help="episode length (steps)")
    ap.add_argument("--sizes", default="1,16,64,256", help="B of the native env")
    ap.add_argument("--serial-sizes", default="4", help="B of SerialEnv over PettingZooWrapper")
    ap.add_argument("--steps", type=int, default=200, help="rollout length T of each timed rollout")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(1)
    import torchrl

    import formation_env

    n = formation_env.parallel_env(args.scenario).params.n_robots
    print(f"scenario {args.scenario} ({n} robots), episodes of {args.max_cycles} steps, rollouts of {args.steps} "
          f"steps, median of {args.repeats}; torch {torch.__version__}, torchrl {torchrl.__version__}, "
          f"{platform.processor() or platform.machine()}, 1 torch thread")
    print(f"{'case':38s} {'B':>5s} {'world-steps/s':>14s} {'robot-steps/s':>14s} {'x PZWrapper':>12s}")
    base = None
    for name, b, make in cases(args.scenario, args.max_cycles, [int(s) for s in args.sizes.split(",")],
                               [int(s) for s in args.serial_sizes.split(",") if s]):
        env = make()
        sec = _time_rollout(env, args.steps, args.repeats)
        env.close()
        rate = b * args.steps / sec
        base = base or rate
        print(f"{name:38s} {b:5d} {rate:14,.0f} {rate * n:14,.0f} {rate / base:11.1f}x", flush=True)


if __name__ == "__main__":
    main()
