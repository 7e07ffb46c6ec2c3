# clearning_td with the setting its tuning study chose (docs/results.md, "Tuning study";
# zoo_configs/sweeps/tuning_few_to_many.yml): lr3e-4_tau0.05, final train success 0.060 on
# Few-to-Many 4x4 after 300k env steps, scored on the train split only. Everything else is
# zoo_configs/compare/clearning.yml (64 envs, 64 transitions per update, one-hot input, MLP (256, 256)).
# Used by zoo_configs/sweeps/few_to_many_cpu.yml for every result of issue 12.

default:
  n_envs: 64
  n_timesteps: 800000
  policy: MultiInputPolicy
  buffer_size: 64000
  learning_starts: 1000
  batch_size: 256
  learning_rate: 0.0003
  gamma: 0.99
  train_freq: 100
  gradient_steps: 100
  target: td
  tau: 0.05
  policy_kwargs: {net_arch: small, encoding: onehot, target_entropy: 1.1, temperature_lr: 0.003}
