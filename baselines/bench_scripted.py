"""Scripted-policy speed next to the core alone (issue 14; prints figures, not a test).

One run measures, each case next to the core stepped with zero actions at the same B and steps:

(1) ``run_episode`` at B = 1 with ``cartesian`` and with ``l-psi`` followers (and the
    ``trajectory-leader``) on ``recker2020_lissajous6``, against a ``FormationParallelEnv`` loop with
    zero actions for the same steps. Target: scripted / core-only <= 2. The per-world reference path
    (``run_episode(..., batched=False)``) is printed beside it.
(2) ``FormationVecEnv`` with 16 worlds, one learner (``follower_1``) and the other followers scripted
    by the law, against the same VecEnv with every follower learning (random actions for the
    learners in both). Target: scripted / all-learning >= 0.5 (env-steps/s).
(3) 100 seeds of the Lissajous (full episodes, 4,200 steps) with one law through
    ``formation-env bench``'s runner (``run_bench``, 2 worker processes, seeds batched), against the
    core alone with zero actions over the same worlds and steps in the same 2-process layout.
    Target: <= 30 s on 2 cores.
(4) The navigator (``navigator`` followers behind ``navigator-leader``): ``run_episode`` at B = 1 on
    ``fujimori2018_large_obstacle`` against the core alone with zero actions for the same steps (target
    <= 2), and ``--nav-worlds`` (default 1,000) worlds of ``fujimori2018_large_obstacle_random`` through
    the navigator sweep (batched core runs of 50 worlds, 2 worker processes; target <= 2 minutes), with
    the success rate; the packaged episode is also timed on the navigator's pure-NumPy reference
    (``fastpath.use_reference``) for the before/after ratio. The navigator's per-step sonar, estimate,
    echo and avoidance arithmetic is compiled; its mode machine still steps per world in Python. The
    ``navigator-leader`` runs batched (``BatchedLeaderNavigator``); the episode with the per-world leader
    (``batched=False``) is printed beside it.
(5) ``FormationVecEnv`` with 16 worlds of ``fujimori2018_large_obstacle``, the followers learning and the
    ``navigator-leader`` as scripted partner (the Fujimori PPO setup, ``baselines/configs/fujimori_ppo.yaml``;
    compiled batched leader, ``BatchedLeaderNavigator``), against the same VecEnv with every robot learning
    (random actions for the learners in both). Target: partner / all-learning >= 0.5 (env-steps/s). The
    per-world path (``scripted="per_world"``: one ``LeaderNavigator`` per world in a Python loop) is printed
    beside it.

Method: ``time.perf_counter``; (1) and (2) interleave their repetitions (scripted, core, scripted, ...)
and keep the best of each, so a slow phase of a shared machine hits both alike; ratios are taken
within one run. (3) runs once per side (its length is the figure of interest).

Usage::

    python baselines/bench_scripted.py                # everything (about 2-4 minutes on 2 cores)
    python baselines/bench_scripted.py --quick        # shorter (1), (2); (3) with 20 seeds
    python baselines/bench_scripted.py --skip-seeds   # without (3)
    python baselines/bench_scripted.py --only-navigator --nav-worlds 200   # just (4), 200 worlds
    python baselines/bench_scripted.py --only-vec-leader                  # just (5)
"""

from __future__ import annotations

import argparse
import multiprocessing
import sys
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_step import machine_info, print_machine  # noqa: E402

SCENARIO = "recker2020_lissajous6"
LAWS = ("cartesian", "l-psi")


def best_of(runs: list[Callable[[], None]], reps: int) -> list[float]:
    """Interleaved repetitions of each callable; the best wall time of each [s]."""
    best = [float("inf")] * len(runs)
    for _ in range(reps):
        for k, run in enumerate(runs):
            t0 = time.perf_counter()
            run()
            best[k] = min(best[k], time.perf_counter() - t0)
    return best


def core_episode(steps: int) -> None:
    """The PettingZoo env of the Lissajous with zero actions for ``steps`` steps (one episode)."""
    core_episode_of(SCENARIO, steps)


def case_episode(steps: int, reps: int) -> list[tuple[str, float, float, float]]:
    import formation_env

    rows = []
    for law in LAWS:
        formation_env.run_episode(SCENARIO, law, seed=0, max_cycles=5)  # compile / warm up
        fast, core = best_of([lambda law=law: formation_env.run_episode(SCENARIO, law, seed=0, max_cycles=steps),
                              lambda: core_episode(steps)], reps)
        (slow,) = best_of([lambda law=law: formation_env.run_episode(SCENARIO, law, seed=0, max_cycles=steps,
                                                                     batched=False)], 1)
        rows.append((law, fast, core, slow))
    return rows


def vec_rate(venv: object, steps: int, rng: np.random.Generator) -> Callable[[], None]:
    actions = rng.uniform(-1, 1, size=(16, venv.num_envs, 2)).astype(np.float32)  # type: ignore[attr-defined]

    def run() -> None:
        for t in range(steps):
            venv.step(actions[t % 16])  # type: ignore[attr-defined]

    return run


def case_vec(steps: int, reps: int) -> list[tuple[str, float, float]]:
    from formation_env.wrappers import FormationVecEnv

    rng = np.random.default_rng(0)
    learn_all = FormationVecEnv(SCENARIO, num_worlds=16, learning_agents="followers", seed=0)
    learn_all.reset()
    rows = []
    for law in LAWS:
        partners = FormationVecEnv(SCENARIO, num_worlds=16, learning_agents="follower_1", policies=law, seed=0)
        partners.reset()
        assert not partners.scripted.uses_loop
        vec_rate(partners, 3, rng)()
        scripted_s, all_s = best_of([vec_rate(partners, steps, rng), vec_rate(learn_all, steps, rng)], reps)
        rows.append((law, 16 * steps / scripted_s, 16 * steps / all_s))
    return rows


def case_vec_leader(steps: int, reps: int, **overrides: object) -> tuple[float, float, float, float]:
    """(partner, all-learning, per-world partner, idle leader) env-steps/s of case (5), interleaved."""
    from formation_env.wrappers import FormationVecEnv

    scenario = "fujimori2018_large_obstacle"
    rng = np.random.default_rng(0)
    kw: dict = dict(num_worlds=16, seed=0, **overrides)
    learn_all = FormationVecEnv(scenario, learning_agents="all", **kw)
    partner = FormationVecEnv(scenario, learning_agents="followers", leader_policy="navigator-leader", **kw)
    looped = FormationVecEnv(scenario, learning_agents="followers", leader_policy="navigator-leader",
                             scripted="per_world", **kw)
    idle = FormationVecEnv(scenario, learning_agents="followers", leader_policy="idle", **kw)
    assert not partner.scripted.uses_loop and looped.scripted.uses_loop
    for venv in (learn_all, partner, looped, idle):
        venv.reset()
        vec_rate(venv, 3, rng)()
    best = best_of([vec_rate(partner, steps, rng), vec_rate(learn_all, steps, rng), vec_rate(looped, steps, rng),
                    vec_rate(idle, steps, rng)], reps)
    return tuple(16 * steps / b for b in best)  # type: ignore[return-value]


def _core_worlds(args: tuple[int, int]) -> float:
    """Core alone, zero actions: ``worlds`` worlds for ``steps`` steps in this process [s]."""
    from formation_env.vector import BatchedFormationEnv

    worlds, steps = args
    t0 = time.perf_counter()
    benv = BatchedFormationEnv(SCENARIO, num_worlds=worlds, auto_reset=False)
    benv.reset(seed=0)
    zero = np.zeros((worlds, benv.n_robots, 2))
    for _ in range(steps):
        benv.step(zero)
    return time.perf_counter() - t0


def case_seeds(n_seeds: int, law: str, workers: int = 2) -> tuple[float, float, dict]:
    from formation_env.bench import run_bench
    from formation_env.config import load_scenario

    steps = load_scenario(SCENARIO).max_cycles
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(workers, mp_context=ctx) as pool:  # warm the workers' imports and kernels, then time
        list(pool.map(_core_worlds, [(1, 2)] * workers))
        t0 = time.perf_counter()
        share = [n_seeds // workers + (k < n_seeds % workers) for k in range(workers)]
        list(pool.map(_core_worlds, [(s, steps) for s in share]))
        core_s = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = run_bench(tmp, [SCENARIO], [law], list(range(n_seeds)), workers=workers, progress=False,
                        figures=False)
        bench_s = time.perf_counter() - t0
    mde = np.array([r["mde_mm"] for r in res.records])
    half = 1.96 * mde.std(ddof=1) / np.sqrt(len(mde)) if len(mde) > 1 else 0.0
    return bench_s, core_s, {"cells": len(res.records), "failed": len(res.failed), "steps": steps,
                             "mde_mean_mm": float(mde.mean()), "mde_ci95_mm": float(half)}


def core_episode_of(scenario: str, steps: int) -> None:
    """The PettingZoo env of ``scenario`` with zero actions for ``steps`` steps."""
    from formation_env.pettingzoo_env import FormationParallelEnv

    env = FormationParallelEnv(scenario, max_cycles=steps)
    env.reset(seed=0)
    zero = {a: np.zeros(2, dtype=np.float32) for a in env.possible_agents}
    while env.agents:
        env.step(zero)


def case_navigator_episode(reps: int) -> tuple[float, float, float, float, int]:
    """(navigator episode [s], the same on the pure-NumPy reference [s], core alone for the same steps [s],
    the episode with the per-world leader (``batched=False``) [s], steps) on the packaged Fujimori world,
    interleaved."""
    import formation_env
    from formation_env.policies.navigator import fastpath

    scenario = "fujimori2018_large_obstacle"
    res = formation_env.run_episode(scenario, "navigator", leader_policy="navigator-leader", seed=0)
    steps = len(res.log.actions)

    def episode(reference: bool, batched: bool = True) -> None:
        with fastpath.use_reference(reference):
            formation_env.run_episode(scenario, "navigator", leader_policy="navigator-leader", seed=0,
                                      batched=batched)

    nav, ref, core, looped = best_of([lambda: episode(False), lambda: episode(True),
                                      lambda: core_episode_of(scenario, steps), lambda: episode(False, False)], reps)
    return nav, ref, core, looped, steps


def case_navigator_worlds(worlds: int, workers: int = 2) -> tuple[float, object]:
    """Wall time [s] and the sweep of ``worlds`` random-family worlds (seeds 0..worlds-1)."""
    from formation_env.policies.navigator.evaluation import sweep

    t0 = time.perf_counter()
    result = sweep("fujimori2018_large_obstacle_random", range(worlds), batch=50, workers=workers)
    return time.perf_counter() - t0, result


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter cases; (3) with 20 seeds")
    ap.add_argument("--skip-seeds", action="store_true", help="skip case (3)")
    ap.add_argument("--seeds", type=int, default=None, help="seeds of case (3) (default 100, 20 with --quick)")
    ap.add_argument("--skip-navigator", action="store_true", help="skip case (4)")
    ap.add_argument("--only-navigator", action="store_true", help="run case (4) only")
    ap.add_argument("--nav-worlds", type=int, default=1000, help="random-family worlds of case (4)")
    ap.add_argument("--only-vec-leader", action="store_true", help="run case (5) only")
    args = ap.parse_args(argv)
    if args.nav_worlds < 1:
        raise SystemExit(f"--nav-worlds = {args.nav_worlds}: must be >= 1")
    steps, reps, vec_steps = (300, 2, 100) if args.quick else (1000, 3, 300)
    print_machine(machine_info())
    print("note: the machine is shared with other jobs; ratios compare cases measured in the same run\n")

    if args.only_vec_leader:
        run_vec_leader(reps, vec_steps)
        return 0
    if not args.only_navigator:
        run_laws(args, steps, reps, vec_steps)
    if not args.skip_navigator:
        print(f"\n== (4) navigator, B = 1 episode (best of {reps}, interleaved) and {args.nav_worlds} random-family "
              "worlds ==")
        nav, ref, core, looped, n_steps = case_navigator_episode(reps)
        print(f"run_episode navigator, fujimori2018_large_obstacle seed 0, {n_steps} steps: {nav:.3f} s; core alone "
              f"{core:.3f} s; ratio {nav / core:.2f}; target <= 2")
        print(f"  the same with the per-world navigator-leader (batched=False): {looped:.3f} s; ratio "
              f"{looped / core:.2f}")
        print(f"  the same on the pure-NumPy reference (fastpath.use_reference): {ref:.3f} s; ratio {ref / core:.2f}; "
              f"fast path / reference {nav / ref:.2f}")
        wall, result = case_navigator_worlds(args.nav_worlds)
        print(f"sweep of {args.nav_worlds} worlds (batches of 50, 2 workers): {wall:.1f} s; target <= 120 s")
        print(result.summary())  # type: ignore[attr-defined]
    if not args.only_navigator:
        run_vec_leader(reps, vec_steps)
    return 0


def run_vec_leader(reps: int, vec_steps: int) -> None:
    """Case (5): the navigator-leader as a FormationVecEnv partner."""
    print(f"\n== (5) FormationVecEnv, 16 worlds of fujimori2018_large_obstacle, followers learning, navigator-leader "
          f"partner, {vec_steps} steps (best of {reps}, interleaved) ==")
    for title, overrides in (("as trained (a collision ends the episode: random learners reset often)", {}),
                             ("collision='count' (no resets within the steps: the leader's own per-step cost)",
                              {"collision": "count"})):
        partner, learn, looped, idle = case_vec_leader(vec_steps, reps, **overrides)
        print(f"-- {title}")
        print(f"{'leader':<30} {'env-steps/s':>12} {'/ all-learning':>15} {'target':>7}")
        print(f"{'navigator-leader, batched':<30} {partner:12,.0f} {partner / learn:15.2f} {'>= 0.5':>7}")
        print(f"{'navigator-leader, per-world':<30} {looped:12,.0f} {looped / learn:15.2f}")
        print(f"{'idle (zero action, no cost)':<30} {idle:12,.0f} {idle / learn:15.2f}")
        print(f"{'learning (all robots learn)':<30} {learn:12,.0f} {1.0:15.2f}")
        print(f"batched / per-world: {partner / looped:.1f}x; batched / idle leader: {partner / idle:.2f}")


def run_laws(args: argparse.Namespace, steps: int, reps: int, vec_steps: int) -> None:
    """Cases (1)-(3): the Recker laws."""
    print(f"== (1) run_episode, B = 1, {SCENARIO}, {steps} steps (best of {reps}, interleaved) ==")
    print(f"{'law':<10} {'scripted [s]':>12} {'core-only [s]':>13} {'ratio':>7} {'target':>7} "
          f"{'per-world ref [s]':>17} {'ref ratio':>9}")
    for law, fast, core, slow in case_episode(steps, reps):
        print(f"{law:<10} {fast:12.3f} {core:13.3f} {fast / core:7.2f} {'<= 2':>7} {slow:17.3f} {slow / core:9.2f}")

    print(f"\n== (2) FormationVecEnv, 16 worlds, {vec_steps} steps (best of {reps}, interleaved) ==")
    print(f"{'partners':<10} {'scripted env-st/s':>17} {'all-learning env-st/s':>21} {'ratio':>7} {'target':>7}")
    for law, scripted, learn in case_vec(vec_steps, reps):
        print(f"{law:<10} {scripted:17,.0f} {learn:21,.0f} {scripted / learn:7.2f} {'>= 0.5':>7}")

    if not args.skip_seeds:
        n = args.seeds if args.seeds is not None else (20 if args.quick else 100)
        law = "cartesian"
        print(f"\n== (3) {n} seeds of {SCENARIO} with {law}, full episodes, 2 workers ==")
        bench_s, core_s, info = case_seeds(n, law)
        print(f"bench (run_bench, seeds batched): {bench_s:.1f} s for {info['cells']} cells x {info['steps']} steps "
              f"({info['failed']} failed); target <= 30 s")
        print(f"core alone, zero actions, same worlds and steps, 2 processes: {core_s:.1f} s; "
              f"ratio {bench_s / core_s:.2f}")
        print(f"MDE over the seeds: {info['mde_mean_mm']:.3f} +- {info['mde_ci95_mm']:.3f} mm (mean, 95 % CI)")


if __name__ == "__main__":
    raise SystemExit(main())
