# The 1M-step Few-to-Many follow-up of docs/results.md: GCDQN-TD and CRL with the dot energy of the
# paper's table, and CRL with the l2 energy, 2 seeds each.
#   sb3-stitch sweep zoo_configs/sweeps/few_to_many_1m.yml    # into runs/few_to_many_1m/
name: few_to_many_1m
base:
  timesteps: 1_000_000
  eval_freq: 200_000
axes:
  algo: [gcdqn_td, crl]
  conf: ["zoo_configs/compare/{algo}.yml"]
  task: [few_to_many-g4-b3-m1]
  variant:
    default: {}
    l2: {policy_kwargs: {energy: l2}}
  seed: [0, 1]
groups:
  - {algo: [gcdqn_td], variant: [default]}
  - {algo: [crl], variant: [default, l2]}
