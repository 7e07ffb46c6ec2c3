# Issue 32's ablation: the goal's agent cell. The env's goal is the solved layout with the agent on its
# start cell (as in the authors' create_solved_state), while a relabeled goal is a later state, with the
# agent wherever it stood; no episode of the planner's Quarters 1-box datasets ends with the agent on
# its start cell, so an agent trained on relabeled goals alone never sees a goal of the form it is
# evaluated on. Here half of every batch's goals are the episode's own goal (goal source `env`, the
# stored desired_goal), the other half the agent's usual relabeling (GCDQN keeps its future:random
# ratio), on the same noisy dataset, updates and evaluations as offline_td_vs_mc_cpu.yml's
# quarters-g6-b1 cell: run directories <algo>/quarters-g6-b1/offline_noisy_env_goals/seed_<s>.
# The episode's own goal is a train-split goal, so the test task still never occurs whole in training.
# Pilots (one seed, this VM, loaded): GCBC 0.835 train / 0.820 test at 20,000 updates (0.07-0.105 /
# 0.01-0.055 without, 5 seeds); CRL 0.445 / 0.175 at 8,000 (0.050 / 0.010 without, same seed); DQN-MC
# 0.000 / 0.000 at 8,000 (unchanged). Cost, from the offline sweep's records (one thread, two trials on
# the 2 cores): GCBC 3-4 min a seed, DQN-TD and -MC 8-17, CRL 25-30; 5 seeds of the four agents about
# 5 CPU-hours. Trials run GCBC first, then CRL, then DQN-TD and -MC, then C-learning MC (the third MC
# critic, future goals like CRL's; ~15 min a seed at the offline sweep's 22 updates/s, added after the
# first four agents' runs, which it leaves as they are: `--only algo=clearning_mc` runs it alone).
#   sb3-stitch sweep zoo_configs/sweeps/offline_env_goals_cpu.yml --out runs/offline_env_goals_cpu [--resume]
#   python -m analysis.records runs/offline_env_goals_cpu --out docs/results/offline_env_goals_cpu --skip-existing
#   python docs/make_results.py
# The dataset is offline_td_vs_mc_cpu.yml's noisy one (datasets/quarters-g6-b1/noisy), made first if
# it is not there.
name: offline_env_goals_cpu
datasets:
  noisy: {kind: noisy, episodes: 10_000, epsilon: 0.2, seed: 0}
base:
  timesteps: 20_000   # gradient updates: an offline trial's clock
  eval_freq: 4_000
  eval_episodes: 200
axes:
  algo: [gcbc, crl, gcdqn_td, gcdqn_mc, clearning_mc]
  conf: ["zoo_configs/cpu/{algo}.yml"]
  task: [quarters-g6-b1]
  dataset: [noisy]
  seed: [0, 1, 2, 3, 4]
  variant:
    env_goals: {goal_mixture: {future: 0.5, env: 0.5}}
    env_goals_random: {goal_mixture: {future: 0.25, random: 0.25, env: 0.5}}
groups:
  - {algo: [gcbc], variant: [env_goals]}
  - {algo: [crl], conf: ["zoo_configs/cpu/tuned_quarters/{label}.yml"], variant: [env_goals]}
  - {algo: [gcdqn_td], conf: ["zoo_configs/cpu/tuned_quarters/{label}.yml"], variant: [env_goals_random]}
  - {algo: [gcdqn_mc], conf: ["zoo_configs/cpu/tuned_quarters/gcdqn_td.yml"], variant: [env_goals_random]}
  - {algo: [clearning_mc], conf: ["zoo_configs/cpu/tuned_quarters/{label}.yml"], variant: [env_goals]}
