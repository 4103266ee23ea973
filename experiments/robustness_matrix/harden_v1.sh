#!/usr/bin/env bash
# Hardening ablation (issue 13, item 4) on Intersection-v1: adversarial TrustNet fine-tuning on adaptive_pgd for
# the campaign's TrustComm cells, then the hardened and the original model on the same episodes.
#   SEEDS="0 1 2" OUT=runs/harden_v1 bash experiments/robustness_matrix/harden_v1.sh
# Resumable: a finished hardening (run.json with rounds_done == ROUNDS) and finished matrix rows (--resume) are kept.
set -euo pipefail
SEEDS=${SEEDS:-"0 1 2"}
OUT=${OUT:-runs/harden_v1}
ROUNDS=${ROUNDS:-2}
CELLS=${CELLS:-runs/campaign/intersection-v1/TrustComm-Intersection-v1/trustcomm}
PY=${PY:-python}
for s in $SEEDS; do
  src=$CELLS/s$s/pretrain
  dst=$OUT/trustcomm_s${s}_advtrust
  if ! $PY -c "import json,sys; sys.exit(json.load(open('$dst/run.json'))['hardening']['rounds_done'] != $ROUNDS)" 2>/dev/null; then
    $PY experiments/robustness_matrix/harden_trustnet.py --run "$src" --out "$dst" --episodes 4 --rounds "$ROUNDS" \
      --epsilons 0.5 1.0 --train-steps 300 --seed "$s"
  fi
  $PY experiments/robustness_matrix/run.py --model "hardened_s$s=$dst" --model "original_s$s=$src" \
    --attacks none pgd adaptive_pgd --epsilons 1.0 --n-episodes 17 --seeds 0 1 --attackers 0 --out "$OUT/matrix_s$s" --resume
done
$PY experiments/robustness_matrix/run.py --merge $OUT/matrix_s* --out "$OUT/all"
