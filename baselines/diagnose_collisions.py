"""Where and when a learned (or scripted) follower's episodes end: one line per held-out episode.

Usage::

    python baselines/diagnose_collisions.py --config baselines/configs/fujimori_ppo.yaml \\
        --model baselines/models/fujimori_ppo.zip --seeds 100-119 [--out docs/results/rl/fujimori_ppo_collisions.csv]

Runs the episodes of ``evaluate.py`` (same held-out worlds, same seeds, the config's
``frame_stack``) and prints, per seed: the world, the episode length [s], whether the leader reached
the goal, the obstacle and robot collision counts, the robots whose last reward holds the collision
penalty (the colliders), and for one of them (``described``: the first learning collider, else the
first) its true position (x, y) [m] at the end and the shortest range its own sonars measured [m] in
the last 1 s and over the 5 s before that (what it saw coming). The
positions come from the episode log's ground truth; they are for this analysis only (no policy reads
them). With ``--scripted NAME`` the followers run that scripted policy instead of the model.
"""

from __future__ import annotations

import argparse
import csv
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
if str(Path(__file__).resolve().parent) not in sys.path:
    sys.path.insert(0, str(Path(__file__).resolve().parent))

from rl_common import FrameStackModel, held_out_world, load_config, load_model, parse_seeds  # noqa: E402

from formation_env.config import load_scenario  # noqa: E402
from formation_env.episode import ModelPolicy, run_episode  # noqa: E402
from formation_env.formation import agent_names  # noqa: E402
from formation_env.wrappers import resolve_learning_agents  # noqa: E402


def diagnose(
    cfg: dict[str, Any], model: Any, seeds: Sequence[int], scripted: str | None = None
) -> list[dict[str, Any]]:
    """One row per seed (see the module docstring)."""
    rows = []
    for seed in seeds:
        scenario, ov = held_out_world(cfg, seed)
        sc = load_scenario(scenario, **ov)
        agents = list(agent_names(sc.n_robots))
        learners = resolve_learning_agents(agents, cfg["learning_agents"])
        if scripted is None:
            actor = FrameStackModel(model, cfg["frame_stack"]) if cfg["frame_stack"] > 1 else model
            shared = ModelPolicy(actor, deterministic=True)
            pols: dict[str, Any] = dict.fromkeys(learners, shared)
        else:
            pols = dict.fromkeys(learners, scripted)
        if cfg["leader_policy"] is not None:
            pols[agents[0]] = cfg["leader_policy"]
        res = run_episode(sc, pols, seed=seed)
        m, log = res.metrics, res.log
        penalty = float(sc.reward.collision_penalty)
        last = log.rewards[-1] if len(log.rewards) else np.zeros(len(agents))
        colliders = [a for i, a in enumerate(agents) if m["collisions"] and penalty > 0 and last[i] <= -0.5 * penalty]
        k = len(log.time) - 1
        n1, n6 = max(1, int(round(1.0 / log.dt))), int(round(6.0 / log.dt))
        row: dict[str, Any] = {
            "seed": seed,
            "world": str(scenario),
            "time_s": round(float(log.time[-1]), 1),
            "goal_reached": bool(m.get("goal_reached")),
            "obstacle_collisions": int(m.get("obstacle_collisions", 0)),
            "robot_collisions": int(m.get("robot_collisions", 0)),
            "colliders": " ".join(colliders),
        }
        if colliders:  # the first learning collider (a follower) if there is one, else the first collider
            i = agents.index(next((a for a in colliders if a in learners), colliders[0]))
            row["described"] = agents[i]
            r = np.where(np.isfinite(log.sonar_ranges[:, i]), log.sonar_ranges[:, i], np.inf)
            row.update(
                x_m=round(float(log.true_pose[k, i, 0]), 3),
                y_m=round(float(log.true_pose[k, i, 1]), 3),
                sonar_min_last_1s_m=round(float(r[max(0, k - n1):].min()), 3),
                sonar_min_1_to_6s_before_m=round(float(r[max(0, k - n6):max(1, k - n1)].min()), 3),
            )
        rows.append(row)
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", required=True, help="training config YAML")
    ap.add_argument("--model", default=None, help="saved model (the config's algo)")
    ap.add_argument("--scripted", default=None, help="scripted follower policy instead of a model")
    ap.add_argument("--seeds", nargs="+", required=True, help="held-out seeds, e.g. 100-119")
    ap.add_argument("--out", default=None, help="CSV of the rows")
    args = ap.parse_args(argv)
    if (args.model is None) == (args.scripted is None):
        ap.error("give exactly one of --model and --scripted")
    cfg = load_config(args.config)
    model = load_model(args.model, cfg["algo"]) if args.model else None
    rows = diagnose(cfg, model, parse_seeds(args.seeds), args.scripted)
    keys = list(dict.fromkeys(k for r in rows for k in r))
    print(" | ".join(keys))
    for r in rows:
        print(" | ".join(str(r.get(k, "")) for k in keys))
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        with open(args.out, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=keys)
            w.writeheader()
            w.writerows(rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
