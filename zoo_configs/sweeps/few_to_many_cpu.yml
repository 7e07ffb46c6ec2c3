# Issue 12's experiments at a CPU budget (docs/results.md), one queue so that both cores stay busy:
#   1. TD vs MC, generalized stitching: Few-to-Many 4x4 (3 boxes, 1 on target in training, none at test),
#      DQN-TD, DQN-MC, C-learning TD, C-learning MC and CRL with their tuned settings, 5 seeds;
#   2. CRL's energy: CRL with the energy its tuning did not choose (the `dot` variant), 5 seeds, against
#      experiment 1's CRL runs;
#   3. a probe of the paper's 5x5 task: DQN-TD (the best agent on 4x4), 2 seeds at 1.6M env steps.
#   sb3-stitch sweep zoo_configs/sweeps/few_to_many_cpu.yml --out runs/few_to_many_cpu
#   python -m analysis.records runs/few_to_many_cpu --out docs/results/few_to_many_cpu --skip-existing
#   python docs/make_results.py
# Cost (one thread per trial, two at a time, from the tuning runs' progress logs): per seed at 800k steps
# CRL ~10 min, C-learning ~5, DQN ~3; about 190 CPU-minutes in all, 95 minutes on 2 cores.
name: few_to_many_cpu
base:
  eval_freq: 80_000
  eval_episodes: 200
axes:
  algo: [crl, clearning_td, clearning_mc, gcdqn_td, gcdqn_mc]
  conf: ["zoo_configs/cpu/tuned/{label}.yml"]
  task: [few_to_many-g4-b3-m1]
  seed: [0, 1, 2, 3, 4]
  timesteps: [800_000]
  variant:
    default: {}
    dot: {policy_kwargs: {energy: dot}}
groups:
  - {variant: [default]}
  - {algo: [crl], variant: [dot]}
  - {algo: [gcdqn_td], task: [few_to_many-g5-b3-m1], timesteps: [1_600_000], seed: [0, 1], variant: [default]}
