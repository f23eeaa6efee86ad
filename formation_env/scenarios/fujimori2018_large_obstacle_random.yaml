# Procedural family of fujimori2018_large_obstacle (issue 10): the same robots, starts, goal and
# sensors; at every reset ONE large obstacle (ellipse, circle or rectangle, 0.8-2.0 m across each
# axis, any orientation) is placed 2-4 m ahead, across the path of L, F1 or F2 (chosen uniformly),
# on either side of it. Every draw comes from the env's seeded generator.
name: fujimori2018_large_obstacle_random
description: >-
  Fujimori's three Pioneers in Triangle formation drive 6 m to a goal past one random large
  obstacle (ellipse, circle or rectangle, 0.8-2.0 m) across the path of L, F1 or F2.
units: m
dt: 0.1                      # Ts = 0.1 s (paper)
max_cycles: 900
collision: terminate
communication: false         # SMI needs no communication (paper)
arena: {x_min: -1.5, x_max: 7.5, y_min: -2.5, y_max: 2.5, walls: true}
procedural:
  large_obstacle: true
  large_size: [0.8, 2.0]      # extent of each axis [m]
  large_x: [2.0, 4.0]         # centre ahead of L's start [m] (near / far)
  clearance: 0.3              # free space to every start pose and to the goal [m]
  max_tries: 200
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
  pose_source: odometry      # positions from dead reckoning (paper: error "a few cm")
observation: {include_pose: true, include_goal: true}
