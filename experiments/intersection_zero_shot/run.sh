#!/usr/bin/env bash
# TrustComm vs MAGIC, clean pretraining then zero-shot PGD: 4-agent Intersection by default, any scenario with ENV=...
# Usage: [VARIANT=_complete] [ENV=TrustComm/Highway-v1] bash experiments/intersection_zero_shot/run.sh [train|evaluate|retrain|all]
#        (repo root, after `make venv`; VARIANT=_complete uses the *_complete_ppo.yml configs, G = comm_mask;
#        ENV picks the scenario: the *_complete_ppo.yml files also have Highway and LaneMerge entries, v0 and v1)
#        Default TrustComm/Intersection-v1; RESULTS.md sections 2.x ran ENV=TrustComm/Intersection-v0 (their commands say so).
#   train     clean pretraining of TrustComm and MAGIC (no attacker ever seen)
#   evaluate  zero-shot evaluation of the pretrained models: clean, PGD (beta 0 and 0.3), gaussian noise, NaN
#   retrain   the paper's adversarial re-training phase (Fig. 5): continue from the pretrained weights, PGD switched
#             on at timestep 4000 by the AttackCallback, then evaluate the re-trained models the same way
# Wall time on the 2-core dev machine: ~35 min training (both methods in parallel, one core each), ~15 min evaluation.
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=${PY:-.venv/bin/python}
HERE=experiments/intersection_zero_shot
OUT=${OUT:-runs/intersection_zero_shot}
SEED=${SEED:-0}
V=${VARIANT:-}   # "" (learned scheduler) or "_complete" (G = comm_mask): picks ${method}${V}_ppo.yml
ENV=${ENV:-TrustComm/Intersection-v1}
read -r -a EVAL_SEEDS <<< "${EVAL_SEEDS:-0 1 2}"
STAGE=${1:-all}
RETRAIN_STEPS=${RETRAIN_STEPS:-30000}
EVAL_ATTACKS=(--attack pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.0 --attack pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.3
              --attack gaussian --attack nan)
mkdir -p "$OUT"

if [[ $STAGE == train || $STAGE == all ]]; then
  for method in trustcomm magic; do
    $PY -m sb3_trustcomm train --env $ENV -c $HERE/${method}${V}_ppo.yml \
      --seed $SEED --out $OUT/$method$V --no-progress-bar -v 0 > $OUT/$method$V.train.log 2>&1 &
  done
  wait
fi

if [[ $STAGE == evaluate || $STAGE == all ]]; then
  # 3 evaluation seeds x 50 episodes, attacker = agent 0, PGD l_inf epsilon 0.5 (messages live in (-1, 1)), 10 steps.
  for method in trustcomm magic; do
    $PY -m sb3_trustcomm evaluate $OUT/$method$V --attackers 0 --n-episodes 50 --seeds "${EVAL_SEEDS[@]}" "${EVAL_ATTACKS[@]}" \
      --out $OUT/$method$V.eval.json > $OUT/$method$V.eval.log 2>&1 &
  done
  wait
  $PY -m sb3_trustcomm report $OUT/trustcomm$V $OUT/magic$V $OUT/trustcomm$V.eval.json $OUT/magic$V.eval.json \
    --out $OUT/report$V
fi

if [[ $STAGE == retrain || $STAGE == all ]]; then
  for method in trustcomm magic; do
    $PY -m sb3_trustcomm train --env $ENV -c $HERE/${method}${V}_retrain_ppo.yml \
      --init-from $OUT/$method$V --seed $SEED -n $RETRAIN_STEPS --out $OUT/${method}${V}_retrain --no-progress-bar -v 0 \
      > $OUT/${method}${V}_retrain.train.log 2>&1 &
  done
  wait
  for method in trustcomm magic; do
    $PY -m sb3_trustcomm evaluate $OUT/${method}${V}_retrain --attackers 0 --n-episodes 50 --seeds "${EVAL_SEEDS[@]}" "${EVAL_ATTACKS[@]}" \
      --out $OUT/${method}${V}_retrain.eval.json > $OUT/${method}${V}_retrain.eval.log 2>&1 &
  done
  wait
  $PY -m sb3_trustcomm report $OUT/trustcomm${V}_retrain $OUT/magic${V}_retrain $OUT/trustcomm${V}_retrain.eval.json \
    $OUT/magic${V}_retrain.eval.json --out $OUT/report${V}_retrain
fi
