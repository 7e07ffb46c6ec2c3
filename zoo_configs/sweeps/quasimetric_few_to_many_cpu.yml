# Issue 31 part 1 at a CPU budget: do quasimetric networks improve stitching? (paper: "Do quasimetric
# networks improve stitching?", figure quasimetrics). CMD (CRL with the MRN quasimetric energy) on
# Few-to-Many 4x4 (3 boxes, 1 on target in training, none at test), 5 seeds, 800k env steps, with the
# setting of its tuning study (zoo_configs/cpu/tuned/cmd.yml: lr 1e-3, 8 MRN components; its 4 trials
# in tuning_few_to_many.yml all stayed at chance, at most 0.005 train success in 300k steps, where CRL's
# best reached 0.270), beside the committed CRL runs of few_to_many_cpu.yml (the same task, budget,
# evaluations and protocol). The 5x5 half is quasimetric_few_to_many_5x5_cpu.yml (its own evaluation
# interval, as mc_vs_td_few_to_many_5x5_cpu.yml's).
# Cost (one thread per trial, two at a time): the tuning trials ran 300k steps in 10 minutes on a quiet
# 2-core VM (18 with other work on the cores), so 27-50 min per seed, 2.3-4 CPU-hours in all.
#   sb3-stitch sweep zoo_configs/sweeps/quasimetric_few_to_many_cpu.yml --out runs/quasimetric_few_to_many_cpu [--resume]
#   python -m analysis.records runs/quasimetric_few_to_many_cpu --out docs/results/quasimetric_few_to_many_cpu \
#       --skip-existing
#   python -m analysis.asymmetry runs/quasimetric_few_to_many_cpu --out docs/results/quasimetric_few_to_many_cpu/asymmetry.csv
# (the asymmetry needs the models, so it runs on the run directories, before they are left behind).
name: quasimetric_few_to_many_cpu
base:
  eval_freq: 80_000
  eval_episodes: 200
axes:
  algo: [cmd]
  conf: ["zoo_configs/cpu/tuned/{label}.yml"]
  task: [few_to_many-g4-b3-m1]
  seed: [0, 1, 2, 3, 4]
  timesteps: [800_000]
