# Issue 13, 4 boxes: does DQN-TD's test success keep rising past the main sweep's 2M env steps, or
# fall towards the paper's 0%? The main sweep (quarters_6x6_cpu.yml) stops at 2M with both splits
# still rising (0.558 train / 0.313 test); this runs its DQN-TD 4-box trial three times as long, four
# seeds, evaluating every 500k steps. Cost: about 27 min per pair of seeds (one core each); seeds 0-1
# ran first, 2-3 in a second pair.
# With the training filter (task id quarters-g6-b4-filtered), as the main sweep's records (issue 30).
#   sb3-stitch sweep zoo_configs/sweeps/quarters_6x6_b4_long_cpu.yml --out runs/quarters_6x6_b4_long_cpu
#   python -m analysis.records runs/quarters_6x6_b4_long_cpu --out docs/results/quarters_6x6_b4_long_cpu
name: quarters_6x6_b4_long_cpu
base:
  timesteps: 6_000_000
  eval_freq: 500_000
  eval_episodes: 200
axes:
  algo: [gcdqn_td]
  conf: ["zoo_configs/cpu/tuned_quarters/{label}.yml"]
  task: [quarters-g6-b4-filtered]
  seed: [0, 1, 2, 3]
