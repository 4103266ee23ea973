#!/usr/bin/env bash
# Which decisions the paper's PGD changes, and which way: each shipped pretrained cell (seeds 0-2) of TrustComm, MAGIC
# and IC3Net on Intersection-v1 and Highway-v2, on 100 fresh episodes (eval seeds 20-21 x 50, one random attacker per
# episode as in the shipped tables, batched backend), clean, under the paper's PGD (epsilon 0.5, beta 0.3) and under
# the same PGD targeted at FASTER_MAJOR (action 1: the largest speed-up). Then the summary of pgd_decisions.py.
#   bash experiments/analysis/pgd_decisions.sh                 # writes ${OUT:-experiments/analysis/pgd_decisions}/*.json
#   python experiments/analysis/pgd_decisions.py experiments/analysis/pgd_decisions/*.json
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=${PY:-.venv/bin/python}
out=${OUT:-experiments/analysis/pgd_decisions}
mkdir -p "$out"
for env in Intersection-v1 Highway-v2; do
  for method in ${METHODS:-ic3net magic trustcomm}; do
    for seed in ${SEEDS:-0 1 2}; do
      cell=checkpoints/TrustComm-$env/$method/s$seed/pretrain
      dest=$out/$env.$method.s$seed.json
      [ -f "$dest" ] && continue
      $PY -m sb3_trustcomm evaluate "$cell" --backend batched --n-attackers 1 --n-episodes 50 --seeds 20 21 --n-envs 50 \
        --attack pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.3 \
        --attack pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.3,target_action=1 --out "$dest"
    done
  done
done
