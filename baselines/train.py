"""Train a Stable-Baselines3 agent (PPO by default, SAC optional) on formation_env from a YAML config.

Usage::

    nice -n 10 python baselines/train.py baselines/configs/lissajous_ppo.yaml [--seed 0]
        [--total-steps N] [--out runs] [--no-progress] [--set key=value ...]

Config keys (defaults in :data:`DEFAULTS`; unknown keys are errors):

==================  ==========================================================================
``name``            run name; outputs go to ``<out>/<name>/seed_<seed>/``
``algo``            ``ppo`` or ``sac``
``view``            ``native`` (:class:`FormationVecEnv`, shared policy over B batched worlds),
                    ``supersuit`` (SuperSuit route, every agent learns) or ``follower``
                    (DummyVecEnv of the single-follower Gymnasium env)
``scenario``        packaged scenario name or YAML path
``learning_agents`` ``followers``, ``all``, or a list of agent ids
``policies``        scripted non-learning followers (name, or mapping agent -> name)
``leader_policy``   scripted leader (when it does not learn); default: the scenario's
``policy_params``   keyword arguments per agent or policy name
``observation``     scenario ``observation`` options (training **and** evaluation)
``reward``          scenario ``reward`` weights (training and evaluation returns)
``overrides``       other scenario overrides for training and evaluation
``train_variants``  list of extra override mappings; one batched env of ``num_worlds`` worlds per
                    variant, concatenated (e.g. a shorter, faster training version of the task)
``num_worlds``      B worlds per variant (``native``), copies (``supersuit``), envs (``follower``)
``seed``            seeds SB3 (torch, action sampling) and the training envs
``total_steps``     environment steps = agent transitions (SB3's ``total_timesteps``)
``torch_threads``   torch intra-op threads (1 keeps runs reproducible and leaves a core free)
``normalize_reward`` wrap in ``VecNormalize(norm_obs=False, norm_reward=True)`` (returns in logs
                    and evaluations stay raw)
``algo_kwargs``     keyword arguments of the SB3 algorithm (``policy_kwargs`` included)
``lr_schedule``     ``constant`` or ``linear`` (``algo_kwargs.learning_rate`` decays linearly to 0)
``policy_features`` ``none`` (plain MLP on the observation) or ``formation``
                    (:class:`formation_env.wrappers.FormationFeaturesExtractor`: a parameter-free
                    layer that appends the own-frame target error and feed-forward velocity
                    computed from the observation's leader and reference blocks)
``frame_stack``     n >= 1: the policy sees its last n observations, concatenated (SB3's
                    ``VecFrameStack`` in training, :class:`rl_common.FrameStackModel` in evaluations)
``formation_bonus`` ``{weight, tolerance, span}``: a terminal reward for ending a successful episode
                    in formation (``baselines/formation_bonus.py``; training only, ``native`` view)
``late_formation``  ``{weight [1/s], tolerance, span}``: its dense version, paid every step after the
                    leader reached its goal on the row's own pair error (same module; training only)
``init_model``      null, or a saved model (path; relative paths from the repository root) whose
                    policy weights start the training (a warm start; the optimiser and the
                    exploration noise ``log_std`` start fresh, from ``policy_kwargs.log_std_init``)
``eval``            ``every_steps``, ``seeds`` (held out), ``overrides`` (evaluation-only scenario
                    overrides, e.g. the real task when training on a variant), ``select``
                    (``best_model.zip`` = lowest validation MDE, ``mde``, or highest validation
                    success then lowest MDE, ``success``, or highest validation rate of the
                    navigator's criterion, then success, then MDE, ``formation_success``)
``checkpoint_every`` steps between checkpoints (0: none)
``wall_budget_s``   stop training (and save) after this many seconds (0: no limit)
``stop_after_steps`` stop (and save) at this many steps while the schedules still use
                    ``total_steps`` (0: off); set it to a budget-stopped run's ``timesteps`` to
                    reproduce that run exactly
==================  ==========================================================================

Outputs: ``config.yaml`` (resolved), ``tb/`` (TensorBoard), ``checkpoints/``, ``eval_curve.csv``
(held-out MDE/MAX [mm] vs steps), ``best_model.zip`` (lowest held-out MDE), ``final_model.zip``,
``summary.json`` (wall time, throughput, final evaluation). Same config and seed => same result
(on the same machine and library versions; torch runs single-threaded).
"""

from __future__ import annotations

import argparse
import copy
import csv
import json
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
if str(Path(__file__).resolve().parent) not in sys.path:
    sys.path.insert(0, str(Path(__file__).resolve().parent))

from rl_common import (  # noqa: E402
    DEFAULTS,
    episode_row,
    eval_scenario,
    held_out_world,
    init_model_path,
    load_config,
    run_model_episode,
    selection_key,
    summarise,
    train_overrides,
    train_world,
)

from formation_env.config import load_scenario  # noqa: E402
from formation_env.errors import ConfigError  # noqa: E402
from formation_env.files import atomic_path, atomic_write_text  # noqa: E402
from formation_env.progress import Progress  # noqa: E402

__all__ = ["DEFAULTS", "load_config", "train", "build_train_env", "build_model", "main"]

# --------------------------------------------------------------------------------------------
# envs and model
# --------------------------------------------------------------------------------------------
def build_train_env(cfg: Mapping[str, Any], seed: int) -> Any:
    """The SB3 VecEnv of the configured view (seeded for the first reset)."""
    from stable_baselines3.common.vec_env import VecCheckNan, VecFrameStack, VecMonitor, VecNormalize

    from formation_env import wrappers

    view = cfg["view"]
    if view == "native":
        worlds = [train_world(cfg, variant) for variant in cfg["train_variants"]]
        parts = [
            wrappers.FormationVecEnv(
                scenario,
                num_worlds=cfg["num_worlds"],
                learning_agents=cfg["learning_agents"],
                policies=cfg["policies"],
                leader_policy=cfg["leader_policy"],
                policy_params=cfg["policy_params"],
                **ov,
            )
            for scenario, ov in worlds
        ]
        if cfg["late_formation"]["weight"] > 0:  # reads each part's world state, so before concatenation
            from formation_bonus import late_formation_wrapper

            lf = cfg["late_formation"]
            parts = [late_formation_wrapper(p, float(lf["weight"]), float(lf["tolerance"]), float(lf["span"]))
                     for p in parts]
        env = parts[0] if len(parts) == 1 else wrappers.ConcatVecEnv(parts)
    elif view == "supersuit":
        if len(cfg["train_variants"]) != 1:
            raise ConfigError("config.view 'supersuit' takes one train variant")
        env = VecMonitor(
            wrappers.supersuit_vec_env(
                cfg["scenario"], cfg["num_worlds"], **train_overrides(cfg, cfg["train_variants"][0])
            )
        )
    else:
        if len(cfg["train_variants"]) != 1:
            raise ConfigError("config.view 'follower' takes one train variant")
        env = wrappers.make_follower_vec_env(
            cfg["num_worlds"],
            seed=seed,
            scenario=cfg["scenario"],
            agent=cfg["learning_agents"],
            policies=cfg["policies"],
            leader_policy=cfg["leader_policy"],
            policy_params=cfg["policy_params"],
            **train_overrides(cfg, cfg["train_variants"][0]),
        )
    env.seed(seed)
    if cfg["target_reward"]["weight"] > 0:
        from target_reward import target_reward_wrapper

        scenario, ov = eval_scenario(cfg)
        feats = wrappers.formation_policy_kwargs(scenario, **ov)["features_extractor_kwargs"]
        dt = float(load_scenario(scenario, **ov).dt)
        env = target_reward_wrapper(env, float(cfg["target_reward"]["weight"]), float(cfg["target_reward"]["scale"]),
                                    dt, feats)
    if cfg["formation_bonus"]["weight"] > 0:
        from formation_bonus import formation_bonus_wrapper

        fb = cfg["formation_bonus"]
        env = formation_bonus_wrapper(env, float(fb["weight"]), float(fb["tolerance"]), float(fb["span"]))
    if cfg["frame_stack"] > 1:  # evaluations stack the same way (rl_common.FrameStackModel)
        env = VecFrameStack(env, n_stack=int(cfg["frame_stack"]))
    if cfg["check_nan"]:
        env = VecCheckNan(env, raise_exception=True)
    if cfg["normalize_reward"]:
        gamma = cfg["algo_kwargs"].get("gamma", 0.99)
        env = VecNormalize(env, norm_obs=False, norm_reward=True, gamma=gamma)
    return env


def build_model(cfg: Mapping[str, Any], env: Any, seed: int, log_dir: str | None) -> Any:
    from stable_baselines3 import PPO, SAC

    from formation_env.wrappers import formation_policy_kwargs

    cls = {"ppo": PPO, "sac": SAC}[cfg["algo"]]
    kwargs = copy.deepcopy(dict(cfg["algo_kwargs"]))
    if cfg["lr_schedule"] == "linear":
        from stable_baselines3.common.utils import LinearSchedule

        kwargs["learning_rate"] = LinearSchedule(float(kwargs.get("learning_rate", 3e-4)), 0.0, 1.0)
    if cfg["policy_features"] == "formation":
        scenario, ov = eval_scenario(cfg)
        kwargs["policy_kwargs"] = {
            **kwargs.get("policy_kwargs", {}),
            **formation_policy_kwargs(scenario, **ov),
        }
    model = cls("MlpPolicy", env, seed=seed, device="cpu", tensorboard_log=log_dir, verbose=0, **kwargs)
    init = init_model_path(cfg)
    if init is not None:  # warm start: the saved policy's weights (same observation and action spaces)
        from stable_baselines3.common.save_util import load_from_zip_file

        _, params, _ = load_from_zip_file(str(init), device="cpu")
        # the exploration noise (log_std) restarts from policy_kwargs.log_std_init: a trained policy's
        # has usually collapsed, and a warm start is made to explore what the first run did not
        weights = {k: v for k, v in params["policy"].items() if k != "log_std"}
        try:
            missing, unexpected = model.policy.load_state_dict(weights, strict=False)
        except RuntimeError as exc:
            raise ConfigError(f"config.init_model {str(init)!r} does not fit this config's policy: {exc}") from exc
        if unexpected or set(missing) - {"log_std"}:
            raise ConfigError(f"config.init_model {str(init)!r} does not fit this config's policy: "
                              f"missing {sorted(set(missing) - {'log_std'})}, unexpected {sorted(unexpected)}")
    return model


def _eval_callback_class() -> type:
    from stable_baselines3.common.callbacks import BaseCallback

    class FormationEvalCallback(BaseCallback):
        """Every ``every_steps`` steps (and at the end): held-out MDE/MAX on the evaluation scenario.

        Logs ``eval/mde_mm``, ``eval/max_mm``, ``eval/collisions``, ``eval/success`` and
        ``eval/return`` to TensorBoard, rewrites ``eval_curve.csv`` (atomically) and keeps the model
        with the lowest MDE as ``best_model.zip``. Also stops training at the wall-clock budget.
        """

        def __init__(self, cfg: Mapping[str, Any], out: Path, every: int, budget_s: float) -> None:
            super().__init__()
            self.cfg, self.out, self.every, self.budget_s = cfg, out, every, budget_s
            self.stop_after = int(cfg.get("stop_after_steps", 0))
            self.next_eval = every if every > 0 else None
            self.best = float("inf")  # validation MDE [mm] of the kept (best) model
            self.best_key: tuple[float, ...] | None = None  # its rl_common.selection_key
            self.best_success: float | None = None
            self.best_formation_success: float | None = None
            self.t0 = time.perf_counter()
            self.eval_time = 0.0
            self.eval_cpu = 0.0  # process CPU time [s] spent in evaluations
            self.history: list[dict[str, Any]] = []
            self.stopped_by_budget = False

        def evaluate_with_bar(self) -> dict[str, Any]:
            """:meth:`evaluate`, shown beside the bar while it runs and with its result after."""
            n = len(self.cfg["eval"]["seeds"])
            if self.bar is not None:
                self.bar.update(f"evaluating ({n} episodes) ...", n=0)
            c = time.process_time()
            rec = self.evaluate()
            self.eval_cpu += time.process_time() - c
            if self.bar is not None:
                self.bar.update(f"eval MDE {rec['mde_mm']:.1f} mm (best {self.best:.1f})", n=0)
            return rec

        def evaluate(self) -> dict[str, Any]:
            from formation_env.formation import agent_names
            from formation_env.wrappers import resolve_learning_agents

            t = time.perf_counter()
            rows = []
            for seed in self.cfg["eval"]["seeds"]:  # validation seeds, disjoint from eval.test_seeds
                scenario, ov = held_out_world(self.cfg, seed)
                sc = load_scenario(scenario, **ov)
                roles = resolve_learning_agents(agent_names(sc.n_robots), self.cfg["learning_agents"])
                summary = run_model_episode(
                    self.model,
                    scenario,
                    seed,
                    roles,
                    self.cfg["policies"],
                    self.cfg["leader_policy"],
                    self.cfg["policy_params"],
                    True,
                    frame_stack=int(self.cfg["frame_stack"]),
                    **ov,
                )
                rows.append(episode_row("model", summary, roles, sc.task.goal is not None))
            s = summarise(rows)[0]
            self.eval_time += time.perf_counter() - t
            rec = {
                "timesteps": int(self.num_timesteps),
                "wall_s": round(time.perf_counter() - self.t0, 2),
                **{k: s[k] for k in ("mde_mm", "max_mm", "collisions", "success", "formation_success", "return")},
            }
            self.history.append(rec)
            for k in ("mde_mm", "max_mm", "collisions", "success", "formation_success", "return"):
                self.logger.record(f"eval/{k}", rec[k])
            self.logger.dump(self.num_timesteps)
            with atomic_path(self.out / "eval_curve.csv") as tmp, tmp.open("w", newline="") as fh:
                w = csv.DictWriter(fh, fieldnames=list(rec))
                w.writeheader()
                w.writerows(self.history)  # the whole curve so far, renamed into place atomically
            key = selection_key(rec, self.cfg["eval"]["select"])
            if self.best_key is None or key < self.best_key:
                self.best, self.best_key, self.best_success = rec["mde_mm"], key, rec["success"]
                self.best_formation_success = rec["formation_success"]
                with atomic_path(self.out / "best_model.zip") as tmp:
                    self.model.save(tmp)
            return rec

        bar: Any = None  # a formation_env.progress.Progress that shows the evaluations

        def _on_step(self) -> bool:
            if self.next_eval is not None and self.num_timesteps >= self.next_eval:
                self.evaluate_with_bar()
                while self.next_eval <= self.num_timesteps:
                    self.next_eval += self.every
            if self.budget_s and time.perf_counter() - self.t0 > self.budget_s:
                self.stopped_by_budget = True
                return False
            return not (self.stop_after and self.num_timesteps >= self.stop_after)

    return FormationEvalCallback


def planned_steps(model: Any, total: int) -> int:
    """The environment steps SB3's ``learn(total)`` really runs: on-policy algorithms collect whole
    rollouts of ``n_steps * num_envs`` transitions, off-policy ones ``num_envs`` per env step, so
    ``total`` is rounded up to that multiple (30,000 with PPO's 2,048 x 15 rows is 30,720)."""
    per = int(model.n_envs) * int(getattr(model, "n_steps", 1) or 1)
    return -(-int(total) // per) * per


def _progress_callback_class() -> type:
    from stable_baselines3.common.callbacks import BaseCallback

    class StepProgress(BaseCallback):
        """Counts the model's environment steps on a :class:`formation_env.progress.Progress` bar."""

        def __init__(self, bar: Any) -> None:
            super().__init__()
            self.bar, self.shown = bar, 0

        def _on_step(self) -> bool:
            n = int(self.num_timesteps) - self.shown
            if n > 0:
                self.bar.update(n=n)
                self.shown += n
            return True

    return StepProgress


# --------------------------------------------------------------------------------------------
# train
# --------------------------------------------------------------------------------------------
def train(
    cfg: Mapping[str, Any], out_root: str | Path = "runs", progress_bar: bool = True, final_eval: bool = True
) -> dict[str, Any]:
    """Train one model; returns the summary (also written to ``summary.json``)."""
    import torch
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback

    torch.set_num_threads(int(cfg["torch_threads"]))
    origin = provenance()  # the code this run starts from
    seed = int(cfg["seed"])
    out = Path(out_root) / cfg["name"] / f"seed_{seed}"
    out.mkdir(parents=True, exist_ok=True)
    curve = out / "eval_curve.csv"
    if curve.exists():
        curve.unlink()
    atomic_write_text(out / "config.yaml", yaml.safe_dump(json.loads(json.dumps(cfg)), sort_keys=False))
    env = build_train_env(cfg, seed)
    model = build_model(cfg, env, seed, str(out / "tb"))
    callbacks = []
    if cfg["checkpoint_every"]:
        callbacks.append(
            CheckpointCallback(
                max(cfg["checkpoint_every"] // env.num_envs, 1), str(out / "checkpoints"), name_prefix="model"
            )
        )
    every = int(cfg["eval"]["every_steps"])
    evaluator = _eval_callback_class()(cfg, out, every, float(cfg["wall_budget_s"]))
    callbacks.append(evaluator)
    total = planned_steps(model, int(cfg["total_steps"]))
    if cfg.get("stop_after_steps"):  # the callback stops at the first env step past it, mid-rollout
        n_envs = int(model.n_envs)
        total = min(total, -(-int(cfg["stop_after_steps"]) // n_envs) * n_envs)
    bar = Progress(total, progress_bar, desc=f"train {cfg['name']}", unit="step")
    evaluator.bar = bar
    callbacks.append(_progress_callback_class()(bar))
    t0, cpu0 = time.perf_counter(), time.process_time()
    try:
        model.learn(int(cfg["total_steps"]), callback=CallbackList(callbacks), tb_log_name="run")
        learn_s, learn_cpu_s = time.perf_counter() - t0, time.process_time() - cpu0
        with atomic_path(out / "final_model.zip") as tmp:
            model.save(tmp)
        final = evaluator.evaluate_with_bar() if final_eval and cfg["eval"]["seeds"] else None
    finally:
        bar.close()
    if final is not None and not (out / "best_model.zip").exists():
        with atomic_path(out / "best_model.zip") as tmp:
            model.save(tmp)
    summary = {
        **origin,
        "name": cfg["name"],
        "seed": seed,
        "algo": cfg["algo"],
        "view": cfg["view"],
        "num_envs": int(env.num_envs),
        "timesteps": int(model.num_timesteps),
        "learn_wall_s": round(learn_s, 1),
        "eval_wall_s": round(evaluator.eval_time, 1),
        "steps_per_s": round(model.num_timesteps / max(learn_s - evaluator.eval_time, 1e-9), 1),
        "learn_cpu_s": round(learn_cpu_s, 1),
        "steps_per_cpu_s": round(model.num_timesteps / max(learn_cpu_s - evaluator.eval_cpu, 1e-9), 1),
        "stopped_by_budget": evaluator.stopped_by_budget,
        "final_eval": final,
        "best_mde_mm": evaluator.best if evaluator.history else None,
        "best_success": evaluator.best_success,
        "best_formation_success": evaluator.best_formation_success,
        "select": cfg["eval"]["select"],
    }
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2))
    env.close()
    return summary


def provenance() -> dict[str, Any]:
    """The git commit of this checkout (with ``-dirty`` if files differ) and the library versions."""
    import subprocess
    from importlib.metadata import PackageNotFoundError, version

    def git(*args: str) -> str:
        try:
            return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()
        except (OSError, subprocess.CalledProcessError):
            return ""

    commit = git("rev-parse", "HEAD") or "unknown"
    if git("status", "--porcelain", "--untracked-files=no", "--", "formation_env", "baselines"):
        commit += "-dirty"
    versions = {}
    for pkg in ("stable_baselines3", "torch", "numpy", "gymnasium", "numba", "python"):
        try:
            versions[pkg] = sys.version.split()[0] if pkg == "python" else version(pkg)
        except PackageNotFoundError:
            versions[pkg] = None
    return {"commit": commit, "versions": versions}


def _parse_set(items: Sequence[str]) -> dict[str, Any]:
    """``--set`` values: the CLI's parser (dotted keys nest, YAML values, ``1e-4`` read as a float)."""
    from formation_env.bench.inputs import parse_overrides

    return parse_overrides(items)


def parser() -> argparse.ArgumentParser:
    """The command line of ``train.py`` (``--set`` may repeat: every KEY=VALUE given is kept)."""
    ap = argparse.ArgumentParser(description="Train an SB3 agent on formation_env from a YAML config.")
    ap.add_argument("config", help="training config YAML")
    ap.add_argument("--seed", type=int, default=None, help="override config.seed")
    ap.add_argument("--total-steps", type=int, default=None, help="override config.total_steps")
    ap.add_argument("--out", default="runs", help="output root (default runs/)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument(
        "--set",
        action="extend",
        nargs="+",
        default=[],
        metavar="KEY=VALUE",
        help="override config values, dotted keys (e.g. algo_kwargs.learning_rate=1e-4)",
    )
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    changes = _parse_set(args.set)
    if args.seed is not None:
        changes["seed"] = args.seed
    if args.total_steps is not None:
        changes["total_steps"] = args.total_steps
    cfg = load_config(args.config, **changes)
    summary = train(cfg, args.out, progress_bar=not args.no_progress)
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
