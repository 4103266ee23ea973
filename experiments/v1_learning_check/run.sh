#!/usr/bin/env bash
# Issue 9 item 7: learning check on the v1 scenarios (TrustComm, MAGIC, NoComm; complete graph; one training seed,
# 1.5e5 steps as in RESULTS section 2.2), then a deterministic clean evaluation of each model.
# Usage: [ENV=TrustComm/LaneMerge-v1] [SEED=0] [OUT=runs/v1_learning_check] bash experiments/v1_learning_check/run.sh [train|resume|evaluate]
#   train     start the three runs (one process each; on 2 cores run at most two at a time: METHODS="trustcomm magic")
#   resume    continue killed runs from their last atomic checkpoint (trustcomm train --resume)
#   evaluate  clean evaluation, 2 seeds x 50 episodes, deterministic
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=${PY:-.venv/bin/python}
ENV=${ENV:-TrustComm/LaneMerge-v1}
SEED=${SEED:-0}
OUT=${OUT:-runs/v1_learning_check}
read -r -a METHODS <<< "${METHODS:-trustcomm magic nocomm}"
STAGE=${1:-train}
NAME=$(basename "$ENV" | tr '[:upper:]' '[:lower:]' | tr -d '-')
config() { if [[ $1 == nocomm ]]; then echo experiments/v1_learning_check/nocomm_ppo.yml; else echo experiments/intersection_zero_shot/$1_complete_ppo.yml; fi; }
mkdir -p "$OUT"
for m in "${METHODS[@]}"; do
  run=$OUT/${NAME}_${m}_s$SEED
  case $STAGE in
    train)    $PY -m sb3_trustcomm train --env "$ENV" -c "$(config "$m")" --seed "$SEED" --out "$run" --no-progress-bar -v 0 > "$run.train.log" 2>&1 & ;;
    resume)   $PY -m sb3_trustcomm train --resume --out "$run" --no-progress-bar -v 0 >> "$run.train.log" 2>&1 & ;;
    evaluate) $PY -m sb3_trustcomm evaluate "$run" --n-episodes 50 --seeds 0 1 --out "$run.eval.json" > "$run.eval.log" 2>&1 & ;;
    *) echo "unknown stage '$STAGE' (train|resume|evaluate)" >&2; exit 2 ;;
  esac
done
wait
