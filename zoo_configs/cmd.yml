# Contrastive Metric Distillation at the paper's full scale (appendix, hyperparameter table): CRL's
# training (sigmoid binary cross-entropy, 64-dimensional representations) with minus the MRN
# quasimetric (8 components) as the energy. Used only in the CMD vs CRL comparison.
#
# Collection/update ratio: a rollout is train_freq = 100 steps of each of the 1024 envs (one full
# episode, 102,400 transitions), then gradient_steps = 1,000 updates: 102.4 transitions per update, so
# 500M env steps give ~4.9M updates. That is the authors' count: the paper's table says 1M updates, its
# text 5M, and their code 5M (50 epochs x 100 intervals x 1,000 updates, each interval 100 steps of
# 1,024 envs: 512M env steps, 102.4 transitions per update). The CPU configs (zoo_configs/cpu/) collect
# 64 envs x 100 steps per rollout and make 100 updates: 64 transitions per update.
# Replay: 10,000 transitions per env (buffer_size = 1024 * 10,000), training starts after 1,000 per env.

default: &paper
  n_envs: 1024
  n_timesteps: 500_000_000
  policy: MultiInputPolicy
  loss: sigmoid_bce
  buffer_size: 10_240_000
  learning_starts: 1_024_000
  batch_size: 256
  learning_rate: 0.0003
  gamma: 0.99
  train_freq: 100
  gradient_steps: 1000
  policy_kwargs:
    net_arch: small
    repr_dim: 64
    energy: mrn
    n_components: 8
    target_entropy: 1.1
  monitor_kwargs: "dict(info_keywords=('is_success',))"   # rl-zoo's monitor.csv logs success

# CMD vs CRL: Few-to-Many with 3 boxes (1 on target) on 5x5 and 6x6.
BoxMoving-few_to_many-g5-b3-m1-train-v0: *paper
BoxMoving-few_to_many-g6-b3-m1-train-v0: *paper
