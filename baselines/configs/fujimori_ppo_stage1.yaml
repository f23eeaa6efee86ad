# (b) STAGE 1 of fujimori_ppo (the 3 M-step run shipped as baselines/models/fujimori_ppo_stage1.zip; fujimori_ppo.yaml
# fine-tunes it). Two followers that see only their sonars and their own odometry (no communication, no goal)
# keep the Fujimori et al. (2018) Triangle behind the navigator-leader past the large obstacle.
# One shared PPO policy (both followers learn); the leader runs the scripted navigator-leader in
# the per-world Python loop (it has no vectorised rule). Compare with the navigator followers on the same
# held-out episodes (baselines/evaluate.py --scripted navigator); see docs/rl.md.
name: fujimori_ppo_stage1
algo: ppo
view: native
scenario: fujimori2018_large_obstacle
learning_agents: followers
leader_policy: navigator-leader
observation: {include_pose: true, include_goal: false, include_leader_broadcast: false}
reward: {pairs: all, w_mde: 1000.0, w_max: 1.0, w_shaping: 20.0, collision_penalty: 20.0}
train_variants:                   # num_worlds worlds each
  - {}
  - {start_jitter: {position: 0.05, heading_deg: 5.0}}
  - {scenario: fujimori2018_large_obstacle_random}          # one random large obstacle per reset
num_worlds: 8
seed: 0
total_steps: 3000000
torch_threads: 1
normalize_reward: true
lr_schedule: linear
algo_kwargs:
  n_steps: 256
  batch_size: 2048
  n_epochs: 10
  learning_rate: 1.0e-3
  gamma: 0.98
  gae_lambda: 0.95
  use_sde: true
  sde_sample_freq: 8
  policy_kwargs: {log_std_init: -2.0, net_arch: [128, 128]}
eval:
  every_steps: 50000
  seeds: [1000, 1001]                 # validation (checkpoint choice): one episode per world
  test_seeds: [100, 101, 102, 103, 104, 105, 106, 107, 108, 109, 110, 111, 112, 113, 114, 115, 116, 117, 118, 119]
  overrides: {start_jitter: {position: 0.05, heading_deg: 5.0}}    # every evaluation episode
  worlds:                             # seed s runs worlds[s % 2]
    - {}                                                 # the packaged scenario (jittered starts)
    - {scenario: fujimori2018_large_obstacle_random}     # its random family (obstacle drawn by the seed)
checkpoint_every: 50000
wall_budget_s: 0                  # the shipped run stopped at total_steps (3.01 M steps, 17 min on a quiet core)
