# GCDQN (DQN-TD / DQN-MC) at CPU scale.
# CPU scale: each experiment of zoo_configs/gcdqn.yml (same sections) on 400k env steps, ~2 minutes
# per run on one CPU thread (`sb3-stitch train --num-threads 1`, its default); it exercises the
# pipeline and shows early trends, not the paper's final numbers. Every algorithm gets the same
# budget, so that CPU-scale runs compare at equal env steps.
#
# Collection/update ratio: a rollout is train_freq = 100 steps of each of the 64 envs (one full
# episode, 6,400 transitions), then gradient_steps = 100 updates: 64 transitions per update, in every
# CPU-scale config (~6,300 updates in 400k env steps). This is the known-working CPU setting of GCDQN-TD
# on Quarters 4x4 (64 envs, 1,000 transitions per env in the buffer, 100 / 100): it keeps the paper's
# rollout of one full episode per env but performs 1.6x more updates per transition than the full
# scale's 102.4 (the authors' 5M updates; the paper's table says 1M, its text and their code 5M),
# because 16x fewer envs collect far less data per second.
# Replay: 1,000 transitions per env (buffer_size = 64 * 1,000); training starts after 1,000 transitions.
#
# CPU tuning (as in zoo_configs/compare/): learning_rate 1e-3 (paper 3e-4), one-hot grid encoding (paper:
# raw codes), a fixed temperature learning rate 3e-3 and, for critics with a target network, tau 0.05
# (0.005 in the authors' code; the paper gives none). With the paper's values nothing learns within this budget (GCDQN-TD on Quarters 4x4:
# 3% train success after 400k steps); with these, GCDQN-TD reaches 1.00 train and 1.00 test success
# there in about 2 minutes of training (README, `make run`). The full-scale files keep the paper's values.

default: &cpu
  n_envs: 64
  n_timesteps: 400_000
  policy: MultiInputPolicy
  target: td
  buffer_size: 64_000
  learning_starts: 1_000
  batch_size: 256
  learning_rate: 0.001
  gamma: 0.99
  tau: 0.05
  train_freq: 100
  gradient_steps: 100
  goal_mixture: {future: 0.5, random: 0.5}   # hindsight relabeling: 50% future, 50% random states
  policy_kwargs:   # MLP (256, 256) with post-activation LayerNorm
    net_arch: small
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
