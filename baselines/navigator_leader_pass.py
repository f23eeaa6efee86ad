"""The leader's pass of a near obstacle in the random family (issue 10 item 3, branch navpassL).

One random world (default 27: a quadrilateral whose near corner lies 1.3 m ahead of L's start), two episodes:
the combined switch set of the navleader / navfollow rounds (the lane pursuit holds a heading along the obstacle's
face and L creeps into it) and the same set with this round's leader switches (``leader_pass_replan``,
``leader_pass_clear``, ``leader_pass_delay`` 0, ``leader_pass_cone``). Each robot's true trace with its footprint
every 5 s and the obstacle; the titles say how each episode ended. Writes ``docs/img/navigator_leader_pass.png``
(or ``--out``). Units: m, s.

    MPLBACKEND=Agg PYTHONPATH=$PWD python baselines/navigator_leader_pass.py --seed 27
"""

from __future__ import annotations

import argparse
import math

import numpy as np

COMBINED = dict(leader_pass=True, leader_open_speed=0.2, open_base=0.07, yield_speed=0.03, guard_reverse=0.06,
                follow_reverse_max=0.005)
PASS = dict(leader_pass_replan=True, leader_pass_clear=True, leader_pass_delay=0.0, leader_pass_cone=True)


def _footprint(ax: object, pose: np.ndarray, colour: str, half_l: float, half_w: float, offset: float) -> None:
    """A robot's rectangle [m] at pose (x, y, theta), its centre ``offset`` [m] ahead of the axle."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    corners = np.array([(half_l, half_w), (-half_l, half_w), (-half_l, -half_w), (half_l, -half_w), (half_l, half_w)])
    corners[:, 0] += offset
    pts = corners @ np.array([[c, s], [-s, c]]) + pose[:2]
    ax.plot(pts[:, 0], pts[:, 1], color=colour, lw=0.6)  # type: ignore[attr-defined]


def _draw_obstacle(ax: object, seed: int) -> None:
    """The world's obstacle (from the env's scene after ``reset(seed)``) in grey."""
    from matplotlib.patches import Circle, Ellipse, Polygon

    from formation_env.config import load_scenario
    from formation_env.pettingzoo_env import FormationParallelEnv

    env = FormationParallelEnv(load_scenario("fujimori2018_large_obstacle_random"))
    env.reset(seed=seed)
    scene = env.world.scene
    for cx, cy, r in scene.circles[0]:
        if abs(cx) < 100.0:
            ax.add_patch(Circle((cx, cy), r, color="0.75"))  # type: ignore[attr-defined]
    for cx, cy, a, b, ang in scene.ellipses[0]:
        if abs(cx) < 100.0:
            ax.add_patch(Ellipse((cx, cy), 2 * a, 2 * b, angle=math.degrees(ang), color="0.75"))  # type: ignore
    for poly in scene.polygons[0]:
        if abs(poly[0, 0]) < 100.0:
            ax.add_patch(Polygon(poly, closed=True, color="0.75"))  # type: ignore[attr-defined]


def main(argv: list[str] | None = None) -> None:
    """Command line: ``--seed N --out PATH``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=27)
    ap.add_argument("--out", default="docs/img/navigator_leader_pass.png")
    args = ap.parse_args(argv)

    import matplotlib.pyplot as plt

    from formation_env.episode import run_episode
    from formation_env.policies.navigator.evaluation import judge
    from formation_env.progress import progress_iter
    from formation_env.robots import list_robot_models

    models = list_robot_models()
    bodies = [models["pioneer2"], models["pioneer1"], models["pioneer1"]]
    colours, names = ["k", "tab:red", "tab:blue"], ["L", "F1", "F2"]
    settings = [("combined set", COMBINED), ("combined set + navpassL leader switches", {**COMBINED, **PASS})]
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.2), sharey=True)
    for ax, (label, params) in zip(axes, progress_iter(settings, enabled=True, desc="episodes", unit="episode")):
        res = run_episode("fujimori2018_large_obstacle_random", "navigator", leader_policy="navigator-leader",
                          seed=args.seed, policy_params={"navigator": params, "navigator-leader": params})
        log, out = res.log, judge(res)
        _draw_obstacle(ax, args.seed)
        for i, name in enumerate(names):
            ax.plot(log.true_pose[:, i, 0], log.true_pose[:, i, 1], color=colours[i], lw=1.2, label=name)
            for k in range(0, len(log.time), 50):  # every 5 s
                _footprint(ax, log.true_pose[k, i], colours[i], bodies[i].half_length, bodies[i].half_width,
                           bodies[i].center_offset)
        ax.plot([6.0], [0.0], "x", color="tab:green", ms=10, mew=2, label="goal")
        ax.set_title(f"world {args.seed}, {label}:\n" + ("success" if out.success else out.cause), fontsize=9)
        ax.set_xlabel("x [m]")
        ax.set_aspect("equal")
        ax.set_xlim(-1.0, 7.0)
        ax.set_ylim(-2.5, 2.5)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("y [m]")
    axes[1].legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
