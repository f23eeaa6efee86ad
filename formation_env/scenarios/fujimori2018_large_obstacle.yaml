# Fujimori, Hosono, Takahashi, Oh-hara (IJMER 2018): three sonar-equipped Pioneers pass a large
# ellipsoidal obstacle in Triangle formation (shape 73), F1 switching to Line (71) to avoid it.
# Origin at L's start, goal (6000, 0) mm, ellipse ~1300 x 800 mm between start and goal.
name: fujimori2018_large_obstacle
description: >-
  Three sonar-equipped Pioneers (L: Pioneer-2, F1/F2: Pioneer-1) in Triangle formation drive 6 m
  to a goal past a 1.3 x 0.8 m ellipse; followers use only their sonars and dead reckoning.
units: m
dt: 0.1                      # Ts = 0.1 s (paper)
max_cycles: 900
collision: terminate
communication: false         # SMI needs no communication (paper)
arena: {x_min: -1.5, x_max: 7.5, y_min: -2.5, y_max: 2.5, walls: true}
obstacles:
  - {type: ellipse, center: [3.0, -0.65], semi_axes: [0.65, 0.4], angle_deg: 0.0}   # see docs/policies_navigator.md
robots:
  leader:
    model: pioneer2
    start: [0.0, 0.0]
    start_heading_deg: 0.0
    v_max: 0.2               # v_max = 200 mm/s (paper)
    omega_max: 6.0           # paper's value; the Pioneer hardware cap (1.75 rad/s) still applies
  followers:
    - {model: pioneer1, v_max: 0.2, omega_max: 6.0}    # F1: d = 600 mm, gamma = +15 deg
    - {model: pioneer1, v_max: 0.2, omega_max: 6.0}    # F2: d = 600 mm, gamma = -30 deg
formation: {shape: fujimori_triangle}
task:
  leader_policy: navigator-leader
  follower_policy: navigator
  goal: [6.0, 0.0]
  goal_tolerance: 0.15
  terminate_on_goal: false   # keep running so the followers settle behind the leader
sonar:
  cone_width_deg: 30.0
  n_rays: 5
  noise_model: proportional
  sigma_min: 0.01
  sigma_rel: 0.01
  firing_mode: sequential    # Pioneer multiplexing: one transducer per 40 ms
  fire_interval: 0.04
odometry:
  pose_source: odometry      # positions from dead reckoning
  # [S0] IV: "the accumulated error on the positions was less than a few centimeters". The env's
  # defaults (formation_env/odometry.py) are tuned for MiR200s on 45.6 m paths [S1]; here they gave a
  # worst-robot final error of 0.17 m (median over seeds 0-29). Rule (docs/policies_navigator.md):
  # every odometry magnitude x c, c = 0.03 m / 0.17 m = 0.18, so that the median worst-robot error
  # is 3 cm ("a few cm"); the model's structure (which errors dominate) is unchanged.
  wheel_noise_rel: 0.0018    # 0.01 x 0.18
  wheel_noise_abs: 0.0009    # 0.005 rad/s x 0.18
  radius_error_std: 0.00036  # 0.002 x 0.18
  track_error_std: 0.0009    # 0.005 x 0.18
  slip_std: 0.0036           # 0.02 x 0.18
  gyro_noise_std: 5.4e-5     # 3e-4 x 0.18 (the gyro is not used by pose_source odometry)
  gyro_bias_std: 3.6e-6      # 2e-5 x 0.18
  gyro_bias_walk: 3.6e-8     # 2e-7 x 0.18
  accel_noise_std: 0.0036    # 0.02 x 0.18
observation: {include_pose: true, include_goal: true}
