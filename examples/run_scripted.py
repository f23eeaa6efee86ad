"""Run one scripted formation episode, write a GIF and a trajectory plot, print the metrics.

python examples/run_scripted.py                       # Fujimori et al.'s large-obstacle run
python examples/run_scripted.py --scenario recker2020_lissajous6 --policy cartesian --max-cycles 1200
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
from pathlib import Path
from typing import Any

os.environ.setdefault("MPLBACKEND", "Agg")


def run(
    scenario: str = "fujimori2018_large_obstacle",
    policy: str | None = None,
    out: str | Path = "outputs/quickstart",
    seed: int = 0,
    max_cycles: int | None = None,
    frame_every: int = 3,
    gif: bool = True,
) -> dict[str, Any]:
    """Run the episode, write ``episode.gif`` and ``trajectories.png`` into ``out``; return the metrics."""
    import formation_env
    from formation_env.render import event_marker, plot_trajectories, write_animation

    overrides = {} if max_cycles is None else {"max_cycles": max_cycles}
    result = formation_env.run_episode(
        scenario, policy, seed=seed, record_frames=gif, frame_every=frame_every, **overrides
    )
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    if gif:
        # 6 frames per second of playback (3 steps each: 1.8x real time) keeps a 30 s GIF under 1 MB
        paths["gif"] = str(write_animation(result.frames, out / "episode.gif", fps=6))
        if importlib.util.find_spec("imageio_ffmpeg") is not None:  # MP4 where available (about half the GIF)
            paths["mp4"] = str(write_animation(result.frames, out / "episode.mp4", fps=6))
    log = result.log
    env = formation_env.parallel_env(scenario, **overrides)
    env.reset(seed=seed)
    markers = [(int(round(t / log.dt)), f"{agent}: {text.split(': ')[-1]}", event_marker(text, k))
               for k, (t, agent, text) in enumerate(log.events)]
    paths["plot"] = str(
        plot_trajectories(
            log.true_pose[..., :2],
            log.agents,
            out / "trajectories.png",
            estimated_xy=log.est_pose[..., :2],
            view=env.render_view(),
            markers=markers,
            title=f"{scenario} (seed {seed})",
        )
    )
    env.close()
    metrics = {k: v for k, v in result.metrics.items() if not k.endswith("_matrix")}
    (out / "metrics.json").write_text(json.dumps(result.metrics, indent=2))
    return {"metrics": metrics, "files": paths, "events": log.events}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="fujimori2018_large_obstacle")
    parser.add_argument("--policy", default=None, help="follower policy name (default: the scenario's)")
    parser.add_argument("--out", default="outputs/quickstart")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-cycles", type=int, default=None)
    parser.add_argument("--no-gif", action="store_true")
    args = parser.parse_args()
    res = run(args.scenario, args.policy, args.out, args.seed, args.max_cycles, gif=not args.no_gif)
    m = res["metrics"]
    print(f"scenario {m['scenario']}  seed {m['seed']}  policies {m['policies']}")
    print(
        f"episode time {m['episode_time']:.1f} s ({m['steps']} steps)  goal reached {m['goal_reached']}"
        f"  time to goal {m['time_to_goal']}"
    )
    print(
        f"MDE (RMS, mean over pairs) {m['mde'] * 1000:.1f} mm   MDE^2 {m['mde_sq'] * 1e6:.0f} mm^2   "
        f"MAX {m['max'] * 1000:.1f} mm"
    )
    print(
        f"collisions {m['collisions']} (robot {m['robot_collisions']}, obstacle {m['obstacle_collisions']})"
        f"   min clearance {m['min_clearance'] * 1000:.0f} mm"
    )
    for t, agent, text in res["events"]:
        print(f"  t = {t:5.1f} s  {agent}: {text}")
    for kind, path in res["files"].items():
        print(f"wrote {kind}: {path}")


if __name__ == "__main__":
    main()
