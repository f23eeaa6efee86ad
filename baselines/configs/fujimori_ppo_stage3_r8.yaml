# (b) STAGE 3, run r8: r7 (fujimori_ppo_stage3_r7.yaml: the dense late_formation rate, its weight rule and
# the reasons are there) plus a fourth training variant, "late-phase worlds" (a curriculum of the part of
# the task stage 2 never learned):
# the formation starts at the end of the course (leader at (5.8, 0), 0.2 m before its goal), every robot
# jittered by up to 0.4 m / 20 deg, 30 s long (max_cycles 300). The jitter puts the followers 0.3-0.8 m
# off their pair distances (stage 2 ends 0.5-0.6 m off), the leader drives the last 0.2-0.4 m and stops,
# and from then on the late_formation rate pays for closing in: every such episode is a late phase that
# starts displaced, where in the full task the late phase comes once per 90 s episode, after the obstacle.
# 0.4 m is the jitter whose pair errors cover stage 2's final 0.52-0.64 m (measured on 8 reset worlds:
# 0.30-0.76 m). Warm start from stage 2 (as r7, not from r7), 1.0 M steps; everything else as r7:
name: fujimori_ppo_stage3_r8
algo: ppo
view: native
scenario: fujimori2018_large_obstacle
learning_agents: followers
leader_policy: navigator-leader
init_model: baselines/models/fujimori_ppo_stage2.zip
observation: {include_pose: true, include_goal: false, include_leader_broadcast: false}
reward: {pairs: all, w_mde: 1000.0, w_max: 1.0, w_shaping: 20.0, collision_penalty: 500.0}
late_formation: {weight: 50.0, tolerance: 0.1, span: 1.0}
train_variants:                   # num_worlds worlds each
  - {}
  - {start_jitter: {position: 0.05, heading_deg: 5.0}}
  - {scenario: fujimori2018_large_obstacle_random}          # one random large obstacle per reset
  - {robots: {leader: {start: [5.8, 0.0]}}, start_jitter: {position: 0.4, heading_deg: 20.0}, max_cycles: 300}
num_worlds: 8
seed: 0
total_steps: 1000000
torch_threads: 1
normalize_reward: true
lr_schedule: linear
algo_kwargs:
  n_steps: 256
  batch_size: 2048
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  use_sde: true
  sde_sample_freq: 8
  policy_kwargs: {log_std_init: -3.0, net_arch: [128, 128]}
eval:
  every_steps: 100000
  seeds: [1000, 1001, 1002, 1003, 1004, 1005]   # validation: one episode per seed, worlds alternate
  select: formation_success           # best_model.zip: highest validation rate of the navigator's criterion
  test_seeds: [100, 101, 102, 103, 104, 105, 106, 107, 108, 109, 110, 111, 112, 113, 114, 115, 116, 117, 118, 119]
  overrides: {start_jitter: {position: 0.05, heading_deg: 5.0}}    # every evaluation episode
  worlds:                             # seed s runs worlds[s % 2]
    - {}                                                 # the packaged scenario (jittered starts)
    - {scenario: fujimori2018_large_obstacle_random}     # its random family (obstacle drawn by the seed)
checkpoint_every: 100000
wall_budget_s: 0
stop_after_steps: 0
