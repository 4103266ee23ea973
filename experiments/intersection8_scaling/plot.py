"""Fig. 7 / Table II of the paper from the scaling study's evaluation files.

Reads ``<out>/<method>.eval_k<k>.json`` (written by ``run.sh evaluate``: clean + PGD with ``k`` attackers), prints a
markdown table of zero-shot success (mean ± std over the evaluation seeds) and writes
``<out>/success_vs_attackers.png``. Usage: ``python experiments/intersection8_scaling/plot.py runs/intersection8_scaling``
"""

from __future__ import annotations

import sys
from pathlib import Path

from sb3_trustcomm.evaluation import load_results
from sb3_trustcomm.plotting import plot_success_vs_attackers

METHODS = ("trustcomm", "magic", "ic3net")


def collect(out: Path) -> dict[str, list[tuple[int, float, float]]]:
    """``{method: [(n_attackers, success mean, success std), ...]}``; 0 attackers = the clean evaluation."""
    data: dict[str, list[tuple[int, float, float]]] = {}
    for method in METHODS:
        points: dict[int, tuple[int, float, float]] = {}
        for path in sorted(out.glob(f"{method}.eval_k*.json")):
            for r in load_results(str(path)):
                k = 0 if r.attack is None else r.n_attackers
                points[k] = (k, r.success_rate_mean, r.success_rate_std)
        if points:
            data[method] = [points[k] for k in sorted(points)]
    return data


def table(data: dict[str, list[tuple[int, float, float]]]) -> str:
    ks = sorted({k for pts in data.values() for k, _, _ in pts})
    head = "| method | " + " | ".join("clean" if k == 0 else f"{k} attacker{'s' * (k > 1)}" for k in ks) + " |"
    rows = [head, "|---" * (len(ks) + 1) + "|"]
    for method, pts in data.items():
        by_k = {k: (m, s) for k, m, s in pts}
        cells = [f"{100 * by_k[k][0]:.1f} ± {100 * by_k[k][1]:.1f} %" if k in by_k else "-" for k in ks]
        rows.append(f"| {method} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def main(argv: list[str]) -> None:
    if len(argv) != 1:
        raise SystemExit("usage: plot.py OUT_DIR")
    out = Path(argv[0])
    data = collect(out)
    if not data:
        raise SystemExit(f"no {out}/<method>.eval_k*.json files: run `run.sh evaluate` first")
    print(table(data))
    path = plot_success_vs_attackers(data, out / "success_vs_attackers.png", title="8-agent Intersection, zero-shot PGD")
    print(f"figure: {path}")


if __name__ == "__main__":
    main(sys.argv[1:])
