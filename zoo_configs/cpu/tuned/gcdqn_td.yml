# gcdqn_td with the setting its tuning study chose: lr3e-4_tau0.005, final train success 0.960 after
# 300,800 env steps, scored on the train split only (zoo_configs/sweeps/tuning_few_to_many.yml;
# docs/results.md). Everything else is zoo_configs/compare/gcdqn.yml. Written by
# docs/write_tuned_configs.py; used by zoo_configs/sweeps/few_to_many_cpu.yml,
# mc_vs_td_few_to_many_5x5_cpu.yml and the Few-to-Many sweeps after them (quasimetric_*, scaling_*,
# box_count_*).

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
  tau: 0.005
  goal_mixture: {future: 0.5, random: 0.5}
  policy_kwargs: {net_arch: small, encoding: onehot, target_entropy: 1.1, temperature_lr: 0.003}
