"""Paired comparison of two cells on the same fresh episodes: each one's success and the episodes only one of them wins.

Two eval JSONs written on the same seeds (every ``evaluate_cells.sh`` file: eval seeds 20-29 x 50) line up episode by
episode, so the differences between two cells are counted, not estimated from two independent rates::

    E=experiments/operating_point/eval
    python experiments/operating_point/paired.py $E/Intersection-v1.trustcomm.s0.learned.fresh500.json \\
        $E/Intersection-v1.nocomm.s0.fresh500.json
"""

from __future__ import annotations

import argparse
import json
import sys

from sb3_trustcomm.evaluation.results import episode_successes


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("a", help="eval JSON of the first cell")
    p.add_argument("b", help="eval JSON of the second cell")
    p.add_argument("--label", default="clean", help="the condition to compare (a result label; default clean)")
    args = p.parse_args(argv)
    wins = []
    for path in (args.a, args.b):
        payload = json.load(open(path))
        if not isinstance(payload, dict):
            p.error(f"{path}: not an eval JSON")
        by_label = {r.get("label"): r for r in payload.get("results") or []}
        if args.label not in by_label:
            p.error(f"{path}: no result labelled {args.label!r}; it has {sorted(map(str, by_label))}")
        wins.append((payload.get("seeds"), episode_successes(by_label[args.label])))
    (seeds_a, a), (seeds_b, b) = wins
    if seeds_a != seeds_b or len(a) != len(b) or not a:
        p.error(f"the two files did not play the same episodes (seeds {seeds_a} / {seeds_b}, {len(a)} / {len(b)} episodes)")
    only_a = sum(x and not y for x, y in zip(a, b, strict=True))
    only_b = sum(y and not x for x, y in zip(a, b, strict=True))
    print(f"{args.label}, {len(a)} episodes: a {100 * sum(a) / len(a):.1f} %, b {100 * sum(b) / len(b):.1f} %; "
          f"won by a only {only_a}, by b only {only_b}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
