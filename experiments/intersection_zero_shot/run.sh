#!/usr/bin/env bash
# First measured results: TrustComm vs MAGIC on 4-agent Intersection, clean pretraining then zero-shot PGD.
# Usage: bash experiments/intersection_zero_shot/run.sh [train|evaluate|all]   (from the repo root, after `make venv`)
# Wall time on the 2-core dev machine: ~35 min training (both methods in parallel, one core each), ~15 min evaluation.
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=${PY:-.venv/bin/python}
HERE=experiments/intersection_zero_shot
OUT=${OUT:-runs/intersection_zero_shot}
SEED=${SEED:-0}
STAGE=${1:-all}
mkdir -p "$OUT"

if [[ $STAGE == train || $STAGE == all ]]; then
  for method in trustcomm magic; do
    $PY -m sb3_trustcomm train --env TrustComm/Intersection-v0 --method $method -c $HERE/${method}_ppo.yml \
      --seed $SEED --out $OUT/$method --no-progress-bar -v 0 > $OUT/$method.train.log 2>&1 &
  done
  wait
fi

if [[ $STAGE == evaluate || $STAGE == all ]]; then
  # 3 evaluation seeds x 50 episodes, attacker = agent 0, PGD l_inf epsilon 0.5 (messages live in (-1, 1)), 10 steps.
  for method in trustcomm magic; do
    $PY -m sb3_trustcomm evaluate $OUT/$method --attackers 0 --n-episodes 50 --seeds 0 1 2 \
      --attack pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.0 \
      --attack pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.3 --attack gaussian --attack nan \
      --out $OUT/$method.eval.json &
  done
  wait
  $PY -m sb3_trustcomm report $OUT/trustcomm $OUT/magic $OUT/trustcomm.eval.json $OUT/magic.eval.json --out $OUT/report
fi
