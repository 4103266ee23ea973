"""Before / after the paper's adversarial re-training (Fig. 5 protocol), per method and attack, paired by seed.

Reads a Fig. 5 campaign spec (``fig5_intersection_v1.yml``, ``fig5_lanemerge_v2.yml``): *before* is the shipped
pretrained cell's zero-shot evaluation (``<init_from>/<cell slug>/pretrain/eval.json``, the Table I evaluation of
RESULTS.md section 2), *after* is the campaign's ``<out>/<cell slug>/retrain_eval.json`` (same episodes: eval seeds and
episode counts are checked to match). Per method and condition: mean ± std over training seeds before and after,
the paired after - before difference with its 95 % percentile-bootstrap interval over seeds, and, after
re-training, each method against TrustComm (unpaired, :func:`~sb3_trustcomm.experiment.campaign.stats.bootstrap_difference`).
A difference is called (``*``) only where its interval excludes 0. The rollout success of the re-training runs
(``progress.csv``; stochastic actions, attack on from ``attack_start``) is summarised over the first and last 2e4 steps.

    python experiments/paper/fig5_table.py --spec experiments/paper/fig5_intersection_v1.yml [--json out.json]
    python experiments/paper/fig5_table.py --spec experiments/paper/fig5_intersection_v1.yml --shipped

``--shipped`` reads *after* from the shipped re-trained cells instead (``<init_from>/<cell slug>/retrain/``: eval.json
and progress.csv, added with ``trustcomm checkpoints add <cell>/retrain``), so the table needs no campaign run.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from sb3_trustcomm.experiment.campaign import load_spec
from sb3_trustcomm.experiment.campaign.stats import bootstrap_difference, format_pct
from sb3_trustcomm.experiment.logs import read_progress
from sb3_trustcomm.experiment.results_doc import reference_method


def _rows(path: Path) -> tuple[dict, dict[str, float]]:
    if not path.is_file():
        raise SystemExit(f"fig5_table: {path} does not exist (run the campaign / ship the checkpoint first)")
    data = json.loads(path.read_text())
    out = {r["attack_label"]: r["success_rate_mean"] for r in data["results"] if "success_rate_mean" in r}
    return data, out


def _rollout(run_dir: Path, first: int, last_from_end: int = 20_000) -> tuple[float, float]:
    """Mean rollout success over the first ``first`` steps and over the last ``last_from_end`` steps."""
    cols = read_progress(run_dir)  # every resume segment, sorted by timesteps
    if "rollout/success_rate" not in cols:
        return math.nan, math.nan
    t, v = cols["time/total_timesteps"], cols["rollout/success_rate"]
    ok = np.isfinite(v)
    t, v = t[ok], v[ok]
    if not len(v):
        return math.nan, math.nan
    head = v[t <= first] if (t <= first).any() else v[:1]
    return float(head.mean()), float(v[t > t.max() - last_from_end].mean())


def collect(spec_path: str, shipped: bool = False) -> dict:
    spec = load_spec(spec_path)
    root = Path(spec.retrain["init_from"] or spec.out)
    labels = ["clean"] + [a.label() for a in spec.attacks]
    cells: dict[str, dict[int, dict]] = {}
    missing: list[str] = []
    for cell in spec.cells():
        before_path = spec.init_model(cell).parent / "eval.json"
        if "pretrain" in spec.scenario(cell.env_id).stages:
            before_path = spec.cell_dir(cell) / "zero_shot.json"
        retrain_dir = (root / cell.slug / "retrain") if shipped else spec.cell_dir(cell) / "retrain"
        after_path = retrain_dir / "eval.json" if shipped else spec.cell_dir(cell) / "retrain_eval.json"
        if not after_path.is_file():
            missing.append(cell.key)
            continue
        b_data, before = _rows(before_path)
        a_data, after = _rows(after_path)
        if (b_data["seeds"], b_data["n_episodes"]) != (a_data["seeds"], a_data["n_episodes"]):
            raise SystemExit(f"fig5_table: {cell.key}: before and after were evaluated on different episodes")
        start = int(spec.retrain["attack_start"])
        cells.setdefault(cell.method, {})[cell.seed] = {
            "before": before,
            "after": after,
            "rollout": _rollout(retrain_dir, first=start + 20_000),
        }
    return {
        "spec": spec_path,
        "env": spec.scenarios[0].env_id,
        "root": str(root),
        "labels": labels,
        "cells": cells,
        "missing": missing,
    }


def _diff(d) -> str:
    if math.isnan(d.diff):
        return "n/a"
    star = "*" if d.called else ""
    return f"{100 * d.diff:+.1f} [{100 * d.low:+.1f}, {100 * d.high:+.1f}]{star}"


def table(res: dict) -> str:
    lines = [
        f"Re-training under attack on {res['env']} ({res['spec']}); success in %, mean ± std over training seeds.",
        "",
        "| method | seeds | condition | before (zero-shot) | after re-training | after - before (paired) "
        "| after: method - TrustComm |",
        "|---|---|---|---|---|---|---|",
    ]
    ref = reference_method(list(res["cells"]))
    tc = res["cells"].get(ref, {})
    for method, seeds in res["cells"].items():
        for label in res["labels"]:
            pairs = [(c["before"].get(label), c["after"].get(label)) for c in seeds.values()]
            pairs = [(b, a) for b, a in pairs if b is not None and a is not None]
            if not pairs:
                lines.append(f"| {method} | {len(seeds)} | {label} | n/a | n/a | | |")
                continue
            paired = bootstrap_difference([a - b for b, a in pairs], [0.0, 0.0])
            versus = ""
            if method != ref and tc:
                tc_after = [c["after"][label] for c in tc.values() if label in c["after"]]
                versus = _diff(bootstrap_difference([a for _, a in pairs], tc_after))
            before, after = format_pct([b for b, _ in pairs], "n/a"), format_pct([a for _, a in pairs], "n/a")
            lines.append(f"| {method} | {len(pairs)} | {label} | {before} | {after} | {_diff(paired)} | {versus} |")
    lines += ["", "Rollout success during re-training (stochastic actions; attack on from step 4000):", ""]
    lines += ["| method | first 2.4e4 steps | last 2e4 steps |", "|---|---|---|"]
    for method, seeds in res["cells"].items():
        head = [c["rollout"][0] for c in seeds.values()]
        tail = [c["rollout"][1] for c in seeds.values()]
        lines.append(f"| {method} | {format_pct(head, 'n/a')} | {format_pct(tail, 'n/a')} |")
    lines += ["", "`*`: the 95 % bootstrap interval over seeds excludes 0."]
    if res["missing"]:
        lines.append(f"Not re-trained yet (left out): {', '.join(res['missing'])}.")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> str:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--spec", required=True, nargs="+", help="Fig. 5 campaign spec(s)")
    p.add_argument("--json", help="also write the collected numbers here")
    p.add_argument("--shipped", action="store_true", help="after = the shipped re-trained cells under init_from")
    args = p.parse_args(argv)
    results = [collect(s, shipped=args.shipped) for s in args.spec]
    text = "\n\n".join(table(r) for r in results)
    print(text)
    if args.json:
        from sb3_trustcomm.io import atomic_write_json

        atomic_write_json(args.json, results)
    return text


if __name__ == "__main__":
    main()
