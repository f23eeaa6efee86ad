"""Goal seeking with reactive avoidance for the formation leader (policy ``navigator-leader``).

[S0] gives only that L travels from its start to the goal (6, 0) m at v0 and avoids the obstacle;
the leader law is our reconstruction [RECON]: N-mode = head for the goal at v0 with a proportional
heading loop; A-mode = the same eight sub-modes as the followers (all sonars watch for obstacles,
there is no leader to track); N-s Keep Command after A-mode; F-mode = linear deceleration inside
``final_radius`` and a stop inside ``final_stop``. Units: m, rad, s.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from formation_env.kinematics import wrap_angle
from formation_env.policies.navigator import avoidance
from formation_env.policies.navigator.config import (
    A_FLAGS,
    FLAG_FINAL,
    FLAG_NF,
    FLAG_NS,
    MODE_NAMES,
    NavigatorConfig,
)
from formation_env.types import SensorPacket


class LeaderNavigator:
    """State machine of the leader; ``step(packet)`` returns (v [m/s], omega [rad/s])."""

    def __init__(self, config: NavigatorConfig) -> None:
        self.cfg = config

    def reset(self, packet: SensorPacket) -> None:
        self.angles = np.asarray(packet.sonar_angles, dtype=np.float64)
        self.groups = avoidance.sonar_groups(self.angles)
        self.thresholds = avoidance.detection_thresholds(self.angles, self.cfg)
        self.flag = FLAG_NF
        self.command = (0.0, 0.0)
        self.a_command = (0.0, 0.0)
        self.keep_until = -math.inf
        self.back_until = -math.inf
        self.shape_code = int(packet.shape_code)
        self.goal_distance = math.nan
        self.arrived = False

    def step(self, packet: SensorPacket) -> tuple[float, float]:
        cfg = self.cfg
        t = float(packet.time)
        pose = np.asarray(packet.pose_estimate, dtype=np.float64)
        ranges = np.asarray(packet.sonar_ranges, dtype=np.float64)
        self.shape_code = int(packet.shape_code)
        if packet.goal is not None and float(np.hypot(*(np.asarray(packet.goal) - pose[:2]))) < cfg.final_stop:
            self.arrived = True
        if self.arrived:  # at the goal: stay stopped (no more avoidance manoeuvres)
            self.flag = FLAG_FINAL
            self.command = (0.0, 0.0)
            return 0.0, 0.0
        detected = avoidance.detect_obstacles(ranges, self.thresholds)
        flag = avoidance.classify(detected, self.groups, ranges, cfg.back_distance)
        if t < self.back_until:
            flag = avoidance.FLAG_BACK
        elif flag == avoidance.FLAG_BACK:
            self.back_until = t + cfg.back_time
        previous = self.flag
        if flag is not None:
            command = avoidance.avoidance_command(flag, ranges, self.groups, self.thresholds, cfg)
            self.a_command = command
            self.flag = flag
        elif cfg.use_keep_command and (previous in A_FLAGS or (previous == FLAG_NS and t < self.keep_until)):
            if previous in A_FLAGS:
                self.keep_until = t + cfg.keep_time
            command = self.a_command
            self.flag = FLAG_NS
        else:
            command = self._seek(pose, packet.goal)
        v = float(np.clip(command[0], -cfg.v_max, cfg.v_max))
        w = float(np.clip(command[1], -cfg.omega_max, cfg.omega_max))
        self.command = (v, w)
        return v, w

    def _seek(self, pose: np.ndarray, goal: np.ndarray | None) -> tuple[float, float]:
        cfg = self.cfg
        self.flag = FLAG_NF
        if goal is None:
            return cfg.v0, 0.0
        dx, dy = float(goal[0] - pose[0]), float(goal[1] - pose[1])
        dist = math.hypot(dx, dy)
        self.goal_distance = dist
        err = float(wrap_angle(math.atan2(dy, dx) - pose[2]))
        omega = float(np.clip(cfg.leader_heading_gain * err, -cfg.omega_avoid, cfg.omega_avoid))
        v = cfg.v0 * max(0.0, math.cos(err))
        if dist < cfg.final_radius:
            self.flag = FLAG_FINAL
            v *= float(np.clip((dist - cfg.final_stop) / (cfg.final_radius - cfg.final_stop), 0.0, 1.0))
            if dist < cfg.final_stop:
                return 0.0, 0.0
        return v, omega

    def status(self) -> dict[str, Any]:
        return {
            "mode_flag": int(self.flag),
            "mode": MODE_NAMES.get(self.flag, str(self.flag)),
            "shape_code": int(self.shape_code),
            "leader": None,
            "goal_distance": float(self.goal_distance),
            "v_cmd": float(self.command[0]),
            "omega_cmd": float(self.command[1]),
        }
