# Issue 29 at a CPU budget (paper: "Does scaling improve stitching?", figure scaling_generalized): does a
# bigger critic close the generalization gap, for MC and TD alike? Few-to-Many 4x4 (3 boxes, 1 on target
# in training, none at test), the set-up and budget of few_to_many_cpu.yml (800k env steps, 64 envs,
# 100 updates per rollout of 6,400 transitions: 12,500 updates), whose small-critic records are the
# "small" side. Here the paper's big critic (residual, width 1024, 2 blocks of 4 layers, Swish,
# pre-activation LayerNorm) in bf16 (which needs AVX512-BF16 or AMX), both set by the variants,
# otherwise each agent's tuned settings (zoo_configs/cpu/tuned/<label>.yml), 5 seeds.
# Run order: what the paper says benefits most first (CRL, C-learning TD, DQN-MC), then DQN-TD and
# C-learning MC; the bf16 check and the middle size are groups of their own.
#   1. bf16 check, before the sweep: CRL, 2 seeds, 200k env steps, fp32 against bf16 (must not move
#      success beyond seed noise).
#   2. the five agents with the big critic, 5 seeds each.
#   3. a middle size (residual, width 512, 1 block of 4 layers) for CRL and C-learning TD, 5 seeds, for
#      the capacity curve (test success and gap against parameter count).
# Cost (bench/update_profile.py and bench/train_throughput.py, one thread, this 2-core machine): a big
# bf16 update costs ~0.3 s for GCDQN, ~0.45 s for C-learning and ~0.9-1.3 s for CRL, whose tuned config
# (like experiment 1's small runs) measures the temperature on all 256 rows: six big forwards of the
# state-action encoder per row. A 12,500-update run is then ~1.2 h (DQN), ~1.8 h (C-learning) and
# ~3.5-4.5 h (CRL) on a quiet core with collection and evaluation; the bf16 check ran at 150-220 s per
# rollout of 100 updates with 3-4 processes on the 2 cores. The five agents x 5 seeds are ~55 CPU-hours,
# the bf16 check ~5 (its fp32 half is ~2x slower), the middle size ~10: many sessions of 2 trials at a
# time. Run it in parts (`--only algo=gcdqn_mc --only variant=big` runs the cheapest of the paper's three
# "benefit the most" agents by itself) with --resume, from a worktree pinned at one commit:
#   git worktree add ../sweep-scaling HEAD && cd ../sweep-scaling
#   sb3-stitch sweep zoo_configs/sweeps/scaling_few_to_many_cpu.yml --out runs/scaling_few_to_many_cpu [--resume]
#   python -m analysis.records runs/scaling_few_to_many_cpu --out docs/results/scaling_few_to_many_cpu --skip-existing
name: scaling_few_to_many_cpu
base:
  eval_freq: 80_000
  eval_episodes: 200
axes:
  algo: [crl, clearning_td, gcdqn_mc, gcdqn_td, clearning_mc]
  conf: ["zoo_configs/cpu/tuned/{label}.yml"]
  task: [few_to_many-g4-b3-m1]
  seed: [0, 1, 2, 3, 4]
  timesteps: [800_000]
  variant:  # merged into each tuned config's policy_kwargs (its encoding, temperature and so on stay)
    big: {policy_kwargs: {net_arch: big, precision: bf16}}
    middle: {policy_kwargs: {net_arch: {arch: residual, width: 512, n_blocks: 1, block_depth: 4},
                             precision: bf16}}
    check_bf16: {policy_kwargs: {net_arch: big, precision: bf16}}
    check_fp32: {policy_kwargs: {net_arch: big, precision: fp32}}
groups:
  - {algo: [crl], seed: [0, 1], timesteps: [200_000], variant: [check_fp32, check_bf16]}
  - {variant: [big]}
  - {algo: [crl, clearning_td], variant: [middle]}
