# (b) STAGE 3, run r7: a DENSE late-formation reward instead of stage 3's terminal bonus.
# A fine-tune of stage 2 (baselines/configs/fujimori_ppo.yaml, shipped as baselines/models/fujimori_ppo_stage2.zip),
# which passes the packaged obstacle without a collision but never returns to the Triangle: follower_1 holds
# about 0.55 m wider than nominal from ~20 s on, also after the leader has stopped at its goal (0/20 test
# episodes within 0.2 m of nominal at the end). r5/r6 paid a terminal bonus once, at 90 s, to a policy that
# does not observe time; r7 pays the same shape of reward as a rate on every step of the late phase:
#   * late_formation (baselines/formation_bonus.py, training only): on every step after the leader has
#     reached its goal, each learning row gets weight * dt * clip(1 - max(0, e - tolerance) / span, 0, 1),
#     e = the row's own largest |pair distance - nominal| (ground truth, a reward only).
#     weight 50 /s = collision_penalty * (1 - gamma) / dt: the discounted value of holding the formation
#       from the moment the leader stops, weight * dt / (1 - gamma), equals one collision penalty (the same
#       rule as r5/r6's bonus: ending in formation is worth as much as not colliding), and since it is
#       paid, not charged, a collision (which ends the episode) forfeits it: no reason to end early;
#     tolerance 0.1 m = half the navigator's 0.2 m, so a deterministic policy at the edge of the full rate
#       is inside the criterion with margin;
#     span 1.0 m (as r5/r6): stage 2's and r5's final errors (0.5-1.1 m) still earn part of it, so the
#       gradient points back from where the policy is.
#   * no terminal formation_bonus; exploration noise reset to log_std_init -3 (std 0.05) as r6, the
#     setting under which stage 2's spacing was kept (r5's -2 made the warm start collide and widen), so
#     r7 differs from r6 only in the reward (dense late term instead of the terminal bonus) and the budget.
#   * 1.0 M steps (linear schedule over them), 6 validation seeds every 100 k steps, checkpoint by the
#     navigator's criterion first (eval.select: formation_success).
# Everything else (env reward, PPO settings, training variants, test seeds) is stage 2's.
name: fujimori_ppo_stage3_r7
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
