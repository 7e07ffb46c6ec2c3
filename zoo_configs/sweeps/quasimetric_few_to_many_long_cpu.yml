# Issue 31 part 1, the longer budget: CMD was still rising at 800k env steps on Few-to-Many 4x4 (0.232
# train, 0.118 at 80% of the run; quasimetric_few_to_many_cpu.yml), so the gap against CRL is
# inconclusive there. This spec runs both agents to 2.4M env steps, same task, settings, evaluations
# (every 80k, 200 episodes per split) and protocol.
# CMD's five 800k runs are extended, not trained again: copy them in, and `--resume` trains each on from
# its final checkpoint (bitwise the 2.4M run from the start, tests/test_sweep.py), costing the extra
# 1.6M steps only:
#   mkdir -p runs/quasimetric_few_to_many_long_cpu
#   cp -r runs/quasimetric_few_to_many_cpu/cmd runs/quasimetric_few_to_many_long_cpu/
#   sb3-stitch sweep zoo_configs/sweeps/quasimetric_few_to_many_long_cpu.yml \
#       --out runs/quasimetric_few_to_many_long_cpu --resume
# CRL's 800k runs (few_to_many_cpu.yml) can be copied in the same way where their run directories are
# at hand; else its trials start from 0.
# Cost (one thread per trial, two at a time on the 2-core VM): CMD ~0.9-1.7 ms per env step (800k in
# 12-23 min), so 25-46 min per extension; CRL ~0.75 ms (800k in ~10 min) so ~30 min per 2.4M run:
# about 5-6.5 CPU-hours in all, 2.5-3.3 h of wall time.
name: quasimetric_few_to_many_long_cpu
base:
  eval_freq: 80_000
  eval_episodes: 200
axes:
  algo: [cmd, crl]
  conf: ["zoo_configs/cpu/tuned/{label}.yml"]
  task: [few_to_many-g4-b3-m1]
  seed: [0, 1, 2, 3, 4]
  timesteps: [2_400_000]
