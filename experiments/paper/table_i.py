"""Table I next to the paper's: zero-shot success under the paper's PGD, from a campaign's finished cells.

    python experiments/paper/table_i.py --spec experiments/paper/intersection_v1.yml
    python experiments/paper/table_i.py --spec experiments/paper/intersection_v1.yml --shipped   # from checkpoints/

Reads the cells' ``zero_shot.json`` (``trustcomm campaign run`` writes them; with ``--shipped``, the eval JSONs shipped
in ``checkpoints/`` for the spec's cells, sha256-checked) and prints, per scenario and method, the
clean success, the success under the paper's attack (PGD, epsilon 0.5, beta 0.3 by default: ``--attack``), what the
attack cost, and the paper's Table I figure (mean ± std over training seeds in both). Our clean success is the
pretrained model's on the same 102 test episodes; the paper pretrains every method to > 99 % first, so its columns
and ours differ in what "clean" is, and the table says both.
"""

from __future__ import annotations

import argparse

from sb3_trustcomm.config import base_method
from sb3_trustcomm.experiment.campaign import load_spec
from sb3_trustcomm.experiment.campaign.report import collect_cells, shipped_records
from sb3_trustcomm.experiment.campaign.stats import format_pct
from sb3_trustcomm.experiment.results_doc import METHOD_ORDER, PAPER_ATTACK, PAPER_TABLE_I

ORDER = METHOD_ORDER


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spec", required=True, help="campaign spec")
    parser.add_argument("--attack", default=PAPER_ATTACK, help="condition label of the attack column")
    parser.add_argument("--shipped", nargs="?", const="checkpoints", metavar="ROOT", help="read the shipped checkpoints")
    args = parser.parse_args(argv)
    spec = load_spec(args.spec)
    per: dict[tuple[str, str], dict[str, list[float]]] = {}
    for rec in collect_cells(spec) if args.shipped is None else shipped_records(spec, args.shipped):
        if rec["stage"] != "zero_shot":
            continue
        rows = {r.get("attack_label"): r for r in rec["results"] if not r.get("not_applicable")}
        if "clean" not in rows or args.attack not in rows:
            continue
        cell = per.setdefault((rec["env"], rec["method"]), {"clean": [], "attack": [], "cost": []})
        clean, attacked = rows["clean"]["success_rate_mean"], rows[args.attack]["success_rate_mean"]
        cell["clean"].append(clean)
        cell["attack"].append(attacked)
        cell["cost"].append(clean - attacked)
    print(f"Attack: {args.attack}; ours: mean ± std over training seeds (n), 102 test episodes per cell")
    print("| scenario | method | seeds | clean (ours) | attacked (ours) | cost (points) | paper, zero-shot (clean > 99 %) |")
    print("|---|---|---|---|---|---|---|")
    for (env, method), v in sorted(per.items(), key=lambda kv: (kv[0][0], ORDER.index(kv[0][1]) if kv[0][1] in ORDER else 9)):
        family = next((k for k in PAPER_TABLE_I if k in env), None)
        paper = PAPER_TABLE_I.get(family or "", {}).get(base_method(method))
        paper_txt = f"{paper[0]:.1f} ± {paper[1]:.1f}" if paper else "-"
        print(f"| {env} | {method} | {len(v['clean'])} | {format_pct(v['clean'])} | {format_pct(v['attack'])} | "
              f"{format_pct(v['cost'])} | {paper_txt} |")  # fmt: skip


if __name__ == "__main__":
    main()
