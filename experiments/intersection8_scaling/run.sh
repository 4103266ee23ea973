#!/usr/bin/env bash
# Scaling to multiple attackers (paper Sec. V.C, Table II / Fig. 7) on the 8-agent Intersection.
# Usage: [ENV=TrustComm/Intersection8-v0] bash experiments/intersection8_scaling/run.sh [train|evaluate|plot|all]   (repo root, after `make venv`)
#   train     clean training of TrustComm, MAGIC (both G = comm_mask) and IC3Net, never seeing an attacker
#   evaluate  zero-shot: clean and PGD with attackers {0}, {0,1}, {0,1,2}, {0,1,2,3}
#   plot      success vs number of attackers (Fig. 7) as PNG, plus a markdown table on stdout
# Wall time on the 2-core dev machine: ~40 min training (three runs sharing two cores), ~15 min evaluation.
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=${PY:-.venv/bin/python}
HERE=experiments/intersection8_scaling
OUT=${OUT:-runs/intersection8_scaling}
SEED=${SEED:-0}
ENV=${ENV:-TrustComm/Intersection8-v1}   # RESULTS.md section 4 ran ENV=TrustComm/Intersection8-v0
N_EPISODES=${N_EPISODES:-30}
read -r -a EVAL_SEEDS <<< "${EVAL_SEEDS:-0 1}"
STAGE=${1:-all}
METHODS=(trustcomm magic ic3net)
PGD=pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.0
mkdir -p "$OUT"

if [[ $STAGE == train || $STAGE == all ]]; then
  for method in "${METHODS[@]}"; do
    $PY -m sb3_trustcomm train --env $ENV -c $HERE/${method}_ppo.yml \
      --seed $SEED --out $OUT/$method --no-progress-bar -v 0 > $OUT/$method.train.log 2>&1 &
  done
  wait
fi

if [[ $STAGE == evaluate || $STAGE == all ]]; then
  for method in "${METHODS[@]}"; do
    (
      attackers=()
      for k in 0 1 2 3; do
        attackers+=("$k")
        $PY -m sb3_trustcomm evaluate $OUT/$method --attackers "${attackers[@]}" --n-episodes $N_EPISODES \
          --seeds "${EVAL_SEEDS[@]}" --attack $PGD --out $OUT/$method.eval_k$((k + 1)).json >> $OUT/$method.eval.log 2>&1
      done
    ) &
    if [[ $method == magic ]]; then wait; fi   # two at a time on two cores
  done
  wait
fi

if [[ $STAGE == plot || $STAGE == all ]]; then
  $PY $HERE/plot.py $OUT
fi
