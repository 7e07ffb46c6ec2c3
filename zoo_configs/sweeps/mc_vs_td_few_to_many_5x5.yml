# Issue 12 at the paper's own scale (paper: "Are MC methods performing stitching, or is TD learning
# necessary?", figure mc_vs_td): Few-to-Many 5x5, 3 boxes, 1 on target in training, none at test;
# 5 agents x 5 seeds with the paper's settings (zoo_configs/<algo>.yml: 1024 envs, 500M env steps,
# ~5M updates: the authors' code and the paper's text; its table says 1M), and CRL with the l2 energy against the table's dot product (experiment 2). This is the run a GPU cluster answers; docs/results.md answers the question at a CPU
# budget with each agent's tuned settings (zoo_configs/sweeps/mc_vs_td_few_to_many_5x5_cpu.yml, 3M env
# steps, where DQN-TD converges and the agents that do not learn there are called inconclusive).
#   sb3-stitch sweep zoo_configs/sweeps/mc_vs_td_few_to_many_5x5.yml --address HOST:PORT --gpus-per-trial 1
#   python -m analysis.records runs/mc_vs_td_few_to_many_5x5 --out docs/results/mc_vs_td_few_to_many_5x5
name: mc_vs_td_few_to_many_5x5
base:
  eval_freq: 50_000_000
  eval_episodes: 200
axes:
  algo: [gcdqn_td, gcdqn_mc, clearning_td, clearning_mc, crl]
  conf: ["zoo_configs/{algo}.yml"]
  task: [few_to_many-g5-b3-m1]
  seed: [0, 1, 2, 3, 4]
  variant:  # experiment 2 at the paper's scale: CRL's l2 energy against the table's dot product
    default: {}
    l2: {policy_kwargs: {energy: l2}}
groups:
  - {variant: [default]}
  - {algo: [crl], variant: [l2]}
