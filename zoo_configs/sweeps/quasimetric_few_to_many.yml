# Issue 31 part 1 at the paper's own scale (paper: "Do quasimetric networks improve stitching?", figure
# quasimetrics): Few-to-Many 5x5 and 6x6, 3 boxes, 1 on target in training, none at test; CMD (the MRN
# quasimetric as CRL's energy, zoo_configs/cmd.yml) against CRL with the l2 energy, the one the paper's
# section names ("replaces the L2 distance used in CRL"), both with the paper's settings (1024 envs,
# 500M env steps, ~5M updates), 5 seeds. This is the run a GPU cluster answers: at a CPU budget CRL
# learns only 0.10 of the 5x5 training task in 3M env steps (docs/results.md), so docs/results.md
# answers the question on 4x4 (quasimetric_few_to_many_cpu.yml).
#   sb3-stitch sweep zoo_configs/sweeps/quasimetric_few_to_many.yml --address HOST:PORT --gpus-per-trial 1
#   python -m analysis.records runs/quasimetric_few_to_many --out docs/results/quasimetric_few_to_many
#   python -m analysis.asymmetry runs/quasimetric_few_to_many/cmd/*/*/seed_*
name: quasimetric_few_to_many
base:
  eval_freq: 50_000_000
  eval_episodes: 200
axes:
  algo: [cmd, crl]
  conf: ["zoo_configs/{algo}.yml"]
  task: [few_to_many-g5-b3-m1, few_to_many-g6-b3-m1]
  seed: [0, 1, 2, 3, 4]
  variant:
    default: {}
    l2: {policy_kwargs: {energy: l2}}
groups:
  - {algo: [cmd], variant: [default]}
  - {algo: [crl], variant: [l2]}
