name: fujimori_ppo_stage3_r8
algo: ppo
view: native
scenario: fujimori2018_large_obstacle
learning_agents: followers
policies: null
leader_policy: navigator-leader
policy_params: {}
observation:
  include_pose: true
  include_goal: false
  include_leader_broadcast: false
reward:
  pairs: all
  w_mde: 1000.0
  w_max: 1.0
  w_shaping: 20.0
  collision_penalty: 500.0
overrides: {}
train_variants:
- {}
- start_jitter:
    position: 0.05
    heading_deg: 5.0
- scenario: fujimori2018_large_obstacle_random
- robots:
    leader:
      start:
      - 5.8
      - 0.0
  start_jitter:
    position: 0.4
    heading_deg: 20.0
  max_cycles: 300
num_worlds: 8
seed: 0
total_steps: 1000000
torch_threads: 1
normalize_reward: true
check_nan: false
algo_kwargs:
  n_steps: 256
  batch_size: 2048
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  use_sde: true
  sde_sample_freq: 8
  policy_kwargs:
    log_std_init: -3.0
    net_arch:
    - 128
    - 128
policy_features: none
target_reward:
  weight: 0.0
  scale: 0.1
formation_bonus:
  weight: 0.0
  tolerance: 0.2
  span: 1.0
late_formation:
  weight: 50.0
  tolerance: 0.1
  span: 1.0
lr_schedule: linear
frame_stack: 1
init_model: baselines/models/fujimori_ppo_stage2.zip
eval:
  every_steps: 100000
  seeds:
  - 1000
  - 1001
  - 1002
  - 1003
  - 1004
  - 1005
  test_seeds:
  - 100
  - 101
  - 102
  - 103
  - 104
  - 105
  - 106
  - 107
  - 108
  - 109
  - 110
  - 111
  - 112
  - 113
  - 114
  - 115
  - 116
  - 117
  - 118
  - 119
  overrides:
    start_jitter:
      position: 0.05
      heading_deg: 5.0
  worlds:
  - {}
  - scenario: fujimori2018_large_obstacle_random
  select: formation_success
checkpoint_every: 100000
wall_budget_s: 0
stop_after_steps: 0
