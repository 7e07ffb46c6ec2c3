# C-learning (the paper's C-learn TD / MC) at the paper's full scale (appendix, hyperparameter table).
# TD or MC is the `target` hyperparameter: `target: td` here; MC with `sb3-stitch train --target mc`
# or rl-zoo's `-params "target:'mc'"`. The goal mixture follows the target (TD: next states, MC:
# future states), so it is not set here.
#
# Collection/update ratio: a rollout is train_freq = 100 steps of each of the 1024 envs (one full
# episode, 102,400 transitions), then gradient_steps = 1,000 updates: 102.4 transitions per update, so
# 500M env steps give ~4.9M updates. That is the authors' count: the paper's table says 1M updates, its
# text 5M, and their code 5M (50 epochs x 100 intervals x 1,000 updates, each interval 100 steps of
# 1,024 envs: 512M env steps, 102.4 transitions per update). The CPU configs (zoo_configs/cpu/) collect
# 64 envs x 100 steps per rollout and make 100 updates: 64 transitions per update.
# Replay: 10,000 transitions per env (buffer_size = 1024 * 10,000), training starts after 1,000 per env.
# Big critic (residual, width 1024, 2 blocks): zoo_configs/big/clearning.yml.

default: &paper
  n_envs: 1024
  n_timesteps: 500_000_000
  policy: MultiInputPolicy
  target: td
  weighting: self_normalized
  buffer_size: 10_240_000
  learning_starts: 1_024_000
  batch_size: 256
  learning_rate: 0.0003
  gamma: 0.99
  tau: 0.005
  train_freq: 100
  gradient_steps: 1000
  policy_kwargs:   # MLP (256, 256) with post-activation LayerNorm
    net_arch: small
    target_entropy: 1.1
  monitor_kwargs: "dict(info_keywords=('is_success',))"   # rl-zoo's monitor.csv logs success

# Exact stitching (Quarters): 4x4 with 1 box, 6x6 with 1-4 boxes,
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
