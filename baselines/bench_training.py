"""Training throughput of PPO on the RL views of formation_env, same settings, same run.

Views (all on one scenario, the same PPO hyper-parameters, the same number of environment steps,
one torch thread, in this process):

* ``native``          :class:`~formation_env.wrappers.FormationVecEnv`, followers learn (shared
                      policy), the leader runs the vectorised ``trajectory-leader`` rule;
* ``native-all``      the same with every agent learning (what the SuperSuit route does);
* ``supersuit``       SuperSuit ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1`` over the
                      PettingZoo env (every agent learns);
* ``follower-dummy``  SB3 ``DummyVecEnv`` of the single-follower Gymnasium env (one learner per env,
                      the others scripted in Python);
* ``native-loop``     FormationVecEnv with one learning follower and the other followers scripted
                      by the per-world Python loop (``cartesian``), to show that path's cost.

An *environment step* is one agent transition (SB3's ``timesteps``). Reported per view: rows
(``num_envs``), PPO steps/s inside ``model.learn`` and, for reference, the collection-only rate of
the same VecEnv with fixed actions.

Usage: ``nice -n 10 python baselines/bench_training.py [--steps 40000] [--worlds 16] [--out DIR]``.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

SCENARIO = "recker2020_lissajous6"
OBS = {"include_pose": False, "include_goal": False, "include_leader_broadcast": True, "position_scale": 4.0}
VIEWS = ("native", "native-all", "supersuit", "follower-dummy", "native-loop")


def make_view(view: str, worlds: int, max_cycles: int, scenario: str = SCENARIO) -> Any:
    """The SB3 VecEnv of one view with ``worlds`` worlds / copies / envs."""
    from formation_env import wrappers

    ov = {"max_cycles": max_cycles, "observation": OBS}
    if view == "native":
        return wrappers.FormationVecEnv(scenario, num_worlds=worlds, **ov)
    if view == "native-all":
        return wrappers.FormationVecEnv(scenario, num_worlds=worlds, learning_agents="all", **ov)
    if view == "native-loop":
        return wrappers.FormationVecEnv(
            scenario,
            num_worlds=worlds,
            learning_agents="follower_0",
            policies="cartesian",
            scripted="per_world",
            **ov,
        )
    if view == "supersuit":
        return wrappers.supersuit_vec_env(scenario, worlds, **ov)
    if view == "follower-dummy":
        return wrappers.make_follower_vec_env(worlds, seed=0, scenario=scenario, **ov)
    raise ValueError(f"unknown view {view!r}; views: {list(VIEWS)}")


def collect_rate(env: Any, steps: int) -> float:
    """Agent transitions per second of the VecEnv alone (fixed actions), for about ``steps`` transitions."""
    env.seed(0)
    env.reset()
    act = np.tile(np.array([[0.3, 0.0]], dtype=np.float32), (env.num_envs, 1))
    calls = max(steps // env.num_envs, 1)
    t0 = time.perf_counter()
    for _ in range(calls):
        env.step(act)
    return calls * env.num_envs / (time.perf_counter() - t0)


def ppo_rate(env: Any, steps: int, n_steps: int, seed: int = 0) -> tuple[float, int]:
    """(PPO steps/s inside ``model.learn``, timesteps done)."""
    from stable_baselines3 import PPO

    batch = max(n_steps * env.num_envs // 4, 2)  # 4 minibatches per epoch in every view
    model = PPO(
        "MlpPolicy",
        env,
        n_steps=n_steps,
        batch_size=batch,
        n_epochs=5,
        seed=seed,
        device="cpu",
        policy_kwargs={"net_arch": [64, 64]},
        verbose=0,
    )
    t0 = time.perf_counter()
    model.learn(steps)
    return model.num_timesteps / (time.perf_counter() - t0), int(model.num_timesteps)


def run(views: Sequence[str], steps: int, worlds: int, max_cycles: int, n_steps: int) -> list[dict[str, Any]]:
    import torch

    torch.set_num_threads(1)
    rows = []
    for view in views:
        env = make_view(view, worlds, max_cycles)
        collect = collect_rate(env, steps // 2)
        env = make_view(view, worlds, max_cycles)
        rate, done = ppo_rate(env, steps, n_steps)
        rows.append(
            {
                "view": view,
                "num_envs": int(env.num_envs),
                "timesteps": done,
                "ppo_steps_per_s": round(rate, 1),
                "collect_steps_per_s": round(collect, 1),
            }
        )
        print(
            f"{view:>15s}: {env.num_envs:4d} rows  PPO {rate:9.1f} steps/s   env-only {collect:9.1f} steps/s",
            flush=True,
        )
        env.close()
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="PPO training throughput of the formation_env RL views.")
    ap.add_argument("--steps", type=int, default=40_000, help="PPO timesteps per view")
    ap.add_argument(
        "--worlds", type=int, default=16, help="worlds (native), copies (supersuit), envs (follower)"
    )
    ap.add_argument("--max-cycles", type=int, default=400, help="episode length")
    ap.add_argument("--n-steps", type=int, default=64, help="PPO n_steps (per row)")
    ap.add_argument("--views", nargs="+", default=list(VIEWS), choices=VIEWS)
    ap.add_argument("--out", default=None, help="write bench_training.csv / .md here")
    args = ap.parse_args(argv)
    print(
        f"scenario {SCENARIO}, {args.worlds} worlds/copies/envs, PPO n_steps={args.n_steps}, 4 minibatches, "
        f"5 epochs, MLP 64x64, 1 torch thread, {args.steps} timesteps per view"
    )
    rows = run(args.views, args.steps, args.worlds, args.max_cycles, args.n_steps)
    base = {r["view"]: r["ppo_steps_per_s"] for r in rows}
    if "native" in base:
        for r in rows:
            r["speedup_vs_native"] = round(r["ppo_steps_per_s"] / base["native"], 3)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        with (out / "bench_training.csv").open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        lines = ["| view | rows | PPO steps/s | env-only steps/s |", "|---|---:|---:|---:|"]
        lines += [
            f"| {r['view']} | {r['num_envs']} | {r['ppo_steps_per_s']:.0f} | {r['collect_steps_per_s']:.0f} |"
            for r in rows
        ]
        (out / "bench_training.md").write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
