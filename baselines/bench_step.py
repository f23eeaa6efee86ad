"""Step-throughput benchmark: formation_env against PettingZoo MPE2 and VMAS (prints figures; not a test).

One run measures env-steps/s and agent-steps/s for:

* ``formation_env`` PettingZoo Parallel API, B = 1, scenario ``fujimori2018_large_obstacle`` (3 robots);
* ``formation_env`` batched core (:class:`formation_env.vector.BatchedFormationEnv`),
  B in {1, 64, 1024, 4096};
* PettingZoo MPE2 ``simple_spread_v3`` (or, where mpe2 >= 1.2 no longer has it, the newest
  ``simple_spread_vN``) Parallel API, N = 3, continuous actions, B = 1 (if ``mpe2`` is installed);
* VMAS on CPU, a small custom scenario written below (3 ``DiffDrive`` agents, each with a 24-ray ``Lidar``
  that sees 5 circular obstacles and the other agents; lidar readings are part of the observation),
  num_envs in {1, 64, 1024, 4096}, ``torch.set_num_threads(2)`` (if ``vmas`` is installed), plus one
  control row at the largest B with ``torch.set_num_threads(1)``.  The script sets
  ``OMP_WAIT_POLICY=PASSIVE`` (unless the caller set it) before torch is imported: with spinning
  OpenMP threads and any other load on a 2-core machine, 2-thread VMAS ran up to ~25x slower, which
  would flatter ratio (b).

Method: every case draws its random actions before the timed region (a pool that the loop cycles
through), runs warm-up steps that also calibrate a fixed step count per repetition (about
``--rep-seconds`` of work), then times 3 repetitions of that many steps with ``time.perf_counter`` and
keeps the best.  env-steps/s = B * steps / s (one env-step = one step of one world); agent-steps/s =
n_agents * env-steps/s.  Single-env loops reset when the episode ends (``env.agents`` empty) and the
reset is inside the timed region, as in a user loop; ``max_cycles`` is set to 100000 and formation_env
uses ``collision="count"`` so that resets are rare.

Usage::

    python baselines/bench_step.py                 # full run (< 3 min on 2 cores)
    python baselines/bench_step.py --quick         # smaller budgets, skips B = 4096
    python baselines/bench_step.py --json out.json # also save the results
    python baselines/bench_step.py --profile       # + cProfile of formation_env PZ B=1 and batched B=4096
    python baselines/bench_step.py --vmas-threads 1 --no-vmas-1thread   # VMAS rows on one thread

Exit status: 0 when every formation_env case ran (missing optional packages only print
``not installed``), 1 when a formation_env case failed.
"""

from __future__ import annotations

import argparse
import cProfile
import importlib
import importlib.metadata
import importlib.util
import json
import os
import pkgutil
import platform
import pstats
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

SCENARIO = "fujimori2018_large_obstacle"
N_AGENTS = 3
MAX_CYCLES = 100_000
BATCH_SIZES = (1, 64, 1024, 4096)
TARGET_RATIO = 3.0
ACTION_POOL = 64  # distinct pre-generated actions per case (cycled through)


@dataclass
class CaseResult:
    """One row of the table. Rates are per wall-clock second."""

    case: str
    framework: str
    api: str
    batch: int
    n_agents: int
    status: str = "ok"  # "ok", "not installed", "skipped (--quick)" or "error: ..."
    steps_per_rep: int = 0  # loop iterations (calls to step) per timed repetition
    best_rep_s: float = 0.0  # seconds of the fastest repetition
    rep_s: list[float] = field(default_factory=list)
    env_steps_per_s: float = 0.0
    agent_steps_per_s: float = 0.0
    cpu_s: list[float] = field(default_factory=list)  # process CPU seconds of each repetition
    env_steps_per_cpu_s: float = 0.0  # env-steps per process CPU-second (cheapest repetition)
    resets: int = 0  # episode resets (world resets for batched cases) during warm-up + timed reps
    note: str = ""


@dataclass
class Budget:
    """Timing budget of one case [s]."""

    warmup_s: float
    rep_s: float
    reps: int = 3


# --------------------------------------------------------------------------------------------- timing


def calibrate(run: Callable[[int], None], budget: Budget, min_steps: int = 3) -> int:
    """Warm up ``run`` (which performs n loop iterations) and return the step count of one repetition.

    After one untimed step, the warm-up doubles the step count until one call takes at least
    ``budget.warmup_s / 2`` (or the total warm-up exceeds ``budget.warmup_s``); its last rate fixes
    the count so that one repetition takes about ``budget.rep_s``.
    """
    run(1)  # one-time costs (first-call allocations, lazy caches) stay out of the calibration
    n, spent, rate = 1, 0.0, 0.0
    while True:
        t0 = time.perf_counter()
        run(n)
        dt = time.perf_counter() - t0
        spent += dt
        rate = n / max(dt, 1e-9)
        if dt >= budget.warmup_s / 2 or spent >= budget.warmup_s:
            break
        n *= 2
    return max(min_steps, int(rate * budget.rep_s))


def time_interleaved(runs: list[Callable[[int], None]], budget: Budget,
                     reps: int | None = None) -> list[tuple[int, list[float], list[float]]]:
    """Calibrate each of ``runs``, then time ``reps`` (default ``budget.reps``) repetitions of each,
    round-robin (repetition 1 of every case, then repetition 2, ...), so that a slow phase of a shared
    machine hits every case alike.

    Returns per run (steps per repetition, wall seconds of each repetition, process CPU seconds of
    each repetition (all threads, ``time.process_time``)).
    """
    steps = [calibrate(run, budget) for run in runs]
    times: list[list[float]] = [[] for _ in runs]
    cpu: list[list[float]] = [[] for _ in runs]
    for _ in range(budget.reps if reps is None else reps):
        for k, run in enumerate(runs):
            c0, t0 = time.process_time(), time.perf_counter()
            run(steps[k])
            times[k].append(time.perf_counter() - t0)
            cpu[k].append(time.process_time() - c0)
    return [(steps[k], times[k], cpu[k]) for k in range(len(runs))]


def time_loop(run: Callable[[int], None], budget: Budget) -> tuple[int, list[float], list[float]]:
    """:func:`time_interleaved` for one case."""
    return time_interleaved([run], budget)[0]


def fill(result: CaseResult, steps: int, times: list[float], cpu: list[float], worlds: int) -> CaseResult:
    """Rates from the fastest repetition (wall) and the cheapest one (CPU)."""
    best = min(times)
    result.env_steps_per_cpu_s = worlds * steps / max(min(cpu), 1e-9)
    result.cpu_s = [round(t, 4) for t in cpu]
    result.steps_per_rep = steps
    result.rep_s = [round(t, 4) for t in times]
    result.best_rep_s = best
    result.env_steps_per_s = worlds * steps / best
    result.agent_steps_per_s = result.n_agents * result.env_steps_per_s
    return result


def error_text(exc: BaseException) -> str:
    return f"error: {type(exc).__name__}: {exc}".replace("\n", " ")[:200]


# ------------------------------------------------------------------------------------ formation_env


def make_formation_parallel() -> Any:
    import formation_env

    return formation_env.parallel_env(SCENARIO, max_cycles=MAX_CYCLES, collision="count")


def parallel_env_runner(env: Any, res: CaseResult, read_packets: bool = False) -> Callable[[int], None]:
    """The timed loop of a PettingZoo Parallel env (``env.step({agent: action})``, reset when done).

    Random actions are drawn once from the agents' Box space (pool of ACTION_POOL) outside the timed
    region; the same loop times formation_env and MPE2 so both are measured identically. With
    ``read_packets`` the loop also reads every agent's sensor packet (``env.packets()``) after each step
    (formation_env fills its packets in on first access; scripted policies read them all). Resets
    are counted in ``res.resets``.
    """
    env.reset(seed=0)
    agents = list(env.possible_agents)
    res.n_agents = len(agents)
    space = env.action_space(agents[0])
    low = np.asarray(space.low, dtype=np.float32)
    high = np.asarray(space.high, dtype=np.float32)
    rng = np.random.default_rng(0)
    raw = rng.uniform(low, high, size=(ACTION_POOL, len(agents), *space.shape)).astype(np.float32)
    pool = [{a: raw[k, i].copy() for i, a in enumerate(agents)} for k in range(ACTION_POOL)]
    counter = {"i": 0}

    def run(n: int) -> None:
        i, resets = counter["i"], 0
        for _ in range(n):
            if not env.agents:
                env.reset()
                resets += 1
            env.step(pool[i % ACTION_POOL])
            if read_packets:
                for packet in env.packets().values():
                    packet.sonar_ranges  # noqa: B018 - the first access fills the packet in
            i += 1
        counter["i"] = i
        res.resets += resets

    return run


def formation_parallel_case(read_packets: bool = False) -> tuple[CaseResult, Callable[[], Any]]:
    """formation_env PettingZoo Parallel API, B = 1: ``env.step({agent: action})`` in a user loop
    (``read_packets``: also read every sensor packet, as a scripted-policy loop does)."""
    if read_packets:
        res = CaseResult("formation_env PZ + packets read", "formation_env", "pettingzoo-parallel+packets", 1,
                         N_AGENTS)
    else:
        res = CaseResult("formation_env PZ parallel", "formation_env", "pettingzoo-parallel", 1, N_AGENTS)
    return res, make_formation_parallel


def bench_parallel_group(cases: list[tuple[CaseResult, Callable[[], Any] | None]], read_packets: list[bool],
                         budget: Budget) -> list[CaseResult]:
    """Time the B = 1 PettingZoo cases together: their repetitions interleave (:func:`time_interleaved`,
    2 more repetitions than ``budget.reps``), so ratio (a) compares runs made under the same load.
    A case whose maker is None (not installed) or fails keeps its status and is left out."""
    runs, live, envs = [], [], []
    for (res, make), packets in zip(cases, read_packets):
        if make is None:
            continue
        try:
            env = make()
            runs.append(parallel_env_runner(env, res, packets))
            live.append(res)
            envs.append(env)
        except Exception as exc:  # noqa: BLE001 - report the failure in the table, keep going
            res.status = error_text(exc)
            traceback.print_exc(file=sys.stderr)
    if runs:
        try:
            for res, (steps, times, cpu) in zip(live, time_interleaved(runs, budget, budget.reps + 2)):
                fill(res, steps, times, cpu, 1)
        except Exception as exc:  # noqa: BLE001
            for res in live:
                res.status = error_text(exc)
            traceback.print_exc(file=sys.stderr)
    for env in envs:
        env.close()
    return [res for res, _ in cases]


def bench_formation_batched(batch: int, budget: Budget) -> CaseResult:
    """formation_env batched core: ``venv.step(actions)`` with actions (B, 3, 2)."""
    res = CaseResult(f"formation_env batched B={batch}", "formation_env", "batched-core", batch, N_AGENTS)
    try:
        from formation_env.vector import BatchedFormationEnv

        venv = BatchedFormationEnv(SCENARIO, num_worlds=batch, max_cycles=MAX_CYCLES, collision="count")
        venv.reset(seed=0)
        n = int(venv.n_robots)
        res.n_agents = n
        rng = np.random.default_rng(0)
        pool = rng.uniform(-1.0, 1.0, size=(ACTION_POOL, batch, n, 2)).astype(np.float32)
        counter = {"i": 0, "done": 0}

        def run(k: int) -> None:
            i, done = counter["i"], 0
            for _ in range(k):
                _, _, term, trunc, _ = venv.step(pool[i % ACTION_POOL])
                done += int(np.count_nonzero(term | trunc))
                i += 1
            counter["i"] = i
            counter["done"] += done

        steps, times, cpu = time_loop(run, budget)
        fill(res, steps, times, cpu, batch)
        res.resets = counter["done"]
        res.note = "auto-reset inside step"
    except Exception as exc:  # noqa: BLE001
        res.status = error_text(exc)
        traceback.print_exc(file=sys.stderr)
    return res




# --------------------------------------------------------------------------------------------- MPE2


def simple_spread_module() -> Any:
    """``mpe2.simple_spread_v3`` (the comparison the targets name) if installed, else the newest
    ``simple_spread_vN``: mpe2 1.2 ships only v4, the same physics with optional partial
    observability (off by default) and success-on-the-last-cycle reported as termination."""
    import mpe2

    versions = sorted(
        int(m.name.rsplit("_v", 1)[1])
        for m in pkgutil.iter_modules(mpe2.__path__)
        if m.name.startswith("simple_spread_v") and m.name.rsplit("_v", 1)[1].isdigit()
    )
    if not versions:
        raise ImportError(f"mpe2 {getattr(mpe2, '__version__', '?')} has no simple_spread_vN module")
    return importlib.import_module(f"mpe2.simple_spread_v{3 if 3 in versions else versions[-1]}")


def mpe2_case() -> tuple[CaseResult, Callable[[], Any] | None]:
    """PettingZoo MPE2 simple_spread (:func:`simple_spread_module`, N = 3, continuous actions), Parallel API, B = 1."""
    res = CaseResult("MPE2 simple_spread PZ parallel", "mpe2", "pettingzoo-parallel", 1, N_AGENTS)
    if importlib.util.find_spec("mpe2") is None:
        res.status = "not installed"
        return res, None

    def make() -> Any:
        module = simple_spread_module()
        res.case = f"MPE2 {module.__name__.rsplit('.', 1)[1]} PZ parallel"
        env = module.parallel_env(N=N_AGENTS, max_cycles=MAX_CYCLES, continuous_actions=True)
        space = env.action_space(env.possible_agents[0])
        res.note = f"actions U{(float(space.low[0]), float(space.high[0]))}^{space.shape[0]} (its Box space)"
        return env

    return res, make


# --------------------------------------------------------------------------------------------- VMAS


def make_vmas_scenario() -> Any:
    """A VMAS scenario comparable to fujimori2018_large_obstacle (built lazily: vmas is optional).

    3 differential-drive agents (radius 0.25 m, v in [-0.2, 0.2] m/s, omega in [-1.75, 1.75] rad/s),
    5 static circular obstacles (radius 0.3-0.5 m) in a 9 m x 5 m bounded arena, dt = 0.1 s, one
    physics substep (VMAS's cheapest setting).  Each agent carries a 24-ray 360-degree ``Lidar`` of
    range 5 m that sees the obstacles and the other agents; the observation is
    [pos (2), vel (2), rot (1), lidar (24)], so the lidar is cast every step.
    """
    import torch
    from vmas.simulator.core import Agent, Landmark, Sphere, World
    from vmas.simulator.dynamics.diff_drive import DiffDrive
    from vmas.simulator.scenario import BaseScenario
    from vmas.simulator.sensors import Lidar
    from vmas.simulator.utils import ScenarioUtils

    obstacle_xy = ((-0.5, 1.2), (1.0, -0.9), (2.2, 1.0), (3.0, -0.75), (-1.8, -1.5))
    obstacle_r = (0.3, 0.4, 0.35, 0.5, 0.3)

    class LidarDiffDriveScenario(BaseScenario):
        def make_world(self, batch_dim: int, device: torch.device, **kwargs: Any) -> World:
            ScenarioUtils.check_kwargs_consumed(kwargs)
            world = World(batch_dim, device, dt=0.1, substeps=1, x_semidim=4.5, y_semidim=2.5)
            for i in range(N_AGENTS):
                agent = Agent(
                    name=f"robot_{i}",
                    collide=True,
                    shape=Sphere(radius=0.25),
                    u_range=[1.0, 1.0],
                    u_multiplier=[0.2, 1.75],
                    dynamics=DiffDrive(world, integration="euler"),
                    sensors=[Lidar(world, n_rays=24, max_range=5.0, entity_filter=lambda e: True)],
                )
                world.add_agent(agent)
            for j, r in enumerate(obstacle_r):
                world.add_landmark(Landmark(name=f"obstacle_{j}", collide=True, movable=False,
                                            shape=Sphere(radius=r)))
            return world

        def reset_world_at(self, env_index: int | None = None) -> None:
            dev = self.world.device
            for lm, xy in zip(self.world.landmarks, obstacle_xy):
                pos = torch.tensor(xy, dtype=torch.float32, device=dev)
                if env_index is None:
                    pos = pos.expand(self.world.batch_dim, 2)
                lm.set_pos(pos, batch_index=env_index)
            ScenarioUtils.spawn_entities_randomly(
                self.world.agents, self.world, env_index, min_dist_between_entities=0.6,
                x_bounds=(-4.2, -2.6), y_bounds=(-2.2, 2.2),
            )

        def observation(self, agent: Agent) -> torch.Tensor:
            lidar = agent.sensors[0].measure()
            return torch.cat([agent.state.pos, agent.state.vel, agent.state.rot, lidar], dim=-1)

        def reward(self, agent: Agent) -> torch.Tensor:
            return torch.zeros(self.world.batch_dim, device=self.world.device)

    return LidarDiffDriveScenario()


def bench_vmas(batch: int, budget: Budget, threads: int = 2) -> CaseResult:
    """VMAS on CPU: ``env.step([u_0, u_1, u_2])`` with u_i (num_envs, 2), no resets (infinite horizon)."""
    res = CaseResult(f"VMAS diff-drive+lidar B={batch}", "vmas", "vmas-vectorised", batch, N_AGENTS)
    if threads != 2:
        res.case += f" ({threads} thr)"
        res.api = f"vmas-vectorised-{threads}thr"
    if importlib.util.find_spec("vmas") is None:
        res.status = "not installed"
        return res
    try:
        import torch
        import vmas

        torch.set_num_threads(threads)
        env = vmas.make_env(scenario=make_vmas_scenario(), num_envs=batch, device="cpu",
                            continuous_actions=True, seed=0, max_steps=None)
        obs = env.reset()
        assert obs[0].shape[-1] == 5 + 24, f"unexpected VMAS obs size {obs[0].shape}"
        gen = torch.Generator().manual_seed(0)
        raw = torch.rand((ACTION_POOL, N_AGENTS, batch, 2), generator=gen) * 2.0 - 1.0
        pool = [list(raw[k].unbind(0)) for k in range(ACTION_POOL)]
        counter = {"i": 0}

        def run(n: int) -> None:
            i = counter["i"]
            for _ in range(n):
                env.step(pool[i % ACTION_POOL])
                i += 1
            counter["i"] = i

        with torch.no_grad():
            steps, times, cpu = time_loop(run, budget)
        fill(res, steps, times, cpu, batch)
        res.note = f"torch {torch.__version__}, {torch.get_num_threads()} threads"
    except Exception as exc:  # noqa: BLE001
        res.status = error_text(exc)
        traceback.print_exc(file=sys.stderr)
    return res


# ------------------------------------------------------------------------------------------- report


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def _load_average() -> list[float] | None:
    """1/5/15-minute load averages (None where the OS has none)."""
    return [round(x, 2) for x in os.getloadavg()] if hasattr(os, "getloadavg") else None


def machine_info() -> dict[str, Any]:
    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count() or 0
    blas = "unknown"
    try:
        blas_cfg = np.__config__.CONFIG["Build Dependencies"]["blas"]  # numpy >= 1.26
        blas = f"{blas_cfg.get('name')} {blas_cfg.get('version', '')}".strip()
    except Exception:  # noqa: BLE001
        pass
    thread_vars = {k: v for k, v in sorted(os.environ.items())
                   if k.startswith("OPENBLAS") or k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS",
                                                       "FORMATION_ENV_THREADS", "FORMATION_ENV_GEOMETRY_THREADS",
                                                       "OMP_WAIT_POLICY")}
    try:
        from formation_env import kernels

        fe_threads: Any = kernels.num_threads()
    except Exception as exc:  # noqa: BLE001
        fe_threads = f"unavailable ({type(exc).__name__})"
    return {
        "cpu": cpu,
        "cpu_count": os.cpu_count(),
        "usable_cores": usable,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": _version("numba"),
        "numpy_blas": blas,
        "thread_env_vars": thread_vars,
        "openblas_env_set": any(k.startswith("OPENBLAS") for k in thread_vars),
        "formation_env_kernel_threads": fe_threads,
        "load_average_1_5_15min": _load_average(),
        "pettingzoo": _version("pettingzoo"),
        "mpe2": _version("mpe2"),
        "vmas": _version("vmas"),
        "torch": _version("torch"),
    }


def _fmt_rate(x: float) -> str:
    return f"{x:,.0f}"


def print_machine(info: dict[str, Any]) -> None:
    print("== machine ==")
    print(f"cpu: {info['cpu']} | os.cpu_count()={info['cpu_count']} usable cores={info['usable_cores']}")
    print(f"platform: {info['platform']} | python {info['python']}")
    print(f"numpy {info['numpy']} (BLAS: {info['numpy_blas']}) | numba {info['numba']} | "
          f"pettingzoo {info['pettingzoo']} | "
          f"mpe2 {info['mpe2']} | vmas {info['vmas']} | torch {info['torch']}")
    load = info["load_average_1_5_15min"]
    if load is not None:
        warn = "  (WARNING: other processes are using the CPUs; figures will be low/noisy)" \
            if load[0] > 0.5 else ""
        print(f"load average before the run (1/5/15 min): {load[0]} / {load[1]} / {load[2]}{warn}")
    env_txt = ", ".join(f"{k}={v}" for k, v in info["thread_env_vars"].items()) or "none set"
    print(f"OPENBLAS env vars set: {'yes' if info['openblas_env_set'] else 'no'} "
          f"(thread env vars: {env_txt}) | formation_env kernel threads: "
          f"{info['formation_env_kernel_threads']} | "
          f"VMAS: torch.set_num_threads({info.get('vmas_torch_threads')})")


def print_table(results: list[CaseResult]) -> None:
    head = f"{'case':<36} {'B':>5} {'N':>2} {'env-steps/s':>12} {'agent-steps/s':>13} " \
           f"{'env-st/CPU-s':>12} {'steps/rep':>9} {'best rep s':>10} {'resets':>6}  note"
    print(head)
    print("-" * len(head))
    for r in results:
        if r.status != "ok":
            print(f"{r.case:<36} {r.batch:>5} {r.n_agents:>2} {r.status}")
            continue
        print(f"{r.case:<36} {r.batch:>5} {r.n_agents:>2} {_fmt_rate(r.env_steps_per_s):>12} "
              f"{_fmt_rate(r.agent_steps_per_s):>13} {_fmt_rate(r.env_steps_per_cpu_s):>12} "
              f"{r.steps_per_rep:>9} {r.best_rep_s:>10.3f} "
              f"{r.resets:>6}  {r.note}")


def _find(results: list[CaseResult], framework: str, api: str, batch: int) -> CaseResult | None:
    for r in results:
        if r.framework == framework and r.api == api and r.batch == batch and r.status == "ok":
            return r
    return None


def compute_ratios(results: list[CaseResult], batches: tuple[int, ...]) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    fe_pz = _find(results, "formation_env", "pettingzoo-parallel", 1)
    mpe = _find(results, "mpe2", "pettingzoo-parallel", 1)
    ratio_a: dict[str, Any] = {"name": "(a) formation_env PZ B=1 env-steps/s / MPE2 simple_spread "
                                       "env-steps/s", "target": TARGET_RATIO, "ratio": None, "verdict": "n/a"}
    if fe_pz and mpe:
        ratio_a["ratio"] = fe_pz.env_steps_per_s / mpe.env_steps_per_s
        ratio_a["verdict"] = "PASS" if ratio_a["ratio"] >= TARGET_RATIO else "MISS"
    out.append(ratio_a)
    fe_read = _find(results, "formation_env", "pettingzoo-parallel+packets", 1)
    if fe_read and mpe:
        ratio = fe_read.env_steps_per_s / mpe.env_steps_per_s
        out.append({"name": "(a, packets read) the same with every sensor packet read after each step",
                    "target": TARGET_RATIO, "ratio": ratio, "verdict": "PASS" if ratio >= TARGET_RATIO else "MISS"})

    b = max(batches)
    fe_b = _find(results, "formation_env", "batched-core", b)
    vm_b = _find(results, "vmas", "vmas-vectorised", b)
    label = f"(b) formation_env batched agent-steps/s / VMAS agent-steps/s at B={b}"
    if b != 4096:
        label += " (quick mode; the target is defined at B=4096)"
    ratio_b: dict[str, Any] = {"name": label, "target": TARGET_RATIO, "ratio": None, "verdict": "n/a",
                               "batch": b}
    if fe_b and vm_b:
        ratio_b["ratio"] = fe_b.agent_steps_per_s / vm_b.agent_steps_per_s
        ratio_b["verdict"] = "PASS" if ratio_b["ratio"] >= TARGET_RATIO else "MISS"
    out.append(ratio_b)

    vm_any = [r for r in results if r.framework == "vmas" and r.batch == b and r.status == "ok"]
    if fe_b and len(vm_any) > 1:
        best = max(vm_any, key=lambda r: r.agent_steps_per_s)
        ratio_c: dict[str, Any] = {
            "name": f"(b, conservative) same, against the fastest VMAS thread setting at B={b} ({best.case})",
            "target": TARGET_RATIO, "ratio": fe_b.agent_steps_per_s / best.agent_steps_per_s, "batch": b}
        ratio_c["verdict"] = "PASS" if ratio_c["ratio"] >= TARGET_RATIO else "MISS"
        out.append(ratio_c)
    if fe_b and vm_any:
        best_cpu = max(vm_any, key=lambda r: r.env_steps_per_cpu_s)
        ratio_d: dict[str, Any] = {
            "name": f"(b, per CPU-second) formation_env / VMAS env-steps per process CPU-s at B={b} "
                    f"(best VMAS row: {best_cpu.case})",
            "target": TARGET_RATIO, "batch": b,
            "ratio": fe_b.env_steps_per_cpu_s / best_cpu.env_steps_per_cpu_s}
        ratio_d["verdict"] = "PASS" if ratio_d["ratio"] >= TARGET_RATIO else "MISS"
        out.append(ratio_d)
    return out


def print_ratios(ratios: list[dict[str, Any]]) -> None:
    print("== target ratios ==")
    for r in ratios:
        val = "n/a (a case is missing or failed)" if r["ratio"] is None else f"{r['ratio']:.2f}x"
        print(f"{r['name']}: {val}  target >= {r['target']:.0f}x  -> {r['verdict']}")


# ------------------------------------------------------------------------------------------ profile


def profile_formation(top: int = 20) -> None:
    """cProfile (sorted by tottime) of formation_env PZ B=1 and batched B=4096 steps."""
    rng = np.random.default_rng(0)

    env = make_formation_parallel()
    env.reset(seed=0)
    agents = list(env.possible_agents)
    acts = rng.uniform(-1, 1, size=(ACTION_POOL, len(agents), 2)).astype(np.float32)
    pool = [{a: acts[k, i].copy() for i, a in enumerate(agents)} for k in range(ACTION_POOL)]

    def pz_loop(n: int) -> None:
        for i in range(n):
            if not env.agents:
                env.reset()
            env.step(pool[i % ACTION_POOL])

    pz_loop(50)
    _profile("formation_env PZ parallel B=1, 2000 steps", lambda: pz_loop(2000), top, 2000)

    from formation_env.vector import BatchedFormationEnv

    venv = BatchedFormationEnv(SCENARIO, num_worlds=4096, max_cycles=MAX_CYCLES, collision="count")
    venv.reset(seed=0)
    bacts = rng.uniform(-1, 1, size=(8, 4096, venv.n_robots, 2)).astype(np.float32)

    def b_loop(n: int) -> None:
        for i in range(n):
            venv.step(bacts[i % 8])

    b_loop(3)
    _profile("formation_env batched B=4096, 30 steps", lambda: b_loop(30), top, 30)


def _profile(title: str, fn: Callable[[], None], top: int, steps: int) -> None:
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    fn()
    prof.disable()
    wall = time.perf_counter() - t0
    stats = pstats.Stats(prof)
    total = stats.total_tt  # type: ignore[attr-defined]
    rows = []
    for (fname, line, func), (_cc, nc, tt, ct, _callers) in stats.stats.items():  # type: ignore[attr-defined]
        rows.append((tt, ct, nc, func, fname, line))
    rows.sort(reverse=True)
    calls = stats.total_calls  # type: ignore[attr-defined]
    print(f"== profile: {title} (wall {wall:.2f} s under cProfile, sum tottime {total:.2f} s, "
          f"{calls / steps:,.0f} Python-level calls per step) ==")
    print(f"{'tottime %':>9} {'cumtime s':>9} {'calls':>8}  function (file:line)")
    for tt, ct, nc, func, fname, line in rows[:top]:
        short = fname
        if str(ROOT) in fname:
            short = os.path.relpath(fname, ROOT)
        elif "site-packages" in fname:
            short = fname.split("site-packages/", 1)[1]
        print(f"{100.0 * tt / total:>8.1f}% {ct:>9.3f} {nc:>8}  {func} ({short}:{line})")
    own = sorted((r for r in rows if "formation_env" in r[4]), key=lambda r: r[1], reverse=True)
    print(f"-- formation_env functions by cumulative time (% of {total:.2f} s) --")
    for _tt, ct, nc, func, fname, line in own[:12]:
        print(f"{100.0 * ct / total:>8.1f}% {nc:>8}  {func} ({os.path.relpath(fname, ROOT)}:{line})")
    print()


# --------------------------------------------------------------------------------------------- main


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="smaller budgets, skip B = 4096")
    parser.add_argument("--json", type=Path, default=None, metavar="PATH", help="save results as JSON")
    parser.add_argument("--rep-seconds", type=float, default=None,
                        help="target seconds per timed repetition (default 0.8, --quick 0.25)")
    parser.add_argument("--vmas-threads", type=int, default=2,
                        help="torch.set_num_threads for VMAS (default 2)")
    parser.add_argument("--no-vmas-1thread", action="store_true",
                        help="skip the VMAS single-thread control row at the largest B")
    parser.add_argument("--profile", action="store_true",
                        help="also cProfile the formation_env PZ B=1 and batched B=4096 steps")
    args = parser.parse_args(argv)
    if "torch" not in sys.modules:
        # torch's OpenMP threads spin-wait by default; with any other load on a 2-core VM that makes
        # 2-thread VMAS up to ~25x slower (measured). PASSIVE is the fair setting here; an explicit
        # OMP_WAIT_POLICY from the caller is kept. Must be set before torch is first imported.
        os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

    rep_s = args.rep_seconds if args.rep_seconds is not None else (0.25 if args.quick else 0.8)
    budget = Budget(warmup_s=0.25 if args.quick else 0.6, rep_s=rep_s)
    batches = tuple(b for b in BATCH_SIZES if not (args.quick and b >= 4096))

    info = machine_info()
    info["vmas_torch_threads"] = args.vmas_threads
    print_machine(info)
    print(f"method: warm-up ~{budget.warmup_s:.2f} s (calibrates steps/rep), then best of {budget.reps} "
          f"reps of ~{budget.rep_s:.2f} s each; time.perf_counter; actions pre-generated "
          f"(pool of {ACTION_POOL}); max_cycles={MAX_CYCLES}")
    print()

    t_start = time.perf_counter()
    results: list[CaseResult] = []
    # Order: the torch-based VMAS cases run last so torch's thread pool cannot disturb the numpy cases.
    results += bench_parallel_group([formation_parallel_case(), formation_parallel_case(read_packets=True),
                                     mpe2_case()], [False, True, False], budget)
    for b in BATCH_SIZES:
        if b in batches:
            results.append(bench_formation_batched(b, budget))
        else:
            results.append(CaseResult(f"formation_env batched B={b}", "formation_env", "batched-core", b,
                                      N_AGENTS, status="skipped (--quick)"))
    for b in BATCH_SIZES:
        if b in batches:
            results.append(bench_vmas(b, budget, threads=args.vmas_threads))
        else:
            results.append(CaseResult(f"VMAS diff-drive+lidar B={b}", "vmas", "vmas-vectorised", b, N_AGENTS,
                                      status="skipped (--quick)"))
    if args.vmas_threads != 1 and not args.no_vmas_1thread:
        # Control row: with other load on the machine, torch's 2-thread OpenMP loops can slow down
        # several-fold; the single-thread figure keeps ratio (b) honest (see the 'conservative' ratio).
        results.append(bench_vmas(max(batches), budget, threads=1))
    elapsed = time.perf_counter() - t_start

    print("== step throughput (best of reps) ==")
    print_table(results)
    print()
    ratios = compute_ratios(results, batches)
    print_ratios(ratios)
    load_end = _load_average()
    print(f"\nbenchmark wall time: {elapsed:.1f} s; load average after (1/5/15 min): {load_end}")

    if args.profile:
        print()
        try:
            profile_formation()
        except Exception:  # noqa: BLE001
            traceback.print_exc()

    if args.json is not None:
        info["load_average_after"] = load_end
        args.json.parent.mkdir(parents=True, exist_ok=True)
        payload = {"machine": info, "quick": args.quick, "budget": asdict(budget),
                   "results": [asdict(r) for r in results], "ratios": ratios, "wall_s": elapsed}
        args.json.write_text(json.dumps(payload, indent=2) + "\n", encoding="utf-8")
        print(f"saved {args.json}")

    failed = [r for r in results if r.framework == "formation_env" and r.status.startswith("error")]
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
