"""Ablation of the Fujimori et al. (2018) navigator on the random large-obstacle family.

Arms (every arm runs the same worlds: ``fujimori2018_large_obstacle_random`` seeds 0..N-1, leader
``navigator-leader``): the proposed method (Fig. 5), the previous method of [12] (Fig. 3,
``navigator-previous``) and the proposed method with one module off: N-s / Keep Command, Form
Change (+ N-r), Sonar Prediction, Move Prediction, Position Approach.

Success (issue 10): L reaches the goal, no collision of any kind, every pairwise distance within
0.2 m of nominal at the end. Prints a markdown table (rate, Wilson 95 % interval, main failure
causes) and writes ``ablation.md`` and ``ablation.png`` to ``--out``.

Usage: ``python baselines/ablation_fujimori2018.py [--worlds 100] [--scenario NAME] [--out DIR]``.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from formation_env.policies.navigator.evaluation import Sweep, cause_kind, sweep, wilson_interval  # noqa: E402

SCENARIO = "fujimori2018_large_obstacle_random"
# arm -> (follower policy, NavigatorConfig overrides)
ARMS: dict[str, tuple[str, dict[str, Any]]] = {
    "proposed": ("navigator", {}),
    "previous [12]": ("navigator-previous", {}),
    "no N-s / Keep Command": ("navigator", {"use_keep_command": False}),
    "no Form Change": ("navigator", {"use_form_change": False}),
    "no Sonar Prediction": ("navigator", {"use_sonar_prediction": False}),
    "no Move Prediction": ("navigator", {"use_move_prediction": False}),
    "no Position Approach": ("navigator", {"use_position_approach": False}),
}


def run_arms(worlds: int, progress: bool, arms: list[str] | None = None, scenario: str = SCENARIO,
             workers: int = 1) -> dict[str, Sweep]:
    """One sweep per arm over seeds 0..worlds-1 (batched core runs over ``workers`` processes)."""
    out = {}
    for arm in arms or list(ARMS):
        policy, overrides = ARMS[arm]
        params = {policy: overrides} if overrides else None
        out[arm] = sweep(scenario, range(worlds), label=arm, follower_policy=policy, policy_params=params,
                         progress=progress, workers=workers)
    return out


def table(results: dict[str, Sweep]) -> str:
    """Markdown: arm, successes / n, rate with Wilson 95 % interval, the three main failure causes."""
    lines = ["| arm | success | rate [95 % CI] | main failure causes |", "|---|---|---|---|"]
    for arm, res in results.items():
        n = len(res.outcomes)
        lo, hi = wilson_interval(res.successes, n)
        causes = Counter(cause_kind(o.cause) for o in res.outcomes if not o.success)
        text = ", ".join(f"{c} x{k}" for c, k in causes.most_common(3)) or "-"
        rate = f"{100 * res.rate:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]"
        lines.append(f"| {arm} | {res.successes}/{n} | {rate} | {text} |")
    return "\n".join(lines)


def plot(results: dict[str, Sweep], path: Path, scenario: str = SCENARIO) -> None:
    """Bar chart of the success rates with their Wilson 95 % intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    names = list(results)
    rates = np.array([results[a].rate for a in names])
    ci = np.array([wilson_interval(results[a].successes, len(results[a].outcomes)) for a in names])
    fig, ax = plt.subplots(figsize=(9, 4))
    ax.bar(range(len(names)), 100 * rates, color="tab:blue")
    ax.errorbar(range(len(names)), 100 * rates, yerr=100 * np.abs(ci.T - rates), fmt="none", ecolor="k", capsize=4)
    ax.set_xticks(range(len(names)))
    ax.set_xticklabels(names, rotation=20, ha="right")
    ax.set_ylabel("success rate [%] (Wilson 95 % CI)")
    ax.set_ylim(0, 100)
    n = len(next(iter(results.values())).outcomes)
    ax.set_title(f"{scenario}: {n} seeds per arm")
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", type=int, default=100, help="worlds (seeds 0..N-1) per arm")
    parser.add_argument("--scenario", default=SCENARIO, help="the random family (default) or another scenario")
    parser.add_argument("--arms", nargs="*", default=None, choices=list(ARMS), help="subset of arms")
    parser.add_argument("--out", default="outputs/fujimori2018_ablation")
    parser.add_argument("--workers", type=int, default=1, help="processes (each runs batches of worlds)")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    if args.worlds < 1:
        raise SystemExit(f"--worlds = {args.worlds}: must be >= 1")
    if args.workers < 1:
        raise SystemExit(f"--workers = {args.workers}: must be >= 1")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = run_arms(args.worlds, not args.no_progress, args.arms, args.scenario, args.workers)
    text = table(results)
    (out / "ablation.md").write_text(text + "\n")
    plot(results, out / "ablation.png", args.scenario)
    print(text)
    print(f"results written to {out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
