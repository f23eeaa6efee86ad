"""Evaluate saved SB3 models and scripted controllers on the same held-out seeds and scenario.

Every method runs one :class:`formation_env.pettingzoo_env.FormationParallelEnv` episode per seed, in the
held-out world of that seed (:func:`rl_common.world_overrides`: the config's ``eval.overrides`` plus
world variant ``eval.worlds[seed % len(worlds)]``). The seed fixes the world's draws (start jitter,
sensor and estimation noise) exactly as in ``formation_env.run_episode``; scripted agents get their
generators from the same ``[seed, 1]`` stream, so a scripted row here is identical to
``run_episode(scenario, policy, seed=seed, **world_overrides(cfg, seed))``. Learning agents act with
``model.predict(obs, deterministic=True)`` (on the last ``frame_stack`` observations where the config
stacks them, as in training); the other agents run the config's scripted policies.

Reported per episode and per method (mean with a 95 % interval; several ``--model`` with the same
label are the training seeds of one method, and the interval is then taken over their means):
``MDE`` = mean over robot pairs of the RMS distance error (Recker Eq. 26, RMS form) [mm], ``MAX`` =
largest |Delta l| over pairs and time [mm], collision events, success
(:func:`formation_env.wrappers.episode_success`: no collision and, with a goal, the leader reached
it; Wilson 95 % interval) and the mean return of the learning agents' roles.

Usage::

    python baselines/evaluate.py --config baselines/configs/lissajous_ppo.yaml \\
        --model "PPO=baselines/models/lissajous_ppo.zip" --scripted cartesian l-psi \\
        --seeds 100-109 --out docs/results/rl --name lissajous

Outputs in ``--out``: ``<name>_episodes.csv``, ``<name>_table.csv``, ``<name>_table.md`` and,
with ``--curves``, ``<name>_curves.png``.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from formation_env.config import load_scenario  # noqa: E402
from formation_env.errors import ConfigError  # noqa: E402
from formation_env.files import atomic_path, atomic_write_text  # noqa: E402
from formation_env.formation import agent_names  # noqa: E402
from formation_env.progress import Progress  # noqa: E402
from formation_env.wrappers import resolve_learning_agents  # noqa: E402

if str(Path(__file__).resolve().parent) not in sys.path:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
from rl_common import (  # noqa: E402
    FORMATION_TOLERANCE,
    check_eval_worlds,
    episode_row,
    eval_scenario,
    held_out_world,
    load_config,
    load_model,
    parse_seeds,
    run_model_episode,
    summarise,
)

__all__ = ["TABLE_COLUMNS", "evaluate", "load_config", "main", "markdown_table", "plot_curves", "summarise"]

TABLE_COLUMNS = (
    "method",
    "episodes",
    "models",
    "mde_mm",
    "mde_mm_std",
    "mde_mm_ci95",
    "max_mm",
    "max_mm_std",
    "max_mm_ci95",
    "collisions",
    "success",
    "success_lo",
    "success_hi",
    "formation_success",
    "formation_success_lo",
    "formation_success_hi",
    "return",
    "time_s",
)


def markdown_table(summary: Sequence[Mapping[str, Any]]) -> str:
    """The summary as a Markdown table (MDE = RMS distance error, mean over pairs)."""
    lines = [
        "| method | models × episodes | MDE RMS [mm] | MAX [mm] | collisions / episode | success [95 % CI] "
        "| + formation back [95 % CI] | episode time [s] | return |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]

    def rate(r: Mapping[str, Any], key: str) -> str:
        if not math.isfinite(float(r.get(key, math.nan))):
            return "-"
        return f"{100 * r[key]:.0f}% [{100 * r[key + '_lo']:.0f}, {100 * r[key + '_hi']:.0f}]"

    for r in summary:
        n = f"{r['models']} × {r['episodes'] // r['models']}" if r.get("models", 0) > 1 else f"{r['episodes']}"
        lines.append(
            f"| {r['method']} | {n} | {r['mde_mm']:.1f} ± {r['mde_mm_ci95']:.1f} | "
            f"{r['max_mm']:.1f} ± {r['max_mm_ci95']:.1f} | {r['collisions']:.2f} | {rate(r, 'success')} | "
            f"{rate(r, 'formation_success')} | {r['time_s']:.1f} | {r['return']:.4f} |"
        )
    lines.append("")
    lines.append("± = 95 % Student-t interval of the mean (over training seeds where models > 1, else over "
                 "episodes); success: no collision and, with a goal, the leader reached it; + formation back: "
                 f"also every final pairwise distance within {FORMATION_TOLERANCE} m of nominal (the navigator's "
                 "criterion, issue 10); Wilson 95 % intervals over episodes.")
    return "\n".join(lines) + "\n"


def write_csv(path: Path, rows: Sequence[Mapping[str, Any]]) -> None:
    with atomic_path(path) as tmp, tmp.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def read_episodes(path: str | Path) -> list[dict[str, Any]]:
    """The rows of an ``NAME_episodes.csv`` written by this script, with their types restored."""
    if not Path(path).is_file():
        raise ConfigError(f"--add-episodes: {str(path)!r} does not exist")
    types = {"seed": int, "collisions": int, "steps": int, "success": lambda v: v == "True",
             "formation_success": lambda v: v == "True"}
    rows = []
    for r in read_csv(path):
        rows.append({k: types.get(k, float)(v) if k not in ("method", "model") else v for k, v in r.items()})
    return rows


def read_csv(path: str | Path) -> list[dict[str, str]]:
    with Path(path).open(newline="") as fh:
        return list(csv.DictReader(fh))


# --------------------------------------------------------------------------------------------
# curves
# --------------------------------------------------------------------------------------------
def plot_curves(
    curves: Sequence[tuple[str, str | Path]],
    out_png: str | Path,
    baselines: Sequence[Mapping[str, Any]] = (),
    title: str = "",
) -> Path:
    """Learning curves (held-out MDE and MAX [mm] vs environment steps) with scripted baselines as lines.

    ``curves``: (label, path of a run's ``eval_curve.csv``); ``baselines``: summary rows to draw flat.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import EngFormatter

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), dpi=90)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (label, path) in enumerate(curves):
        rows = read_csv(path)
        x = np.array([float(r["timesteps"]) for r in rows])
        for ax, key in zip(axes, ("mde_mm", "max_mm")):
            ax.plot(
                x, [float(r[key]) for r in rows], "o-", color=colours[k % len(colours)], label=label, ms=3
            )
    for k, b in enumerate(baselines):
        for ax, key in zip(axes, ("mde_mm", "max_mm")):
            ax.axhline(
                float(b[key]),
                ls="--",
                lw=1,
                color=colours[(k + len(curves)) % len(colours)],
                label=f"{b['method']}",
            )
    for ax, name in zip(axes, ("MDE (RMS, mean over pairs) [mm]", "MAX [mm]")):
        ax.set_xlabel("environment steps (agent transitions)")
        ax.xaxis.set_major_formatter(EngFormatter(sep=""))  # 200k, not 200000 (labels would collide)
        ax.set_ylabel(name)
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
    # one legend for both panels, below them: never over a curve
    handles, labels = axes[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.02), ncol=min(4, len(handles)),
                   fontsize=8, frameon=False)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out_png) as tmp:
        fig.savefig(tmp, format="png", bbox_inches="tight")
    plt.close(fig)
    return out_png


# --------------------------------------------------------------------------------------------
# driver
# --------------------------------------------------------------------------------------------
def evaluate(
    cfg: Mapping[str, Any],
    models: Sequence[tuple[str, str | Path]],
    scripted: Sequence[str],
    seeds: Sequence[int],
    extra_overrides: Mapping[str, Any] | None = None,
    scripted_leader: str | None = None,
    log: bool = True,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Episode rows for every (method, seed).

    Args:
        cfg: a training config (:func:`train.load_config`): its evaluation scenario, learning
            agents and scripted policies are used.
        models: (label, path) of saved models.
        scripted: registered policy names that replace the model in the learning agents' roles.
        seeds: held-out seeds (the same for every method).
        extra_overrides: more scenario overrides (e.g. ``max_cycles`` for a quick run).
        scripted_leader: leader policy for the scripted rows (default: the config's).
        log: print one line per episode (above the bar). progress: a bar with the count of episodes
            and an ETA on stderr.
    """
    scenario, overrides = eval_scenario(cfg)
    check_eval_worlds(cfg)
    extra = dict(extra_overrides or {})
    scen_cfg = load_scenario(scenario, **{**overrides, **extra})
    has_goal = scen_cfg.task.goal is not None
    agents = agent_names(scen_cfg.n_robots)
    roles = resolve_learning_agents(agents, cfg["learning_agents"])
    common = {
        "policies": cfg.get("policies"),
        "leader_policy": cfg.get("leader_policy"),
        "policy_params": cfg.get("policy_params"),
    }
    rows = []
    jobs = [(label, path, None) for label, path in models] + [(name, None, name) for name in scripted]
    with Progress(len(jobs) * len(seeds), enabled=progress, desc="evaluate", unit="episode") as bar:
        for label, path, name in jobs:
            if name is None:
                model, pol, who = load_model(path, cfg["algo"]), common, roles
            else:
                model, pol, who = None, dict(common), []
                mapping = dict(pol["policies"]) if isinstance(pol["policies"], Mapping) else {}
                mapping.update({a: name for a in roles})
                pol["policies"] = mapping
                if scripted_leader is not None:
                    pol["leader_policy"] = scripted_leader
            for seed in seeds:
                t0 = time.perf_counter()
                world, ov = held_out_world(cfg, seed)
                summary = run_model_episode(model, world, seed, who, **pol, frame_stack=int(cfg["frame_stack"]),
                                            **{**ov, **extra})
                rows.append(episode_row(label, summary, roles, has_goal, str(path) if path is not None else ""))
                line = (f"  {label:>28s} seed {seed}: MDE {rows[-1]['mde_mm']:.1f} mm, "
                        f"MAX {rows[-1]['max_mm']:.1f} mm, collisions {rows[-1]['collisions']} "
                        f"({time.perf_counter() - t0:.1f} s)")
                if log:
                    bar.write(line)
                bar.update(f"{label} seed {seed}")
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", required=True, help="training config YAML (scenario, agents, observation)")
    ap.add_argument(
        "--model", action="append", default=[], metavar="[LABEL=]PATH", help="saved model (repeatable)"
    )
    ap.add_argument("--scripted", action="extend", nargs="+", default=[], help="scripted follower policies to compare")
    ap.add_argument(
        "--scripted-leader", default=None, help="leader policy of the scripted rows (default: config)"
    )
    ap.add_argument("--seeds", nargs="+", default=None,
                    help="held-out seeds, e.g. 100-109 or 100 101 (default: the config's eval.test_seeds)")
    ap.add_argument("--max-cycles", type=int, default=None, help="override the episode length (quick runs)")
    ap.add_argument("--out", default="outputs/rl_eval", help="output folder")
    ap.add_argument("--name", default="eval", help="file name stem")
    ap.add_argument(
        "--curves",
        action="append",
        default=[],
        metavar="[LABEL=]CSV",
        help="eval_curve.csv of a run, plotted against steps (repeatable)",
    )
    ap.add_argument(
        "--add-episodes",
        action="append",
        default=[],
        metavar="CSV",
        help="episode rows of an earlier run of this script (its NAME_episodes.csv) to pool with this one's, "
        "e.g. the other training seeds of a method evaluated on the same seeds (repeatable)",
    )
    ap.add_argument("--title", default="", help="plot title")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)

    cfg = load_config(args.config)
    models = [
        tuple(m.split("=", 1)) if "=" in m else (f"{cfg['algo'].upper()} {Path(m).parent.name}", m)
        for m in args.model
    ]
    extra = {"max_cycles": args.max_cycles} if args.max_cycles else {}
    seeds = parse_seeds(args.seeds) if args.seeds else list(cfg["eval"]["test_seeds"])
    if not seeds:
        raise ConfigError(f"no seeds: pass --seeds or set eval.test_seeds in {args.config}")
    overlap = sorted(set(seeds) & set(cfg["eval"]["seeds"]))
    if overlap:
        print(f"warning: seeds {overlap} are validation seeds of {args.config} (eval.seeds), not held out")
    print(f"evaluating {len(models)} model(s) and {len(args.scripted)} scripted policies on seeds {seeds}")
    rows = evaluate(cfg, models, args.scripted, seeds, extra, args.scripted_leader, progress=not args.no_progress)
    rows = [r for path in args.add_episodes for r in read_episodes(path)] + rows
    summary = summarise(rows)
    out = Path(args.out)
    write_csv(out / f"{args.name}_episodes.csv", rows)
    write_csv(out / f"{args.name}_table.csv", [{k: r[k] for k in TABLE_COLUMNS} for r in summary])
    table = markdown_table(summary)
    pooled = [r["method"] for r in summary if r["models"] > 1]
    if pooled:  # one row per training seed as well: NAME_by_model.csv
        per = summarise([{**r, "method": f"{r['method']} [{r['model']}]"} for r in rows if r["method"] in pooled])
        write_csv(out / f"{args.name}_by_model.csv", [{k: r[k] for k in TABLE_COLUMNS} for r in per])
        table += "\nPer training seed (interval over its episodes):\n\n" + markdown_table(per)
    atomic_write_text(out / f"{args.name}_table.md", table)
    print(table)
    if args.curves:
        curves = [tuple(c.split("=", 1)) if "=" in c else (Path(c).parent.name, c) for c in args.curves]
        scripted_rows = [r for r in summary if r["models"] == 0]  # scripted rows, pooled ones included
        png = plot_curves(curves, out / f"{args.name}_curves.png", scripted_rows, args.title)
        print(f"curves: {png}")
    return 0 if all(math.isfinite(r["mde_mm"]) for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
