# Issue 13 at the paper's own scale (paper: "Do any of today's methods do stitching?", figure
# all_three_setups_exact): Quarters 6x6 with 1-4 boxes, DQN-TD and the MC baselines CRL and C-learning
# (MC and TD), 5 seeds, the paper's settings (zoo_configs/<algo>.yml: 1024 envs, 500M env steps, ~5M
# updates: the authors' code and the paper's text; its table says 1M). As the authors ran it (issue 30):
# no training filter (their exact-stitching scripts pass no filtering flag), and their figure's
# C-learning is C-learning TD (clearn_td_exact.sh); C-learning MC stays as the MC baseline.
# The run a GPU cluster answers; docs/results.md answers it at a CPU budget
# (zoo_configs/sweeps/quarters_6x6_unfiltered_cpu.yml; with the filter, quarters_6x6_cpu.yml).
#   sb3-stitch sweep zoo_configs/sweeps/quarters_6x6.yml --address HOST:PORT --gpus-per-trial 1
#   python -m analysis.records runs/quarters_6x6 --out docs/results/quarters_6x6
name: quarters_6x6
base:
  eval_freq: 50_000_000
  eval_episodes: 200
axes:
  algo: [gcdqn_td, clearning_mc, crl, clearning_td]
  conf: ["zoo_configs/{algo}.yml"]
  task: [quarters-g6-b1, quarters-g6-b2, quarters-g6-b3, quarters-g6-b4]
  seed: [0, 1, 2, 3, 4]
