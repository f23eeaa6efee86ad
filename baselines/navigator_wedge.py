"""Traces of the navigator with 3 and 4 followers (the Fujimori wedge) on the packaged world (issue 10).

One episode per follower count (shipped noise), each robot's true trace with its footprint every 10 s,
the formation changes (stars: Form Change and the N-r request) and the obstacle; the title says
whether the episode succeeded and, if not, the first failure. Writes ``docs/img/navigator_wedge.png``
(or ``--out``). Units: m, s.

    MPLBACKEND=Agg PYTHONPATH=$PWD python baselines/navigator_wedge.py --seed 2
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np


def _footprint(ax: object, x: float, y: float, th: float, colour: str, half_l: float = 0.225,
               half_w: float = 0.2) -> None:
    """Draw a robot's rectangle (Pioneer-1 size [m]) at pose (x, y, th)."""
    c, s = math.cos(th), math.sin(th)
    corners = np.array([(half_l, half_w), (-half_l, half_w), (-half_l, -half_w), (half_l, -half_w), (half_l, half_w)])
    pts = corners @ np.array([[c, s], [-s, c]]) + np.array([x, y])
    ax.plot(pts[:, 0], pts[:, 1], color=colour, lw=0.7)  # type: ignore[attr-defined]


def main(argv: list[str] | None = None) -> None:
    """Command line: ``--seed N --out PATH``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--out", default="docs/img/navigator_wedge.png")
    args = ap.parse_args(argv)

    import matplotlib.pyplot as plt
    from matplotlib.patches import Ellipse

    from formation_env.episode import run_episode
    from formation_env.policies.navigator.evaluation import judge, scenario_variant
    from formation_env.progress import progress_iter

    colours = ["k", "tab:red", "tab:blue", "tab:orange", "tab:green"]
    fig, axes = plt.subplots(2, 1, figsize=(10, 6.5), sharex=True)
    for ax, n in zip(axes, progress_iter([3, 4], enabled=True, desc="episodes", unit="episode")):
        scenario = scenario_variant(n_followers=n)
        res = run_episode(scenario, "navigator", leader_policy="navigator-leader", seed=args.seed)
        log, out = res.log, judge(res)
        for ob in scenario["obstacles"]:
            ax.add_patch(Ellipse(ob["center"], 2 * ob["semi_axes"][0], 2 * ob["semi_axes"][1],
                                 angle=ob.get("angle_deg") or 0.0, color="0.75"))
        names = ["L"] + [f"F{k}" for k in range(1, n + 1)]
        for i, name in enumerate(names):
            ax.plot(log.true_pose[:, i, 0], log.true_pose[:, i, 1], color=colours[i], lw=1.2, label=name)
            for k in range(0, len(log.time), 100):  # every 10 s
                _footprint(ax, *log.true_pose[k, i], colours[i])
        for t, agent, text in log.events:
            if text.startswith("formation change: follows"):
                i, k = log.agents.index(agent), int(round(t / log.dt))
                ax.plot(*log.true_pose[min(k, len(log.time) - 1), i, :2], "*", color=colours[i], ms=11, mec="k")
        verdict = "success" if out.success else f"failed: {out.cause}"
        ax.set_title(f"{n} followers, seed {args.seed}: {verdict}\n"
                     "stars = formation changes (Form Change, N-r request), boxes every 10 s", fontsize=9)
        ax.set_aspect("equal")
        ax.set_ylabel("y [m]")
        ax.set_ylim(-1.3, 1.3)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=5, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # outside the data
    axes[-1].set_xlabel("x [m]")
    fig.tight_layout()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=120, bbox_inches="tight")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
