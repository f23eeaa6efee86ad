# Procedural worlds: at every reset the leader's start, the goal and circle obstacles are sampled
# from the env's seeded generator (bounded rejection sampling; infeasible requests raise).
name: random
description: >-
  Random worlds: a wedge of Pioneer-1 robots, random circle obstacles, a random goal 3-6 m away.
units: m
dt: 0.1
max_cycles: 400
collision: terminate
communication: true
arena: {x_min: -5.0, x_max: 5.0, y_min: -5.0, y_max: 5.0, walls: true}
robots:
  leader: {model: pioneer1}
  followers:
    - {model: pioneer1}
    - {model: pioneer1}
formation: {shape: wedge, spacing: 0.8}
task:
  leader_policy: goal-seeker
  follower_policy: cartesian
  goal_tolerance: 0.25
  terminate_on_goal: true
procedural:
  n_obstacles: 3
  obstacle_radius: [0.2, 0.5]
  goal_distance: [3.0, 6.0]
  clearance: 0.15
  max_tries: 200
odometry:
  pose_source: ekf
observation: {include_pose: true, include_goal: true, include_leader_broadcast: true}
