#!/usr/bin/env bash
# Zero-shot robustness where communication is essential: TrustComm, MAGIC, IC3Net on the CommRelay toy env.
# Usage: bash experiments/commrelay_zero_shot/run.sh   (repo root, after `make venv`; a few minutes on 2 cores)
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=${PY:-.venv/bin/python}
HERE=experiments/commrelay_zero_shot
OUT=${OUT:-runs/commrelay_zero_shot}
SEED=${SEED:-0}
mkdir -p "$OUT"
for method in trustcomm magic ic3net; do
  $PY -m sb3_trustcomm train --env TrustComm/CommRelay-v0 --method $method -c $HERE/${method}_ppo.yml --seed $SEED \
    --out $OUT/$method --no-progress-bar -v 0 > $OUT/$method.train.log 2>&1
  $PY -m sb3_trustcomm evaluate $OUT/$method --attackers 0 --n-episodes 50 --seeds 0 1 2 \
    --attack pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.0 --attack pgd:epsilon=0.2,alpha=0.05,steps=10,beta=0.0 \
    --attack pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.3 --attack gaussian --attack nan \
    --out $OUT/$method.eval.json > $OUT/$method.eval.log 2>&1
done
$PY -m sb3_trustcomm report $OUT/trustcomm $OUT/magic $OUT/ic3net $OUT/trustcomm.eval.json $OUT/magic.eval.json \
  $OUT/ic3net.eval.json --out $OUT/report
