# Issue 31 part 1 on the paper's 5x5: CMD on Few-to-Many 5x5 (3 boxes, 1 on target in training), 5 seeds,
# 3M env steps, its tuned setting (zoo_configs/cpu/tuned/cmd.yml), beside the committed CRL runs of
# mc_vs_td_few_to_many_5x5_cpu.yml (same budget and evaluation interval; CRL reached 0.103 train / 0.032
# test there). Run after the 4x4 half (quasimetric_few_to_many_cpu.yml): if CMD learns nothing on 4x4,
# 5x5 cannot say more at this budget.
# Cost (one thread per trial, two at a time): from the 4x4 tuning trials' rate (300k steps in 10-18 min)
# and 5x5's larger first layer, about 2-3.5 hours per seed, 10-17 CPU-hours in all.
#   sb3-stitch sweep zoo_configs/sweeps/quasimetric_few_to_many_5x5_cpu.yml --out runs/quasimetric_few_to_many_5x5_cpu [--resume]
name: quasimetric_few_to_many_5x5_cpu
base:
  eval_freq: 300_000
  eval_episodes: 200
axes:
  algo: [cmd]
  conf: ["zoo_configs/cpu/tuned/{label}.yml"]
  task: [few_to_many-g5-b3-m1]
  seed: [0, 1, 2, 3, 4]
  timesteps: [3_000_000]
