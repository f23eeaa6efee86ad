"""Train RLlib PPO on the formation_env PettingZoo env through RLlib's PettingZoo wrapper.

RLlib (``pip install "ray[rllib]"``) wraps any PettingZoo ``ParallelEnv`` as a ``MultiAgentEnv``
with :class:`ray.rllib.env.wrappers.pettingzoo_env.ParallelPettingZooEnv`; here every agent of
:func:`formation_env.parallel_env` is an RLlib agent. Two RL modules are trained: ``leader``
(``leader_0``) and ``follower`` (shared by every ``follower_i``, parameter sharing), mapped by
agent id. The reward is formation_env's (negative formation error terms, see ``docs``).

    python examples/rllib_pettingzoo.py                               # a short run, prints a line per iteration
    python examples/rllib_pettingzoo.py --iterations 50 --max-cycles 400 --scenario recker2020_path4

This is a wiring demonstration (RLlib's new API stack: RLModule / Learner / EnvRunner), not a
tuned baseline; the tuned baselines are SB3's (``formation-env train``). Tested with Ray 2.61.

RLlib has its own dependency set (Ray 2.61's ``ray[rllib]`` pins ``gymnasium==1.2.2``; the main
test environment uses 1.4), so install it in a venv of its own (docs/rl.md)::

    python -m venv venv-rllib && . venv-rllib/bin/activate
    pip install torch==2.13.0 && pip install -e ".[rllib]" && python examples/rllib_pettingzoo.py

A missing piece (Ray, RLlib's ``dm-tree``, torch, ...) is reported with that install command.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from typing import Any

os.environ.setdefault("MPLBACKEND", "Agg")


RLLIB_INSTALL = 'pip install -e ".[rllib]"  (in its own venv: docs/rl.md, "RLlib")'
"""The install command printed when RLlib or one of its dependencies is missing."""


def require_rllib() -> None:
    """Import RLlib's PPO and PettingZoo wrapper, or raise ``DependencyNotInstalled`` naming the missing
    module and the install command (instead of a bare ``ModuleNotFoundError`` such as ``'tree'``)."""
    from formation_env.errors import DependencyNotInstalled

    try:
        import ray.rllib.algorithms.ppo  # noqa: F401
        import ray.rllib.env.wrappers.pettingzoo_env  # noqa: F401
        import torch  # noqa: F401
    except ImportError as exc:
        missing = getattr(exc, "name", None) or str(exc)
        hint = " (the 'dm-tree' package)" if missing == "tree" else ""
        raise DependencyNotInstalled(
            f"RLlib needs the module {missing!r}{hint}, which is not installed; install RLlib with: {RLLIB_INSTALL}"
        ) from exc


def env_creator(env_config: dict[str, Any]) -> Any:
    """RLlib env factory: the formation_env ParallelEnv wrapped by ``ParallelPettingZooEnv``.

    ``env_config`` keys: ``scenario`` (name or YAML path) and any scenario override
    (``max_cycles``, ``noise_scale``, ...).
    """
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    import formation_env

    cfg = dict(env_config)
    scenario = cfg.pop("scenario", "recker2020_lissajous6")
    return ParallelPettingZooEnv(formation_env.parallel_env(scenario=scenario, **cfg))


def policy_mapping_fn(agent_id: str, episode: Any = None, **kwargs: Any) -> str:
    """``leader_0`` -> module ``leader``; every follower -> the shared module ``follower``."""
    return "leader" if str(agent_id).startswith("leader") else "follower"


def build_config(scenario: str = "recker2020_lissajous6", max_cycles: int = 60, batch: int = 240,
                 minibatch: int = 60, epochs: int = 2, seed: int = 0, lr: float = 3e-4) -> Any:
    """The PPOConfig: one local env runner (no extra processes), small networks, CPU only."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.tune.registry import register_env

    register_env("formation_env", env_creator)
    return (
        PPOConfig()
        .environment("formation_env", env_config={"scenario": scenario, "max_cycles": max_cycles})
        .multi_agent(policies={"leader", "follower"}, policy_mapping_fn=policy_mapping_fn)
        .env_runners(num_env_runners=0, num_envs_per_env_runner=1, rollout_fragment_length="auto")
        .learners(num_learners=0)
        .training(train_batch_size_per_learner=batch, minibatch_size=minibatch, num_epochs=epochs, lr=lr,
                  gamma=0.99)
        .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=[32, 32]))
        .resources(num_gpus=0)
        .debugging(seed=seed)
    )


def _mean_return(result: dict[str, Any]) -> float:
    """Mean episode return (sum over agents) from an RLlib result dict (new API stack keys)."""
    runners = result.get("env_runners", {})
    value = runners.get("episode_return_mean", float("nan"))
    return float(value) if value is not None else float("nan")


def train(iterations: int = 2, **kwargs: Any) -> list[dict[str, Any]]:
    """Build the algorithm, run ``iterations`` training iterations; returns one record per iteration."""
    require_rllib()
    import ray

    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False, ignore_reinit_error=True)
    algo = build_config(**kwargs).build_algo()
    history = []
    try:
        for it in range(iterations):
            result = algo.train()
            rec = {
                "iteration": it + 1,
                "env_steps": int(result.get("num_env_steps_sampled_lifetime",
                                            result.get("env_runners", {}).get("num_env_steps_sampled_lifetime", 0))),
                "episode_return_mean": _mean_return(result),
                "episodes": int(result.get("env_runners", {}).get("num_episodes_lifetime", 0) or 0),
            }
            history.append(rec)
            ret = rec["episode_return_mean"]
            print(f"iteration {rec['iteration']}: env steps {rec['env_steps']}, episodes {rec['episodes']}, "
                  f"mean return {ret if math.isnan(ret) else round(ret, 4)}", flush=True)
    finally:
        algo.stop()
        if started:
            ray.shutdown()
    return history


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="recker2020_lissajous6")
    ap.add_argument("--iterations", type=int, default=2)
    ap.add_argument("--max-cycles", type=int, default=60, help="episode length (steps)")
    ap.add_argument("--batch", type=int, default=240, help="train batch size (agent steps) per iteration")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    try:
        require_rllib()
    except ImportError as exc:
        raise SystemExit(f"error: {exc}") from None
    history = train(args.iterations, scenario=args.scenario, max_cycles=args.max_cycles, batch=args.batch,
                    minibatch=max(1, args.batch // 4), seed=args.seed)
    print(json.dumps(history[-1] if history else {}, indent=2))


if __name__ == "__main__":
    main()
