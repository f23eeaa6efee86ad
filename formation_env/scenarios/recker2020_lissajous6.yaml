# Recker, Heinrich, Raatz (CIRPe 2020) Fig. 3: six MiR200 in the paper-era formation follow a
# leader on the Lissajous x = 3 sin(w t), y = 3 sin(2 w t), w = 0.03 rad/s (one period, 209.4 s).
name: recker2020_lissajous6
description: >-
  Six MiR200 (leader + 5) keep the paper-era formation while the leader tracks one period of a
  3 m Lissajous figure (w = 0.03 rad/s, ratio 2); followers receive the leader's broadcast.
units: m
dt: 0.05                     # 20 Hz, the rate of the repository's trajectory generator
max_cycles: 4200
collision: count
communication: true
arena: {x_min: -12.0, x_max: 12.0, y_min: -12.0, y_max: 12.0, walls: true}
robots:
  leader: {model: mir200, start: [0.0, 0.0], start_heading_deg: 0.0}
  followers:
    - {model: mir200}
    - {model: mir200}
    - {model: mir200}
    - {model: mir200}
    - {model: mir200}
formation: {shape: recker6}
task:
  leader_policy: trajectory-leader
  follower_policy: cartesian
  trajectory: {type: lissajous, amplitude: [3.0, 3.0], omega: 0.03, ratio: 2.0, phase: 0.0, periods: 1.0}
  end_with_trajectory: true
sonar: {cone_width_deg: 30.0, n_rays: 3, firing_mode: all}
odometry:
  pose_source: ground_truth
  ekf_use_accel: true        # the paper fuses the IMU accelerations too (robot_localization imu0: ax)
  slip_moves_robot: true     # the paper's "simulated wheel slip" moves the robot (docs/sensors.md)
observation: {include_pose: true, include_goal: false, include_leader_broadcast: true}
