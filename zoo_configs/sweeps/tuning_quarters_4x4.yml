# Issue 13's tuning study on the cheaper proxy: the search of tuning_quarters.yml (4 trials per agent,
# the same grids) on Quarters 4x4 with 1 box, 300k env steps (~4,700 updates), seed 0, train split only.
# Why: on the experiment's own Quarters 6x6 with 1 box (tuning_quarters.yml, 400k steps) every trial of
# the MC critics stayed at chance (CRL at most 0.045 train success, C-learning MC 0.055), so their
# choices there would be tie-breaks; on 4x4 every agent learns within minutes (bench/time_to_success.py:
# CRL 0.9 in 168 s, C-learning TD in 108 s), so the search has something to choose from.
# The chosen settings are zoo_configs/cpu/tuned_quarters/<agent>.yml, used by quarters_6x6_cpu.yml.
# With the training filter (task id quarters-g4-b1-filtered), as every Quarters run before issue 30.
#   sb3-stitch sweep zoo_configs/sweeps/tuning_quarters_4x4.yml --out runs/tuning_quarters_4x4
#   python -m analysis.records runs/tuning_quarters_4x4 --out docs/results/tuning_quarters_4x4 --skip-existing
#   python docs/make_results.py      # the study's table (block tuning_quarters_4x4)
# Cost (one thread per trial, two at a time): about 45 CPU-minutes, 25 minutes on 2 cores.
name: tuning_quarters_4x4
base:
  timesteps: 300_000
  eval_freq: 100_000
  eval_episodes: 200
  eval_splits: [train]
axes:
  algo: [crl, clearning_mc, clearning_td, gcdqn_td]
  conf: ["zoo_configs/compare/{algo}.yml"]
  task: [quarters-g4-b1-filtered]
  seed: [0]
  variant:
    lr3e-4_tau0.005: {learning_rate: 0.0003, tau: 0.005}
    lr3e-4_tau0.05: {learning_rate: 0.0003, tau: 0.05}
    lr1e-3_tau0.005: {learning_rate: 0.001, tau: 0.005}
    lr1e-3_tau0.05: {learning_rate: 0.001, tau: 0.05}
    lr3e-4_templr3e-4: {learning_rate: 0.0003, policy_kwargs: {temperature_lr: 0.0003}}
    lr3e-4_templr3e-3: {learning_rate: 0.0003, policy_kwargs: {temperature_lr: 0.003}}
    lr1e-3_templr3e-4: {learning_rate: 0.001, policy_kwargs: {temperature_lr: 0.0003}}
    lr1e-3_templr3e-3: {learning_rate: 0.001, policy_kwargs: {temperature_lr: 0.003}}
    lr3e-4_dot: {learning_rate: 0.0003, policy_kwargs: {energy: dot}}
    lr3e-4_l2: {learning_rate: 0.0003, policy_kwargs: {energy: l2}}
    lr1e-3_dot: {learning_rate: 0.001, policy_kwargs: {energy: dot}}
    lr1e-3_l2: {learning_rate: 0.001, policy_kwargs: {energy: l2}}
groups:  # slowest agents first, so that the two cores stay busy to the end
  - algo: [crl]
    variant: [lr3e-4_dot, lr3e-4_l2, lr1e-3_dot, lr1e-3_l2]
  - algo: [clearning_mc]
    variant: [lr3e-4_templr3e-4, lr3e-4_templr3e-3, lr1e-3_templr3e-4, lr1e-3_templr3e-3]
  - algo: [clearning_td, gcdqn_td]
    variant: [lr3e-4_tau0.005, lr3e-4_tau0.05, lr1e-3_tau0.005, lr1e-3_tau0.05]
