"""Copy the best trained model of a run into ``baselines/models/`` with its provenance.

Usage::

    python baselines/ship_model.py runs/lissajous_ppo [--name lissajous_ppo] [--out baselines/models]

Among the run's ``seed_*`` folders it takes the one with the lowest **validation** MDE
(``best_mde_mm`` of ``summary.json``, measured on ``eval.seeds``, never on the test seeds; with
``eval.select: success`` the highest validation success rate first, ``rl_common.selection_key``) and copies
its ``best_model.zip`` to ``<out>/<name>.zip``. Beside it, ``<name>.json`` holds the commit and library
versions the run started from, the resolved config, the seed, the steps, the wall and CPU times, and
the validation MDE of every seed. ``VecNormalize`` (when used) scales only the reward during training,
so no statistics are needed to run the policy.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from formation_env.errors import ConfigError  # noqa: E402
from formation_env.files import atomic_write_text  # noqa: E402

if str(Path(__file__).resolve().parent) not in sys.path:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
from rl_common import selection_key  # noqa: E402


def ship(run_root: str | Path, name: str, out: str | Path) -> dict[str, Any]:
    """Copy the lowest-validation-MDE seed's ``best_model.zip`` of ``run_root`` and write its metadata."""
    run_root = Path(run_root)
    seeds = sorted(p for p in run_root.glob("seed_*") if (p / "summary.json").is_file())
    if not seeds:
        raise ConfigError(f"run {str(run_root)!r} holds no seed_*/summary.json")
    summaries = {p: json.loads((p / "summary.json").read_text()) for p in seeds}
    select = str(summaries[seeds[0]].get("select", "mde"))

    def rank(p: Path) -> tuple[float, ...]:
        s = summaries[p]
        if s.get("best_mde_mm") is None:
            return (float("inf"), float("inf"))
        return selection_key({"mde_mm": s["best_mde_mm"], "success": s.get("best_success") or 0.0,
                              "formation_success": s.get("best_formation_success") or 0.0}, select)

    best = min(seeds, key=rank)
    s = summaries[best]
    cfg = yaml.safe_load((best / "config.yaml").read_text())
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(best / "best_model.zip", out / f"{name}.zip")
    meta = {
        "model": f"{name}.zip",
        "source": str(best / "best_model.zip"),
        "chosen_by": {
            "mde": "lowest validation MDE (eval.seeds) over the training seeds",
            "success": "highest validation success rate, then lowest validation MDE (eval.seeds), "
                       "over the training seeds",
            "formation_success": "highest validation rate of the navigator's criterion (success with every final "
                                 "pair within 0.2 m), then success, then lowest validation MDE (eval.seeds), "
                                 "over the training seeds",
        }[select],
        "commit": s.get("commit"),
        "versions": s.get("versions"),
        "seed": s["seed"],
        "timesteps": s["timesteps"],
        "learn_wall_s": s["learn_wall_s"],
        "learn_cpu_s": s.get("learn_cpu_s"),
        "steps_per_cpu_s": s.get("steps_per_cpu_s"),
        "stopped_by_budget": s.get("stopped_by_budget"),
        "best_validation_mde_mm": s.get("best_mde_mm"),
        "best_validation_success": s.get("best_success"),
        "best_validation_formation_success": s.get("best_formation_success"),
        "validation_mde_mm_by_seed": {int(summaries[p]["seed"]): summaries[p].get("best_mde_mm") for p in seeds},
        "vecnormalize": "reward only (norm_obs false): not needed to run the policy" if cfg.get("normalize_reward")
        else None,
        "config": cfg,
    }
    atomic_write_text(out / f"{name}.json", json.dumps(meta, indent=2) + "\n")
    return meta


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", help="run folder holding seed_* (e.g. runs/lissajous_ppo)")
    ap.add_argument("--name", default=None, help="model name (default: the run folder's name)")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "models"), help="output folder")
    args = ap.parse_args(argv)
    meta = ship(args.run, args.name or Path(args.run).name, args.out)
    print(json.dumps({k: v for k, v in meta.items() if k != "config"}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
