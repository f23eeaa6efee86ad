# (b) Two followers that see only their sonars and their own odometry (no communication, no goal)
# keep the Fujimori et al. (2018) Triangle behind the navigator-leader past the large obstacle.
# One shared PPO policy (both followers learn); the leader runs the scripted navigator-leader (batched
# over the worlds since branch navleadvec; the shipped models were trained with the per-world loop). Compare with the navigator followers on the same
# held-out episodes (baselines/evaluate.py --scripted navigator); see docs/rl.md, section 7 (b).
#
# STAGE 2: a fine-tune of stage 1 (baselines/configs/fujimori_ppo_stage1.yaml, 3 M steps, shipped as
# baselines/models/fujimori_ppo_stage1.zip), which keeps the formation but collides at the obstacle:
# with collision_penalty 20 a collision cost less than the formation error of driving around it.
# Changes against stage 1: collision_penalty 20 -> 500, gamma 0.98 -> 0.99, learning rate 1e-3 -> 3e-4
# (linear), warm start from stage 1 with fresh exploration noise (log_std back to log_std_init),
# 4 validation seeds and the checkpoint chosen by validation success first (eval.select: success).
name: fujimori_ppo
algo: ppo
view: native
scenario: fujimori2018_large_obstacle
learning_agents: followers
leader_policy: navigator-leader
init_model: baselines/models/fujimori_ppo_stage1.zip
observation: {include_pose: true, include_goal: false, include_leader_broadcast: false}
reward: {pairs: all, w_mde: 1000.0, w_max: 1.0, w_shaping: 20.0, collision_penalty: 500.0}
train_variants:                   # num_worlds worlds each
  - {}
  - {start_jitter: {position: 0.05, heading_deg: 5.0}}
  - {scenario: fujimori2018_large_obstacle_random}          # one random large obstacle per reset
num_worlds: 8
seed: 0
total_steps: 1500000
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
  policy_kwargs: {log_std_init: -2.0, net_arch: [128, 128]}
eval:
  every_steps: 50000
  seeds: [1000, 1001, 1002, 1003]     # validation (checkpoint choice): one episode per seed, worlds alternate
  select: success                     # best_model.zip: highest validation success, then lowest MDE
  test_seeds: [100, 101, 102, 103, 104, 105, 106, 107, 108, 109, 110, 111, 112, 113, 114, 115, 116, 117, 118, 119]
  overrides: {start_jitter: {position: 0.05, heading_deg: 5.0}}    # every evaluation episode
  worlds:                             # seed s runs worlds[s % 2]
    - {}                                                 # the packaged scenario (jittered starts)
    - {scenario: fujimori2018_large_obstacle_random}     # its random family (obstacle drawn by the seed)
checkpoint_every: 50000
wall_budget_s: 0
