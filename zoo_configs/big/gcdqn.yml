# GCDQN (DQN-TD / DQN-MC) with the big critic (the paper's scaling section) at full scale:
# the residual network of Wang et al. (2025), width 1024, 2 blocks of 4 dense layers, Swish,
# pre-activation LayerNorm.
# Everything else is zoo_configs/gcdqn.yml (the collection/update ratio is documented there: 102.4
# transitions per update, the authors' ~5M updates in 500M env steps; CPU configs: 64). Sections are keyed by env id, hence this file.

default: &paper_big
  n_envs: 1024
  n_timesteps: 500_000_000
  policy: MultiInputPolicy
  target: td
  buffer_size: 10_240_000
  learning_starts: 1_024_000
  batch_size: 256
  learning_rate: 0.0003
  gamma: 0.99
  tau: 0.005
  train_freq: 100
  gradient_steps: 1000
  goal_mixture: {future: 0.5, random: 0.5}   # hindsight relabeling: 50% future, 50% random states
  policy_kwargs:   # residual: width 1024, 2 blocks of 4 layers
    net_arch: big
    target_entropy: 1.1
  monitor_kwargs: "dict(info_keywords=('is_success',))"   # rl-zoo's monitor.csv logs success

# Generalized stitching (Few-to-Many, 3 boxes of which 1 starts on target) on 4x4 and 5x5.
BoxMoving-few_to_many-g4-b3-m1-train-v0: *paper_big
BoxMoving-few_to_many-g5-b3-m1-train-v0: *paper_big
