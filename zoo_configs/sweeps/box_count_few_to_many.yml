# Issue 31 part 2 at the paper's own scale (paper: figure all_three_setups_generalized): Few-to-Many 5x5
# with 4 boxes, 0 (no stitching: train = test), 1, 2 or 3 of them on their targets in training and none
# at test; DQN-TD, CRL and C-learning TD (the paper's three) with the paper's settings (1024 envs, 500M
# env steps, ~5M updates), 5 seeds. This is the run a GPU cluster answers: docs/results.md answers the
# question at a CPU budget on 4x4 with the tuned settings (box_count_few_to_many_cpu.yml, 1.6M env
# steps), where C-learning TD learns nothing with 4 boxes.
#   sb3-stitch sweep zoo_configs/sweeps/box_count_few_to_many.yml --address HOST:PORT --gpus-per-trial 1
#   python -m analysis.records runs/box_count_few_to_many --out docs/results/box_count_few_to_many
name: box_count_few_to_many
base:
  eval_freq: 50_000_000
  eval_episodes: 200
axes:
  algo: [gcdqn_td, crl, clearning_td]
  conf: ["zoo_configs/{algo}.yml"]
  task: [no_stitching-g5-b4, few_to_many-g5-b4-m1, few_to_many-g5-b4-m2, few_to_many-g5-b4-m3]
  seed: [0, 1, 2, 3, 4]
