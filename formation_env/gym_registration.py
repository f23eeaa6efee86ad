"""Gymnasium ids of the single-follower view (:class:`formation_env.wrappers.FollowerEnv`).

=====================================  ==================================================================
id                                     what it is
=====================================  ==================================================================
``formation_env/Follower-v0``          any scenario (``scenario=...`` keyword, default the Lissajous one)
``formation_env/LissajousFollower-v0`` ``recker2020_lissajous6``: ``follower_0`` learns behind the
                                       ``trajectory-leader``; the other four followers run ``cartesian``
``formation_env/FujimoriFollower-v0``  ``fujimori2018_large_obstacle``: ``follower_0`` learns from its
                                       sonars and odometry only (no goal in the observation); the leader
                                       runs ``navigator-leader``, ``follower_1`` runs ``navigator``
=====================================  ==================================================================

Every keyword of :class:`~formation_env.wrappers.FollowerEnv` can be passed to
``gymnasium.make`` (``agent=``, ``policies=``, ``leader_policy=``, scenario overrides such as
``max_cycles=``). The env truncates by itself (``max_cycles`` or the end of the leader's
trajectory), so no ``TimeLimit`` wrapper is added.

Usage::

    import gymnasium, formation_env                      # registers the ids
    env = gymnasium.make("formation_env/Follower-v0", scenario="recker2020_lissajous6")
"""

from __future__ import annotations

from typing import Any

ENTRY_POINT = "formation_env.wrappers:FollowerEnv"

ENV_IDS: dict[str, dict[str, Any]] = {
    "formation_env/Follower-v0": {},
    "formation_env/LissajousFollower-v0": {
        "scenario": "recker2020_lissajous6",
        "agent": "follower_0",
        "leader_policy": "trajectory-leader",
        "policies": "cartesian",
    },
    "formation_env/FujimoriFollower-v0": {
        "scenario": "fujimori2018_large_obstacle",
        "agent": "follower_0",
        "leader_policy": "navigator-leader",
        "policies": "navigator",
        "observation": {"include_pose": True, "include_goal": False, "include_leader_broadcast": False},
    },
}


def register_envs() -> list[str]:
    """Register the ids of :data:`ENV_IDS` with Gymnasium (idempotent); returns the ids."""
    import gymnasium

    for env_id, kwargs in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=ENTRY_POINT, kwargs=dict(kwargs))
    return list(ENV_IDS)
