# CRL of the comparison with the l2 energy (-||phi - psi||) instead of the dot product: the paper's
# table lists dot_product, but its CMD section calls CRL's energy an L2 distance. At 1M steps on
# Few-to-Many 4x4 it learns where dot does not (docs/results.md, 'Few-to-Many at 1M steps').
# Otherwise the settings of zoo_configs/compare/crl.yml (file names are algorithm names, hence l2/).

default:
  n_envs: 64
  n_timesteps: 200_000
  policy: MultiInputPolicy
  buffer_size: 64_000
  learning_starts: 1_000
  batch_size: 256
  learning_rate: 0.001
  gamma: 0.99
  train_freq: 100
  gradient_steps: 100
  loss: sigmoid_bce
  policy_kwargs: {net_arch: small, repr_dim: 64, energy: l2, encoding: onehot, target_entropy: 1.1, temperature_lr: 0.003}
