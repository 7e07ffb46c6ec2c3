# Contrastive RL with the big critic at CPU scale.
# CPU scale of zoo_configs/big/crl.yml: the big critic (residual, width 1024, 2 blocks of 4 layers)
# with the CPU-scale settings of zoo_configs/cpu/crl.yml (64 transitions per update, see there), on
# 25,600 env steps: 4 rollouts, ~400 updates, ~8 minutes on one CPU thread (a big-critic update costs
# 30-60 small-critic ones on a CPU). It is a smoke-scale run: the scaling effect needs the full scale.
#
# CPU tuning (as in zoo_configs/compare/): learning_rate 1e-3 (paper 3e-4), one-hot grid encoding (paper:
# raw codes), a fixed temperature learning rate 3e-3 and, for critics with a target network, tau 0.05
# (authors' code 0.005; the paper gives none). With the paper's values nothing learns within this budget (GCDQN-TD on Quarters 4x4:
# 3% train success after 400k steps); with these, GCDQN-TD reaches 1.00 train and 1.00 test success
# there in ~2.5 minutes. The full-scale files keep the paper's values.
# Contrastive critics also measure the temperature's entropy on 64 of the batch's 256 observations
# (temperature_batch_size; the paper: all of them): that step evaluates the state-action encoder once per
# action, and on a CPU it cost more than the loss (36 -> 65 CRL updates/s).

default: &cpu_big
  n_envs: 64
  n_timesteps: 25_600
  policy: MultiInputPolicy
  loss: sigmoid_bce
  buffer_size: 64_000
  learning_starts: 1_000
  batch_size: 256
  learning_rate: 0.001
  gamma: 0.99
  train_freq: 100
  gradient_steps: 100
  temperature_batch_size: 64   # entropy on 64 of the 256 observations (paper: all); see the header
  policy_kwargs:
    net_arch: big
    encoding: onehot
    temperature_lr: 0.003
    repr_dim: 64
    energy: dot
    target_entropy: 1.1
  monitor_kwargs: "dict(info_keywords=('is_success',))"   # rl-zoo's monitor.csv logs success

# Generalized stitching (Few-to-Many, 3 boxes of which 1 starts on target) on 4x4 and 5x5.
BoxMoving-few_to_many-g4-b3-m1-train-v0: *cpu_big
BoxMoving-few_to_many-g5-b3-m1-train-v0: *cpu_big
