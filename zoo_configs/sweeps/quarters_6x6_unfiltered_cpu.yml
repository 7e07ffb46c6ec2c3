# Issue 30 at a CPU budget: exact stitching on Quarters 6x6 with 1-4 boxes as the paper's authors ran
# it (paper: "Do any of today's methods do stitching?", figure all_three_setups_exact; their scripts
# scripts/screen/{dqn_td,clearn_td,crl_mc}_exact.sh at commit 906b3f9): no training filter (they pass
# no --exp.filtering, so the agent roams the whole board in training; task ids quarters-g6-bK), and
# their figure's agents, DQN-TD, C-learning TD (clearn_td_exact.sh passes --agent.is_td) and CRL. Each
# agent with the settings of its Quarters tuning study (zoo_configs/cpu/tuned_quarters/: DQN-TD's
# study ran on 6x6, the others' on the 4x4 proxy, both with the filter), 5 seeds, 2M env steps (31,250
# updates, 64 transitions per update) for every agent and box count, as quarters_6x6_cpu.yml, whose
# filtered runs (task ids quarters-g6-bK-filtered) are the filter ablation beside these.
# Encoding ablation (variant raw): DQN-TD on 4 boxes with raw cell codes, the authors' input (one-hot
# came to their repository later), against the one-hot of the tuned config (its default runs here).
# Order: DQN-TD first at every box count, 4 boxes first (its 4-box test success, 0.31 with the filter
# against the paper's 0%, is the verdict the filter question is about), then the encoding ablation, then
# C-learning TD box count by box count, then CRL with 1-2 boxes; CRL with 3-4 boxes last, where its
# filtered runs learned nothing (0.000 train success at 2M steps): it runs if the budget allows.
# Cost (one thread per trial, two at a time), from the filtered runs' progress logs (the same env steps
# and updates: the filter changes neither): per seed and box count DQN-TD 9-15 min, C-learning TD 16-21
# (measured with 1 box), CRL 21-40 with 1-2 boxes and 23-30 with 3-4; 65 trials, about 16-25
# CPU-hours (8-12 hours on 2 cores): DQN-TD 3-5, C-learning TD 5-7, CRL 7-12, raw codes 1 (the
# --dry-run gives the time left at these rates). Run it over sessions with --resume, committing records
# as they come.
#   sb3-stitch sweep zoo_configs/sweeps/quarters_6x6_unfiltered_cpu.yml --out runs/quarters_6x6_unfiltered_cpu [--resume]
#   python -m analysis.records runs/quarters_6x6_unfiltered_cpu --out docs/results/quarters_6x6_unfiltered_cpu \
#       --skip-existing
# On a fresh machine, first copy the committed records into the out folder
# (cp -r docs/results/quarters_6x6_unfiltered_cpu/* runs/quarters_6x6_unfiltered_cpu/): the sweep skips
# complete trials.
name: quarters_6x6_unfiltered_cpu
base:
  timesteps: 2_000_000
  eval_freq: 200_000
  eval_episodes: 200
axes:
  algo: [gcdqn_td, clearning_td, crl]
  conf: ["zoo_configs/cpu/tuned_quarters/{label}.yml"]
  task: [quarters-g6-b1, quarters-g6-b2, quarters-g6-b3, quarters-g6-b4]
  seed: [0, 1, 2, 3, 4]
  variant:
    default: {}
    raw: {policy_kwargs: {encoding: raw}}
groups:
  - {task: [quarters-g6-b4], algo: [gcdqn_td], variant: [default]}
  - {task: [quarters-g6-b1, quarters-g6-b2, quarters-g6-b3], algo: [gcdqn_td], variant: [default]}
  - {task: [quarters-g6-b4], algo: [gcdqn_td], variant: [raw]}
  - {task: [quarters-g6-b1, quarters-g6-b2, quarters-g6-b3, quarters-g6-b4], algo: [clearning_td], variant: [default]}
  - {task: [quarters-g6-b1, quarters-g6-b2], algo: [crl], variant: [default]}
  - {task: [quarters-g6-b3, quarters-g6-b4], algo: [crl], variant: [default]}
