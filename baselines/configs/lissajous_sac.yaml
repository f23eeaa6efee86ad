# SAC on the Lissajous task (same views, observation, reward and variants as lissajous_ppo.yaml).
# Not used for the published table: on 2 shared cores it ran at ~800 steps/s (vs ~8000 for PPO),
# see docs/rl.md.
name: lissajous_sac
algo: sac
view: native
scenario: recker2020_lissajous6
learning_agents: followers
leader_policy: trajectory-leader
policy_features: formation
observation: {include_pose: false, include_goal: false, include_leader_broadcast: true, position_scale: 4.0}
reward: {pairs: all, w_mde: 1000.0, w_max: 1.0, w_shaping: 20.0}
train_variants:
  - {max_cycles: 200, start_jitter: {position: 0.4, heading_deg: 20.0}}
  - {max_cycles: 900, start_jitter: {position: 0.05, heading_deg: 3.0}}
  - {max_cycles: 900, start_jitter: {position: 0.05, heading_deg: 3.0}, task: {trajectory: {amplitude: [3.0, -3.0]}}}
num_worlds: 4
seed: 0
total_steps: 2000000
torch_threads: 1
normalize_reward: true
algo_kwargs:
  learning_rate: 3.0e-4
  buffer_size: 1000000
  batch_size: 512
  learning_starts: 10000
  train_freq: 1
  gradient_steps: 2
  gamma: 0.97
  use_sde: true
  policy_kwargs: {net_arch: [256, 256]}
eval: {every_steps: 250000, seeds: [1000]}
checkpoint_every: 500000
wall_budget_s: 1500
