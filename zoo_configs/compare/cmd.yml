# The algorithm comparison of docs/results.md (issue 4): every algorithm with one shared CPU budget.
# Paper settings except where a 200k-step budget needs faster learning: lr 1e-3 (paper 3e-4), one-hot
# grid encoding (paper: raw codes), a fixed temperature lr 3e-3, and tau 0.05 for TD critics (authors' code 0.005; the paper gives none).
# With the paper's lr / encoding / tau, nothing learns Quarters 4x4 within 400k steps here (measured: 1% train success).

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
  policy_kwargs: {net_arch: small, repr_dim: 64, energy: mrn, n_components: 8, encoding: onehot, target_entropy: 1.1, temperature_lr: 0.003}
