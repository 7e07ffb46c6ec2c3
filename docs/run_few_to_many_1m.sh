#!/usr/bin/env bash
# The 1M-step Few-to-Many follow-up of docs/results.md: GCDQN-TD, CRL (dot) and CRL (l2), 2 seeds each,
# two runs at a time (about 35 min here).
#   bash docs/run_few_to_many_1m.sh [RUN_ROOT=runs/f2m_1m]
# Dot and l2 CRL go to separate roots: both carry the algo label "crl".
set -euo pipefail
root=${1:-runs/f2m_1m}
task="--task few_to_many --grid-size 4 --n-boxes 3 --n-on-target 1 --timesteps 1000000 --eval-freq 200000"
jobs=()
for seed in 0 1; do
  jobs+=("train --algo gcdqn --target td $task --seed $seed --conf zoo_configs/compare/gcdqn.yml --run-dir $root/dot --overwrite")
  jobs+=("train --algo crl $task --seed $seed --conf zoo_configs/compare/crl.yml --run-dir $root/dot --overwrite")
  jobs+=("train --algo crl $task --seed $seed --conf zoo_configs/compare/l2/crl.yml --run-dir $root/l2 --overwrite")
done
printf '%s\n' "${jobs[@]}" | xargs -P 2 -I{} sh -c '.venv/bin/sb3-stitch {} > /dev/null 2>&1 || echo "FAILED: sb3-stitch {}"'
