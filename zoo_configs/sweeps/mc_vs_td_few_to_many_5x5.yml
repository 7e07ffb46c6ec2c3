# Issue 12, experiment 1 (paper: "Are MC methods performing stitching, or is TD learning necessary?",
# figure mc_vs_td): Few-to-Many 5x5, 3 boxes, 1 on target in training, none at test; 5 agents x 5 seeds.
# The configs are the 4x4 comparison's (tuned for DQN-TD only); the issue's equal-effort tuning study
# replaces them with zoo_configs/cpu/tuned/<algo>.yml before the results count.
#   sb3-stitch sweep zoo_configs/sweeps/mc_vs_td_few_to_many_5x5.yml --dry-run
# Cost estimate (one thread per trial, from bench/train_throughput.py and the 4x4 runs): about 160
# CPU-minutes at 1M steps, i.e. about 80 minutes on 2 cores.
name: mc_vs_td_few_to_many_5x5
base:
  timesteps: 1_000_000
  eval_freq: 200_000
  eval_episodes: 200
axes:
  algo: [gcdqn_td, gcdqn_mc, clearning_td, clearning_mc, crl]
  conf: ["zoo_configs/compare/{algo}.yml"]
  task: [few_to_many-g5-b3-m1]
  seed: [0, 1, 2, 3, 4]
