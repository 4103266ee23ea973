"""Table II next to the paper's: zero-shot success by number of attackers, from a campaign's cells or the shipped ones.

    python experiments/paper/table_ii.py --spec experiments/paper/table2_intersection8_v1.yml
    python experiments/paper/table_ii.py --spec experiments/paper/table2_intersection8_v1.yml --shipped   # checkpoints/

Reads each cell's zero-shot evaluation (``zero_shot.json`` of the campaign; with ``--shipped`` the eval JSON shipped in
``checkpoints/``, sha256-checked) and prints, per number of attackers, every method's success under the paper's attack
(PGD, epsilon 0.5, beta 0.3 by default; ``--attack`` picks another row label) as mean ± std over training seeds, the
paper's Table II figure beside it, and TrustComm minus each baseline with its 95 % bootstrap interval over seeds
(``*``: the interval excludes 0). The paper pretrains every method to > 99 % on its own 8-agent intersection first;
the clean row says how far ours got.
"""

from __future__ import annotations

import argparse

from sb3_trustcomm.config import base_method
from sb3_trustcomm.experiment.campaign import load_spec
from sb3_trustcomm.experiment.campaign.report import collect_cells, shipped_records
from sb3_trustcomm.experiment.campaign.stats import bootstrap_difference, format_pct
from sb3_trustcomm.experiment.results_doc import METHOD_ORDER, PAPER_ATTACK, PAPER_TABLE_II, reference_method

ORDER = METHOD_ORDER


def collect(records: list[dict], attack: str) -> tuple[dict, dict]:
    """``({(method, attackers): {seed: success}}, {method: {seed: clean success}})`` of the zero-shot records."""
    by: dict[tuple[str, int], dict[int, float]] = {}
    clean: dict[str, dict[int, float]] = {}
    for rec in records:
        if rec["stage"] != "zero_shot":
            continue
        for row in rec["results"]:
            if row.get("not_applicable") or row.get("success_rate_mean") is None:
                continue
            if row.get("attack_label") == "clean":
                clean.setdefault(rec["method"], {})[rec["seed"]] = row["success_rate_mean"]
            elif row.get("attack_label") == attack:
                k = int(row.get("n_attackers_requested") or row.get("n_attackers") or 1)
                by.setdefault((rec["method"], k), {})[rec["seed"]] = row["success_rate_mean"]
    return by, clean


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spec", required=True, help="campaign spec with an attackers list")
    parser.add_argument("--attack", default=PAPER_ATTACK, help="condition label of the attacked rows")
    parser.add_argument("--shipped", nargs="?", const="checkpoints", metavar="ROOT", help="read the shipped checkpoints")
    args = parser.parse_args(argv)
    spec = load_spec(args.spec)
    records = collect_cells(spec) if args.shipped is None else shipped_records(spec, args.shipped)
    by, clean = collect(records, args.attack)
    if not by:
        raise SystemExit(f"table_ii: no zero-shot row {args.attack!r} with attackers in the cells of {args.spec}")
    methods = [m for m in ORDER if any(k[0] == m for k in by)] + sorted({k[0] for k in by} - set(ORDER))
    counts = sorted({k[1] for k in by})
    print(f"Attack: {args.attack}; ours: mean ± std over training seeds (n), 102 test episodes per cell")
    print("| attackers | " + " | ".join(f"{m} (ours) | {m} (paper)" for m in methods) + " |")
    print("|---|" + "---|---|" * len(methods))
    in_paper = {m for row in PAPER_TABLE_II.values() for m in row}  # the paper has no NoComm row
    in_paper |= {m for m in methods if base_method(m) in in_paper}  # the complete-graph variants: the paper's figure
    print("| 0 (clean) | " + " | ".join(
        f"{format_pct(list(clean.get(m, {}).values()))} | {'> 99' if m in in_paper else '-'}" for m in methods
    ) + " |")  # fmt: skip
    for k in counts:
        cells = []
        for m in methods:
            v = list(by.get((m, k), {}).values())
            paper = PAPER_TABLE_II.get(k, {}).get(base_method(m))
            cells += [f"{format_pct(v)} (n={len(v)})", f"{paper[0]:.1f} ± {paper[1]:.1f}" if paper else "-"]
        print(f"| {k} | " + " | ".join(cells) + " |")
    ref = reference_method(methods)
    if ref not in methods or len(methods) < 2:
        return
    print("\nTrustComm minus each baseline, points (95 % bootstrap interval over seeds; * = excludes 0)")
    others = [m for m in methods if m != ref]
    print("| attackers | " + " | ".join(f"{ref} - {m}" for m in others) + " |")
    print("|---|" + "---|" * len(others))
    for k in counts:
        a = list(by.get((ref, k), {}).values())
        cells = []
        for m in others:
            b = list(by.get((m, k), {}).values())
            if len(a) < 2 or len(b) < 2:
                cells.append("- (fewer than 2 seeds)")
                continue
            d = bootstrap_difference(a, b)
            star = " *" if d.called else ""
            cells.append(f"{100 * d.diff:+.1f} [{100 * d.low:+.1f}, {100 * d.high:+.1f}]{star}")
        print(f"| {k} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
