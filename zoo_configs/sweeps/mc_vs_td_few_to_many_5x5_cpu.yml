# Issue 12 on the paper's own task at a CPU budget: Few-to-Many 5x5 (3 boxes, 1 on target in training,
# none at test), the five agents with their tuned settings (zoo_configs/cpu/tuned/), 5 seeds, 2M env
# steps (31,250 updates), plus CRL with the dot energy (experiment 2 on this task).
# Budget: the 5x5 probe of docs/results.md (DQN-TD, tuned) reached 0.945 train success at 1.5M env
# steps and was still rising; 2M leaves it the last 20% to flatten.
# Cost (one thread per trial, two at a time; 5x5 rates of the probe and the 4x4 runs): per seed DQN
# ~12 min, C-learning ~17, CRL ~40; about 11 CPU-hours with the dot variant, 5.5 hours on 2 cores:
# run it over sessions with --resume (records of finished runs committed as they come).
#   sb3-stitch sweep zoo_configs/sweeps/mc_vs_td_few_to_many_5x5_cpu.yml --out runs/mc_vs_td_few_to_many_5x5_cpu [--resume]
#   python -m analysis.records runs/mc_vs_td_few_to_many_5x5_cpu --out docs/results/mc_vs_td_few_to_many_5x5_cpu --skip-existing
# On a fresh machine, first copy the committed records into the out folder
# (cp -r docs/results/mc_vs_td_few_to_many_5x5_cpu/* runs/mc_vs_td_few_to_many_5x5_cpu/): their
# run_state.json says complete, so the sweep skips those trials instead of training them again.
name: mc_vs_td_few_to_many_5x5_cpu
base:
  eval_freq: 200_000
  eval_episodes: 200
axes:
  algo: [gcdqn_td, gcdqn_mc, clearning_td, clearning_mc, crl]
  conf: ["zoo_configs/cpu/tuned/{label}.yml"]
  task: [few_to_many-g5-b3-m1]
  seed: [0, 1, 2, 3, 4]
  timesteps: [2_000_000]
  variant:
    default: {}
    dot: {policy_kwargs: {energy: dot}}
groups:
  - {variant: [default]}
  - {algo: [crl], variant: [dot]}
