"""Fig. 7 / Table II of the paper from the scaling study's evaluation files.

Reads ``<out>/<method>.eval_k<k>.json`` (written by ``run.sh evaluate``: clean + PGD with ``k`` attackers), prints
markdown tables of zero-shot success, team return and victims' action-flip rate (mean ± std over the evaluation seeds;
0 attackers = clean) plus TrustNet's ROC AUC, and writes ``<out>/success_vs_attackers.png`` and
``<out>/return_vs_attackers.png``.
Usage: ``python experiments/intersection8_scaling/plot.py runs/intersection8_scaling``
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

from sb3_trustcomm.evaluation import EvaluationResult, load_results
from sb3_trustcomm.experiment.figures import plot_metric_vs_attackers, plot_success_vs_attackers

METHODS = ("trustcomm", "magic", "ic3net")
Points = dict[str, list[tuple[int, float, float]]]


def collect(out: Path) -> dict[str, dict[int, EvaluationResult]]:
    """``{method: {n_attackers: result}}``; 0 attackers = the clean evaluation."""
    data: dict[str, dict[int, EvaluationResult]] = {}
    for method in METHODS:
        by_k: dict[int, EvaluationResult] = {}
        for path in sorted(out.glob(f"{method}.eval_k*.json")):
            for r in load_results(str(path)):
                by_k[0 if r.attack is None else r.n_attackers] = r
        if by_k:
            data[method] = dict(sorted(by_k.items()))
    return data


def points(data: dict[str, dict[int, EvaluationResult]], metric: str) -> Points:
    """``{method: [(k, mean, std), ...]}`` of ``<metric>_mean`` / ``<metric>_std``, skipping missing values."""
    out: Points = {}
    for method, by_k in data.items():
        pts = []
        for k, r in by_k.items():
            mean, std = getattr(r, f"{metric}_mean"), getattr(r, f"{metric}_std")
            if mean is not None and math.isfinite(mean):
                pts.append((k, float(mean), float(std or 0.0)))
        out[method] = pts
    return out


def table(data: Points, title: str, scale: float = 1.0, unit: str = "") -> str:
    ks = sorted({k for pts in data.values() for k, _, _ in pts})
    head = f"| {title} | " + " | ".join("clean" if k == 0 else f"{k} attacker{'s' * (k > 1)}" for k in ks) + " |"
    rows = [head, "|---" * (len(ks) + 1) + "|"]
    for method, pts in data.items():
        by_k = {k: (m, s) for k, m, s in pts}
        cells = [f"{scale * by_k[k][0]:.2f} ± {scale * by_k[k][1]:.2f}{unit}" if k in by_k else "-" for k in ks]
        rows.append(f"| {method} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def main(argv: list[str]) -> None:
    if len(argv) != 1:
        raise SystemExit("usage: plot.py OUT_DIR")
    out = Path(argv[0])
    data = collect(out)
    if not data:
        raise SystemExit(f"no {out}/<method>.eval_k*.json files: run `run.sh evaluate` first")
    success, team_return = points(data, "success_rate"), points(data, "return")
    print(table(success, "success", 100.0, " %"), end="\n\n")
    print(table(team_return, "team return"), end="\n\n")
    print(table(points(data, "action_flip_rate"), "victims' action flips", 100.0, " %"), end="\n\n")
    for method, by_k in data.items():
        aucs = {k: r.detection.roc_auc for k, r in by_k.items() if k and r.detection is not None}
        if aucs:
            print(f"{method} trust ROC AUC under PGD: " + ", ".join(f"{k} attackers {v:.3f}" for k, v in aucs.items()))
    title = "8-agent Intersection, zero-shot PGD"
    print(f"figure: {plot_success_vs_attackers(success, out / 'success_vs_attackers.png', title=title)}")
    print(f"figure: {plot_metric_vs_attackers(team_return, out / 'return_vs_attackers.png', 'team return', title)}")


if __name__ == "__main__":
    main(sys.argv[1:])
