# The algorithm comparison of docs/results.md: 6 agents x 2 tasks x 3 seeds at 200k env steps.
#   sb3-stitch sweep zoo_configs/sweeps/comparison.yml        # into runs/comparison/
name: comparison
base:
  eval_freq: 100_000
axes:
  algo: [gcdqn_td, gcdqn_mc, clearning_td, clearning_mc, crl, cmd]
  conf: ["zoo_configs/compare/{algo}.yml"]
  task: [quarters-g4-b1, few_to_many-g4-b3-m1]
  seed: [0, 1, 2]
