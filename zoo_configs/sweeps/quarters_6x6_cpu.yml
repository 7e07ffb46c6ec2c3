# Issue 13 at a CPU budget: exact stitching on Quarters 6x6 with 1-4 boxes (paper: "Do any of today's
# methods do stitching?", figure all_three_setups_exact), DQN-TD and the MC baselines C-learning MC and
# CRL, then C-learning TD; each agent with the settings of its Quarters tuning study
# (zoo_configs/cpu/tuned_quarters/, sweeps/tuning_quarters.yml), 5 seeds, 2M env steps (31,250 updates)
# for every agent and box count. Experiment 2 (off-support visits) is measured on these runs' records.
# Budget: in the DQN-TD probe (docs/results.md) 1 box converges within 600k steps and 2 boxes by about
# 1.6M; 3 and 4 boxes are still rising at 2M (0.81 and 0.61 train), so their rows are a CPU-budget
# snapshot, answered at full scale by sweeps/quarters_6x6.yml.
# Order: box count by box count (so a session that stops part-way leaves whole box counts done), DQN-TD
# first within each; C-learning TD, which the issue asks for only if the budget allows, last, and with
# 1 box only: there 4 of its 5 seeds learned nothing in 2M steps (at most 0.02 train success at any
# evaluation) and the fifth took off only after 1.4M, while C-learning MC, which learned 1 box in every
# seed, learned nothing with 2-4 boxes; its 2-4 box runs would cost about 4.5 CPU-hours to show zeros
# at this budget. The full-scale spec (quarters_6x6.yml) runs it on every box count.
# Cost (one thread per trial, two at a time), from the runs' progress logs: per seed and box count
# DQN-TD 9-15 min, C-learning MC 11-20, CRL 21-40 with 1-2 boxes and 23-30 with 3-4, C-learning TD
# 16-21; about 20 CPU-hours in all (--dry-run gives the time left at these rates). Run it over
# sessions with --resume, committing records as they come.
# With the training filter (task ids ...-filtered, sb3-stitch train --quarter-filter): these are the
# runs of docs/results.md made before the filter became an option (issue 30), and re-running this spec
# reproduces them. The paper's authors ran without it: sweeps/quarters_6x6_unfiltered_cpu.yml.
#   sb3-stitch sweep zoo_configs/sweeps/quarters_6x6_cpu.yml --out runs/quarters_6x6_cpu [--resume]
#   python -m analysis.records runs/quarters_6x6_cpu --out docs/results/quarters_6x6_cpu --skip-existing
# On a fresh machine, first copy the committed records into the out folder
# (cp -r docs/results/quarters_6x6_cpu/* runs/quarters_6x6_cpu/): the sweep skips complete trials.
name: quarters_6x6_cpu
base:
  timesteps: 2_000_000
  eval_freq: 200_000
  eval_episodes: 200
axes:
  algo: [gcdqn_td, clearning_mc, crl, clearning_td]
  conf: ["zoo_configs/cpu/tuned_quarters/{label}.yml"]
  task: [quarters-g6-b1-filtered, quarters-g6-b2-filtered, quarters-g6-b3-filtered, quarters-g6-b4-filtered]
  seed: [0, 1, 2, 3, 4]
groups:
  - {task: [quarters-g6-b1-filtered], algo: [gcdqn_td, clearning_mc, crl]}
  - {task: [quarters-g6-b2-filtered], algo: [gcdqn_td, clearning_mc, crl]}
  - {task: [quarters-g6-b3-filtered], algo: [gcdqn_td, clearning_mc, crl]}
  - {task: [quarters-g6-b4-filtered], algo: [gcdqn_td, clearning_mc, crl]}
  - {task: [quarters-g6-b1-filtered], algo: [clearning_td]}
