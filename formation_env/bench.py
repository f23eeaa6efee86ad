"""Benchmark grids (scenarios x policies x seeds) and single recorded runs, behind ``formation-env``.

A *cell* is one episode: (scenario, follower policy, seed) plus the shared scenario overrides.
:func:`run_bench` runs every cell of a grid that is not already finished in the output folder,
serially, in worker processes (``backend="process"``) or on Ray (``backend="ray"``), and writes

``OUT/``
    ``bench.json``            the grid (scenarios, policies, seeds, overrides; the manifest)
    ``cells/<key>.json``      one finished cell, written atomically (temp file + rename) by the
                              driver; a rerun skips every cell whose file is there and valid
    ``results.csv``           tidy table, one row per cell (``results.parquet`` with pyarrow)
    ``summary.csv``/``.md``   mean and sample std over seeds per (scenario, policy)
    ``figures/*.png``         summary heatmap, per-pair MDE/MAX matrices, box plots

:func:`run_single` runs one episode and writes its metrics JSON, trajectory plot, animation and
per-step log table (see ``docs/cli.md``).

Policies are registered names (:func:`formation_env.policies.list_policies`) or paths to
trained Stable-Baselines3 models (a ``.zip`` file or a ``baselines/train.py`` run folder holding
``best_model.zip`` / ``final_model.zip`` and ``config.yaml``); a model drives its learning agents
(the config's ``learning_agents``, default every follower) and scripted policies the others.

Units: metrics in the cell files are SI (metres) except the ``*_mm`` columns (millimetres);
``episode_time`` and ``wall_s`` in seconds. Nothing here draws random numbers itself: every draw
follows the cell's seed exactly as in :func:`formation_env.run_episode`.
"""

from __future__ import annotations

import contextlib
import csv
import difflib
import hashlib
import importlib.util
import json
import logging
import math
import os
import re
import time
import uuid
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from formation_env.errors import ConfigError, DependencyNotInstalled
from formation_env.files import TMP_MARK, atomic_path, atomic_write_text, remove_stale_temps  # noqa: F401
from formation_env.progress import Progress
from formation_env.scenario_checks import MAX_BENCH_CELLS, MAX_SEED

__all__ = [
    "BenchResult", "Cell", "PolicySpec", "RECORD_VERSION", "RESULT_COLUMNS", "atomic_path", "atomic_write_text",
    "cell_key", "check_output_dir", "figure_stems", "format_summary", "load_bench", "make_cells", "parse_overrides",
    "parse_seeds", "resolve_policy", "resolve_scenario", "run_bench", "run_cell", "run_policy_episode", "run_single",
    "summarise", "write_bench_figures", "write_table",
]

RECORD_VERSION = 1
"""Bumped when the content of a cell record changes; older cell files are then rerun."""

RESULT_COLUMNS: tuple[str, ...] = (
    "scenario", "policy", "seed", "leader_policy", "n_robots", "steps", "episode_time", "mde_mm", "mde_sq_mm2",
    "max_mm", "collisions", "robot_collisions", "obstacle_collisions", "min_clearance_m", "goal_reached",
    "time_to_goal", "success", "follower_return", "leader_return", "wall_s", "key",
)
"""Columns of ``results.csv`` (scalars of each cell record, in this order)."""

_QUANTILES = np.linspace(0.0, 100.0, 101)


# ----------------------------------------------------------------------------------------------
# atomic files
# ----------------------------------------------------------------------------------------------
def _remove_stale_temps(folder: Path) -> None:
    remove_stale_temps(folder)  # only files whose writing process is gone


def check_output_dir(path: str | Path) -> Path:
    """Create ``path`` (and parents) and check that a file can be written there.

    Raises:
        ConfigError: naming the folder and the OS error (not a directory, permission denied...).
    """
    if str(path).strip() == "":
        raise ConfigError("output directory must not be empty (give a folder, e.g. --out outputs/bench)")
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".write-probe{TMP_MARK}{os.getpid()}-{uuid.uuid4().hex[:8]}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        reason = exc.strerror or str(exc)
        raise ConfigError(f"output directory {str(path)!r} is not writable: {reason}") from exc
    return path


# ----------------------------------------------------------------------------------------------
# tables
# ----------------------------------------------------------------------------------------------
TABLE_FORMATS = ("csv", "parquet")


def require_table_format(fmt: str) -> str:
    """Check a table format name (``csv`` or ``parquet``; Parquet needs pyarrow)."""
    if fmt not in TABLE_FORMATS:
        raise ConfigError(f"table format must be one of {list(TABLE_FORMATS)}, got {fmt!r}")
    if fmt == "parquet" and importlib.util.find_spec("pyarrow") is None:
        raise DependencyNotInstalled(
            "writing Parquet tables needs pyarrow: `pip install pyarrow` (or use --format csv)"
        )
    return fmt


def _columns(rows: Sequence[Mapping[str, Any]], first: Sequence[str] = ()) -> list[str]:
    cols = [c for c in first if any(c in r for r in rows)]
    seen = set(cols)
    for r in rows:
        for k in r:
            if k not in seen:
                seen.add(k)
                cols.append(k)
    return cols


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def write_table(rows: Sequence[Mapping[str, Any]], path: str | Path, fmt: str | None = None,
                first: Sequence[str] = ()) -> Path:
    """Write tidy ``rows`` (dicts; missing keys are empty) as CSV or Parquet, atomically.

    Args:
        rows: the rows; columns are the union of their keys (``first`` ones first, then in order seen).
        path: target file. fmt: ``csv`` or ``parquet``; default from the suffix.
        first: preferred leading columns.

    Returns:
        The path written.
    """
    path = Path(path)
    fmt = fmt or ("parquet" if path.suffix.lower() == ".parquet" else "csv")
    require_table_format(fmt)
    cols = _columns(rows, first)
    with atomic_path(path) as tmp:
        if fmt == "csv":
            with tmp.open("w", newline="", encoding="utf-8") as fh:
                writer = csv.DictWriter(fh, fieldnames=cols, restval="", extrasaction="ignore")
                writer.writeheader()
                for r in rows:
                    writer.writerow({k: ("" if v is None else v) for k, v in r.items()})
        else:
            import pyarrow as pa
            import pyarrow.parquet as pq

            arrays = {}
            for c in cols:
                values = [r.get(c) for r in rows]
                present = [v for v in values if v is not None]
                if present and all(isinstance(v, (bool, np.bool_)) for v in present):
                    arrays[c] = pa.array([None if v is None else bool(v) for v in values], type=pa.bool_())
                elif present and all(isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))
                                     for v in present):
                    arrays[c] = pa.array([None if v is None else int(v) for v in values], type=pa.int64())
                elif present and all(_is_number(v) for v in present):
                    arrays[c] = pa.array([None if v is None else float(v) for v in values], type=pa.float64())
                else:
                    arrays[c] = pa.array([None if v is None else str(v) for v in values], type=pa.string())
            pq.write_table(pa.table(arrays), tmp)
    return path


def read_table(path: str | Path) -> list[dict[str, Any]]:
    """Rows of a table written by :func:`write_table` (CSV values are strings)."""
    path = Path(path)
    if path.suffix.lower() == ".parquet":
        import pyarrow.parquet as pq

        return pq.read_table(path).to_pylist()
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


# ----------------------------------------------------------------------------------------------
# argument parsing helpers
# ----------------------------------------------------------------------------------------------
def parse_seeds(text: str | int | Sequence[int], offset: int = 0) -> list[int]:
    """Seeds from ``N`` (the first N seeds ``offset .. offset+N-1``), ``A-B`` (inclusive) or ``A,B,C``.

    Raises:
        ConfigError: empty, negative, non-integer, reversed range or duplicate seeds.
    """
    if isinstance(offset, bool) or not isinstance(offset, (int, np.integer)) or offset < 0:
        raise ConfigError(f"seed offset must be an integer >= 0, got {offset!r}")
    offset = int(offset)

    def span(first: int, count: int, what: str) -> list[int]:
        if count > MAX_BENCH_CELLS:
            raise ConfigError(f"--seeds {what} gives {count} seeds; at most {MAX_BENCH_CELLS} per bench are supported")
        if first + count - 1 > MAX_SEED:
            raise ConfigError(f"--seeds {what} reaches seed {first + count - 1}; seeds must be <= {MAX_SEED}")
        return list(range(first, first + count))

    if isinstance(text, (list, tuple)):
        seeds = list(text)
    elif isinstance(text, (int, np.integer)) and not isinstance(text, (bool, np.bool_)):
        if text < 1:
            raise ConfigError(f"--seeds must be a count >= 1, a range A-B or a list A,B,C; got {text}")
        return span(offset, int(text), str(int(text)))
    else:
        s = str(text).strip()
        try:
            if re.fullmatch(r"\d+", s):
                n = int(s)
                if n < 1:
                    raise ConfigError(f"--seeds must be a count >= 1, a range A-B or a list A,B,C; got {s!r}")
                return span(offset, n, repr(s))
            m = re.fullmatch(r"(\d+)\s*[-:]\s*(\d+)", s)
            if m:
                lo, hi = int(m.group(1)), int(m.group(2))
                if hi < lo:
                    raise ConfigError(f"--seeds range {s!r} is empty (end < start)")
                seeds = span(lo, hi - lo + 1, repr(s))
            elif "," in s:
                if s.count(",") >= MAX_BENCH_CELLS:
                    raise ConfigError(f"--seeds lists more than {MAX_BENCH_CELLS} seeds")
                seeds = [int(p) for p in s.split(",") if p.strip() != ""]
            else:
                raise ValueError(s)
        except ConfigError:
            raise
        except ValueError:
            raise ConfigError(
                f"--seeds must be a count N >= 1, a range A-B or a list A,B,C of integers >= 0; got {s!r}"
            ) from None
    if len(seeds) > MAX_BENCH_CELLS:
        raise ConfigError(f"{len(seeds)} seeds given; at most {MAX_BENCH_CELLS} per bench are supported")
    bad = [v for v in seeds if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or v < 0
           or v > MAX_SEED]
    if bad or not seeds:
        raise ConfigError(f"seeds must be integers in [0, {MAX_SEED}], got {bad[:5] if bad else seeds!r}")
    if len(set(seeds)) != len(seeds):
        raise ConfigError(f"seeds must be distinct, got {seeds!r}")
    return [int(v) for v in seeds]


def parse_overrides(items: Iterable[str]) -> dict[str, Any]:
    """Scenario overrides from ``key=value`` strings; dotted keys nest (``sonar.n_rays=3``).

    Values are parsed as YAML (``0.5``, ``true``, ``[1, 2]``, ``{a: 1}``); ``1e-3``-style numbers
    that YAML 1.1 reads as text become floats.
    """
    import yaml

    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item or not item.split("=", 1)[0].strip():
            raise ConfigError(f"--set expects key=value (e.g. max_cycles=50 or sonar.n_rays=3), got {item!r}")
        key, raw = item.split("=", 1)
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError as exc:
            raise ConfigError(f"--set {key}: cannot parse value {raw!r}: {exc.__class__.__name__}") from None
        except RecursionError:
            raise ConfigError(f"--set {key}: the value nests too deeply") from None
        if isinstance(value, str):
            with contextlib.suppress(ValueError):
                value = float(value) if re.fullmatch(r"[-+]?\d*\.?\d+[eE][-+]?\d+", value) else value
        node = out
        parts = [p.strip() for p in key.strip().split(".")]
        if any(not p for p in parts):
            raise ConfigError(f"--set key {key!r} has an empty part")
        for p in parts[:-1]:
            nxt = node.setdefault(p, {})
            if not isinstance(nxt, dict):
                raise ConfigError(f"--set {key}: {p!r} was already set to a value, not a mapping")
            node = nxt
        node[parts[-1]] = value
    return out


def _merge(base: Mapping[str, Any], extra: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in extra.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


def resolve_scenario(spec: str) -> str:
    """A packaged scenario name unchanged, or a YAML path made absolute (for workers elsewhere)."""
    from formation_env.config import list_scenarios

    if spec in list_scenarios():
        return spec
    p = Path(spec)
    if p.suffix.lower() in (".yaml", ".yml") or p.exists():
        if not p.is_file():
            raise ConfigError(f"scenario file {spec!r} does not exist")
        return str(p.resolve())
    close = difflib.get_close_matches(spec, list_scenarios(), n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    raise ConfigError(f"unknown scenario {spec!r}{hint} (packaged: {', '.join(list_scenarios())}; or a YAML path)")


# ----------------------------------------------------------------------------------------------
# policies: registered names or trained models
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PolicySpec:
    """A follower policy of the grid.

    Attributes:
        label: what the tables show (the name or the path as given).
        name: the registered policy name, or ``None`` for a model.
        model_path: absolute path of the saved SB3 model (``.zip``), or ``None``.
        run_config: the training ``config.yaml`` beside the model, or ``None``.
        model_digest: SHA-1 of the model file (cell identity: a retrained model reruns its cells).
    """

    label: str
    name: str | None = None
    model_path: str | None = None
    run_config: str | None = None
    model_digest: str | None = None

    @property
    def is_model(self) -> bool:
        return self.model_path is not None


def _looks_like_path(text: str) -> bool:
    return "/" in text or os.sep in text or text.endswith(".zip") or text.startswith(".") or Path(text).exists()


def resolve_policy(spec: str) -> PolicySpec:
    """A registered policy name or a trained model path (``.zip`` or a run folder).

    Raises:
        ConfigError: unknown name (with a suggestion) or a model path that does not exist.
    """
    from formation_env.policies import list_policies

    names = list_policies()
    if not isinstance(spec, str) or not spec.strip():
        raise ConfigError(f"policy must be a registered name or a model path, got {spec!r}")
    if spec in names:
        return PolicySpec(label=spec, name=spec)
    if not _looks_like_path(spec):
        close = difflib.get_close_matches(spec, names, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ConfigError(
            f"unknown policy {spec!r}{hint} (registered: {', '.join(names)}; or a trained model .zip / run folder)"
        )
    p = Path(spec)
    if p.is_dir():
        model = next((p / n for n in ("best_model.zip", "final_model.zip") if (p / n).is_file()), None)
        if model is None:
            raise ConfigError(f"policy {spec!r}: run folder holds no best_model.zip or final_model.zip")
    elif p.is_file():
        model = p
    else:
        raise ConfigError(f"policy {spec!r}: no such trained model file or run folder")
    config = model.parent / "config.yaml"
    digest = hashlib.sha1(model.read_bytes()).hexdigest()
    return PolicySpec(label=spec, model_path=str(model.resolve()),
                      run_config=str(config.resolve()) if config.is_file() else None, model_digest=digest)


def check_leader_policy(name: str | None) -> str | None:
    """``None`` (the scenario's leader policy) or a registered name; raise ConfigError otherwise."""
    from formation_env.policies import list_policies

    if name is not None and name not in list_policies():
        close = difflib.get_close_matches(str(name), list(list_policies()), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ConfigError(f"unknown leader policy {name!r}{hint} (registered: {', '.join(list_policies())})")
    return name


_MODEL_CACHE: dict[tuple[str, str | None], tuple[Any, dict[str, Any]]] = {}


def _load_model(spec: PolicySpec) -> tuple[Any, dict[str, Any]]:
    """(SB3 model, run config mapping) of a model policy; cached per process."""
    key = (spec.model_path, spec.model_digest)
    if key in _MODEL_CACHE:
        return _MODEL_CACHE[key]
    import yaml

    try:
        import stable_baselines3 as sb3
        import torch
    except ImportError as exc:
        raise DependencyNotInstalled(
            "trained-model policies need stable-baselines3 and torch: `pip install formation-env[rl]`"
        ) from exc
    torch.set_num_threads(1)
    run_cfg: dict[str, Any] = {}
    if spec.run_config:
        run_cfg = yaml.safe_load(Path(spec.run_config).read_text()) or {}
    algos = {"ppo": sb3.PPO, "sac": sb3.SAC}
    order = [run_cfg["algo"]] if run_cfg.get("algo") in algos else list(algos)
    errors = []
    for algo in order:
        try:
            model = algos[algo].load(spec.model_path, device="cpu")
            break
        except Exception as exc:  # noqa: BLE001 - try the next algorithm, report all
            errors.append(f"{algo}: {exc}")
    else:
        raise ConfigError(f"policy {spec.label!r}: cannot load the model ({'; '.join(errors)})")
    _MODEL_CACHE[key] = (model, run_cfg)
    return model, run_cfg


def model_overrides(spec: PolicySpec) -> dict[str, Any]:
    """Scenario overrides a model needs (its training ``observation`` options, so the layout matches)."""
    if not spec.is_model or not spec.run_config:
        return {}
    import yaml

    run_cfg = yaml.safe_load(Path(spec.run_config).read_text()) or {}
    obs = run_cfg.get("observation") or {}
    return {"observation": dict(obs)} if obs else {}


def _run_model_episode(spec: PolicySpec, scenario: Any, seed: int, leader_policy: str | None,
                       record_frames: bool, frame_every: int, overrides: Mapping[str, Any],
                       on_step: Callable[[int], None] | None = None) -> Any:
    """One logged episode in which a trained model drives its learning agents (shared policy).

    Runs :func:`formation_env.run_episode` with a :class:`~formation_env.episode.ModelPolicy` for the
    learning agents (``model.predict(obs, deterministic=True)``) and the run's scripted policies for the
    others, so seeding, formation changes and the log are exactly those of a scripted episode.
    """
    from formation_env.episode import ModelPolicy, run_episode
    from formation_env.formation import agent_names
    from formation_env.observations import observation_layout
    from formation_env.world import compile_world
    from formation_env.wrappers import resolve_learning_agents, scripted_policy_names

    model, run_cfg = _load_model(spec)
    cfg = _load(scenario, overrides)
    agents = list(agent_names(cfg.n_robots))
    learners = resolve_learning_agents(agents, run_cfg.get("learning_agents", "followers"))
    scripted = [a for a in agents if a not in learners]
    lead = leader_policy if leader_policy is not None else run_cfg.get("leader_policy")
    specs = scripted_policy_names(cfg, agents, scripted, run_cfg.get("policies"), lead)
    obs_shape = (observation_layout(compile_world(cfg)).size,)
    model_shape = tuple(getattr(model.observation_space, "shape", ()) or ())
    if model_shape != obs_shape:
        raise ConfigError(
            f"policy {spec.label!r}: the model expects observations of shape {model_shape}, scenario "
            f"{cfg.name!r} gives {obs_shape} (observation options {asdict(cfg.observation)})"
        )
    learned = ModelPolicy(model, deterministic=True, name=f"model:{spec.label}")
    policies = {**specs, **dict.fromkeys(learners, learned)}
    return run_episode(cfg, policies, seed=seed, policy_params=run_cfg.get("policy_params"),
                       record_frames=record_frames, frame_every=frame_every, on_step=on_step)


def _load(scenario: Any, overrides: Mapping[str, Any]) -> Any:
    from formation_env.config import load_scenario

    return load_scenario(scenario, **dict(overrides))


def run_policy_episode(scenario: Any, policy: str | PolicySpec, seed: int = 0, *, leader_policy: str | None = None,
                       record_frames: bool = False, frame_every: int = 1,
                       overrides: Mapping[str, Any] | None = None,
                       on_step: Callable[[int], None] | None = None) -> Any:
    """One episode with a registered policy (via :func:`formation_env.run_episode`) or a trained model
    (``on_step``: called with the step count after each step).

    Returns:
        :class:`formation_env.episode.EpisodeResult` (metrics, log, frames).
    """
    import formation_env

    spec = policy if isinstance(policy, PolicySpec) else resolve_policy(policy)
    ov = dict(overrides or {})
    if spec.is_model:
        return _run_model_episode(spec, scenario, seed, leader_policy, record_frames, frame_every,
                                  _merge(model_overrides(spec), ov), on_step)
    return formation_env.run_episode(scenario, spec.name, leader_policy=leader_policy, seed=seed,
                                     record_frames=record_frames, frame_every=frame_every, on_step=on_step, **ov)


# ----------------------------------------------------------------------------------------------
# cells
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Cell:
    """One episode of a grid.

    Attributes:
        scenario: packaged name or absolute YAML path. scenario_label: as given on the command line.
        policy: the follower policy. seed: env seed (>= 0).
        overrides: scenario overrides shared by the grid. leader_policy: ``None`` = scenario default.
        key: file stem of the cell record (names plus a hash of everything that defines the episode).
    """

    scenario: str
    scenario_label: str
    policy: PolicySpec
    seed: int
    overrides: Mapping[str, Any] = field(default_factory=dict)
    leader_policy: str | None = None
    key: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {"scenario": self.scenario, "scenario_label": self.scenario_label, "policy": asdict(self.policy),
                "seed": self.seed, "overrides": dict(self.overrides), "leader_policy": self.leader_policy,
                "key": self.key}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Cell:
        return cls(scenario=d["scenario"], scenario_label=d["scenario_label"], policy=PolicySpec(**d["policy"]),
                   seed=int(d["seed"]), overrides=dict(d["overrides"]), leader_policy=d["leader_policy"],
                   key=d["key"])


def _slug(text: str, limit: int = 40) -> str:
    s = re.sub(r"[^A-Za-z0-9_.-]+", "-", Path(text).stem if ("/" in text or os.sep in text) else text).strip("-.")
    return (s or "x")[:limit]


def figure_stems(labels: Sequence[str]) -> dict[str, str]:
    """A distinct file-name stem per scenario label: its slug, plus 6 hex digits of SHA-1 of the label
    where two labels share a slug (``a/x.yaml`` and ``b/x.yaml`` must not overwrite each other's figures)."""
    slugs = {label: _slug(label) for label in labels}
    counts: dict[str, int] = {}
    for v in slugs.values():
        counts[v] = counts.get(v, 0) + 1
    return {label: v if counts[v] == 1 else f"{v}-{hashlib.sha1(label.encode()).hexdigest()[:6]}"
            for label, v in slugs.items()}


def cell_key(scenario_label: str, policy_label: str, seed: int, identity: Mapping[str, Any]) -> str:
    """File stem of a cell: readable names, the seed and 10 hex digits of SHA-1 of ``identity``."""
    blob = json.dumps(identity, sort_keys=True, default=str).encode()
    return f"{_slug(scenario_label)}__{_slug(policy_label)}__s{seed}__{hashlib.sha1(blob).hexdigest()[:10]}"


def make_cells(scenarios: Sequence[str], policies: Sequence[str], seeds: Sequence[int],
               overrides: Mapping[str, Any] | None = None, leader_policy: str | None = None) -> list[Cell]:
    """Validate the grid and build its cells (scenario-major, then policy, then seed).

    Every scenario is loaded with the overrides (and each model's observation options), so a bad
    name, path or override fails here, before anything runs.

    Raises:
        ConfigError: unknown/duplicate scenario or policy, bad override, bad seeds.
    """
    from formation_env.config import load_scenario

    ov = dict(overrides or {})
    for what, items in (("scenarios", scenarios), ("policies", policies)):
        if not items:
            raise ConfigError(f"--{what} must name at least one entry")
        if len(set(items)) != len(items):
            raise ConfigError(f"--{what} lists an entry twice: {list(items)}")
    seeds = parse_seeds(list(seeds))
    if len(scenarios) * len(policies) * len(seeds) > MAX_BENCH_CELLS:
        raise ConfigError(f"the grid has {len(scenarios)} x {len(policies)} x {len(seeds)} cells; at most "
                          f"{MAX_BENCH_CELLS} per bench are supported")
    check_leader_policy(leader_policy)
    specs = [resolve_policy(p) for p in policies]
    cells = []
    for s_label in scenarios:
        s = resolve_scenario(s_label)
        for spec in specs:
            cfg = load_scenario(s, **_merge(model_overrides(spec), ov))
            identity = {"v": RECORD_VERSION, "scenario": cfg.to_dict(), "policy": spec.name,
                        "model": spec.model_digest, "leader": leader_policy}
            for seed in seeds:
                key = cell_key(s_label, spec.label, seed, {**identity, "seed": seed})
                cells.append(Cell(scenario=s, scenario_label=s_label, policy=spec, seed=seed, overrides=ov,
                                  leader_policy=leader_policy, key=key))
    return cells


def episode_record(result: Any, cell: Cell, wall_s: float) -> dict[str, Any]:
    """The JSON record of one finished cell: :data:`RESULT_COLUMNS` plus matrices and Δl quantiles.

    ``dl_quantiles_mm`` holds the 0..100th percentiles (101 values) of the signed pair errors
    Δl_ij = nominal - actual [mm] over every step t >= 1 and pair i < j (the box plots pool them).
    """
    from formation_env.wrappers import episode_success

    m = result.metrics
    log = result.log
    n = len(log.agents)
    iu = np.triu_indices(n, 1)
    dl = log.pair_error[1:][:, iu[0], iu[1]].ravel() * 1000.0
    quant = np.percentile(dl, _QUANTILES).tolist() if dl.size else []
    cfg = _load(cell.scenario, _merge(model_overrides(cell.policy), cell.overrides))
    has_goal = cfg.task.goal is not None or cfg.procedural is not None
    rets = m.get("returns", {})
    followers = [float(rets[a]) for a in log.agents[1:] if a in rets]
    return {
        "scenario": cell.scenario_label, "policy": cell.policy.label, "seed": cell.seed,
        "leader_policy": m.get("policies", {}).get(log.agents[0], cell.leader_policy), "n_robots": n,
        "steps": int(m["steps"]), "episode_time": float(m["episode_time"]),
        "mde_mm": 1000.0 * float(m["mde"]), "mde_sq_mm2": 1e6 * float(m["mde_sq"]), "max_mm": 1000.0 * float(m["max"]),
        "collisions": int(m["collisions"]), "robot_collisions": int(m["robot_collisions"]),
        "obstacle_collisions": int(m["obstacle_collisions"]), "min_clearance_m": float(m["min_clearance"]),
        "goal_reached": bool(m["goal_reached"]) if has_goal else None,
        "time_to_goal": None if m.get("time_to_goal") is None else float(m["time_to_goal"]),
        "success": bool(episode_success(m, has_goal)),
        "follower_return": float(np.mean(followers)) if followers else None,
        "leader_return": float(rets[log.agents[0]]) if log.agents[0] in rets else None,
        "wall_s": round(float(wall_s), 4), "key": cell.key,
        # not tabular
        "agents": list(log.agents),
        "mde_matrix_mm": (1000.0 * np.asarray(m["mde_matrix"])).tolist(),
        "max_matrix_mm": (1000.0 * np.asarray(m["max_matrix"])).tolist(),
        "dl_quantiles_mm": quant,
        "events": [list(e) for e in log.events],
        "policies": m.get("policies", {}),
        "record_version": RECORD_VERSION,
        "cell": cell.to_dict(),
    }


def run_cell(cell: Cell) -> dict[str, Any]:
    """Run one cell and return its record (see :func:`episode_record`)."""
    t0 = time.perf_counter()
    result = run_policy_episode(cell.scenario, cell.policy, cell.seed, leader_policy=cell.leader_policy,
                                overrides=cell.overrides)
    return episode_record(result, cell, time.perf_counter() - t0)


def _run_cell_task(cell_dict: Mapping[str, Any]) -> dict[str, Any]:
    """Worker entry point (process pool / Ray task): never raises; errors come back as ``{"error": ...}``."""
    os.environ.setdefault("MPLBACKEND", "Agg")
    cell = Cell.from_dict(cell_dict)
    try:
        return run_cell(cell)
    except Exception as exc:  # noqa: BLE001 - reported per cell by the driver
        msg = f"{type(exc).__name__}: {exc}".replace("\n", " ")
        return {"error": msg, "key": cell.key}


def _read_cell(path: Path, key: str) -> dict[str, Any] | None:
    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(rec, dict) or rec.get("key") != key or rec.get("record_version") != RECORD_VERSION:
        return None
    return rec


# ----------------------------------------------------------------------------------------------
# the grid runner
# ----------------------------------------------------------------------------------------------
BACKENDS = ("process", "serial", "ray")
MAX_WORKERS = 256
"""Most worker processes (or Ray CPUs) of one bench."""


@dataclass
class BenchResult:
    """What :func:`run_bench` did.

    Attributes:
        out: the bench folder. records: every finished cell of the grid (grid order).
        ran, skipped: keys of the cells run now / found finished. failed: key -> error message.
        summary: rows of :func:`summarise`. files: name -> path of the tables and figures written.
    """

    out: Path
    records: list[dict[str, Any]]
    ran: list[str]
    skipped: list[str]
    failed: dict[str, str]
    summary: list[dict[str, Any]]
    files: dict[str, Path]


def _execute(todo: Sequence[Cell], backend: str, workers: int, address: str | None,
             on_done: Callable[[Cell, dict[str, Any]], None], ray_init: Mapping[str, Any] | None) -> None:
    if not todo:
        return
    payloads = {c.key: c.to_dict() for c in todo}
    by_key = {c.key: c for c in todo}
    if backend == "serial" or (backend == "process" and (workers <= 1 or len(todo) <= 1)):
        for c in todo:
            on_done(c, _run_cell_task(payloads[c.key]))
        return
    if backend == "process":
        import multiprocessing
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

        ctx = multiprocessing.get_context("spawn")  # safe with threads (tqdm, torch) in the driver
        with ProcessPoolExecutor(max_workers=min(workers, len(todo)), mp_context=ctx) as pool:
            futures = {pool.submit(_run_cell_task, payloads[c.key]): c.key for c in todo}
            pending = set(futures)
            try:
                while pending:
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for f in done:
                        key = futures[f]
                        try:
                            rec = f.result()
                        except Exception as exc:  # noqa: BLE001 - e.g. a worker killed by the OS
                            rec = {"error": f"worker failed: {type(exc).__name__}: {exc}".replace("\n", " "),
                                   "key": key}
                        on_done(by_key[key], rec)
            except BaseException:
                for f in pending:
                    f.cancel()
                raise
        return
    _execute_ray(todo, payloads, by_key, workers, address, on_done, ray_init)


def _require_ray() -> Any:
    try:
        import ray
    except ImportError as exc:
        raise DependencyNotInstalled(
            "--backend ray needs Ray: `pip install \"ray[default]\"` (or `pip install formation-env[ray]`)"
        ) from exc
    return ray


def _execute_ray(todo: Sequence[Cell], payloads: Mapping[str, Any], by_key: Mapping[str, Cell], workers: int,
                 address: str | None, on_done: Callable[[Cell, dict[str, Any]], None],
                 ray_init: Mapping[str, Any] | None) -> None:
    ray = _require_ray()
    # logging_level WARNING: Ray's INFO start-up line ("Started a local Ray instance") would print into
    # the progress bar on stderr
    kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "ignore_reinit_error": True,
                              "logging_level": logging.WARNING}
    if address is None:
        # a local one-node instance: workers import formation_env from this checkout
        root = str(Path(__file__).resolve().parents[1])
        path = os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH", "")) if p)
        kwargs["num_cpus"] = max(1, workers)
        kwargs["runtime_env"] = {"env_vars": {"PYTHONPATH": path, "MPLBACKEND": "Agg"}}
    else:
        kwargs["address"] = address
    kwargs.update(dict(ray_init or {}))
    started_here = not ray.is_initialized()
    try:
        ray.init(**kwargs)
    except Exception as exc:  # noqa: BLE001 - connection problems become one clear line
        where = f"at {address!r}" if address else "locally"
        raise ConfigError(f"cannot start or reach a Ray cluster {where}: {type(exc).__name__}: {exc}") from None
    try:
        task = ray.remote(num_cpus=1, max_retries=1)(_run_cell_task)
        refs = {task.remote(payloads[c.key]): c.key for c in todo}
        pending = list(refs)
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    key = refs[ref]
                    try:
                        rec = ray.get(ref)
                    except Exception as exc:  # noqa: BLE001 - a dead worker fails its cell only
                        rec = {"error": f"ray task failed: {type(exc).__name__}: {exc}".replace("\n", " "),
                               "key": key}
                    on_done(by_key[key], rec)
        except BaseException:
            for ref in pending:
                with contextlib.suppress(Exception):
                    ray.cancel(ref, force=True)
            raise
    finally:
        if started_here:
            ray.shutdown()


def run_bench(out: str | Path, scenarios: Sequence[str], policies: Sequence[str], seeds: Sequence[int] | str | int,
              *, overrides: Mapping[str, Any] | None = None, leader_policy: str | None = None, workers: int = 1,
              backend: str = "process", address: str | None = None, table_format: str = "csv",
              progress: bool = True, figures: bool = True, ray_init: Mapping[str, Any] | None = None) -> BenchResult:
    """Run every unfinished cell of the grid and write the tables and figures.

    Args:
        out: bench folder (created). scenarios, policies: names / paths. seeds: list, or see :func:`parse_seeds`.
        overrides: scenario overrides shared by every cell (e.g. ``{"max_cycles": 50}``).
        leader_policy: leader policy for every cell (default: each scenario's).
        workers: parallel worker processes (or Ray CPUs of a local Ray instance).
        backend: ``process`` (a spawn process pool; 1 worker runs in-process), ``serial`` or ``ray``.
        address: Ray cluster address (``ray://host:10001`` or ``auto``); ``None`` starts a local instance.
        table_format: ``csv`` or ``parquet``. progress: show a progress bar on stderr.
        figures: write the figures. ray_init: extra keyword arguments of ``ray.init``.

    Returns:
        :class:`BenchResult`. Cells that raised are in ``failed`` and get no file (a rerun retries them).
    """
    if backend not in BACKENDS:
        raise ConfigError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= MAX_WORKERS:
        raise ConfigError(f"workers must be an integer in [1, {MAX_WORKERS}], got {workers!r}")
    require_table_format(table_format)
    if backend == "ray":
        _require_ray()
    seed_list = parse_seeds(seeds) if not isinstance(seeds, (list, tuple)) else parse_seeds(list(seeds))
    cells = make_cells(scenarios, policies, seed_list, overrides, leader_policy)
    out = check_output_dir(out)
    cells_dir = out / "cells"
    cells_dir.mkdir(exist_ok=True)
    for folder in (cells_dir, out, out / "figures"):
        _remove_stale_temps(folder)
    manifest = {
        "kind": "bench", "record_version": RECORD_VERSION, "scenarios": list(scenarios), "policies": list(policies),
        "seeds": seed_list, "overrides": dict(overrides or {}), "leader_policy": leader_policy,
        "table_format": table_format, "cells": [c.key for c in cells], "updated": time.strftime("%Y-%m-%dT%H:%M:%S"),
    }
    atomic_write_text(out / "bench.json", json.dumps(manifest, indent=2))
    records: dict[str, dict[str, Any]] = {}
    skipped: list[str] = []
    for c in cells:
        rec = _read_cell(cells_dir / f"{c.key}.json", c.key)
        if rec is not None:
            records[c.key] = rec
            skipped.append(c.key)
    todo = [c for c in cells if c.key not in records]
    ran: list[str] = []
    failed: dict[str, str] = {}
    bar = Progress(len(todo), progress, desc="bench", unit="cell")

    def on_done(cell: Cell, rec: dict[str, Any]) -> None:
        label = f"{cell.scenario_label} / {cell.policy.label} / seed {cell.seed}"
        if "error" in rec:
            failed[cell.key] = rec["error"]
        else:
            atomic_write_text(cells_dir / f"{cell.key}.json", json.dumps(rec, indent=1))
            records[cell.key] = rec
            ran.append(cell.key)
        bar.update(label)

    try:
        _execute(todo, backend, workers, address, on_done, ray_init)
    finally:
        bar.close()
    ordered = [records[c.key] for c in cells if c.key in records]
    files = write_outputs(out, ordered, table_format, figures)
    return BenchResult(out=out, records=ordered, ran=ran, skipped=skipped, failed=failed,
                       summary=summarise(ordered), files=files)


def write_outputs(out: Path, records: Sequence[Mapping[str, Any]], table_format: str = "csv",
                  figures: bool = True) -> dict[str, Path]:
    """Write ``results.<fmt>``, ``summary.csv``, ``summary.md`` and (optionally) the figures."""
    files: dict[str, Path] = {}
    if not records:
        return files
    rows = [{k: r.get(k) for k in RESULT_COLUMNS} for r in records]
    files["results"] = write_table(rows, out / f"results.{table_format}", table_format, RESULT_COLUMNS)
    summary = summarise(records)
    files["summary_csv"] = write_table(summary, out / "summary.csv", "csv")
    files["summary_md"] = atomic_write_text(out / "summary.md", summary_markdown(summary))
    if figures:
        files.update(write_bench_figures(records, out / "figures"))
    return files


def load_bench(out: str | Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """(manifest, finished cell records in grid order) of a bench folder.

    Raises:
        ConfigError: no ``bench.json`` in the folder.
    """
    out = Path(out)
    try:
        manifest = json.loads((out / "bench.json").read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{str(out)!r} is not a bench folder (cannot read bench.json: {exc})") from None
    recs = []
    for key in manifest.get("cells", []):
        if not isinstance(key, str) or not re.fullmatch(r"[A-Za-z0-9_.-]+", key) or key.startswith("."):
            raise ConfigError(f"{str(out / 'bench.json')!r} lists a cell key {key!r} that is not a plain file stem")
        rec = _read_cell(out / "cells" / f"{key}.json", key)
        if rec is not None:
            recs.append(rec)
    return manifest, recs


# ----------------------------------------------------------------------------------------------
# summary
# ----------------------------------------------------------------------------------------------
def _stats(values: Sequence[float]) -> tuple[float, float]:
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if a.size == 0:
        return float("nan"), float("nan")
    return float(a.mean()), float(a.std(ddof=1)) if a.size > 1 else 0.0


def summarise(records: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per (scenario, policy), in grid order: episodes, mean and sample std (ddof=1; 0 for one seed)
    of MDE and MAX [mm], mean collisions, goal rate (``None`` without a goal), success rate, mean wall time [s]."""
    groups: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    for r in records:
        groups.setdefault((r["scenario"], r["policy"]), []).append(r)
    out = []
    for (scen, pol), rs in groups.items():
        mde = _stats([r["mde_mm"] for r in rs])
        mx = _stats([r["max_mm"] for r in rs])
        goals = [r["goal_reached"] for r in rs if r.get("goal_reached") is not None]
        out.append({
            "scenario": scen, "policy": pol, "episodes": len(rs),
            "mde_mm_mean": mde[0], "mde_mm_std": mde[1], "max_mm_mean": mx[0], "max_mm_std": mx[1],
            "collisions_mean": float(np.mean([r["collisions"] for r in rs])),
            "goal_rate": float(np.mean(goals)) if goals else None,
            "success_rate": float(np.mean([bool(r["success"]) for r in rs])),
            "wall_s_mean": float(np.mean([r["wall_s"] for r in rs])),
        })
    return out


def _pm(mean: float, std: float) -> str:
    return "n/a" if not math.isfinite(mean) else f"{mean:.1f} ± {std:.1f}"


def format_summary(summary: Sequence[Mapping[str, Any]]) -> str:
    """A plain-text table of :func:`summarise` rows (MDE/MAX in mm, mean ± sample std over seeds)."""
    head = ("scenario", "policy", "n", "MDE [mm]", "MAX [mm]", "collisions", "goal", "success")
    rows = [(r["scenario"], r["policy"], str(r["episodes"]), _pm(r["mde_mm_mean"], r["mde_mm_std"]),
             _pm(r["max_mm_mean"], r["max_mm_std"]), f"{r['collisions_mean']:.2f}",
             "-" if r["goal_rate"] is None else f"{100 * r['goal_rate']:.0f}%", f"{100 * r['success_rate']:.0f}%")
            for r in summary]
    widths = [max(len(h), *(len(row[i]) for row in rows)) if rows else len(h) for i, h in enumerate(head)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(head, widths))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(c.ljust(w) for c, w in zip(row, widths)) for row in rows]
    return "\n".join(lines)


def summary_markdown(summary: Sequence[Mapping[str, Any]]) -> str:
    """:func:`summarise` rows as a Markdown table."""
    lines = ["| scenario | policy | episodes | MDE RMS [mm] | MAX [mm] | collisions / episode | goal | success |",
             "|---|---|---:|---:|---:|---:|---:|---:|"]
    for r in summary:
        goal = "-" if r["goal_rate"] is None else f"{100 * r['goal_rate']:.0f}%"
        lines.append(f"| {r['scenario']} | `{r['policy']}` | {r['episodes']} "
                     f"| {_pm(r['mde_mm_mean'], r['mde_mm_std'])} | {_pm(r['max_mm_mean'], r['max_mm_std'])} "
                     f"| {r['collisions_mean']:.2f} | {goal} | {100 * r['success_rate']:.0f}% |")
    note = ("MDE: RMS of Δl_ij over time, mean over pairs; MAX: max |Δl_ij| over time and pairs; "
            "mean ± sample std over seeds.")
    return "\n".join(lines) + "\n\n" + note + "\n"


# ----------------------------------------------------------------------------------------------
# figures (matplotlib's Agg canvas, no pyplot)
# ----------------------------------------------------------------------------------------------
def _figure(w: float, h: float, layout: str | None = None) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), dpi=100, layout=layout)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Any, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    fig.clear()
    return path


def _short(agent: str) -> str:
    m = re.fullmatch(r"(leader|follower)_(\d+)", agent)
    if not m:
        return agent
    return "L" if m.group(1) == "leader" else f"F{int(m.group(2)) + 1}"


def _heat(ax: Any, mat: np.ndarray, rows: Sequence[str], cols: Sequence[str], title: str, fmt: str = "{:.1f}",
          vmax: float | None = None) -> Any:
    """A heat map with values written in the cells; ``vmax`` (default the matrix's own maximum) fixes
    the top of the colour scale so that panels compared side by side share it."""
    if vmax is None:
        finite = mat[np.isfinite(mat)]
        vmax = float(finite.max()) if finite.size else 1.0
    im = ax.imshow(mat, cmap="viridis", vmin=0.0, vmax=vmax if vmax > 0 else 1.0, aspect="auto")
    ax.set_xticks(range(len(cols)), labels=list(cols), rotation=30, ha="right", fontsize=8)
    ax.set_yticks(range(len(rows)), labels=list(rows), fontsize=8)
    ax.set_title(title, fontsize=9)
    if mat.size <= 144:
        for (i, j), v in np.ndenumerate(mat):
            if np.isfinite(v):
                light = v > 0.6 * vmax
                ax.text(j, i, fmt.format(v), ha="center", va="center", fontsize=7, color="k" if light else "w")
    return im


def write_bench_figures(records: Sequence[Mapping[str, Any]], folder: str | Path) -> dict[str, Path]:
    """Paper-style figures of a grid (PNG, written atomically):

    * ``summary_heatmap.png``: mean MDE and MAX [mm] per scenario (rows) x policy (columns);
    * ``matrix_<scenario>.png``: per-pair MDE_ij and MAX_ij matrices [mm] (Recker Figs. 5-6), mean
      over seeds, one column per policy;
    * ``boxplot_<scenario>.png``: Δl_ij over time and pairs pooled over seeds (Recker Fig. 7) and
      the per-episode MDE over seeds, one box per policy.

    The MDE row and the MAX row of a matrix figure each share one colour scale and one colour bar
    across the policies. ``matrix_*`` / ``boxplot_*`` files of an earlier grid in ``folder`` are
    removed, and ``figures.json`` records which cells the figures show (:func:`figures_current`).

    Returns:
        figure name -> path.
    """
    folder = Path(folder)
    files: dict[str, Path] = {}
    if not records:
        return files
    scenarios = list(dict.fromkeys(r["scenario"] for r in records))
    stems = figure_stems(scenarios)
    policies = list(dict.fromkeys(r["policy"] for r in records))
    groups: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    for r in records:
        groups.setdefault((r["scenario"], r["policy"]), []).append(r)

    fig = _figure(max(6.0, 2.2 + 1.3 * len(policies)) * 2 / 1.4, 1.6 + 0.45 * len(scenarios))
    # MDE and MAX are different quantities: one colour scale and colour bar each
    panels = (("mde_mm", "MDE [mm] (mean over seeds)"), ("max_mm", "MAX [mm] (mean over seeds)"))
    for k, (key, name) in enumerate(panels):
        ax = fig.add_subplot(1, 2, k + 1)
        mat = np.array([[np.mean([g[key] for g in groups[(s, p)]]) if (s, p) in groups else np.nan for p in policies]
                        for s in scenarios])
        im = _heat(ax, mat, scenarios, policies, name)
        fig.colorbar(im, ax=ax, shrink=0.8, label=name.split(" (")[0])
    fig.tight_layout()
    files["summary_heatmap"] = _save(fig, folder / "summary_heatmap.png")

    for s in scenarios:
        pols = [p for p in policies if (s, p) in groups]
        agents = groups[(s, pols[0])][0]["agents"]
        labels = [_short(a) for a in agents]
        n = len(agents)
        side = 1.0 + 0.38 * n
        fig = _figure(1.6 + side * len(pols) * 1.15, 2 * side + 0.8, layout="constrained")
        for i, (key, name) in enumerate((("mde_matrix_mm", "MDE"), ("max_matrix_mm", "MAX"))):
            row = []
            for p in pols:
                mats = [np.asarray(g[key], dtype=float) for g in groups[(s, p)] if len(g[key]) == n]
                mat = np.mean(mats, axis=0) if mats else np.full((n, n), np.nan)
                row.append(np.where(np.eye(n, dtype=bool), np.nan, mat))
            finite = np.concatenate([m[np.isfinite(m)] for m in row])
            vmax = float(finite.max()) if finite.size and finite.max() > 0 else 1.0  # one scale per row
            axes = []
            for j, (p, mat) in enumerate(zip(pols, row)):
                ax = fig.add_subplot(2, len(pols), i * len(pols) + j + 1)
                im = _heat(ax, mat, labels, labels, f"{name} · {_slug(p, 24)}", "{:.0f}" if n > 6 else "{:.1f}",
                           vmax=vmax)
                axes.append(ax)
            fig.colorbar(im, ax=axes, shrink=0.9, label=f"{name}_ij [mm]")
        fig.suptitle(f"{s}: per-pair errors, mean over {len(groups[(s, pols[0])])} seed(s)", fontsize=10)
        files[f"matrix_{stems[s]}"] = _save(fig, folder / f"matrix_{stems[s]}.png")

        fig = _figure(2.5 + 2.0 * len(pols), 3.6)
        ax1, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
        pooled = [np.concatenate([np.asarray(g["dl_quantiles_mm"], dtype=float) for g in groups[(s, p)]] or [[]])
                  for p in pols]
        ok = [i for i, v in enumerate(pooled) if v.size]
        if ok:
            ax1.boxplot([pooled[i] for i in ok], whis=1.5, flierprops={"markersize": 2})
            ax1.set_xticks(range(1, len(ok) + 1), labels=[_slug(pols[i], 18) for i in ok], rotation=20, fontsize=8)
        ax1.axhline(0.0, color="#888888", lw=0.8)
        ax1.set_ylabel("Δl_ij = nominal - actual [mm]")
        ax1.set_title("pair errors over time (pooled seeds)", fontsize=9)
        ax2.boxplot([[g["mde_mm"] for g in groups[(s, p)]] for p in pols], whis=1.5)
        ax2.set_xticks(range(1, len(pols) + 1), labels=[_slug(p, 18) for p in pols], rotation=20, fontsize=8)
        ax2.set_ylabel("episode MDE [mm]")
        ax2.set_title("MDE per episode (seeds)", fontsize=9)
        for ax in (ax1, ax2):
            ax.grid(True, axis="y", alpha=0.3)
        fig.suptitle(s, fontsize=10)
        fig.tight_layout()
        files[f"boxplot_{stems[s]}"] = _save(fig, folder / f"boxplot_{stems[s]}.png")
    current = {p.name for p in files.values()}
    for old in [*folder.glob("matrix_*.png"), *folder.glob("boxplot_*.png")]:
        if old.name not in current:  # a figure of an earlier grid in this folder
            old.unlink()
    files["figures_manifest"] = atomic_write_text(folder / FIGURES_MANIFEST, json.dumps(
        {"records": figures_fingerprint(records), "files": sorted(current)}, indent=1))
    return files


FIGURES_MANIFEST = "figures.json"
"""What :func:`write_bench_figures` drew them from (``figures/figures.json``), so that a report can tell
figures of the run it describes from those of an earlier bench into the same folder."""


def figures_fingerprint(records: Sequence[Mapping[str, Any]]) -> str:
    """A digest of the cell records a set of figures shows (their keys and metric values)."""
    payload = json.dumps([[r.get("key"), r.get("mde_mm"), r.get("max_mm")] for r in records], default=str)
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


def figures_current(folder: str | Path, records: Sequence[Mapping[str, Any]]) -> bool:
    """True when ``folder`` holds the figures of exactly these ``records`` (see :data:`FIGURES_MANIFEST`)."""
    try:
        stamp = json.loads((Path(folder) / FIGURES_MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return (isinstance(stamp, dict) and stamp.get("records") == figures_fingerprint(records)
            and all((Path(folder) / name).is_file() for name in stamp.get("files", [])))


# ----------------------------------------------------------------------------------------------
# one recorded run
# ----------------------------------------------------------------------------------------------
VIDEO_FORMATS = ("gif", "mp4", "none")
LOG_COLUMNS = ("step", "time", "agent", "x", "y", "theta", "x_est", "y_est", "theta_est", "v", "omega", "reward",
               "leader", "shape_code")
"""Leading columns of the per-step log (then ``status_*`` policy status and ``sonar_*`` ranges [m])."""


def _jsonable(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.bool_,)):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def run_single(scenario: str, policy: str, out: str | Path, *, seed: int = 0,
               overrides: Mapping[str, Any] | None = None, leader_policy: str | None = None, video: str = "gif",
               fps: float = 6.0, frame_every: int | None = None, table_format: str = "csv",
               video_width: int | None = 480, gif_colors: int = 32, progress: bool = False) -> dict[str, Any]:
    """Run one episode and write its files into ``out`` (each atomically).

    Files: ``metrics.json`` (episode summary, SI units, plus events), ``trajectories.png``,
    ``episode.gif`` / ``episode.mp4`` (unless ``video="none"``), ``log.csv`` / ``log.parquet``
    (one row per step and agent: poses, estimates, commands, sonar ranges, policy status and
    mode) and ``run.json`` (what was run and the file names; written last).

    Args:
        fps: animation frames per second of playback; video_width: largest animation width [px]
            (None keeps the frames' 640 px); gif_colors: GIF palette size (see
            :func:`formation_env.render.write_animation`).
        frame_every: record a frame every k steps (default: about 300 frames at most).
        progress: a bar on stderr counting the episode's steps, then naming each file as it is written.

    Returns:
        ``{"metrics": ..., "files": {name: path}}``.

    Raises:
        ConfigError: bad scenario, policy, override, seed or output folder (before anything runs).
        DependencyNotInstalled: Parquet without pyarrow, MP4 without imageio-ffmpeg.
    """
    from formation_env.render import event_marker, plot_trajectories, write_animation
    from formation_env.validation import validate_seed

    if video not in VIDEO_FORMATS:
        raise ConfigError(f"--video must be one of {list(VIDEO_FORMATS)}, got {video!r}")
    if video == "mp4" and importlib.util.find_spec("imageio_ffmpeg") is None:
        raise DependencyNotInstalled("writing MP4 needs imageio-ffmpeg: `pip install imageio-ffmpeg` (or --video gif)")
    try:
        seed = validate_seed(seed)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"--seed: {exc}") from None
    if seed is None:
        raise ConfigError("--seed must be an integer >= 0")
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise ConfigError(f"--fps must be a number > 0, got {fps!r}")
    if frame_every is not None and (isinstance(frame_every, bool) or not isinstance(frame_every, int)
                                    or frame_every < 1):
        raise ConfigError(f"--frame-every must be an integer >= 1, got {frame_every!r}")
    require_table_format(table_format)
    ov = dict(overrides or {})
    spec = resolve_policy(policy)
    scen = resolve_scenario(scenario)
    check_leader_policy(leader_policy)
    cfg = _load(scen, _merge(model_overrides(spec), ov))
    out = check_output_dir(out)
    _remove_stale_temps(out)
    record = video != "none"
    every = frame_every or max(1, math.ceil(cfg.max_cycles / 300))
    # the bar counts the episode's steps (max_cycles; an early end fills the rest), then names each file
    bar = Progress(int(cfg.max_cycles), progress, desc="run", unit="step")
    try:
        t0 = time.perf_counter()
        result = run_policy_episode(scen, spec, seed, leader_policy=leader_policy, record_frames=record,
                                    frame_every=every, overrides=ov, on_step=lambda k: bar.update(n=1))
        wall = time.perf_counter() - t0
        bar.update(f"episode ended at step {result.metrics['steps']}; writing the log",
                   n=max(0, int(cfg.max_cycles) - bar.done))
        log = result.log
        files: dict[str, Path] = {}
        metrics = _jsonable({**result.metrics, "events": [list(e) for e in log.events], "wall_s": round(wall, 3),
                             "policy_label": spec.label, "overrides": ov})
        files["metrics"] = atomic_write_text(out / "metrics.json", json.dumps(metrics, indent=2))
        files["log"] = write_table(log.to_records(), out / f"log.{table_format}", table_format, LOG_COLUMNS)
        bar.update("writing the trajectory plot", n=0)
        from formation_env.pettingzoo_env import FormationParallelEnv

        env = FormationParallelEnv(cfg)
        env.reset(seed=seed)
        view = env.render_view()
        env.close()
        markers = [(min(int(round(t / log.dt)), len(log.time) - 1), f"{text.split(':')[0]} ({agent}, t = {t:.1f} s)",
                    event_marker(text, k)) for k, (t, agent, text) in enumerate(log.events)]
        files["trajectories"] = plot_trajectories(log.true_pose[..., :2], log.agents, out / "trajectories.png",
                                                  estimated_xy=log.est_pose[..., :2], view=view, markers=markers,
                                                  title=f"{cfg.name} · {spec.label} · seed {seed}")
        if record and result.frames:
            bar.update(f"writing the {video} ({len(result.frames)} frames)", n=0)
            files["video"] = write_animation(result.frames, out / f"episode.{video}", fps=fps, max_width=video_width,
                                             colors=gif_colors)
        manifest = {"kind": "run", "scenario": scenario, "policy": spec.label, "seed": seed, "overrides": ov,
                    "leader_policy": leader_policy, "files": {k: p.name for k, p in files.items()},
                    "created": time.strftime("%Y-%m-%dT%H:%M:%S")}
        files["manifest"] = atomic_write_text(out / "run.json", json.dumps(manifest, indent=2))
        bar.update("done", n=0)
    finally:
        bar.close()
    return {"metrics": metrics, "files": files}
