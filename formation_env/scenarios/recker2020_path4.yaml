# Recker et al. Fig. 4: four MiR200 in a 2 m square (leader at the front-left corner) drive a
# ~45.6 m path; the paper reports 78 mm drift between robots 1 and 2 with fused (EKF) estimates.
name: recker2020_path4
description: >-
  Four MiR200 in a 2 m square follow a leader along a ~45.6 m path; estimates from the EKF
  fusion of wheel odometry and IMU.
units: m
dt: 0.05
max_cycles: 3928           # 196.4 s at 0.25 m/s along the 45.7 m planned path
collision: count
communication: true
arena: {x_min: -20.0, x_max: 20.0, y_min: -20.0, y_max: 20.0, walls: true}
robots:
  leader: {model: mir200, start: [-10.0, 9.0], start_heading_deg: 0.0}
  followers:
    - {model: mir200}
    - {model: mir200}
    - {model: mir200}
formation: {shape: recker4}
task:
  leader_policy: trajectory-leader
  follower_policy: cartesian
  trajectory: {type: planned, map: recker_hall, speed: 0.25}   # A* on a hall map + smoothing (planning.py)
  end_with_trajectory: true
sonar: {cone_width_deg: 30.0, n_rays: 3, firing_mode: all}
odometry:
  pose_source: ekf
  ekf_use_accel: true        # the paper fuses the IMU accelerations too (robot_localization imu0: ax)
  slip_moves_robot: true     # the paper's "simulated wheel slip" moves the robot (docs/sensors.md)
observation: {include_pose: true, include_goal: false, include_leader_broadcast: true}
