# Issue 12 on the paper's own task at a CPU budget: Few-to-Many 5x5 (3 boxes, 1 on target in training,
# none at test), the five agents with their tuned settings (zoo_configs/cpu/tuned/), 5 seeds, 3M env
# steps (46,900 updates), plus CRL with the dot energy (experiment 2 on this task).
# Budget: at 2M steps DQN-TD (4 seeds) was flat per seed from 1.8M on (0.93-0.97 train) but its IQM
# still rose 0.07 over the last 20% (1.6M -> 2M), so it had not converged by the protocol's rule;
# 3M puts the rule's 80% point at 2.4M, past that plateau, and leaves test success (still rising at
# 2M) room to settle.
# Cost (one thread per trial, two at a time): per seed DQN ~13 min, C-learning ~23, CRL ~45; about
# 14 CPU-hours with the dot variant, 7 hours on 2 cores: run it over sessions with --resume
# (records of finished runs committed as they come).
#   sb3-stitch sweep zoo_configs/sweeps/mc_vs_td_few_to_many_5x5_cpu.yml --out runs/mc_vs_td_few_to_many_5x5_cpu [--resume]
#   python -m analysis.records runs/mc_vs_td_few_to_many_5x5_cpu --out docs/results/mc_vs_td_few_to_many_5x5_cpu --skip-existing
# On a fresh machine, first copy the committed records into the out folder
# (cp -r docs/results/mc_vs_td_few_to_many_5x5_cpu/* runs/mc_vs_td_few_to_many_5x5_cpu/): their
# run_state.json says complete, so the sweep skips those trials instead of training them again.
name: mc_vs_td_few_to_many_5x5_cpu
base:
  eval_freq: 300_000
  eval_episodes: 200
axes:
  algo: [gcdqn_td, gcdqn_mc, clearning_td, clearning_mc, crl]
  conf: ["zoo_configs/cpu/tuned/{label}.yml"]
  task: [few_to_many-g5-b3-m1]
  seed: [0, 1, 2, 3, 4]
  timesteps: [3_000_000]
  variant:
    default: {}
    dot: {policy_kwargs: {energy: dot}}
groups:  # the most informative trials first, so that a session that stops part-way leaves them done:
  # the best agent (it sets the budget), the MC critic that stitches on 4x4, C-learning TD, then the
  # two MC critics that learned nothing on 4x4, and the dot energy last.
  - {algo: [gcdqn_td], variant: [default]}
  - {algo: [crl], variant: [default]}
  - {algo: [clearning_td], variant: [default]}
  - {algo: [gcdqn_mc, clearning_mc], variant: [default]}
  - {algo: [crl], variant: [dot]}
