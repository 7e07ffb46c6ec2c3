# GC-QR-DQN (GCDQN's TD target with quantiles, sb3_stitch.GCQRDQN) at CPU scale.
# The settings, budget and sections of zoo_configs/cpu/gcdqn.yml (see its header: 64 envs, 400k env
# steps, 64 transitions per update, lr 1e-3, one-hot input, temperature lr 3e-3, tau 0.05), with 32
# quantiles instead of QR-DQN's 200: the quantile Huber loss compares every pair of quantiles, so its
# cost grows with their square. Fixed-batch updates per CPU second on this 2-core machine (issue 32,
# `python bench/update_rate.py gcqrdqn --n-quantiles N`): 200 quantiles 0.7, 32 quantiles 27, 16
# quantiles 44; GCDQN-TD 68. At 32, a 400k-step run takes about 2.5x GCDQN-TD's time.

default: &cpu
  n_envs: 64
  n_timesteps: 400_000
  policy: MultiInputPolicy
  buffer_size: 64_000
  learning_starts: 1_000
  batch_size: 256
  learning_rate: 0.001
  gamma: 0.99
  tau: 0.05
  train_freq: 100
  gradient_steps: 100
  goal_mixture: {future: 0.5, random: 0.5}   # hindsight relabeling: 50% future, 50% random states
  policy_kwargs:   # MLP (256, 256) with post-activation LayerNorm, 32 quantiles per action
    net_arch: small
    n_quantiles: 32
    encoding: onehot
    temperature_lr: 0.003
    target_entropy: 1.1
  monitor_kwargs: "dict(info_keywords=('is_success',))"   # rl-zoo's monitor.csv logs success

# Exact stitching (Quarters): 4x4 with 1 box (the README's main job at CPU scale), 6x6 with 1-4 boxes,
# as the paper's authors ran them: without the training filter.
BoxMoving-quarters-g4-b1-train-v0: *cpu
BoxMoving-quarters-g6-b1-train-v0: *cpu
BoxMoving-quarters-g6-b2-train-v0: *cpu
BoxMoving-quarters-g6-b3-train-v0: *cpu
BoxMoving-quarters-g6-b4-train-v0: *cpu
# The filter ablation (sb3-stitch train --quarter-filter), and the earlier runs of docs/results.md.
BoxMoving-quarters-g4-b1-filtered-train-v0: *cpu
BoxMoving-quarters-g6-b1-filtered-train-v0: *cpu
BoxMoving-quarters-g6-b2-filtered-train-v0: *cpu
BoxMoving-quarters-g6-b3-filtered-train-v0: *cpu
BoxMoving-quarters-g6-b4-filtered-train-v0: *cpu
# Generalized stitching (Few-to-Many, 3 boxes of which 1 starts on target): MC vs TD on 5x5, and 4x4.
BoxMoving-few_to_many-g5-b3-m1-train-v0: *cpu
BoxMoving-few_to_many-g4-b3-m1-train-v0: *cpu
