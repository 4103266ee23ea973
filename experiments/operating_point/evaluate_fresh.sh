#!/usr/bin/env bash
# Greedy clean success of each recipe-comparison run on 500 fresh episodes (eval seeds 20-29 x 50, disjoint from the
# stopping / selection episodes 1000-1003), and under the paper's PGD on 100 of them (seeds 20-21), on the batched
# backend the runs trained on. The model is each run's best_model.zip (chosen on the stopping episodes only).
#   bash experiments/operating_point/evaluate_fresh.sh            # writes experiments/operating_point/eval/*.json
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=${PY:-.venv/bin/python}
out=experiments/operating_point/eval
mkdir -p "$out"
for run in baseline op op-complete; do
  method=magic; [ "$run" = op-complete ] && method=magic_complete   # the complete-graph run's method key
  dir=${RUNS:-runs}/operating_point/recipe-$run/TrustComm-Intersection-v1/$method/s0/pretrain
  [ -f "$dir/best_model.zip" ] || { echo "skip $run: no $dir/best_model.zip"; continue; }
  $PY -m sb3_trustcomm evaluate "$dir/best_model.zip" --env TrustComm/Intersection-v1 -c "$dir/config.yml" \
    --attack none --attackers 0 --n-episodes 50 --seeds 20 21 22 23 24 25 26 27 28 29 --n-envs 50 --backend batched \
    --out "$out/magic_$run.clean500.json"
  $PY -m sb3_trustcomm evaluate "$dir/best_model.zip" --env TrustComm/Intersection-v1 -c "$dir/config.yml" \
    --attack pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.3 --attackers 0 --n-episodes 50 --seeds 20 21 --n-envs 50 \
    --backend batched --out "$out/magic_$run.pgd100.json"
  cp "$dir/ceiling.json" "$out/magic_$run.ceiling.json"
  cp "$dir/progress.csv" "$out/magic_$run.progress.csv"
done
