# Issue 31, part 2 at a CPU budget (paper: figure all_three_setups_generalized): does the generalization
# gap widen as more boxes start on their targets in training? Few-to-Many with 4 boxes and 1, 2 or 3 of
# them on their targets in training (none at test), and 0 on target (no stitching: train = test);
# DQN-TD, CRL and C-learning TD (the paper's three), with their tuned settings, 5 seeds, on 4x4 (where
# every agent learns at a CPU budget), and DQN-TD on the paper's 5x5.
# Budget: the first group is a DQN-TD probe of the hardest setting (4x4, 4 boxes, none on target,
# 2 seeds, then seeds 2-4 of the same group; records of all 5 in docs/results/box_count_few_to_many_cpu/).
# It converged by the protocol's rule well inside 1.6M env steps: train success 0.02-0.05 at 160k,
# 0.66-0.74 at 320k, 0.945-0.97 at 480k and 0.975-1.0 at every evaluation from 640k to 1.6M (final
# 0.985-1.0; test, the same task, 0.975-0.995). 1.6M is kept for every agent: CRL and C-learning TD learn slower than DQN-TD, and 1.6M is 2.5x
# where DQN-TD flattened. A probe seed took 8 min with its evaluations (two at a time, quiet machine).
# Cost (one thread per trial, two at a time, from the few_to_many_cpu records' progress logs, where a
# 4x4 seed at 800k steps took CRL ~10 min, C-learning ~5, DQN ~3 on a quiet machine): at 1.6M steps
# ~20 / 10 / 6 min per seed, 4 settings x 5 seeds x 3 agents ~12 CPU-hours with the 5x5 DQN-TD runs
# (3M steps, ~13 min each): 6 hours on 2 cores, over several sessions with --resume.
#   git worktree add ../sweep-box-count HEAD && cd ../sweep-box-count
#   sb3-stitch sweep zoo_configs/sweeps/box_count_few_to_many_cpu.yml --out runs/box_count_few_to_many_cpu [--resume]
#   python -m analysis.records runs/box_count_few_to_many_cpu --out docs/results/box_count_few_to_many_cpu --skip-existing
name: box_count_few_to_many_cpu
base:
  eval_freq: 160_000
  eval_episodes: 200
axes:
  algo: [gcdqn_td, crl, clearning_td]
  conf: ["zoo_configs/cpu/tuned/{label}.yml"]
  task: [no_stitching-g4-b4, few_to_many-g4-b4-m1, few_to_many-g4-b4-m2, few_to_many-g4-b4-m3]
  seed: [0, 1, 2, 3, 4]
  timesteps: [1_600_000]
groups:  # the probe first (its 2 seeds), then the rest of DQN-TD, the other agents, the 5x5 runs
  - {algo: [gcdqn_td], task: [no_stitching-g4-b4], seed: [0, 1]}
  - {algo: [gcdqn_td], task: [no_stitching-g4-b4], seed: [2, 3, 4]}
  - {algo: [gcdqn_td], task: [few_to_many-g4-b4-m1, few_to_many-g4-b4-m2, few_to_many-g4-b4-m3]}
  - {algo: [crl, clearning_td]}
  - {algo: [gcdqn_td], task: [no_stitching-g5-b4, few_to_many-g5-b4-m1, few_to_many-g5-b4-m2,
                              few_to_many-g5-b4-m3], timesteps: [3_000_000]}
