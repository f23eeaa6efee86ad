"""Train BenchMARL's MAPPO (or IPPO) on a packaged scenario for a few iterations.

The task is :class:`formation_env.benchmarl.FormationTask` (the native batched TorchRL env: B
worlds per call, groups ``leader`` and ``followers``). BenchMARL 1.5 pins TorchRL 0.11, so it
lives in its own venv (docs/rl.md)::

    python -m venv venv-benchmarl && . venv-benchmarl/bin/activate
    pip install torch==2.13.0 torchvision==0.28.0 && pip install -e ".[benchmarl]"
    python examples/benchmarl_mappo.py                      # MAPPO, recker2020_lissajous6, 3 iterations
    python examples/benchmarl_mappo.py --algorithm ippo --iterations 10 --worlds 32

This is a wiring demonstration, not a tuned baseline (the tuned baselines are SB3's, docs/rl.md).
It prints one line per iteration (frames so far, mean episode return over the collected episodes)
and writes BenchMARL's CSV logs under ``--out``.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

os.environ.setdefault("MPLBACKEND", "Agg")

try:  # the callback base class; without BenchMARL, build_experiment reports the install command
    from benchmarl.experiment.callback import Callback
except ImportError:
    Callback = object  # type: ignore[assignment,misc]

BENCHMARL_INSTALL = 'pip install torch==2.13.0 torchvision==0.28.0 && pip install -e ".[benchmarl]"  (its own venv)'


def build_experiment(scenario: str = "recker2020_lissajous6", algorithm: str = "mappo", iterations: int = 3,
                     worlds: int = 8, max_cycles: int = 100, seed: int = 0, out: str | Path = "outputs/benchmarl",
                     hidden: int = 64) -> Any:
    """A BenchMARL ``Experiment``: ``iterations`` iterations of ``worlds * max_cycles`` frames each, CPU,
    CSV logger, one evaluation of 2 episodes at the end, no checkpoints, no rendering."""
    try:
        from benchmarl.algorithms import IppoConfig, MappoConfig
        from benchmarl.experiment import Experiment, ExperimentConfig
        from benchmarl.models.mlp import MlpConfig
    except ImportError as exc:
        from formation_env.errors import DependencyNotInstalled

        raise DependencyNotInstalled(
            f"BenchMARL is not installed ({exc}); install it with: {BENCHMARL_INSTALL}"
        ) from exc
    import torch

    from formation_env.benchmarl import FormationTask

    task = FormationTask[scenario.upper()].get_task(config={"max_cycles": max_cycles})
    algo = {"mappo": MappoConfig, "ippo": IppoConfig}[algorithm].get_from_yaml()
    model = MlpConfig(num_cells=[hidden, hidden], activation_class=torch.nn.Tanh, layer_class=torch.nn.Linear)
    cfg = ExperimentConfig.get_from_yaml()
    frames = worlds * max_cycles
    cfg.sampling_device = cfg.train_device = cfg.buffer_device = "cpu"
    cfg.max_n_iters, cfg.max_n_frames = iterations, None
    cfg.on_policy_collected_frames_per_batch = frames
    cfg.on_policy_n_envs_per_worker = worlds
    cfg.on_policy_n_minibatch_iters = 2
    cfg.on_policy_minibatch_size = max(1, frames // 4)
    cfg.evaluation, cfg.render = True, False
    cfg.evaluation_interval, cfg.evaluation_episodes = frames * iterations, 2
    cfg.loggers, cfg.create_json = ["csv"], True
    cfg.checkpoint_interval, cfg.checkpoint_at_end = 0, False
    cfg.lr = 3e-4
    Path(out).mkdir(parents=True, exist_ok=True)
    cfg.save_folder = str(Path(out).resolve())
    return Experiment(task=task, algorithm_config=algo, model_config=model, critic_model_config=model,
                      seed=seed, config=cfg, callbacks=[IterationPrinter()])


class IterationPrinter(Callback):
    """BenchMARL callback: one line per iteration (frames so far, episodes ended, mean episode return)."""

    def __init__(self) -> None:
        super().__init__()
        self.history: list[dict[str, float]] = []

    def on_batch_collected(self, batch: Any) -> None:
        exp = self.experiment
        rec = {"iteration": exp.n_iters_performed + 1, "frames": exp.total_frames,
               "episodes": int(batch.get(("next", "done")).sum()), "mean_return": float(exp.mean_return)}
        self.history.append(rec)
        print(f"iteration {rec['iteration']}: frames {rec['frames']}, episodes {rec['episodes']}, "
              f"mean return {rec['mean_return']:.4f}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="recker2020_lissajous6")
    ap.add_argument("--algorithm", choices=["mappo", "ippo"], default="mappo")
    ap.add_argument("--iterations", type=int, default=3)
    ap.add_argument("--worlds", type=int, default=8, help="B, worlds stepped together")
    ap.add_argument("--max-cycles", type=int, default=100, help="episode length (steps)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="outputs/benchmarl")
    args = ap.parse_args()
    try:
        exp = build_experiment(args.scenario, args.algorithm, args.iterations, args.worlds, args.max_cycles,
                               args.seed, args.out)
    except ImportError as exc:
        raise SystemExit(f"error: {exc}") from None
    exp.run()
    print(f"done: {exp.n_iters_performed} iterations, {exp.total_frames} frames; logs in {exp.folder_name}")


if __name__ == "__main__":
    main()
