# GCDQN (DQN-TD / DQN-MC) with the big critic at CPU scale.
# CPU scale of zoo_configs/big/gcdqn.yml: the big critic (residual, width 1024, 2 blocks of 4 layers)
# with the CPU-scale settings of zoo_configs/cpu/gcdqn.yml (64 transitions per update, see there), on
# 40k env steps (~700 updates): a big-critic update costs about 10 small-critic ones on a CPU, so this
# runs in about the time of the small critic's 400k steps. It is a smoke-scale run: the scaling effect
# needs the full-scale budget.

default: &cpu_big
  n_envs: 64
  n_timesteps: 40_000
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
  policy_kwargs: {net_arch: big, target_entropy: 1.1}   # residual: width 1024, 2 blocks of 4 layers
  monitor_kwargs: "dict(info_keywords=('is_success',))"   # rl-zoo's monitor.csv logs success

# Generalized stitching (Few-to-Many, 3 boxes of which 1 starts on target) on 4x4 and 5x5.
BoxMoving-few_to_many-g4-b3-m1-train-v0: *cpu_big
BoxMoving-few_to_many-g5-b3-m1-train-v0: *cpu_big
