"""Success criterion and many-seed evaluation of the navigator (used by tests, ablation, reproduction).

Success of one episode (issue 10): the leader reaches the goal, no collision of any kind happens,
and at the end every pairwise distance is within ``pair_tolerance`` (0.2 m) of its nominal value.
Rates are reported with a Wilson 95 % interval. Run ``python -m formation_env.policies.navigator.evaluation
--help`` for a command-line sweep. Units: m, s.
"""

from __future__ import annotations

import argparse
import math
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

PAIR_TOLERANCE = 0.2  # [m] final |l~_ij - l_ij| allowed for success


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score 95 % interval of a binomial rate (lo, hi), both in [0, 1]; (0, 1) when n = 0."""
    if n <= 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def mean_ci(values: Iterable[float], z: float = 1.959964) -> tuple[float, float, int]:
    """(mean, half width of the normal-approximation 95 % interval, count) of the finite values."""
    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=np.float64)
    if x.size == 0:
        return math.nan, math.nan, 0
    half = z * float(x.std(ddof=1)) / math.sqrt(x.size) if x.size > 1 else math.nan
    return float(x.mean()), half, int(x.size)


def scenario_variant(name: str = "fujimori2018_large_obstacle", n_followers: int | None = None,
                     mirror: bool = False) -> dict[str, Any]:
    """A packaged Fujimori scenario as a mapping, with ``n_followers`` (1 to 4, Fujimori wedge) and/or
    its obstacles mirrored about L's path (y -> -y: the obstacle then blocks F2 instead of F1)."""
    import dataclasses

    from formation_env.config import load_scenario

    cfg = load_scenario(name)
    data = dataclasses.asdict(cfg)
    if n_followers is not None:
        one = data["robots"]["followers"][0]
        data["robots"]["followers"] = [dict(one) for _ in range(n_followers)]
        data["name"] = f"{cfg.name}_{n_followers}f"
    if mirror:
        for ob in data["obstacles"]:
            ob["center"] = [ob["center"][0], -ob["center"][1]]
            if ob.get("angle_deg") is not None:
                ob["angle_deg"] = -ob["angle_deg"]
        data["name"] = f"{data['name']}_mirrored"
    return data


@dataclass
class Outcome:
    """Verdict on one episode: ``success`` and, if it failed, the first cause (a short text);
    ``refusals``: formation-change requests the env refused (``formation_change``)."""

    success: bool
    cause: str
    final_pair_error: float
    events: dict[str, float] = field(default_factory=dict)
    refusals: int = 0


def _first_event_times(log: Any, agent: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for k, st in enumerate(log.status):
        text = (st.get(agent) or {}).get("event") or ""
        for name in ("Form Change", "N-r start", "Reconstruction done"):
            if name in text and name not in out:
                out[name] = float(log.time[k])
    return out


def judge(result: Any, pair_tolerance: float = PAIR_TOLERANCE) -> Outcome:
    """Apply the success criterion to an :class:`~formation_env.episode.EpisodeResult`."""
    m, log = result.metrics, result.log
    final = float(np.max(np.abs(log.pair_error[-1]))) if log.pair_error.size else 0.0
    events: dict[str, float] = {}
    refusals = int(m.get("formation_refusals", 0))
    for agent in log.agents[1:]:
        for name, t in _first_event_times(log, agent).items():
            events.setdefault(name, t)
    collisions = [e for e in log.events if e[2].startswith("collision")]
    if collisions:
        t, agent, text = collisions[0]
        kind = "obstacle" if "obstacle" in text else "robot"
        return Outcome(False, f"{kind} collision: {agent} {text} at {t:.1f} s", final, events, refusals)
    if not m.get("goal_reached"):
        return Outcome(False, "leader did not reach the goal", final, events, refusals)
    if final > pair_tolerance:
        n = log.pair_error.shape[1]
        i, j = np.unravel_index(int(np.argmax(np.abs(log.pair_error[-1]))), (n, n))
        return Outcome(
            False, f"final pair error {final:.2f} m > {pair_tolerance} m ({log.agents[i]}-{log.agents[j]})",
            final, events, refusals,
        )
    return Outcome(True, "", final, events, refusals)


def cause_kind(cause: str) -> str:
    """A failure cause without its time and numbers (for counting)."""
    if cause.startswith("final pair error"):
        return f"final pair error > {PAIR_TOLERANCE} m"
    return cause.split(" at ")[0].split(" (")[0]


@dataclass
class Sweep:
    """Outcomes of many episodes of one setting."""

    label: str
    outcomes: list[Outcome]
    seeds: list[int]

    @property
    def successes(self) -> int:
        return sum(o.success for o in self.outcomes)

    @property
    def rate(self) -> float:
        return self.successes / max(1, len(self.outcomes))

    def summary(self) -> str:
        """One line: rate, Wilson interval, failure causes (grouped by kind and agent)."""
        n = len(self.outcomes)
        lo, hi = wilson_interval(self.successes, n)
        causes = Counter(cause_kind(o.cause) for o in self.outcomes if not o.success)
        failed = [s for s, o in zip(self.seeds, self.outcomes) if not o.success]
        text = f"{self.label}: {self.successes}/{n} = {100 * self.rate:.0f} % (95 % CI {100 * lo:.0f}-{100 * hi:.0f} %)"
        if causes:
            text += "; failures: " + ", ".join(f"{c} x{k}" for c, k in causes.most_common())
            text += f"; failed seeds {failed[:20]}"
        refused = [(s, o.refusals) for s, o in zip(self.seeds, self.outcomes) if o.refusals]
        if refused:
            text += f"; formation requests refused (seed, count): {refused[:20]}"
        return text


def judged_episodes(
    scenario: Any,
    seeds: Sequence[int],
    follower_policy: str = "navigator",
    leader_policy: str = "navigator-leader",
    policy_params: Mapping[str, Mapping[str, Any]] | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> list[Outcome]:
    """Judge one episode per seed, all seeds as one batched core run (:func:`~formation_env.episode_batch.
    run_episodes`, which equals ``run_episode`` seed by seed); only what :func:`judge` reads is logged."""
    from formation_env.episode_batch import run_episodes

    results = run_episodes(scenario, follower_policy, list(seeds), leader_policy=leader_policy,
                           policy_params=policy_params, log_fields=("time", "pair_error"), status=True,
                           **dict(overrides or {}))
    return [judge(r) for r in results]


def sweep(
    scenario: Any,
    seeds: Iterable[int],
    label: str = "",
    follower_policy: str = "navigator",
    leader_policy: str = "navigator-leader",
    policy_params: Mapping[str, Mapping[str, Any]] | None = None,
    progress: bool = False,
    batch: int = 16,
    workers: int = 1,
    **overrides: Any,
) -> Sweep:
    """Run one episode per seed and judge each.

    The seeds run in batches of ``batch`` worlds through one batched core each (results equal per-seed
    ``run_episode`` runs), spread over ``workers`` processes (``spawn``).

    Raises:
        ConfigError: ``batch`` or ``workers`` not a positive integer.
    """
    from formation_env.errors import ConfigError
    from formation_env.progress import Progress

    for name, value in (("batch", batch), ("workers", workers)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ConfigError(f"sweep {name} must be a positive integer, got {value!r}")
    seeds = list(seeds)
    chunks = [seeds[i:i + batch] for i in range(0, len(seeds), batch)]
    args = (follower_policy, leader_policy, policy_params, overrides)
    outcomes: list[Outcome] = []
    with Progress(len(seeds), enabled=progress, desc=label or "episodes", unit="episode") as bar:
        if workers == 1 or len(chunks) == 1:
            done: Iterable[list[Outcome]] = (judged_episodes(scenario, c, *args) for c in chunks)
            for chunk, out in zip(chunks, done):
                outcomes += out
                for s in chunk:
                    bar.update(f"seed {s}")
        else:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            ctx = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(max_workers=min(workers, len(chunks)), mp_context=ctx) as pool:
                futures = [pool.submit(judged_episodes, scenario, c, *args) for c in chunks]
                for chunk, fut in zip(chunks, futures):  # in seed order
                    outcomes += fut.result()
                    for s in chunk:
                        bar.update(f"seed {s}")
    return Sweep(label or str(scenario), outcomes, seeds)


def main(argv: list[str] | None = None) -> None:
    """Command line: ``--scenario NAME --seeds 0-99 [--noise-scale X] [--followers N] [--mirror]
    [--jitter POSITION_M HEADING_DEG] [--set k=v ...]``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="fujimori2018_large_obstacle")
    ap.add_argument("--seeds", default="0-29", help="a-b (inclusive) or comma list")
    ap.add_argument("--noise-scale", type=float, default=None)
    ap.add_argument("--policy", default="navigator")
    ap.add_argument("--set", action="extend", nargs="+", default=[],
                    help="NavigatorConfig overrides k=v (followers and leader; may repeat)")
    ap.add_argument("--followers", type=int, default=None, help="1 to 4 followers (Fujimori wedge)")
    ap.add_argument("--mirror", action="store_true", help="mirror the obstacles about L's path")
    ap.add_argument("--jitter", type=float, nargs=2, metavar=("POSITION_M", "HEADING_DEG"), default=None,
                    help="start jitter: uniform position offset up to POSITION_M [m] and heading up to HEADING_DEG "
                         "[deg] per robot (scenario.start_jitter; not for procedural scenarios)")
    ap.add_argument("--progress", action="store_true")
    ap.add_argument("--batch", type=int, default=16, help="worlds per batched core run")
    ap.add_argument("--workers", type=int, default=1, help="processes")
    args = ap.parse_args(argv)
    if "-" in args.seeds:
        a, b = args.seeds.split("-")
        seeds = list(range(int(a), int(b) + 1))
    else:
        seeds = [int(s) for s in args.seeds.split(",")]
    from formation_env.bench.inputs import parse_overrides  # the CLI's key=value parser (YAML values)

    params: dict[str, Any] = parse_overrides(args.set)
    overrides: dict[str, Any] = {}
    if args.noise_scale is not None:
        overrides["noise_scale"] = args.noise_scale
    if args.jitter is not None:
        overrides["start_jitter"] = {"position": args.jitter[0], "heading_deg": args.jitter[1]}
    pp = {args.policy: params, "navigator-leader": params} if params else None
    scenario: Any = args.scenario
    if args.followers is not None or args.mirror:
        scenario = scenario_variant(args.scenario, args.followers, args.mirror)
    result = sweep(scenario, seeds, label=(f"{args.scenario} f={args.followers} mirror={args.mirror} "
                          f"noise={args.noise_scale} jitter={args.jitter} {args.policy} {args.set}"),
                   follower_policy=args.policy, policy_params=pp, progress=args.progress, batch=args.batch,
                   workers=args.workers, **overrides)
    print(result.summary())
    for s, o in zip(result.seeds, result.outcomes):
        if not o.success:
            print(f"  seed {s}: {o.cause}; events {o.events}")


if __name__ == "__main__":
    main()
