# (b) PROBE (not a candidate for shipping): can a policy learn, FROM SCRATCH, to close in on a stopped
# leader from displaced starts with the followers' own sonar and odometry? Only r8's late-phase worlds
# (the formation at the end of the course, leader at (5.8, 0) m 0.2 m before its goal, every robot
# jittered by up to 0.4 m / 20 deg, 30 s) and the late_formation rate of r7/r8 (50 /s, 0.1 m, 1.0 m).
# fs10 (this file): fujimori_probe_late_fs1.yaml (memoryless, 300 k steps) with the last 10 observations
# stacked (1.0 s of sonar history, every transducer fired 3-4 times) and 600 k steps; its like-for-like
# baseline is fs1 run to the same 600 k steps (--set name=fujimori_probe_late_fs1_600k total_steps=600000).
# Seed 0, no periodic validation (the full task is not what it trains); checked with
# baselines/late_phase_check.py.
# PPO settings: stage 1's (fujimori_ppo_stage1.yaml) except gamma 0.99 and 16 worlds of one variant.
name: fujimori_probe_late_fs10
algo: ppo
view: native
scenario: fujimori2018_large_obstacle
learning_agents: followers
leader_policy: navigator-leader
observation: {include_pose: true, include_goal: false, include_leader_broadcast: false}
reward: {pairs: all, w_mde: 1000.0, w_max: 1.0, w_shaping: 20.0, collision_penalty: 500.0}
late_formation: {weight: 50.0, tolerance: 0.1, span: 1.0}
train_variants:
  - {robots: {leader: {start: [5.8, 0.0]}}, start_jitter: {position: 0.4, heading_deg: 20.0}, max_cycles: 300}
num_worlds: 16
seed: 0
total_steps: 600000
torch_threads: 1
normalize_reward: true
lr_schedule: linear
frame_stack: 10
algo_kwargs:
  n_steps: 256
  batch_size: 2048
  n_epochs: 10
  learning_rate: 1.0e-3
  gamma: 0.99
  gae_lambda: 0.95
  use_sde: true
  sde_sample_freq: 8
  policy_kwargs: {log_std_init: -2.0, net_arch: [128, 128]}
eval:
  every_steps: 0
  seeds: []
  test_seeds: [100, 101, 102, 103, 104, 105, 106, 107, 108, 109, 110, 111, 112, 113, 114, 115, 116, 117, 118, 119]
  overrides: {start_jitter: {position: 0.05, heading_deg: 5.0}}
  worlds:
    - {}
    - {scenario: fujimori2018_large_obstacle_random}
checkpoint_every: 0
wall_budget_s: 0
stop_after_steps: 0
