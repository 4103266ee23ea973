#!/usr/bin/env bash
# Fresh-episode evaluation of operating-point cells: for each pretrain folder given, its chosen model
# (best_model.zip, chosen on the stopping episodes, eval seeds 1000-1003) on 500 fresh episodes (eval seeds 20-29 x 50,
# disjoint from stopping and choice), clean and under the paper's PGD (epsilon 0.5, alpha 0.1, 10 steps, beta 0.3),
# attacker agent 0 as in training, batched backend, greedy. Writes experiments/operating_point/eval/
# <scenario>.<method>.s<seed>[.<VARIANT>].{fresh500.json,ceiling.json,progress.csv,config.yml,run.json,model.zip}, all
# from one snapshot of the cell taken before the evaluation (a cell still training cannot change them under it);
# VARIANT names a second stage or another graph beside the first-stage cell (it never overwrites that cell's files,
# which a warm-started stage starts from).
#   bash experiments/operating_point/evaluate_cells.sh runs/operating_point/op-trustcomm-ic3net/TrustComm-Intersection-v1/*/s0/pretrain
#   VARIANT=anneal bash experiments/operating_point/evaluate_cells.sh runs/operating_point/op-anneal-seed0/TrustComm-*/*/s0/pretrain
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=${PY:-.venv/bin/python}
out=${OUT:-experiments/operating_point/eval}
variant=${VARIANT:-}
[[ -z "$variant" || "$variant" =~ ^[a-z0-9_-]+$ ]] || { echo "VARIANT=$variant: expected letters, digits, '_' or '-'" >&2; exit 2; }
mkdir -p "$out"
[ "$#" -ge 1 ] || { echo "usage: $0 <pretrain folder>..." >&2; exit 2; }
for dir in "$@"; do
  dir=${dir%/}
  [ -f "$dir/best_model.zip" ] || { echo "skip $dir: no best_model.zip" >&2; continue; }
  seed=$(basename "$(dirname "$dir")"); method=$(basename "$(dirname "$(dirname "$dir")")")
  scenario=$(basename "$(dirname "$(dirname "$(dirname "$dir")")")"); scenario=${scenario#TrustComm-}
  tag=$out/$scenario.$method.$seed${variant:+.$variant}
  # a snapshot first: a cell still training may keep a new best (model and ceiling.json) while it is evaluated, and
  # the files shipped beside the eval JSON must be the ones evaluated; they replace the old ones only on success
  stage=$(mktemp -d "$out/.stage.XXXXXX")
  cp "$dir/best_model.zip" "$stage/model.zip"
  for f in ceiling.json progress.csv config.yml run.json; do cp "$dir/$f" "$stage/$f"; done
  $PY -m sb3_trustcomm evaluate "$stage/model.zip" --env "TrustComm/$scenario" -c "$stage/config.yml" \
    --attack pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.3 --attackers 0 \
    --n-episodes 50 --seeds 20 21 22 23 24 25 26 27 28 29 --n-envs 50 --backend batched --out "$stage/fresh500.json" \
    || { rm -rf "$stage"; exit 1; }
  $PY -c 'import json, sys; p, m = sys.argv[1:]; d = json.load(open(p)); d["model"] = m; json.dump(d, open(p, "w"), indent=2)' \
    "$stage/fresh500.json" "$tag.model.zip"
  for f in model.zip ceiling.json progress.csv config.yml run.json fresh500.json; do mv "$stage/$f" "$tag.$f"; done
  rmdir "$stage"
done
