name: lissajous_ppo
algo: ppo
view: native
scenario: recker2020_lissajous6
learning_agents: followers
policies: null
leader_policy: trajectory-leader
policy_params: {}
observation:
  include_pose: false
  include_goal: false
  include_leader_broadcast: true
  position_scale: 4.0
reward:
  pairs: all
  w_mde: 1000.0
  w_max: 1.0
  w_shaping: 20.0
overrides: {}
train_variants:
- max_cycles: 200
  start_jitter:
    position: 0.4
    heading_deg: 20.0
- max_cycles: 900
  start_jitter:
    position: 0.05
    heading_deg: 3.0
- max_cycles: 900
  start_jitter:
    position: 0.05
    heading_deg: 3.0
  task:
    trajectory:
      amplitude:
      - 3.0
      - -3.0
- max_cycles: 600
  task:
    trajectory:
      omega: 0.045
      phase: 1.5708
num_worlds: 8
seed: 0
total_steps: 10000000
torch_threads: 1
normalize_reward: true
check_nan: false
algo_kwargs:
  n_steps: 64
  batch_size: 2048
  n_epochs: 10
  learning_rate: 0.001
  gamma: 0.97
  gae_lambda: 0.95
  use_sde: true
  sde_sample_freq: 8
  policy_kwargs:
    log_std_init: -2.0
    net_arch:
    - 128
    - 128
policy_features: formation
lr_schedule: linear
eval:
  every_steps: 2000000
  seeds:
  - 1000
  overrides: {}
checkpoint_every: 2000000
wall_budget_s: 1500
