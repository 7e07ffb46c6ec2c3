# Issue 13's tuning study on the experiment's own simplest task: the search of tuning_few_to_many.yml
# (4 trials per agent, the same grids) for the agents of the exact-stitching experiment, on Quarters
# 6x6 with 1 box, 400k env steps (~6,250 updates), one seed, scored on the training split only
# (eval_splits: [train], so the diagonal test transfers are never seen while tuning).
# Outcome (docs/results.md): only DQN-TD learns within the budget (0.835 at best); every trial of
# C-learning (TD and MC) and CRL stays at chance (at most 0.055), so for them the choice comes from the
# cheaper proxy, sweeps/tuning_quarters_4x4.yml (analysis.experiments.choose_settings).
# With the training filter (task id quarters-g6-b1-filtered), as every Quarters run before issue 30.
#   sb3-stitch sweep zoo_configs/sweeps/tuning_quarters.yml --out runs/tuning_quarters
#   python -m analysis.records runs/tuning_quarters --out docs/results/tuning_quarters --skip-existing
#   python docs/make_results.py      # the study's table (block tuning_quarters)
# The chosen settings are zoo_configs/cpu/tuned_quarters/<agent>.yml (docs/write_tuned_configs.py).
# Cost (one thread per trial, two at a time): about 70 CPU-minutes, 35 minutes on 2 cores.
name: tuning_quarters
base:
  timesteps: 400_000
  eval_freq: 100_000
  eval_episodes: 200
  eval_splits: [train]
axes:
  algo: [crl, clearning_mc, clearning_td, gcdqn_td]
  conf: ["zoo_configs/compare/{algo}.yml"]
  task: [quarters-g6-b1-filtered]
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
