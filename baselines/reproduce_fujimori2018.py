"""Reproduce the experiment of Fujimori et al. (2018), Figs. 6-10, on ``fujimori2018_large_obstacle``.

Runs the leader (``navigator-leader``) and both followers (``navigator``) over ``--seeds`` seeds
(default 30): the success rate (Wilson 95 % interval) and the event times (mean +- 95 % interval
over the seeds where the event happens) next to the paper's. The figures are drawn for a typical
seed: a successful one whose Form Change time is nearest the median of the successful seeds (or
``--seed``). Writes to ``--out`` (default ``outputs/fujimori2018``):

* ``fig6_traces.png``: x-y traces of L, F1, F2 (solid) and each follower's estimated leader
  (dashed), with markers at Form Change (*), N-r start (triangles; the cyan ones are F1's leader
  estimate at t_k3-1 and t_k3, the green one the target P of Eqs. 7-8) and reconstruction done (o);
* ``fig7_x.png``: x(t) of the robots and the leader x estimated by F1 and F2;
* ``fig8_modes.png``: mode flag (Table II) and formation shape code of F1 and F2 over time;
* ``fig9_d_f1.png`` / ``fig10_gamma_f1.png``: d_f1 and gamma_f1 from Eq. 3 (sonar), from F1's
  leader estimate, and the true values from the logged true poses (relative to F1's current leader);
* ``events.csv`` (per seed) / ``events.md``: success rate, our event times next to the paper's
  (17.2 s, 40.0 s, 49.4 s);
* ``metrics.json``: the episode summary.

Usage: ``python baselines/reproduce_fujimori2018.py [--seeds 30] [--out DIR] [--seed N] [--previous] [--workers N]``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Ellipse, Polygon  # noqa: E402

import formation_env  # noqa: E402
from formation_env.kinematics import wrap_angle  # noqa: E402

SCENARIO = "fujimori2018_large_obstacle"
PAPER_EVENTS = {"Form Change": 17.2, "N-r start": 40.0, "Reconstruction done": 49.4}
NAMES = {"leader_0": "L", "follower_0": "F1", "follower_1": "F2"}
COLOURS = {"leader_0": "k", "follower_0": "b", "follower_1": "r"}
EST_COLOURS = {"follower_0": "c", "follower_1": "m"}


def run(seed: int = 0, previous: bool = False, **overrides: Any) -> Any:
    """One episode of the paper scenario with the navigator (or the previous algorithm)."""
    follower = "navigator-previous" if previous else "navigator"
    return formation_env.run_episode(SCENARIO, follower, leader_policy="navigator-leader", seed=seed, **overrides)


def status_series(log: Any, agent: str, key: str) -> np.ndarray:
    """(T,) float series of one status field (NaN where missing / None)."""
    out = np.full(len(log.status), np.nan)
    for k, st in enumerate(log.status):
        value = st.get(agent, {}).get(key)
        if isinstance(value, (int, float)) and value is not None:
            out[k] = float(value)
    return out


def event_times(log: Any, agent: str = "follower_0") -> dict[str, float | None]:
    """First time [s] of each paper event in ``agent``'s status ``event`` field."""
    found: dict[str, float | None] = dict.fromkeys(PAPER_EVENTS)
    for k, st in enumerate(log.status):
        text = st.get(agent, {}).get("event") or ""
        for name in PAPER_EVENTS:
            if found[name] is None and name in text:
                found[name] = float(log.time[k])
    return found


def true_relative(log: Any, agent: str = "follower_0") -> tuple[np.ndarray, np.ndarray]:
    """True (d_f [m], gamma_f [rad]) of ``agent`` w.r.t. its current leader, from the true poses."""
    i = log.agents.index(agent)
    T = len(log.status)
    d = np.full(T, np.nan)
    g = np.full(T, np.nan)
    for k in range(T):
        j = int(log.leader_index[k, i])
        if j < 0:
            continue
        rel = log.true_pose[k, j, :2] - log.true_pose[k, i, :2]
        d[k] = math.hypot(rel[0], rel[1])
        g[k] = float(wrap_angle(math.atan2(rel[1], rel[0]) - log.true_pose[k, i, 2]))
    return d, g


def _draw_obstacles(ax: Any, cfg: Any) -> None:
    for ob in cfg.obstacles:
        if ob.type == "ellipse":
            ax.add_patch(Ellipse(ob.center, 2 * ob.semi_axes[0], 2 * ob.semi_axes[1], angle=ob.angle_deg,
                                 fc="0.8", ec="0.3"))
        elif ob.type == "circle":
            ax.add_patch(plt.Circle(ob.center, ob.radius, fc="0.8", ec="0.3"))
        elif ob.type == "polygon":
            ax.add_patch(Polygon(ob.vertices, fc="0.8", ec="0.3"))
        elif ob.type == "wall":
            ax.plot([ob.start[0], ob.end[0]], [ob.start[1], ob.end[1]], "0.3", lw=2)


def make_figures(result: Any, out: Path, cfg: Any) -> dict[str, float | None]:
    """Write Figs. 6-10 and return the event times."""
    log = result.log
    t = log.time[: len(log.status)]
    pose = log.true_pose
    events = event_times(log)
    idx = {name: (None if tv is None else int(round(tv / log.dt))) for name, tv in events.items()}
    agents = [a for a in log.agents if a in NAMES]
    est = {a: (status_series(log, a, "leader_est_x"), status_series(log, a, "leader_est_y"))
           for a in agents if a != "leader_0"}

    # ---- Fig. 6
    fig, ax = plt.subplots(figsize=(10, 4.8))
    _draw_obstacles(ax, cfg)
    for a in agents:
        i = log.agents.index(a)
        ax.plot(pose[:, i, 0], pose[:, i, 1], COLOURS[a], lw=1.4, label=NAMES[a])
    for a, (ex, ey) in est.items():
        ax.plot(ex, ey, EST_COLOURS[a] + "--", lw=1.0, label=f"leader estimated by {NAMES[a]}")
    markers = {"Form Change": "*", "N-r start": "^", "Reconstruction done": "o"}
    for name, k in idx.items():
        if k is None:
            continue
        for a in agents:
            i = log.agents.index(a)
            ax.plot(pose[k, i, 0], pose[k, i, 1], markers[name], color=COLOURS[a], ms=10, mfc="none" if
                    name != "Form Change" else COLOURS[a], mew=1.5)
    k3 = idx["N-r start"]
    if k3 is not None and k3 >= 1:
        ex, ey = est["follower_0"]
        ax.plot(ex[k3 - 1], ey[k3 - 1], "^", color="c", mec="r", ms=11, mew=1.5, label="F1 estimate at t_k3-1")
        ax.plot(ex[k3], ey[k3], "^", color="c", mec="k", ms=11, mew=1.5, label="F1 estimate at t_k3")
        tx = status_series(log, "follower_0", "target_x")[k3]
        ty = status_series(log, "follower_0", "target_y")[k3]
        if np.isfinite(tx):
            ax.plot(tx, ty, "^", color="g", ms=11, label="target P (Eqs. 7-8)")
    if cfg.task.goal is not None:
        ax.plot(*cfg.task.goal, "kx", ms=10, label="goal")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("Fig. 6: traces (solid) and estimated leader traces (dashed)")
    ax.legend(fontsize=7, ncol=4, loc="upper center", bbox_to_anchor=(0.5, -0.25))  # below the axes
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "fig6_traces.png", dpi=130, bbox_inches="tight")  # equal aspect: crop the empty band
    plt.close(fig)

    # ---- Fig. 7
    fig, ax = plt.subplots(figsize=(8, 4))
    for a in agents:
        i = log.agents.index(a)
        ax.plot(log.time, pose[:, i, 0], COLOURS[a], label=f"x_{NAMES[a]}")
    for a, (ex, _) in est.items():
        ax.plot(t, ex, EST_COLOURS[a] + "--", label=f"leader x estimated by {NAMES[a]}")
    for name, tv in events.items():
        if tv is not None:
            ax.axvline(tv, color="0.5", ls=":", lw=1)
            ax.text(tv, ax.get_ylim()[1], name, rotation=90, va="top", fontsize=7)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("x [m]")
    ax.set_title("Fig. 7: x(t)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "fig7_x.png", dpi=130)
    plt.close(fig)

    # ---- Fig. 8
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for a in agents:
        if a == "leader_0":
            continue
        a1.step(t, status_series(log, a, "mode_flag"), COLOURS[a], where="post", label=NAMES[a])
        a2.step(t, status_series(log, a, "shape_code"), COLOURS[a], where="post", label=NAMES[a])
    a1.set_ylabel("mode flag (Table II)")
    a1.set_yticks(range(18, 30))
    a1.set_yticklabels(["18 N-r", "19 N-s", "20 N-f", "21 R", "22 F", "23 FR", "24 L", "25 LR", "26 FL",
                        "27 LFR", "28 B", "29 F-mode"], fontsize=7)
    a2.set_ylabel("shape code")
    a2.set_yticks([71, 73])
    a2.set_yticklabels(["71 Line", "73 Triangle"])
    a2.set_ylim(70, 74)
    a2.set_xlabel("t [s]")
    a1.legend(fontsize=8)
    a1.set_title("Fig. 8: mode flag and formation shape")
    for axis in (a1, a2):
        axis.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "fig8_modes.png", dpi=130)
    plt.close(fig)

    # ---- Figs. 9-10
    d_true, g_true = true_relative(log)
    d_eq3 = status_series(log, "follower_0", "d_eq3")
    g_eq3 = status_series(log, "follower_0", "gamma_eq3")
    d_est = status_series(log, "follower_0", "d_est")
    g_est = status_series(log, "follower_0", "gamma_est")
    for fname, title, ylabel, series, scale in (
        ("fig9_d_f1.png", "Fig. 9: d_f1", "d_f1 [m]", (d_eq3, d_est, d_true), 1.0),
        ("fig10_gamma_f1.png", "Fig. 10: gamma_f1", "gamma_f1 [deg]", (g_eq3, g_est, g_true), 180 / math.pi),
    ):
        fig, ax = plt.subplots(figsize=(8, 3.5))
        ax.plot(t, series[0] * scale, "c.", ms=2, label="Eq. 3 (sonar, last fix)")
        ax.plot(t, series[1] * scale, "b-", lw=1, label="from F1's leader estimate")
        ax.plot(t, series[2] * scale, "k-", lw=1, label="true (w.r.t. F1's current leader)")
        for tv in events.values():
            if tv is not None:
                ax.axvline(tv, color="0.5", ls=":", lw=1)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(out / fname, dpi=130)
        plt.close(fig)
    return events


def event_table(events: dict[str, float | None], stats: dict[str, tuple[float, float, int]] | None = None) -> str:
    """Markdown table: our event times (the plotted seed, and mean +- 95 % CI over seeds) next to the paper's."""
    lines = ["| event (F1) | paper [s] | plotted seed [s] | mean +- 95 % CI over seeds [s] (n) |",
             "|---|---|---|---|"]
    for name, paper in PAPER_EVENTS.items():
        ours = events.get(name)
        cell = "-"
        if stats is not None and stats[name][2] > 0:
            mean, half, n = stats[name]
            cell = f"{mean:.1f} +- {half:.1f} ({n})"
        lines.append(f"| {name} | {paper:.1f} | {'-' if ours is None else f'{ours:.1f}'} | {cell} |")
    return "\n".join(lines)


def typical_seed(outcomes: dict[int, Any]) -> int:
    """The successful seed whose Form Change time is closest to the median over successful seeds
    (ties: the lower seed); the first seed when none succeeded."""
    ok = [s for s, o in outcomes.items() if o.success and "Form Change" in o.events]
    if not ok:
        return min(outcomes)
    med = float(np.median([outcomes[s].events["Form Change"] for s in ok]))
    return min(ok, key=lambda s: (abs(outcomes[s].events["Form Change"] - med), s))


def main(argv: list[str] | None = None) -> int:
    from formation_env.policies.navigator.evaluation import mean_ci, sweep, wilson_interval

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="outputs/fujimori2018", help="output directory")
    parser.add_argument("--seeds", type=int, default=30, help="episodes (seeds 0..N-1) for the rates and event times")
    parser.add_argument("--seed", type=int, default=None, help="plot this seed instead of the typical one")
    parser.add_argument("--previous", action="store_true", help="run the previous algorithm (Fig. 3)")
    parser.add_argument("--workers", type=int, default=1, help="processes (each runs batches of seeds)")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    if args.seeds < 1:
        raise SystemExit(f"--seeds = {args.seeds}: must be >= 1")
    if args.workers < 1:
        raise SystemExit(f"--workers = {args.workers}: must be >= 1")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    follower = "navigator-previous" if args.previous else "navigator"
    # the rates and event times: the seeds as batched core runs (equal to per-seed run_episode), then the
    # plotted seed once more with its full log
    swept = sweep(SCENARIO, range(args.seeds), label="reproduce", follower_policy=follower,
                  progress=not args.no_progress, workers=args.workers)
    outcomes: dict[int, Any] = dict(zip(swept.seeds, swept.outcomes))
    wins = sum(o.success for o in outcomes.values())
    lo, hi = wilson_interval(wins, args.seeds)
    stats = {name: mean_ci(o.events.get(name, math.nan) for o in outcomes.values()) for name in PAPER_EVENTS}
    seed = args.seed if args.seed is not None else typical_seed(outcomes)
    result = run(seed=seed, previous=args.previous)
    cfg = formation_env.load_scenario(SCENARIO)
    events = make_figures(result, out, cfg)
    with open(out / "events.csv", "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["seed", "success", "cause", *PAPER_EVENTS])
        for s, o in outcomes.items():
            writer.writerow([s, o.success, o.cause, *(o.events.get(n, "") for n in PAPER_EVENTS)])
    table = event_table(events, stats)
    head = (f"success {wins}/{args.seeds} = {100 * wins / args.seeds:.0f} % (Wilson 95 % CI "
            f"{100 * lo:.0f}-{100 * hi:.0f} %); figures: seed {seed} "
            f"({'typical: successful, Form Change nearest the median' if args.seed is None else 'chosen'})")
    (out / "events.md").write_text(head + "\n\n" + table + "\n")
    summary = {k: v for k, v in result.metrics.items() if not k.endswith("matrix")}
    with open(out / "metrics.json", "w") as fh:
        json.dump(summary, fh, indent=2, default=float)
    print(head)
    print(table)
    print(f"figures written to {out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
