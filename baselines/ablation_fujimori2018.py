"""Ablation: previous algorithm (Fig. 3 of Fujimori et al. 2018) vs the proposed one (Fig. 5).

Randomised variants of ``fujimori2018_large_obstacle`` (passed as scenario overrides): ellipse
length 0.5-1.6 m (width = 0.8/1.3 of the length, as in the paper), lateral offset of the ellipse's
upper edge relative to F1's nominal path, its x position, start jitter and the noise seed. Each
variant runs once with ``navigator-previous`` and once with ``navigator`` followers (same leader
``navigator-leader``, same seed).

Success = no collision, the leader at its goal, and the formation re-established: at the end every
follower follows its original leader with |Delta l| < ``--tol`` (default 0.15 m) to it over the
last 3 s. Writes ``ablation.csv``, ``ablation.md`` and ``ablation.png`` to ``--out``
(default ``outputs/fujimori2018_ablation``) and prints the table.

Usage: ``python baselines/ablation_fujimori2018.py [--variants 60] [--workers 2] [--out DIR]``.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import formation_env  # noqa: E402

SCENARIO = "fujimori2018_large_obstacle"
ARMS = {"previous": "navigator-previous", "proposed": "navigator"}
SIZE_BINS = ((0.5, 0.9, "small 0.5-0.9 m"), (0.9, 1.25, "medium 0.9-1.25 m"), (1.25, 1.61, "large 1.25-1.6 m"))


def sample_variants(n: int, seed: int = 2018) -> list[dict[str, Any]]:
    """``n`` random variants (obstacle length/offset/x, start jitter, noise seed)."""
    rng = np.random.default_rng(seed)
    base = formation_env.load_scenario(SCENARIO)
    ob = base.obstacles[0]
    cx0 = float(ob.center[0])
    top0 = float(ob.center[1] + ob.semi_axes[1])
    out = []
    for k in range(n):
        length = float(rng.uniform(0.5, 1.6))
        a = 0.5 * length
        b = a * 0.8 / 1.3
        top = top0 + float(rng.uniform(-0.12, 0.12))  # lateral offset of the upper edge [m]
        cx = cx0 + float(rng.uniform(-0.3, 0.3)) + (a - float(ob.semi_axes[0]))  # keep the front edge near
        out.append({
            "variant": k,
            "length": length,
            "obstacles": [{"type": "ellipse", "center": [cx, top - b], "semi_axes": [a, b], "angle_deg": 0.0}],
            "start_jitter": {"position": float(rng.uniform(0.0, 0.03)), "heading_deg": float(rng.uniform(0.0, 3.0))},
            "seed": int(rng.integers(0, 2**31 - 1)),
        })
    return out


def evaluate(result: Any, tol: float, window_s: float = 3.0) -> dict[str, Any]:
    """Success criteria on one episode result."""
    m = result.metrics
    log = result.log
    n_last = max(1, int(round(window_s / log.dt)))
    start_leaders = log.leader_index[0]
    end_leaders = log.leader_index[-1]
    same_tree = bool(np.array_equal(start_leaders, end_leaders))
    errs = []
    for i, j in enumerate(start_leaders):
        if j >= 0:
            errs.append(float(np.max(np.abs(log.pair_error[-n_last:, i, j]))))
    formation_ok = same_tree and bool(errs) and max(errs) < tol
    collided = int(m.get("collisions", 0)) > 0
    goal = bool(m.get("goal_reached", False))
    return {
        "collision": collided,
        "goal_reached": goal,
        "formation_ok": formation_ok,
        "final_error": max(errs) if errs else math.nan,
        "success": (not collided) and goal and formation_ok,
        "time_to_goal": m.get("time_to_goal"),
        "episode_time": m.get("episode_time"),
    }


def run_one(job: tuple[dict[str, Any], str, float]) -> dict[str, Any]:
    variant, arm, tol = job
    result = formation_env.run_episode(
        SCENARIO, ARMS[arm], leader_policy="navigator-leader", seed=variant["seed"],
        obstacles=variant["obstacles"], start_jitter=variant["start_jitter"],
    )
    row = {"variant": variant["variant"], "arm": arm, "length": variant["length"],
           "obstacle_y": variant["obstacles"][0]["center"][1], "obstacle_x": variant["obstacles"][0]["center"][0],
           "seed": variant["seed"]}
    row.update(evaluate(result, tol))
    return row


def summarise(rows: list[dict[str, Any]]) -> str:
    """Markdown table: success rate and mean time-to-goal per size bin and arm."""
    lines = ["| obstacle length | n | previous success | proposed success | previous time-to-goal [s] "
             "| proposed time-to-goal [s] |", "|---|---|---|---|---|---|"]
    bins = list(SIZE_BINS) + [(0.0, 10.0, "all")]
    for lo, hi, label in bins:
        cells = []
        n = 0
        for metric in ("success", "time_to_goal"):
            for arm in ARMS:
                sel = [r for r in rows if r["arm"] == arm and lo <= r["length"] < hi]
                n = len(sel)
                if metric == "success":
                    cells.append(f"{np.mean([r['success'] for r in sel]):.0%}" if sel else "-")
                else:
                    times = [r["time_to_goal"] for r in sel if r["success"] and r["time_to_goal"] is not None]
                    cells.append(f"{np.mean(times):.1f} (n={len(times)})" if times else "-")
        lines.append(f"| {label} | {n} | " + " | ".join(cells) + " |")
    fail = ["", "| failure cause | previous | proposed |", "|---|---|---|"]
    for key, label in (("collision", "collision"), ("goal_reached", "leader not at goal"),
                       ("formation_ok", "formation not re-established")):
        vals = []
        for arm in ARMS:
            sel = [r for r in rows if r["arm"] == arm]
            bad = sum((r[key] if key == "collision" else not r[key]) for r in sel)
            vals.append(f"{bad}/{len(sel)}")
        fail.append(f"| {label} | " + " | ".join(vals) + " |")
    return "\n".join(lines + fail)


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    width = 0.38
    for j, arm in enumerate(ARMS):
        rates = []
        for lo, hi, _ in SIZE_BINS:
            sel = [r["success"] for r in rows if r["arm"] == arm and lo <= r["length"] < hi]
            rates.append(np.mean(sel) if sel else 0.0)
        a1.bar(np.arange(len(SIZE_BINS)) + (j - 0.5) * width, rates, width, label=arm)
        sel = [r for r in rows if r["arm"] == arm]
        ok = [r for r in sel if r["success"]]
        a2.scatter([r["length"] for r in ok], [r["time_to_goal"] for r in ok], s=14, label=f"{arm} (success)")
        bad = [r for r in sel if not r["success"]]
        a2.scatter([r["length"] for r in bad], [r["episode_time"] or 0 for r in bad], s=14, marker="x",
                   label=f"{arm} (failed; episode end)")
    a1.set_xticks(range(len(SIZE_BINS)))
    a1.set_xticklabels([b[2] for b in SIZE_BINS])
    a1.set_ylim(0, 1.05)
    a1.set_ylabel("success rate")
    a1.legend()
    a1.set_title("success: no collision, formation re-established, L at goal")
    a2.set_xlabel("obstacle length [m]")
    a2.set_ylabel("time [s]")
    a2.set_title("time to goal")
    a2.legend(fontsize=7)
    for axis in (a1, a2):
        axis.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variants", type=int, default=60)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--tol", type=float, default=0.15, help="formation error tolerance [m]")
    parser.add_argument("--seed", type=int, default=2018, help="seed of the variant sampler")
    parser.add_argument("--out", default="outputs/fujimori2018_ablation")
    args = parser.parse_args(argv)
    if args.variants < 1:
        raise SystemExit("--variants must be >= 1")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    variants = sample_variants(args.variants, args.seed)
    jobs = [(v, arm, args.tol) for v in variants for arm in ARMS]
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as pool:
            rows = list(pool.map(run_one, jobs, chunksize=2))
    else:
        rows = [run_one(j) for j in jobs]
    keys = list(rows[0])
    with open(out / "ablation.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)
    table = summarise(rows)
    (out / "ablation.md").write_text(table + "\n")
    plot(rows, out / "ablation.png")
    print(table)
    print(f"results written to {out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
