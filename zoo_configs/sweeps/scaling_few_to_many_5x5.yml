# Issue 29 at the paper's own scale (paper: "Does scaling improve stitching?", figure scaling_generalized,
# the 5x5 panel): Few-to-Many 5x5, 3 boxes, 1 on target in training, none at test; the paper's five
# agents with the small critic (zoo_configs/<algo>.yml) and the big one (zoo_configs/big/<algo>.yml:
# residual, width 1024, 2 blocks of 4 layers) in bf16, 5 seeds, the full-scale settings (1024 envs,
# 500M env steps). A GPU cluster's run: docs/results.md answers the question at a CPU budget on 4x4
# (zoo_configs/sweeps/scaling_few_to_many_cpu.yml).
#   sb3-stitch sweep zoo_configs/sweeps/scaling_few_to_many_5x5.yml --address HOST:PORT --gpus-per-trial 1
#   python -m analysis.records runs/scaling_few_to_many_5x5 --out docs/results/scaling_few_to_many_5x5
name: scaling_few_to_many_5x5
base:
  eval_freq: 50_000_000
  eval_episodes: 200
axes:
  algo: [crl, clearning_td, gcdqn_mc, gcdqn_td, clearning_mc]
  conf: ["zoo_configs/{algo}.yml", "zoo_configs/big/{algo}.yml"]
  task: [few_to_many-g5-b3-m1]
  seed: [0, 1, 2, 3, 4]
  variant:
    small: {}
    big: {policy_kwargs: {precision: bf16}}
groups:
  - {conf: ["zoo_configs/{algo}.yml"], variant: [small]}
  - {conf: ["zoo_configs/big/{algo}.yml"], variant: [big]}
