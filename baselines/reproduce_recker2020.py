"""Reproduce Recker, Heinrich & Raatz (CIRPe 2020): l-psi vs Cartesian formation control.

Writes into ``--out`` (default ``outputs/recker2020``):

* ``fig5_max.png``, ``fig6_mde.png``: 6x6 MAX and MDE matrices [mm] of l-psi and Cartesian control
  on ``recker2020_lissajous6`` (one Lissajous period), annotated heatmaps like the paper's Fig. 5/6.
  MDE is reported as RMS, sqrt(mean(Delta l^2)) in mm (the paper's Eq. 26 prints a mean square but
  tabulates mm; seed fact R8).
* ``fig7_boxplot.png``: pooled Delta l_ij of all pairs and steps for I (target from the leader's
  estimated pose, Cartesian with input filter), II (target from the leader's desired trajectory,
  with filter), III (as I without the input filter), under the EKF pose source (noisy leader
  velocity), Cartesian control with the closed-form feed-forward whose leader accelerations are
  differentiated from the (filtered, N = 20) leader velocity.
* ``odometry_vs_ekf.png``: inter-robot distance drift (mean and max |Delta l_ij| over pairs) over
  time on the Lissajous with odometry-only and EKF estimates, with collision counts.
* ``path4_drift.png``: Delta l between robots 1 and 2 (and all pairs) over distance travelled on
  the ~45.6 m planned path (``recker2020_path4`` with the ``planned`` leader path), EKF and odometry.
* ``table.md``, ``results.json``: the paper's numbers next to ours, and the settings used.

Settings: MiR200 robots, dt = 0.05 s, gains l-psi alpha1 = 1, alpha2 = 4, d = 0.3 m; Cartesian
(k_x, k_y, k_phi) = (7, 12, 1). Sensor noise: the core's odometry/IMU/EKF defaults
(formation_env/odometry.py, printed into the table), tuned there so that the fused drift over
45.6 m is of the paper's order.

Usage: ``python baselines/reproduce_recker2020.py [--out DIR] [--seeds N] [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import formation_env  # noqa: E402
from formation_env.config import SCENARIO_DIR  # noqa: E402

# Paper values (Fig. 5 and 6), mm; rows/cols: leader, robot 1..5.
PAPER_MAX = {
    "l-psi": [
        [0, 49.4, 82, 48.1, 52.3, 56],
        [49.4, 0, 68.9, 72, 59.6, 66.7],
        [82, 68.9, 0, 73.8, 90.5, 68.2],
        [48.1, 72, 73.8, 0, 48.7, 31],
        [52.3, 59.6, 90.5, 48.7, 0, 36.5],
        [56, 66.7, 68.2, 31, 36.5, 0],
    ],
    "cartesian": [
        [0, 46, 42.3, 58.8, 40.3, 52.5],
        [46, 0, 38.9, 58.7, 39.5, 44.7],
        [42.3, 38.9, 0, 37.8, 78.1, 62.5],
        [58.8, 58.7, 37.8, 0, 30.9, 22.4],
        [40.3, 39.5, 78.1, 30.9, 0, 32],
        [52.5, 44.7, 62.5, 22.4, 32, 0],
    ],
}
PAPER_MDE = {
    "l-psi": [
        [0, 16.3, 25.9, 21.2, 21.5, 19.3],
        [16.3, 0, 25.9, 36.5, 33.9, 34.8],
        [25.9, 25.9, 0, 31.4, 40.6, 31],
        [21.2, 36.5, 31.4, 0, 16.7, 7.5],
        [21.5, 33.9, 40.6, 16.7, 0, 15.6],
        [19.3, 34.8, 31, 7.5, 15.6, 0],
    ],
    "cartesian": [
        [0, 16.6, 17.2, 14.8, 8.6, 13.9],
        [16.6, 0, 9, 17, 13.5, 12.5],
        [17.2, 9, 0, 14.7, 15.1, 10.5],
        [14.8, 17, 14.7, 0, 10.6, 7.2],
        [8.6, 13.5, 15.1, 10.6, 0, 9.7],
        [13.9, 12.5, 10.5, 7.2, 9.7, 0],
    ],
}
LABELS6 = ["leader", "robot 1", "robot 2", "robot 3", "robot 4", "robot 5"]

# Policy configurations (the blocks of Fig. 2).
LAWS = {
    "l-psi": ("l-psi", {}),
    "cartesian": ("cartesian", {"feedforward": "closed_form", "filter_window": 20}),
}
CASES = {
    "I": ("cartesian", {"source": "actual", "feedforward": "closed_form", "filter_window": 20}),
    "II": ("cartesian", {"source": "reference", "feedforward": "closed_form", "filter_window": 20}),
    "III": ("cartesian", {"source": "actual", "feedforward": "closed_form", "filter_window": 1}),
}


def _offdiag_mean(m: np.ndarray) -> float:
    n = m.shape[0]
    return float(m[~np.eye(n, dtype=bool)].mean())


def run(scenario: Any, law: str, params: dict, seed: int, **overrides: Any) -> Any:
    """One episode of ``scenario`` with every follower running ``law`` with ``params``."""
    return formation_env.run_episode(scenario, law, seed=seed, policy_params={law: params}, **overrides)


def path4_scenario() -> dict:
    """``recker2020_path4`` with the ~45.6 m planned path as the leader trajectory (mapping form)."""
    import yaml

    from formation_env.trajectories import make_trajectory

    spec = yaml.safe_load((SCENARIO_DIR / "recker2020_path4.yaml").read_text())
    traj = {"type": "planned", "map": "recker_hall", "speed": 0.25}
    spec.setdefault("task", {})["trajectory"] = traj
    leader = spec["robots"]["leader"]
    duration = make_trajectory(traj, np.zeros(3)).duration
    spec["max_cycles"] = int(np.ceil(duration / float(spec.get("dt", 0.05))))
    # keep the formation inside the arena: the path spans about 21 m x 20 m from its start
    leader.setdefault("start", [-10.0, 9.0])
    if spec.get("arena"):
        a = spec["arena"]
        sx, sy = leader["start"]
        need = (sx - 3.0 >= a["x_min"]) and (sx + 24.0 <= a["x_max"]) and (sy - 23.0 >= a["y_min"])
        if not need:
            leader["start"] = [-10.0, 9.0]
            leader["start_heading_deg"] = 0.0
    return spec


def heatmaps(mats: dict[str, np.ndarray], paper: dict, title: str, path: Path, vmax: float) -> None:
    fig, axes = plt.subplots(2, 2, figsize=(12, 10.5))
    for col, law in enumerate(("l-psi", "cartesian")):
        for row, (name, m) in enumerate((("ours", mats[law]), ("paper", np.array(paper[law])))):
            ax = axes[row, col]
            im = ax.imshow(m, cmap="viridis", vmin=0, vmax=vmax)
            for i in range(m.shape[0]):
                for j in range(m.shape[1]):
                    ax.text(
                        j,
                        i,
                        f"{m[i, j]:.1f}",
                        ha="center",
                        va="center",
                        color="white" if m[i, j] < 0.6 * vmax else "black",
                        fontsize=8,
                    )
            ax.set_xticks(range(6), LABELS6, rotation=45, fontsize=8)
            ax.set_yticks(range(6), LABELS6, fontsize=8)
            ax.set_title(f"{law} ({name}) [mm], mean {_offdiag_mean(m):.1f}")
            fig.colorbar(im, ax=ax, fraction=0.046)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def pooled_pair_errors(result: Any) -> np.ndarray:
    pe = result.log.pair_error
    n = pe.shape[1]
    iu = np.triu_indices(n, 1)
    return pe[:, iu[0], iu[1]].ravel()


def pair_stats_over_time(result: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    pe = np.abs(result.log.pair_error)
    n = pe.shape[1]
    iu = np.triu_indices(n, 1)
    vals = pe[:, iu[0], iu[1]]
    return result.log.time, vals.mean(axis=1), vals.max(axis=1)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="outputs/recker2020", help="output directory")
    ap.add_argument("--seeds", type=int, default=3, help="seeds for the noisy runs (drift statistics)")
    ap.add_argument("--seed", type=int, default=0, help="first seed")
    ap.add_argument("--quick", action="store_true", help="shorter runs (smoke test; numbers not comparable)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    quick = {"max_cycles": 600} if args.quick else {}
    seeds = list(range(args.seed, args.seed + max(args.seeds, 1)))
    res: dict[str, Any] = {"settings": {"laws": LAWS, "cases": CASES, "seeds": seeds, "quick": args.quick}}
    try:
        import dataclasses

        from formation_env.odometry import OdometryParams

        res["settings"]["odometry_defaults"] = {
            f.name: f.default
            for f in dataclasses.fields(OdometryParams)
            if isinstance(f.default, (int, float)) and not isinstance(f.default, bool)
        }
    except Exception as exc:  # pragma: no cover - informative only
        res["settings"]["odometry_defaults"] = f"unavailable: {exc}"

    # ---------------------------------------------------------------- Fig. 5/6
    fig56: dict[str, dict[str, Any]] = {}
    for source in ("ground_truth", "ekf"):
        mats_max, mats_mde, summary = {}, {}, {}
        for law, (name, params) in LAWS.items():
            per_seed = [
                run("recker2020_lissajous6", name, params, s, pose_source=source, **quick)
                for s in (seeds if source != "ground_truth" else seeds[:1])
            ]
            mats_max[law] = 1e3 * np.mean([np.asarray(r.metrics["max_matrix"]) for r in per_seed], axis=0)
            mats_mde[law] = 1e3 * np.mean([np.asarray(r.metrics["mde_matrix"]) for r in per_seed], axis=0)
            summary[law] = {
                "max_mean_mm": _offdiag_mean(mats_max[law]),
                "max_peak_mm": float(mats_max[law].max()),
                "mde_mean_mm": _offdiag_mean(mats_mde[law]),
                "mde_peak_mm": float(mats_mde[law].max()),
                "collisions": int(np.sum([r.metrics["robot_collisions"] for r in per_seed])),
                "max_matrix_mm": mats_max[law].round(1).tolist(),
                "mde_matrix_mm": mats_mde[law].round(1).tolist(),
            }
        fig56[source] = summary
        tag = "" if source == "ground_truth" else "_ekf"
        heatmaps(
            mats_max,
            PAPER_MAX,
            f"MAX |Delta l_ij| on the Lissajous, pose source {source} (Fig. 5)",
            out / f"fig5_max{tag}.png",
            vmax=100.0,
        )
        heatmaps(
            mats_mde,
            PAPER_MDE,
            f"MDE (RMS Delta l_ij) on the Lissajous, pose source {source} (Fig. 6)",
            out / f"fig6_mde{tag}.png",
            vmax=max(25.0, float(max(m.max() for m in mats_mde.values()))),
        )
    res["fig56"] = fig56

    # ---------------------------------------------------------------- Fig. 7
    fig7 = {}
    pooled = {}
    for case, (name, params) in CASES.items():
        vals = [
            pooled_pair_errors(run("recker2020_lissajous6", name, params, s, pose_source="ekf", **quick)) for s in seeds
        ]
        v = 1e3 * np.concatenate(vals)
        pooled[case] = v
        q1, med, q3 = np.percentile(v, [25, 50, 75])
        fig7[case] = {
            "median_mm": float(med),
            "iqr_mm": float(q3 - q1),
            "rms_mm": float(np.sqrt(np.mean(v**2))),
            "p1_mm": float(np.percentile(v, 1)),
            "p99_mm": float(np.percentile(v, 99)),
        }
    res["fig7"] = fig7
    fig, ax = plt.subplots(figsize=(6, 5))
    ax.boxplot([pooled[c] for c in CASES], tick_labels=list(CASES), showfliers=True, flierprops={"markersize": 1})
    ax.set_ylabel("Delta l_ij [mm]")
    ax.set_title(
        "Pooled Delta l_ij, 6 robots, Lissajous, EKF (Fig. 7)\n"
        "I: leader estimate, II: leader reference, III: no input filter"
    )
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "fig7_boxplot.png", dpi=110)
    plt.close(fig)

    # ---------------------------------------------------------------- odometry vs EKF (Lissajous)
    name, params = LAWS["cartesian"]
    drift = {}
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for source, color in (("odometry", "tab:red"), ("ekf", "tab:blue")):
        finals, collisions, first_hits = [], [], []
        for k, s in enumerate(seeds):
            r = run("recker2020_lissajous6", name, params, s, pose_source=source, **quick)
            t, mean_err, max_err = pair_stats_over_time(r)
            finals.append(float(mean_err[-1]))
            collisions.append(int(r.metrics["robot_collisions"]))
            # first time two robot centres are closer than the MiR200 body width (0.64 m): contact
            pos = r.log.true_pose[:, :, :2]
            dmin = np.min(
                np.linalg.norm(pos[:, :, None, :] - pos[:, None, :, :], axis=-1) + 1e3 * np.eye(pos.shape[1]),
                axis=(1, 2),
            )
            close = np.nonzero(dmin < 0.64)[0]
            first_hits.append(round(float(r.log.time[close[0]]), 1) if len(close) else None)
            ax.plot(t, 1e3 * mean_err, color=color, alpha=0.8, lw=1, label=f"{source} mean |dl|" if k == 0 else None)
            ax.plot(
                t,
                1e3 * max_err,
                color=color,
                alpha=0.4,
                lw=0.8,
                ls="--",
                label=f"{source} max |dl|" if k == 0 else None,
            )
        drift[source] = {
            "final_mean_abs_dl_mm": 1e3 * float(np.mean(finals)),
            "robot_collisions": collisions,
            "first_collision_s": first_hits,
            "duration_s": float(t[-1]),
        }
    ax.set_xlabel("time [s]")
    ax.set_ylabel("|Delta l_ij| [mm]")
    ax.set_yscale("log")
    ax.set_title("Inter-robot distance drift, Cartesian control, Lissajous (6 robots)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "odometry_vs_ekf.png", dpi=110)
    plt.close(fig)
    res["lissajous_drift"] = drift

    # ---------------------------------------------------------------- 45.6 m path
    scen = path4_scenario()
    if args.quick:
        scen["max_cycles"] = 600
    path = {}
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for source, color in (("ekf", "tab:blue"), ("odometry", "tab:red"), ("ground_truth", "black")):
        finals12, finals_all = [], []
        for k, s in enumerate(seeds if source != "ground_truth" else seeds[:1]):
            r = run(scen, "cartesian", {"feedforward": "closed_form", "filter_window": 20}, s, pose_source=source)
            pose = r.log.true_pose
            dist = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pose[:, 0, :2], axis=0), axis=1))])
            dl12 = r.log.pair_error[:, 1, 2]
            tail = max(1, int(5.0 / r.log.dt))
            finals12.append(float(np.mean(np.abs(dl12[-tail:]))))
            pe = np.abs(r.log.pair_error)
            iu = np.triu_indices(pe.shape[1], 1)
            finals_all.append(float(np.mean(pe[-tail:, iu[0], iu[1]])))
            ax.plot(dist, 1e3 * dl12, color=color, lw=1, alpha=0.8, label=f"{source}, robots 1-2" if k == 0 else None)
        path[source] = {
            "final_abs_dl12_mm": 1e3 * float(np.mean(finals12)),
            "final_abs_dl12_mm_per_seed": [round(1e3 * f, 1) for f in finals12],
            "final_mean_abs_dl_all_pairs_mm": 1e3 * float(np.mean(finals_all)),
            "path_length_m": float(dist[-1]),
        }
    ax.axhline(78.0, color="gray", ls=":", label="paper: 78 mm (EKF, after 45.6 m)")
    ax.axhline(-78.0, color="gray", ls=":")
    ax.set_xlabel("distance travelled by the leader [m]")
    ax.set_ylabel("Delta l_12 [mm]")
    ax.set_title("Drift between robots 1 and 2, 4-robot square, planned ~45.6 m path")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "path4_drift.png", dpi=110)
    plt.close(fig)
    res["path4"] = path

    # ---------------------------------------------------------------- table
    gt = fig56["ground_truth"]
    ek = fig56["ekf"]
    rows = [
        ("MAX peak l-psi [mm] (Fig. 5)", 90.5, gt["l-psi"]["max_peak_mm"], ek["l-psi"]["max_peak_mm"]),
        ("MAX peak Cartesian [mm] (Fig. 5)", 78.1, gt["cartesian"]["max_peak_mm"], ek["cartesian"]["max_peak_mm"]),
        (
            "MAX mean l-psi [mm]",
            _offdiag_mean(np.array(PAPER_MAX["l-psi"])),
            gt["l-psi"]["max_mean_mm"],
            ek["l-psi"]["max_mean_mm"],
        ),
        (
            "MAX mean Cartesian [mm]",
            _offdiag_mean(np.array(PAPER_MAX["cartesian"])),
            gt["cartesian"]["max_mean_mm"],
            ek["cartesian"]["max_mean_mm"],
        ),
        (
            "MDE mean l-psi [mm] (Fig. 6)",
            _offdiag_mean(np.array(PAPER_MDE["l-psi"])),
            gt["l-psi"]["mde_mean_mm"],
            ek["l-psi"]["mde_mean_mm"],
        ),
        (
            "MDE mean Cartesian [mm] (Fig. 6)",
            _offdiag_mean(np.array(PAPER_MDE["cartesian"])),
            gt["cartesian"]["mde_mean_mm"],
            ek["cartesian"]["mde_mean_mm"],
        ),
        (
            "MDE ratio Cartesian / l-psi",
            _offdiag_mean(np.array(PAPER_MDE["cartesian"])) / _offdiag_mean(np.array(PAPER_MDE["l-psi"])),
            gt["cartesian"]["mde_mean_mm"] / gt["l-psi"]["mde_mean_mm"],
            ek["cartesian"]["mde_mean_mm"] / ek["l-psi"]["mde_mean_mm"],
        ),
    ]
    lines = [
        "# Recker et al. 2020 reproduction",
        "",
        f"seeds {seeds}; quick={args.quick}; wall time {time.time() - t0:.0f} s",
        "",
        "| quantity | paper | ours (ground truth) | ours (EKF) |",
        "|---|---|---|---|",
    ]
    lines += [f"| {a} | {b:.2f} | {c:.2f} | {d:.2f} |" for a, b, c, d in rows]
    lines += [
        "",
        "| Fig. 7 case (EKF) | paper | ours median [mm] | IQR [mm] | RMS [mm] |",
        "|---|---|---|---|---|",
    ]
    paper7 = {"I": "wider than II", "II": "best", "III": "worst (no input filter)"}
    lines += [
        f"| {c} | {paper7[c]} | {fig7[c]['median_mm']:.1f} | {fig7[c]['iqr_mm']:.1f} | {fig7[c]['rms_mm']:.1f} |"
        for c in CASES
    ]
    lines += [
        "",
        "| Lissajous, Cartesian | paper | ours final mean abs dl [mm] | robot collisions per seed "
        "| first contact [s] |",
        "|---|---|---|---|---|",
        "| odometry only | collide after ~3/4 of the period | "
        f"{drift['odometry']['final_mean_abs_dl_mm']:.1f} | "
        f"{drift['odometry']['robot_collisions']} | {drift['odometry']['first_collision_s']} |",
        f"| EKF | no collision | {drift['ekf']['final_mean_abs_dl_mm']:.1f} | {drift['ekf']['robot_collisions']} | "
        f"{drift['ekf']['first_collision_s']} |",
        "",
        "| 45.6 m path, 4 robots | paper | ours abs dl_12 at the end [mm] (per seed) | all pairs [mm] | length [m] |",
        "|---|---|---|---|---|",
    ]
    paper_path = {"ekf": "78 mm", "odometry": "-", "ground_truth": "-"}
    for source, v in path.items():
        lines.append(
            f"| {source} | {paper_path[source]} | {v['final_abs_dl12_mm']:.1f} "
            f"({v['final_abs_dl12_mm_per_seed']}) | {v['final_mean_abs_dl_all_pairs_mm']:.1f} | "
            f"{v['path_length_m']:.1f} |"
        )
    lines += ["", "Noise model (formation_env.odometry defaults):", "", f"`{res['settings']['odometry_defaults']}`"]
    table = "\n".join(lines)
    (out / "table.md").write_text(table + "\n")
    (out / "results.json").write_text(json.dumps(res, indent=1, default=str))
    print(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
