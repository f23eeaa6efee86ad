# (b) STAGE 3, run r6: stage 3 (fujimori_ppo_stage3.yaml, run r5) with log_std_init -3.0 (std 0.05) instead of -2.0
# (0.135): in r5 the reset noise made training rollouts collide and the followers widened their spacing.
# Otherwise identical to fujimori_ppo_stage3.yaml:
# (b) STAGE 3: come back into formation after the obstacle. A fine-tune of stage 2
# (baselines/configs/fujimori_ppo.yaml, shipped as baselines/models/fujimori_ppo_stage2.zip), which
# passes the packaged obstacle without a collision but never returns to the Triangle (0/20 test
# episodes within 0.2 m of nominal at the end). Changes against stage 2:
#   * formation_bonus (baselines/formation_bonus.py, training only): on the last step of an episode
#     without a collision and with the leader at its goal, every learning row gets
#     weight * clip(1 - max(0, e - 0.2 m) / 1.0 m, 0, 1), e = largest final |pair distance - nominal|.
#     weight 500 = the collision penalty (rule: ending in formation is worth as much as not colliding);
#   * warm start from stage 2 with fresh exploration noise (log_std back to log_std_init);
#   * 6 validation seeds (1000-1005, three per world) every 100 k steps and the checkpoint chosen by the
#     navigator's criterion first (eval.select: formation_success), then success, then MDE.
# Everything else (reward, PPO settings, training variants, test seeds) is stage 2's.
name: fujimori_ppo_stage3_r6
algo: ppo
view: native
scenario: fujimori2018_large_obstacle
learning_agents: followers
leader_policy: navigator-leader
init_model: baselines/models/fujimori_ppo_stage2.zip
observation: {include_pose: true, include_goal: false, include_leader_broadcast: false}
reward: {pairs: all, w_mde: 1000.0, w_max: 1.0, w_shaping: 20.0, collision_penalty: 500.0}
formation_bonus: {weight: 500.0, tolerance: 0.2, span: 1.0}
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
