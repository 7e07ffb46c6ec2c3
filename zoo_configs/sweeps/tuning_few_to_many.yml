# Issue 12's tuning study: the same search for every agent of the MC-vs-TD experiment, scored on the
# training split only (eval_splits: [train], so the test split is never seen while tuning).
# Proxy task: Few-to-Many 4x4 (3 boxes, 1 on target in training), 300k env steps (~4,700 updates), one
# seed: at the CPU budget nothing learns the 5x5 task within minutes (docs/results.md), while on 4x4 the
# agents separate within 300k steps.
# Every agent gets 4 trials: learning rate {3e-4 (paper), 1e-3 (CPU configs)} x its most important
# other knob (tau for TD critics, the temperature learning rate for MC critics, the energy for CRL, the
# number of MRN components for CMD: 4 or 8, i.e. 16 or 8 dimensions per component of its 64, half
# symmetric and half asymmetric, the quasimetric's own knob; CMD was added by issue 31 for the
# quasimetric comparison, with the same 4 trials).
#   sb3-stitch sweep zoo_configs/sweeps/tuning_few_to_many.yml --out runs/tuning
#   python docs/make_results.py tuning runs/tuning      # the study's table -> docs/results/tuning/
# Cost (one thread per trial, two at a time): about 45 CPU-minutes, 25 minutes on 2 cores, for the first
# five agents; CMD's 4 trials about 60 CPU-minutes more (its MRN energy costs ~1.5x CRL's update). On a
# fresh machine, copy the committed records first (cp -r docs/results/tuning_few_to_many/* runs/tuning/)
# and add --resume: the sweep skips the complete trials.
name: tuning_few_to_many
base:
  timesteps: 300_000
  eval_freq: 100_000
  eval_episodes: 200
  eval_splits: [train]
axes:
  algo: [crl, clearning_td, gcdqn_td, clearning_mc, gcdqn_mc, cmd]
  conf: ["zoo_configs/compare/{algo}.yml"]
  task: [few_to_many-g4-b3-m1]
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
    lr3e-4_mrn4: {learning_rate: 0.0003, policy_kwargs: {n_components: 4}}
    lr3e-4_mrn8: {learning_rate: 0.0003, policy_kwargs: {n_components: 8}}
    lr1e-3_mrn4: {learning_rate: 0.001, policy_kwargs: {n_components: 4}}
    lr1e-3_mrn8: {learning_rate: 0.001, policy_kwargs: {n_components: 8}}
groups:  # slowest agents first, so that the two cores stay busy to the end
  - algo: [crl]
    variant: [lr3e-4_dot, lr3e-4_l2, lr1e-3_dot, lr1e-3_l2]
  - algo: [clearning_td, gcdqn_td]
    variant: [lr3e-4_tau0.005, lr3e-4_tau0.05, lr1e-3_tau0.005, lr1e-3_tau0.05]
  - algo: [clearning_mc, gcdqn_mc]
    variant: [lr3e-4_templr3e-4, lr3e-4_templr3e-3, lr1e-3_templr3e-4, lr1e-3_templr3e-3]
  - algo: [cmd]
    variant: [lr3e-4_mrn4, lr3e-4_mrn8, lr1e-3_mrn4, lr1e-3_mrn8]
