"""What ``train.py`` and ``evaluate.py`` share: the training config and the held-out episodes.

* **Config** (:data:`DEFAULTS`, :func:`load_config`): a YAML mapping merged over the defaults and
  checked (a bad value raises :class:`~formation_env.errors.ConfigError` naming the field, the value
  and the rule).
* **Held-out worlds** (:func:`world_overrides`): the scenario overrides of one evaluation episode.
  ``eval.overrides`` apply to every evaluation episode (e.g. start jitter, the EKF's estimation
  noise); ``eval.worlds`` is a list of world variants (e.g. another phase, the mirrored or a faster
  Lissajous figure), and seed ``s`` runs variant ``s % len(worlds)``. The seed itself draws the
  jitter and the sensor noise from the env's seeded generator. ``eval.seeds`` (validation, used to
  pick the checkpoint) and ``eval.test_seeds`` (the table) must be disjoint.
* **Episodes and tables** (:func:`run_model_episode`, :func:`episode_row`, :func:`summarise`):
  one episode per (method, seed) and the per-method means with 95 % intervals.

Units: metres, radians and seconds in the configs; the rows and tables are in mm.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from formation_env.config import load_scenario
from formation_env.errors import ConfigError
from formation_env.policies.navigator.evaluation import PAIR_TOLERANCE
from formation_env.wrappers import episode_success, resolve_learning_agents, scripted_policy_names

ROOT = Path(__file__).resolve().parents[1]  # relative config paths (init_model) are read from here
DEFAULTS: dict[str, Any] = {
    "name": "run",
    "algo": "ppo",
    "view": "native",
    "scenario": "recker2020_lissajous6",
    "learning_agents": "followers",
    "policies": None,
    "leader_policy": None,
    "policy_params": {},
    "observation": {},
    "reward": {},
    "overrides": {},
    "train_variants": [{}],
    "num_worlds": 8,
    "seed": 0,
    "total_steps": 100_000,
    "torch_threads": 1,
    "normalize_reward": True,
    "check_nan": False,
    "algo_kwargs": {},
    "policy_features": "none",
    "target_reward": {"weight": 0.0, "scale": 0.1},
    "formation_bonus": {"weight": 0.0, "tolerance": PAIR_TOLERANCE, "span": 1.0},
    "late_formation": {"weight": 0.0, "tolerance": PAIR_TOLERANCE, "span": 1.0},
    "lr_schedule": "constant",
    "frame_stack": 1,
    "init_model": None,
    "eval": {"every_steps": 0, "seeds": [1000], "test_seeds": [], "overrides": {}, "worlds": [{}], "select": "mde"},
    "checkpoint_every": 0,
    "wall_budget_s": 0,
    "stop_after_steps": 0,
}
VIEWS = ("native", "supersuit", "follower")
ALGOS = ("ppo", "sac")
EVAL_KEYS = ("every_steps", "overrides", "seeds", "select", "test_seeds", "worlds")
SELECT = ("mde", "success", "formation_success")
FORMATION_TOLERANCE = PAIR_TOLERANCE  # [m] final |distance - nominal| of every pair for ``formation_success``


# --------------------------------------------------------------------------------------------
# config
# --------------------------------------------------------------------------------------------
def merge(base: Mapping[str, Any], extra: Mapping[str, Any]) -> dict[str, Any]:
    """Deep merge: mappings merge key by key, every other value of ``extra`` replaces ``base``'s."""
    out = copy.deepcopy(dict(base))
    for k, v in extra.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _seed_list(value: Any, field: str) -> list[int]:
    if not isinstance(value, list) or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0
                                              for s in value):
        raise ConfigError(f"config.{field} must be a list of integers >= 0, got {value!r}")
    return value


def _check_eval(cfg: Mapping[str, Any]) -> None:
    ev = cfg["eval"]
    bad = sorted(set(ev) - set(EVAL_KEYS))
    if bad:
        raise ConfigError(f"unknown config.eval key(s) {bad}; valid: {sorted(EVAL_KEYS)}")
    val = _seed_list(ev["seeds"], "eval.seeds")
    test = _seed_list(ev["test_seeds"], "eval.test_seeds")
    shared = sorted(set(val) & set(test))
    if shared:
        raise ConfigError(
            f"config.eval.seeds (validation) and config.eval.test_seeds must be disjoint, both hold {shared}"
        )
    worlds = ev["worlds"]
    if not isinstance(worlds, list) or not worlds or not all(isinstance(w, Mapping) for w in worlds):
        raise ConfigError(f"config.eval.worlds must be a non-empty list of override mappings, got {worlds!r}")
    if not isinstance(ev["overrides"], Mapping):
        raise ConfigError(f"config.eval.overrides must be a mapping, got {ev['overrides']!r}")
    if ev["select"] not in SELECT:
        raise ConfigError(f"config.eval.select must be one of {list(SELECT)}, got {ev['select']!r}")


def _check_target_reward(cfg: Mapping[str, Any]) -> None:
    tr = cfg["target_reward"]
    bad = sorted(set(tr) - {"weight", "scale"})
    if bad:
        raise ConfigError(f"unknown config.target_reward key(s) {bad}; valid: ['scale', 'weight']")
    w, s = tr["weight"], tr["scale"]
    if isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w) or w < 0:
        raise ConfigError(f"config.target_reward.weight must be a finite number >= 0, got {w!r}")
    if isinstance(s, bool) or not isinstance(s, (int, float)) or not math.isfinite(s) or s <= 0:
        raise ConfigError(f"config.target_reward.scale must be a finite number > 0 [m], got {s!r}")
    if w > 0 and cfg["view"] != "native":
        raise ConfigError(f"config.target_reward needs view 'native', got view {cfg['view']!r}")


def _check_formation_bonus(cfg: Mapping[str, Any], field: str = "formation_bonus") -> None:
    """``config.formation_bonus`` or ``config.late_formation`` (``field``): {weight, tolerance, span}."""
    fb = cfg[field]
    if not isinstance(fb, Mapping):
        raise ConfigError(f"config.{field} must be a mapping {{weight, tolerance, span}}, got {fb!r}")
    bad = sorted(set(fb) - {"weight", "tolerance", "span"})
    if bad:
        raise ConfigError(f"unknown config.{field} key(s) {bad}; valid: ['span', 'tolerance', 'weight']")
    unit = " [1/s]" if field == "late_formation" else ""
    for key, rule, ok in (("weight", f">= 0{unit}", lambda v: v >= 0),
                          ("tolerance", ">= 0 [m]", lambda v: v >= 0), ("span", "> 0 [m]", lambda v: v > 0)):
        v = fb[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not ok(v):
            raise ConfigError(f"config.{field}.{key} must be a finite number {rule}, got {v!r}")
    if fb["weight"] > 0 and cfg["view"] != "native":
        raise ConfigError(f"config.{field} needs view 'native', got view {cfg['view']!r}")


def load_config(source: str | Path | Mapping[str, Any], **changes: Any) -> dict[str, Any]:
    """Read and validate a training config (a YAML path or a mapping) merged over :data:`DEFAULTS`.

    Raises:
        ConfigError: an unknown key or a value that breaks its rule, naming the field and value.
    """
    if isinstance(source, Mapping):
        data = dict(source)
    else:
        path = Path(source)
        if not path.is_file():
            raise ConfigError(f"training config {str(path)!r} does not exist")
        data = yaml.safe_load(path.read_text()) or {}
        if not isinstance(data, dict):
            raise ConfigError(f"training config {str(path)!r} must hold a mapping, got {type(data).__name__}")
    data = merge(data, changes)
    unknown = sorted(set(data) - set(DEFAULTS))
    if unknown:
        raise ConfigError(f"unknown training config key(s) {unknown}; valid keys: {sorted(DEFAULTS)}")
    cfg = merge(DEFAULTS, data)
    if cfg["algo"] not in ALGOS:
        raise ConfigError(f"config.algo must be one of {list(ALGOS)}, got {cfg['algo']!r}")
    if cfg["view"] not in VIEWS:
        raise ConfigError(f"config.view must be one of {list(VIEWS)}, got {cfg['view']!r}")
    for key in ("num_worlds", "total_steps", "torch_threads", "frame_stack"):
        v = cfg[key]
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ConfigError(f"config.{key} must be an integer >= 1, got {v!r}")
    for key in ("seed", "checkpoint_every", "stop_after_steps"):
        v = cfg[key]
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise ConfigError(f"config.{key} must be an integer >= 0, got {v!r}")
    if (
        not isinstance(cfg["train_variants"], list)
        or not cfg["train_variants"]
        or not all(isinstance(v, Mapping) for v in cfg["train_variants"])
    ):
        raise ConfigError(
            f"config.train_variants must be a non-empty list of mappings, got {cfg['train_variants']!r}"
        )
    _check_eval(cfg)
    _check_target_reward(cfg)
    _check_formation_bonus(cfg)
    _check_formation_bonus(cfg, "late_formation")
    init = cfg["init_model"]
    if init is not None and (not isinstance(init, str) or not (ROOT / init).is_file() and not Path(init).is_file()):
        raise ConfigError(f"config.init_model must be null or the path of a saved model file, got {init!r}")
    if cfg["policy_features"] not in ("none", "formation"):
        raise ConfigError(
            f"config.policy_features must be 'none' or 'formation', got {cfg['policy_features']!r}"
        )
    if cfg["lr_schedule"] not in ("constant", "linear"):
        raise ConfigError(f"config.lr_schedule must be 'constant' or 'linear', got {cfg['lr_schedule']!r}")
    if cfg["view"] == "supersuit" and cfg["learning_agents"] != "all":
        raise ConfigError("config.view 'supersuit' trains every agent: set learning_agents: all")
    if cfg["view"] == "follower" and not (
        isinstance(cfg["learning_agents"], str) and cfg["learning_agents"] not in ("followers", "all")
    ):
        raise ConfigError("config.view 'follower' trains one agent: set learning_agents to one agent id")
    return cfg


def init_model_path(cfg: Mapping[str, Any]) -> Path | None:
    """``config.init_model`` as a path (relative to the repository root unless it exists as given)."""
    init = cfg["init_model"]
    if init is None:
        return None
    return Path(init) if Path(init).is_file() else ROOT / init


def train_overrides(cfg: Mapping[str, Any], variant: Mapping[str, Any]) -> dict[str, Any]:
    """Scenario overrides of one training variant."""
    ov = merge(cfg["overrides"], {"observation": cfg["observation"], "reward": cfg["reward"]})
    return merge(ov, variant)


def train_world(cfg: Mapping[str, Any], variant: Mapping[str, Any]) -> tuple[Any, dict[str, Any]]:
    """(scenario, overrides) of one training variant; its ``scenario`` key (e.g. a random family)
    replaces the config's scenario, its other keys are overrides."""
    v = dict(variant)
    scenario = v.pop("scenario", cfg["scenario"])
    return scenario, train_overrides(cfg, v)


def eval_scenario(cfg: Mapping[str, Any]) -> tuple[Any, dict[str, Any]]:
    """(scenario, overrides) shared by every evaluation episode (observation, reward, ``eval.overrides``)."""
    ov = merge(cfg["overrides"], {"observation": cfg["observation"], "reward": cfg["reward"]})
    return cfg["scenario"], merge(ov, cfg["eval"].get("overrides") or {})


def held_out_world(cfg: Mapping[str, Any], seed: int) -> tuple[Any, dict[str, Any]]:
    """(scenario, overrides) of the held-out episode with ``seed``: :func:`eval_scenario`'s plus world
    variant ``eval.worlds[seed % len(eval.worlds)]``. A variant's ``scenario`` key (e.g. the random
    family of a packaged scenario) replaces the config's scenario; its other keys are overrides."""
    worlds = cfg["eval"]["worlds"]
    world = dict(worlds[int(seed) % len(worlds)])
    scenario = world.pop("scenario", cfg["scenario"])
    return scenario, merge(eval_scenario(cfg)[1], world)


def world_overrides(cfg: Mapping[str, Any], seed: int) -> dict[str, Any]:
    """The overrides of :func:`held_out_world` (its scenario is the config's unless the variant names one)."""
    return held_out_world(cfg, seed)[1]


def check_eval_worlds(cfg: Mapping[str, Any]) -> list[float]:
    """Load every held-out world and check that its leader trajectory stays within the robots' limits.

    For a trajectory leader, the reference point of every follower (the leader pose moved by the
    formation offset (a, b) [m], leader frame) moves at sqrt((v - w b)^2 + (w a)^2) [m/s] when the
    leader moves at v [m/s] and turns at w [rad/s]; its peak over the episode must not exceed the
    follower's ``v_max``, and the leader's peak |w| must not exceed its ``omega_max``.

    Returns:
        The peak reference speed [m/s] of each world (leaders without a trajectory: 0).

    Raises:
        ConfigError: naming ``eval.worlds[i]``, the peak and the limit.
    """
    from formation_env.trajectories import make_trajectory
    from formation_env.world import compile_world

    peaks = []
    for i in range(len(cfg["eval"]["worlds"])):
        where = f"config.eval.worlds[{i}]"
        try:
            scenario, ov = held_out_world(cfg, i)
            sc = load_scenario(scenario, **ov)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from exc
        spec = sc.task.trajectory
        if not spec:
            peaks.append(0.0)
            continue
        params = compile_world(sc)
        traj = make_trajectory(spec, np.zeros(3))
        horizon = min(float(traj.duration), sc.max_cycles * sc.dt)
        st = traj.states(np.arange(0.0, horizon, sc.dt))
        v, w = st["speed"][:, None], st["omega"][:, None]
        off = np.asarray(params.formation.offset)[1:]
        ref = np.sqrt((v - w * off[None, :, 1]) ** 2 + (w * off[None, :, 0]) ** 2)
        peak, v_lim = float(ref.max()), float(np.min(params.v_max[1:]))
        w_peak, w_lim = float(np.abs(st["omega"]).max()), float(params.omega_max[0])
        if peak > v_lim:
            raise ConfigError(
                f"{where}: trajectory {dict(spec)} moves a follower's reference point at {peak:.3f} m/s; "
                f"it must stay <= the followers' v_max {v_lim} m/s"
            )
        if w_peak > w_lim:
            raise ConfigError(
                f"{where}: trajectory {dict(spec)} turns the leader at {w_peak:.3f} rad/s; "
                f"it must stay <= its omega_max {w_lim} rad/s"
            )
        peaks.append(peak)
    return peaks


def parse_seeds(values: Sequence[str]) -> list[int]:
    """Seeds from ``100 101`` or ``100-109`` (a range must not run backwards)."""
    out: list[int] = []
    for v in values:
        try:
            lo, hi = (int(x) for x in v.split("-")) if "-" in v.strip("-") else (int(v), int(v))
        except ValueError as exc:
            raise ConfigError(f"seeds: {v!r} is not an integer or a range LOW-HIGH") from exc
        if hi < lo:
            raise ConfigError(f"seeds: range {v!r} runs backwards (write LOW-HIGH)")
        out += list(range(lo, hi + 1))
    return out


# --------------------------------------------------------------------------------------------
# episodes
# --------------------------------------------------------------------------------------------
def load_model(path: str | Path, algo: str) -> Any:
    """Load a saved SB3 model (``ppo`` or ``sac``) on the CPU; torch is set to one thread (a batch of a
    few observations per step gains nothing from more, and on shared cores threads only contend)."""
    import torch
    from stable_baselines3 import PPO, SAC

    torch.set_num_threads(1)

    cls = {"ppo": PPO, "sac": SAC}.get(algo)
    if cls is None:
        raise ConfigError(f"algo must be 'ppo' or 'sac', got {algo!r}")
    if not Path(path).is_file():
        raise ConfigError(f"model {str(path)!r} does not exist")
    return cls.load(str(path), device="cpu")


class FrameStackModel:
    """A model that acts on the last ``n_stack`` observations of each agent, concatenated oldest first.

    The evaluation twin of SB3's ``VecFrameStack`` (which :func:`train.build_train_env` puts around the
    training env when ``frame_stack`` > 1): the stack starts as zeros with the first observation in
    the newest slot, and every call shifts the frames one slot older and writes the new observation.
    Make one per episode (the stack is the episode's memory); the rows must keep their order.
    """

    def __init__(self, model: Any, n_stack: int) -> None:
        self.model, self.n_stack = model, int(n_stack)
        self.stack: np.ndarray | None = None

    def predict(self, observations: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """(K, D) observations of this step -> the model's actions on the (K, n_stack * D) stack."""
        obs = np.asarray(observations, dtype=np.float32)
        d = obs.shape[1]
        if self.stack is None:
            self.stack = np.zeros((obs.shape[0], self.n_stack * d), dtype=np.float32)
        elif self.stack.shape != (obs.shape[0], self.n_stack * d):
            raise ConfigError(f"FrameStackModel: observations {obs.shape} do not fit the stack {self.stack.shape}")
        self.stack = np.roll(self.stack, -d, axis=1)
        self.stack[:, -d:] = obs
        return self.model.predict(self.stack, deterministic=deterministic)


def selection_key(record: Mapping[str, Any], select: str) -> tuple[float, ...]:
    """The key a checkpoint's validation record is ranked by (smaller is better).

    ``mde``: the validation MDE [mm]; ``success``: the higher validation success rate first, then the
    lower MDE (for tasks where the early collisions of a poor policy make its MDE look low);
    ``formation_success``: the higher rate of the navigator's criterion (success and every final pair
    within ``FORMATION_TOLERANCE``) first, then the higher success rate, then the lower MDE.
    """
    if select not in SELECT:
        raise ConfigError(f"eval.select must be one of {list(SELECT)}, got {select!r}")
    mde = float(record["mde_mm"])
    if select == "mde":
        return (mde,)
    if select == "success":
        return (-float(record["success"]), mde)
    return (-float(record["formation_success"]), -float(record["success"]), mde)


def run_model_episode(
    model: Any,
    scenario: Any,
    seed: int,
    learning_agents: str | Sequence[str] = "followers",
    policies: Any = None,
    leader_policy: Any = None,
    policy_params: Mapping[str, Any] | None = None,
    deterministic: bool = True,
    *,
    frame_stack: int = 1,
    **overrides: Any,
) -> dict[str, Any]:
    """One episode: ``model`` drives the learning agents (shared policy), scripted policies the rest.

    ``model`` needs ``predict(obs (K, D), deterministic) -> (actions (K, 2), state)`` (any SB3
    model); with no learning agents (``learning_agents=[]``) it is not called and the episode equals
    ``formation_env.run_episode`` with the same policies and seed. ``frame_stack`` > 1: the model
    acts on the last ``frame_stack`` observations (:class:`FrameStackModel`, fresh for this episode).

    Returns the episode summary (``mde`` [m], ``max`` [m], ``collisions``, ...) with per-agent
    ``returns``, ``seed``, ``scenario`` and ``final_pair_error`` (largest |distance - nominal| over the
    pairs at the last step [m]).
    """
    from formation_env.episode import ModelPolicy, run_episode
    from formation_env.formation import agent_names

    cfg = load_scenario(scenario, **overrides)
    agents = list(agent_names(cfg.n_robots))
    learners = [] if not learning_agents else resolve_learning_agents(agents, learning_agents)
    scripted = [a for a in agents if a not in learners]
    chosen: dict[str, Any] = dict(scripted_policy_names(cfg, agents, scripted, policies, leader_policy))
    if learners:
        if isinstance(frame_stack, bool) or not isinstance(frame_stack, int) or frame_stack < 1:
            raise ConfigError(f"frame_stack must be an integer >= 1, got {frame_stack!r}")
        actor = FrameStackModel(model, frame_stack) if frame_stack > 1 else model
        chosen.update(dict.fromkeys(learners, ModelPolicy(actor, deterministic=deterministic)))
    result = run_episode(cfg, chosen, seed=seed, policy_params=policy_params)
    summary = dict(result.metrics)
    summary.pop("policies", None)
    pair = result.log.pair_error
    summary["final_pair_error"] = float(np.max(np.abs(pair[-1]))) if pair.size else 0.0
    return summary


def episode_row(
    method: str, summary: Mapping[str, Any], roles: Sequence[str], has_goal: bool, model: str = ""
) -> dict[str, Any]:
    """One table row (mm units) from an episode summary; ``roles`` = agents whose returns are averaged;
    ``model`` names the trained model (one per training seed) that drove the episode ('' if scripted).

    ``success``: no collision and, with a goal, the leader reached it. ``formation_success``: that, and at
    the end every pairwise distance within ``FORMATION_TOLERANCE`` [m] of nominal -- the navigator's
    criterion (issue 10, :func:`formation_env.policies.navigator.evaluation.judge`)."""
    rets = [summary["returns"][a] for a in roles]
    return {
        "method": method,
        "model": model,
        "seed": int(summary["seed"]),
        "mde_mm": 1000.0 * float(summary["mde"]),
        "max_mm": 1000.0 * float(summary["max"]),
        "collisions": int(summary["collisions"]),
        "success": bool(episode_success(summary, has_goal)),
        "final_pair_mm": 1000.0 * float(summary["final_pair_error"]),
        "formation_success": bool(episode_success(summary, has_goal)
                                  and float(summary["final_pair_error"]) <= FORMATION_TOLERANCE),
        "return": float(np.mean(rets)) if rets else float("nan"),
        "steps": int(summary["steps"]),
        "time_s": float(summary["episode_time"]),
    }


def ci95(values: Sequence[float]) -> float:
    """Half-width of the Student-t 95 % interval of the mean of ``values`` (0 for one value)."""
    x = np.asarray(values, dtype=np.float64)
    if x.size < 2:
        return 0.0
    from scipy.stats import t

    return float(t.ppf(0.975, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))


def wilson95(successes: int, n: int) -> tuple[float, float]:
    """Wilson 95 % interval (low, high) of a rate of ``successes`` out of ``n``."""
    if n == 0:
        return (float("nan"), float("nan"))
    z, p = 1.959963984540054, successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def summarise(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per method: episodes, models, mean, std and 95 % interval of MDE/MAX [mm], collisions, success
    rate with its Wilson interval, return and episode time [s].

    With several models under one method (one per training seed), the mean is the mean of the
    models' means and the MDE/MAX interval is taken over those means (the training seed is the unit);
    with one model or a scripted policy it is taken over the episodes.
    """
    out = []
    for method in dict.fromkeys(r["method"] for r in rows):
        sel = [r for r in rows if r["method"] == method]
        models = list(dict.fromkeys(str(r.get("model", "")) for r in sel))

        def col(key: str, sel: list = sel) -> np.ndarray:
            return np.array([float(r[key]) for r in sel])

        def unit_means(key: str, sel: list = sel, models: list = models) -> np.ndarray:
            if len(models) < 2:
                return col(key)
            return np.array([np.mean([float(r[key]) for r in sel if str(r.get("model", "")) == m]) for m in models])

        wins = int(col("success").sum())
        lo, hi = wilson95(wins, len(sel))
        kept = [r for r in sel if "formation_success" in r]  # rows from before the column existed lack it
        f_wins = int(sum(bool(r["formation_success"]) for r in kept))
        f_lo, f_hi = wilson95(f_wins, len(kept)) if len(kept) == len(sel) else (math.nan, math.nan)
        f_rate = f_wins / len(sel) if len(kept) == len(sel) else math.nan
        out.append(
            {
                "method": method,
                "episodes": len(sel),
                "models": len(models) if models != [""] else 0,
                "mde_mm": float(unit_means("mde_mm").mean()),
                "mde_mm_std": float(col("mde_mm").std()),
                "mde_mm_ci95": ci95(unit_means("mde_mm")),
                "max_mm": float(unit_means("max_mm").mean()),
                "max_mm_std": float(col("max_mm").std()),
                "max_mm_ci95": ci95(unit_means("max_mm")),
                "collisions": float(col("collisions").mean()),
                "success": float(col("success").mean()),
                "success_lo": lo,
                "success_hi": hi,
                "formation_success": f_rate,
                "formation_success_lo": f_lo,
                "formation_success_hi": f_hi,
                "return": float(col("return").mean()),
                "time_s": float(col("time_s").mean()) if all("time_s" in r for r in sel) else float("nan"),
            }
        )
    return out
