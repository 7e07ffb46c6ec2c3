# GCBC (goal-conditioned behaviour cloning; online, GCSL; sb3_stitch.GCBC) at the paper's full scale.
# The budget, collection/update ratio and sections of zoo_configs/gcdqn.yml (the paper's table; see its
# header); no target network and a fixed temperature (see zoo_configs/cpu/gcbc.yml).

default: &paper
  n_envs: 1024
  n_timesteps: 500_000_000
  policy: MultiInputPolicy
  buffer_size: 10_240_000
  learning_starts: 1_024_000
  batch_size: 256
  learning_rate: 0.0003
  gamma: 0.99   # the future goals' geometric law
  train_freq: 100
  gradient_steps: 1000
  goal_mixture: {future: 1.0}   # hindsight relabeling: future states of the same trajectory
  policy_kwargs:   # one MLP (256, 256) with post-activation LayerNorm
    net_arch: small
    target_entropy: 1.1   # unused: GCBC's temperature is fixed
  monitor_kwargs: "dict(info_keywords=('is_success',))"   # rl-zoo's monitor.csv logs success

# Exact stitching (Quarters): 4x4 with 1 box (the README's main job at CPU scale), 6x6 with 1-4 boxes,
# as the paper's authors ran them: without the training filter.
BoxMoving-quarters-g4-b1-train-v0: *paper
BoxMoving-quarters-g6-b1-train-v0: *paper
BoxMoving-quarters-g6-b2-train-v0: *paper
BoxMoving-quarters-g6-b3-train-v0: *paper
BoxMoving-quarters-g6-b4-train-v0: *paper
# The filter ablation (sb3-stitch train --quarter-filter), and the earlier runs of docs/results.md.
BoxMoving-quarters-g4-b1-filtered-train-v0: *paper
BoxMoving-quarters-g6-b1-filtered-train-v0: *paper
BoxMoving-quarters-g6-b2-filtered-train-v0: *paper
BoxMoving-quarters-g6-b3-filtered-train-v0: *paper
BoxMoving-quarters-g6-b4-filtered-train-v0: *paper
# Generalized stitching (Few-to-Many, 3 boxes of which 1 starts on target): MC vs TD on 5x5, and 4x4.
BoxMoving-few_to_many-g5-b3-m1-train-v0: *paper
BoxMoving-few_to_many-g4-b3-m1-train-v0: *paper
