"""Paired table of the hardening ablation (issue 13, item 4): original vs hardened TrustComm, per seed and mean.

Reads the matrix folders that ``harden_v1.sh`` writes (``<out>/matrix_s*/matrix.json``, plus any extra matrix
folders given with ``--extra``, e.g. mimic / selective on the hardened models) and prints a markdown table:

    python experiments/robustness_matrix/harden_table.py --out runs/harden_v1 \
        --extra runs/harden_v1/ms1_hardened_s012 runs/s6/int_ms1_s012

Rows are matched by (seed, attack, epsilon); a model label ``hardened_s<k>`` / ``original_s<k>`` or
``trustcomm_s<k>`` (= original) gives the seed. Columns: success, the victims' action flips and the share of the
attacker's messages blocked, original -> hardened; under each mean, the paired hardened - original difference
with its 95 % percentile-bootstrap interval over seeds (``campaign.stats.bootstrap_difference``).
"""

from __future__ import annotations

import argparse
import json
import math
import re
from pathlib import Path

from sb3_trustcomm.experiment.campaign.stats import bootstrap_difference

LABEL = re.compile(r"^(hardened|original|trustcomm)_s(\d+)$")


def load_rows(folders: list[Path]) -> dict[tuple[str, int, str], dict]:
    """``{(kind, seed, condition): row}`` with kind ``hardened`` or ``original``."""
    rows: dict[tuple[str, int, str], dict] = {}
    for folder in folders:
        path = folder / "matrix.json"
        if not path.is_file():
            raise SystemExit(f"harden_table: {path} does not exist (run harden_v1.sh / run.py first)")
        for row in json.loads(path.read_text())["rows"]:
            m = LABEL.match(row["method"])
            if m is None:
                raise SystemExit(f"harden_table: {path}: model label {row['method']!r} is not <kind>_s<seed>")
            kind = "original" if m.group(1) == "trustcomm" else m.group(1)
            eps = row.get("epsilon")
            cond = row["attack"] if eps is None else f"{row['attack']} ε {eps:g}"
            rows[(kind, int(m.group(2)), cond)] = row
    return rows


def pct(x: float | None) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.1f}"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", required=True, help="harden_v1.sh's OUT folder (holds matrix_s*)")
    p.add_argument("--extra", nargs="*", default=[], help="more matrix folders")
    args = p.parse_args()
    out = Path(args.out)
    rows = load_rows(sorted(out.glob("matrix_s*")) + [Path(e) for e in args.extra])
    seeds = sorted({s for (_, s, _) in rows})
    conds = sorted({c for (_, _, c) in rows}, key=lambda c: (c != "none", c))
    print("| condition | seed | success original → hardened | flips | attacker blocked |")
    print("|---|---|---|---|---|")
    for cond in conds:
        pairs = [(rows.get(("original", s, cond)), rows.get(("hardened", s, cond)), s) for s in seeds]
        pairs = [(o, h, s) for o, h, s in pairs if o is not None and h is not None]
        for o, h, s in pairs:
            print(f"| {cond} | {s} | {pct(o['success_mean'])} → {pct(h['success_mean'])} | "
                  f"{pct(o['action_flip_rate'])} → {pct(h['action_flip_rate'])} | "
                  f"{pct(o['attacker_blocked_share'])} → {pct(h['attacker_blocked_share'])} |")  # fmt: skip
        if pairs:
            mo = sum(o["success_mean"] for o, _, _ in pairs) / len(pairs)
            mh = sum(h["success_mean"] for _, h, _ in pairs) / len(pairs)
            # paired over seeds: the bootstrap resamples the per-seed differences (b = zeros keeps mean(b) at 0)
            d = bootstrap_difference([h["success_mean"] - o["success_mean"] for o, h, _ in pairs], [0.0, 0.0])
            diff = f"hardened - original {100 * d.diff:+.1f} [{100 * d.low:+.1f}, {100 * d.high:+.1f}]"
            print(f"| **{cond}** | mean of {len(pairs)} | **{pct(mo)} → {pct(mh)}** | {diff} | |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
