"""Do learned followers close in on a stopped leader? Run saved models in one training variant of a config.

For analysis only (docs/rl.md §7 (b)). Runs every ``--model`` deterministically in ``--worlds`` batched
worlds of training variant ``--variant`` of ``--config`` (for ``fujimori_ppo_stage3_r8.yaml`` variant 3:
the late-phase worlds, the formation jittered by up to 0.4 m / 20 deg at the end of the course, the
leader 0.2 m before its goal) from one reset seed (``--config`` is the models' training config: its
``frame_stack`` is applied), the same worlds for every model, and prints and
writes, per world, the largest |pair distance - nominal| [m] (ground truth, the navigator's criterion
is <= 0.2 m) at the start and at the listed times [s] (NaN after a world ended), and whether it collided.

Usage::

    python baselines/late_phase_check.py --config baselines/configs/fujimori_ppo_stage3_r8.yaml --variant 3 \\
        --model "stage 2=baselines/models/fujimori_ppo_stage2.zip" --seed 12345 --out docs/results/rl/x.csv
"""

from __future__ import annotations

import argparse
import csv
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for p in (ROOT, Path(__file__).resolve().parent):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from rl_common import FrameStackModel, load_config, load_model, train_world  # noqa: E402

from formation_env.errors import ConfigError  # noqa: E402
from formation_env.files import atomic_path  # noqa: E402
from formation_env.progress import Progress  # noqa: E402

TIMES_S = (0.0, 5.0, 15.0, 29.0)


def run(cfg: dict, variant: int, path: str, worlds: int, seed: int, times_s: Sequence[float]) -> dict[str, np.ndarray]:
    """(worlds,) largest pair error [m] at each of ``times_s`` (key ``e_<t>s``) and ``collided`` (bool)."""
    from formation_env.wrappers import FormationVecEnv

    variants = cfg["train_variants"]
    if not 0 <= variant < len(variants):
        raise ConfigError(f"--variant must be in [0, {len(variants) - 1}] for this config, got {variant}")
    scenario, ov = train_world(cfg, variants[variant])
    env = FormationVecEnv(scenario, num_worlds=worlds, learning_agents=cfg["learning_agents"],
                          policies=cfg["policies"], leader_policy=cfg["leader_policy"],
                          policy_params=cfg["policy_params"], **ov)
    model = load_model(path, cfg["algo"])
    if int(cfg["frame_stack"]) > 1:  # the config is the model's own: it stacks as it was trained
        model = FrameStackModel(model, int(cfg["frame_stack"]))
    env.seed(seed)
    obs = env.reset()
    dt = float(env.params.dt)
    steps = {int(round(t / dt)): t for t in times_s}
    if max(steps) >= int(env.params.max_cycles):
        raise ConfigError(f"the last time {max(times_s)} s must end before the episode ({env.params.max_cycles} steps)")
    out: dict[str, np.ndarray] = {}
    collided = np.zeros(worlds, dtype=bool)
    ended = np.zeros(worlds, dtype=bool)  # a collision ends (and auto-resets) a world: NaN from then on
    for k in range(max(steps) + 1):
        if k in steps:
            out[f"e_{steps[k]:g}s"] = np.where(ended, np.nan, np.abs(env.benv.state.pair_error).max(axis=(1, 2)))
        if k == max(steps):
            break
        action, _ = model.predict(obs, deterministic=True)
        obs, _, done, infos = env.step(action)
        for b in np.flatnonzero(np.asarray(done).reshape(worlds, -1).any(-1)):
            if not ended[b]:
                collided[b] = bool(infos[b * env.n_learning]["metrics"]["collisions"])
            ended[b] = True
    out["collided"] = collided
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", required=True)
    ap.add_argument("--variant", type=int, required=True, help="index into the config's train_variants")
    ap.add_argument("--model", action="append", required=True, metavar="NAME=PATH")
    ap.add_argument("--worlds", type=int, default=8)
    ap.add_argument("--seed", type=int, default=12345)
    ap.add_argument("--out", default=None, help="CSV: one row per (model, world)")
    args = ap.parse_args(argv)
    cfg = load_config(args.config)
    rows = []
    with Progress(len(args.model), True, desc="late-phase check", unit="model") as bar:
        for spec in args.model:
            if "=" not in spec:
                raise ConfigError(f"--model must be NAME=PATH, got {spec!r}")
            name, path = spec.split("=", 1)
            res = run(cfg, args.variant, path, args.worlds, args.seed, TIMES_S)
            keys = [k for k in res if k != "collided"]
            bar.write(f"{name}: " + "; ".join(
                f"{k[2:]} median {np.nanmedian(res[k]):.2f} m ({np.nanmin(res[k]):.2f}-{np.nanmax(res[k]):.2f}), "
                f"<= 0.2 m: {int((res[k] <= 0.2).sum())}/{args.worlds}" for k in keys)
                + f"; collided {int(res['collided'].sum())}/{args.worlds}")
            for b in range(args.worlds):
                rows.append({"model": name, "world": b, **{k: round(float(res[k][b]), 4) for k in keys},
                             "collided": bool(res["collided"][b])})
            bar.update(name)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(Path(args.out)) as tmp, tmp.open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
