#!/usr/bin/env bash
# The algorithm comparison of docs/results.md: 6 agents x 2 tasks x 3 seeds, two runs at a time.
#   bash docs/run_comparison.sh [RUN_ROOT=runs/compare]
# then: .venv/bin/python -m analysis RUN_ROOT --out report/compare
set -euo pipefail
root=${1:-runs/compare}
jobs=()
for seed in 0 1 2; do
  for task in "quarters --grid-size 4 --n-boxes 1" "few_to_many --grid-size 4 --n-boxes 3 --n-on-target 1"; do
    for agent in "gcdqn --target td" "gcdqn --target mc" "clearning --target td" "clearning --target mc" "crl" "cmd"; do
      algo=${agent%% *}
      jobs+=("train --algo $agent --task $task --seed $seed --conf zoo_configs/compare/$algo.yml --run-dir $root --eval-freq 100000 --overwrite")
    done
  done
done
printf '%s\n' "${jobs[@]}" | xargs -P 2 -I{} sh -c '.venv/bin/sb3-stitch {} > /dev/null 2>&1 || echo "FAILED: sb3-stitch {}"'
