# Issue 30, 4 boxes without the training filter: does DQN-TD's test success stay near the paper's 0% once
# it learns the training task, or rise as with the filter? Its five 2M-step runs of
# quarters_6x6_unfiltered_cpu.yml were still rising steeply (0.262 train / 0.073 test, 0.118 train at
# 80% of the run); this extends them to 6M env steps, the budget of the filtered long runs
# (quarters_6x6_b4_long_cpu.yml: 0.78-0.82 test at 6M), with the same settings and evaluations (every
# 200k steps, 200 episodes per split). Copy the 2M runs in, and `--resume` trains each on from its final
# checkpoint (bitwise the 6M run from the start), paying for the extra 4M steps only:
#   mkdir -p runs/quarters_6x6_unfiltered_b4_long_cpu/gcdqn_td
#   cp -r runs/quarters_6x6_unfiltered_cpu/gcdqn_td/quarters-g6-b4 runs/quarters_6x6_unfiltered_b4_long_cpu/gcdqn_td/
#   sb3-stitch sweep zoo_configs/sweeps/quarters_6x6_unfiltered_b4_long_cpu.yml \
#       --out runs/quarters_6x6_unfiltered_b4_long_cpu --resume
#   python -m analysis.records runs/quarters_6x6_unfiltered_b4_long_cpu \
#       --out docs/results/quarters_6x6_unfiltered_b4_long_cpu --skip-existing
# Without the 2M runs at hand, the trials start from 0 (three times the cost).
# The raw variant (issue 30's encoding ablation: raw cell codes, as the authors' paper-era runs fed the
# grid) extends the spec's raw 2M runs the same way (the cp above copies them too): with raw codes DQN-TD
# had learned nothing by 2M (0.000 train success on every seed, 0.23-0.32 boxes on target of 4, where
# one-hot had 2.49-3.18), so only a longer budget can say whether the encoding changes the 4-box verdict. The one-hot
# trials come first and are unchanged.
# Cost (one thread per trial, two at a time): DQN-TD's 2M runs took 9-15 min quiet, so 18-30 min per
# extension, 1.5-2.5 CPU-hours for the five of each variant.
name: quarters_6x6_unfiltered_b4_long_cpu
base:
  timesteps: 6_000_000
  eval_freq: 200_000
  eval_episodes: 200
axes:
  algo: [gcdqn_td]
  conf: ["zoo_configs/cpu/tuned_quarters/{label}.yml"]
  task: [quarters-g6-b4]
  seed: [0, 1, 2, 3, 4]
  variant:
    default: {}
    raw: {policy_kwargs: {encoding: raw}}
groups:  # one-hot first (complete), then raw
  - {variant: [default]}
  - {variant: [raw]}
