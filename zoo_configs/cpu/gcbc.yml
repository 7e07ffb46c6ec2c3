# GCBC (goal-conditioned behaviour cloning; online, GCSL; sb3_stitch.GCBC) at CPU scale.
# The budget, collection/update ratio and sections of zoo_configs/cpu/gcdqn.yml (see its header: 64 envs,
# 400k env steps, 64 transitions per update, lr 1e-3, one-hot input). GCBC has no value function, so
# no target network (tau) and no learned temperature: it clones the buffer's actions under goals
# relabeled from the same trajectory's future (OGBench's GCBC samples them so), and acts by sampling
# its softmax (alpha fixed at init_alpha = 1).

default: &cpu
  n_envs: 64
  n_timesteps: 400_000
  policy: MultiInputPolicy
  buffer_size: 64_000
  learning_starts: 1_000
  batch_size: 256
  learning_rate: 0.001
  gamma: 0.99   # the future goals' geometric law
  train_freq: 100
  gradient_steps: 100
  goal_mixture: {future: 1.0}   # hindsight relabeling: future states of the same trajectory
  policy_kwargs:   # one MLP (256, 256) with post-activation LayerNorm
    net_arch: small
    encoding: onehot
    target_entropy: 1.1   # unused: GCBC's temperature is fixed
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
