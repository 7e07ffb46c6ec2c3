# Issue 32 part 3 at a CPU budget: TD vs MC with the data held fixed. Every agent trains offline, with no
# env step, on the same dataset of its task's train split made by the exact planner (sb3-stitch dataset):
# Quarters 6x6 with 1 and 4 boxes, no training filter (task ids quarters-g6-b1, quarters-g6-b4, as
# quarters_6x6_unfiltered_cpu.yml), and Few-to-Many 5x5 (3 boxes, 1 on target in training); an expert
# and a noisy (epsilon 0.2) dataset per task, both of 10,000 episodes. Agents: DQN-TD and -MC,
# C-learning TD and MC, CRL, GCBC (the floor without a value function) and GC-QR-DQN (a distributional
# TD critic), 5 seeds, 20,000 gradient updates each (batch 256 in every config), evaluated every 4,000.
# Configs: the tuned ones (zoo_configs/cpu/tuned_quarters/ for Quarters, zoo_configs/cpu/tuned/ for
# Few-to-Many); DQN-MC on Quarters, which has no Quarters tuning, takes DQN-TD's tuned config with the MC
# target (so the two differ by the target alone); GCBC and GC-QR-DQN their CPU configs
# (zoo_configs/cpu/gcbc.yml, gcqrdqn.yml: 32 quantiles).
# Sizes: 10,000 episodes is 77k (expert) / 103k (noisy) transitions on Quarters 1 box, 320k / 424k on 4
# boxes, 152k / 201k on Few-to-Many (mean lengths of 2,000 generated episodes): each dataset is read in
# 3-50 s per trial at Minari's 8-24k transitions/s (README, Offline datasets), under a tenth of the
# shortest trial, and 20,000 updates x 256 samples draw each transition 12-66 times, the regime of
# offline GCRL benchmarks, while the agents' 10,000 (start, goal) tasks are the same for every agent.
# 20,000 updates is two thirds of the online Quarters runs' 31,250 (2M env steps), the most that keeps
# the sweep near the online ones' cost. Pilot (one seed, one thread, this VM under the load below): on
# quarters-g6-b1's noisy dataset of 10,000 episodes DQN-TD reached 0.015 / 0.65 / 0.81 / 0.93 train
# success (test 0.005 / 0.58 / 0.76 / 0.87) at 2,500 / 5,000 / 7,500 / 10,000 updates, in 166 CPU-s
# (281 s wall) with loading and evaluations, its record's critic rank 0.77 train / 0.82 test; DQN-MC
# stayed at 0.000 (0.005 at 7,500), rank -0.07 / -0.22, in 129 CPU-s. On 2,000 episodes both were at 0
# after 2,000 updates: the experiment needs its 10^4 updates.
# Cost, from `python bench/update_rate.py ALGO [--target td|mc] [--n-quantiles 32]` (fixed batch 256,
# Few-to-Many 5x5, small critic, one torch thread, median of 3; per CPU second of the process, on this
# 2-core AMD EPYC VM with a load average of 6-9: two training runs and other helpers beside it):
# DQN-TD 98 updates/s, DQN-MC 127, C-learning TD 56, C-learning MC 72, CRL 23, GCBC 227, GC-QR-DQN 45
# (32 quantiles; its policy's default of 200 runs at 0.9). Per seed, task and dataset: DQN-TD 3.4 min,
# DQN-MC 2.6, C-learning TD 5.9, C-learning MC 4.6, CRL 14.4, GCBC 1.5, GC-QR-DQN 7.4, about 40 CPU-min
# in all; 210 trials (7 agents x 3 tasks x 2 datasets x 5 seeds), about 20 CPU-hours of updates plus
# evaluation (2 x 200 episodes, every 4,000 updates) and loading, so 22-26 CPU-hours: 11-13 hours on 2
# cores. Quarters' 36 cells make its updates somewhat slower than the 5x5 benchmark. Run it over
# sessions with --resume (the --dry-run gives the time left at the measured rates); the trials come
# DQN-TD and -MC first, then C-learning TD and MC, then the three others.
#   sb3-stitch sweep zoo_configs/sweeps/offline_td_vs_mc_cpu.yml --out runs/offline_td_vs_mc_cpu [--resume]
#   python -m analysis.records runs/offline_td_vs_mc_cpu --out docs/results/offline_td_vs_mc_cpu --skip-existing
#   python docs/make_results.py
# The sweep makes its 6 datasets first (datasets/<task id>/<expert|noisy>/, git-ignored; about 6 CPU-min
# in all), or make them ahead, one per core (the --dry-run prints these commands):
#   sb3-stitch dataset quarters-g6-b1 --kind expert --episodes 10000 --seed 0 --out datasets/quarters-g6-b1/expert
#   sb3-stitch dataset quarters-g6-b1 --kind noisy --episodes 10000 --epsilon 0.2 --seed 0 --out datasets/quarters-g6-b1/noisy
#   (and the same for quarters-g6-b4 and few_to_many-g5-b3-m1)
# On a fresh machine, first copy the committed records into the out folder
# (cp -r docs/results/offline_td_vs_mc_cpu/* runs/offline_td_vs_mc_cpu/): the sweep skips complete trials.
name: offline_td_vs_mc_cpu
datasets:
  expert: {kind: expert, episodes: 10_000, seed: 0}
  noisy: {kind: noisy, episodes: 10_000, epsilon: 0.2, seed: 0}
base:
  timesteps: 20_000   # gradient updates: an offline trial's clock
  eval_freq: 4_000
  eval_episodes: 200
axes:
  algo: [gcdqn_td, gcdqn_mc, clearning_td, clearning_mc, crl, gcbc, gcqrdqn]
  conf: ["zoo_configs/cpu/{algo}.yml"]
  task: [quarters-g6-b1, quarters-g6-b4, few_to_many-g5-b3-m1]
  dataset: [expert, noisy]
  seed: [0, 1, 2, 3, 4]
groups:
  - {algo: [gcdqn_td], task: [quarters-g6-b1, quarters-g6-b4], conf: ["zoo_configs/cpu/tuned_quarters/{label}.yml"]}
  - {algo: [gcdqn_mc], task: [quarters-g6-b1, quarters-g6-b4], conf: ["zoo_configs/cpu/tuned_quarters/gcdqn_td.yml"]}
  - {algo: [gcdqn_td, gcdqn_mc], task: [few_to_many-g5-b3-m1], conf: ["zoo_configs/cpu/tuned/{label}.yml"]}
  - {algo: [clearning_td, clearning_mc], task: [quarters-g6-b1, quarters-g6-b4],
     conf: ["zoo_configs/cpu/tuned_quarters/{label}.yml"]}
  - {algo: [clearning_td, clearning_mc], task: [few_to_many-g5-b3-m1], conf: ["zoo_configs/cpu/tuned/{label}.yml"]}
  - {algo: [crl], task: [quarters-g6-b1, quarters-g6-b4], conf: ["zoo_configs/cpu/tuned_quarters/{label}.yml"]}
  - {algo: [crl], task: [few_to_many-g5-b3-m1], conf: ["zoo_configs/cpu/tuned/{label}.yml"]}
  - {algo: [gcbc, gcqrdqn]}
