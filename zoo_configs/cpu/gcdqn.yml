# GCDQN (DQN-TD / DQN-MC) at CPU scale.
# CPU scale: each experiment of zoo_configs/gcdqn.yml (same sections, same algorithm settings) on a
# budget that runs in about 10 minutes on 2 CPU cores; it exercises the pipeline and shows the
# early trends, not the paper's final numbers.
#
# Collection/update ratio: a rollout is train_freq = 100 steps of each of the 64 envs (one full
# episode, 6,400 transitions), then gradient_steps = 100 updates: 64 transitions per update, in every
# CPU-scale config (~6,300 updates in 400k env steps). This is the known-working CPU setting of GCDQN-TD
# on Quarters 4x4 (64 envs, 1,000 transitions per env in the buffer, 100 / 100): it keeps the paper's
# rollout of one full episode per env but performs ~7.8x more updates per transition than the full
# scale's 499.5, because 16x fewer envs collect far less data per second.
# Replay: 1,000 transitions per env (buffer_size = 64 * 1,000); training starts after 1,000 transitions.

default: &cpu
  n_envs: 64
  n_timesteps: 400_000
  policy: MultiInputPolicy
  target: td
  buffer_size: 64_000
  learning_starts: 1_000
  batch_size: 256
  learning_rate: 0.0003
  gamma: 0.99
  tau: 0.005
  train_freq: 100
  gradient_steps: 100
  goal_mixture: {future: 0.5, random: 0.5}   # hindsight relabeling: 50% future, 50% random states
  policy_kwargs: {net_arch: small, target_entropy: 1.1}   # MLP (256, 256) with post-activation LayerNorm
  monitor_kwargs: "dict(info_keywords=('is_success',))"   # rl-zoo's monitor.csv logs success

# Exact stitching (Quarters): 4x4 with 1 box (the README's main job at CPU scale), 6x6 with 1-4 boxes.
BoxMoving-quarters-g4-b1-train-v0: *cpu
BoxMoving-quarters-g6-b1-train-v0: *cpu
BoxMoving-quarters-g6-b2-train-v0: *cpu
BoxMoving-quarters-g6-b3-train-v0: *cpu
BoxMoving-quarters-g6-b4-train-v0: *cpu
# Generalized stitching (Few-to-Many, 3 boxes of which 1 starts on target): MC vs TD on 5x5, and 4x4.
BoxMoving-few_to_many-g5-b3-m1-train-v0: *cpu
BoxMoving-few_to_many-g4-b3-m1-train-v0: *cpu
