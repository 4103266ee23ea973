"""One-decision-step equivalence of the batched backend, every id and policy (issue 12 item 3, level 1).

For each row, :func:`sb3_trustcomm.batched.equivalence.one_step_report` samples ``--n-states`` states from
highway-env episodes and steps both backends once. The script prints, per row: the flagged near-ties (the criterion of
:func:`~sb3_trustcomm.batched.equivalence.twin_jitter`) and, on the same jitter draws, what a full 2-D jitter of every
vehicle would flag (the criterion before it); how many flagged states still agree with highway-env; mismatches outside
and inside contact ties; states where an axis-locked vehicle is not bit-identical to highway-env (must be 0); the
largest position error; the load average before and after (the machine may be shared).

Usage::

    python benchmarks/near_ties.py                       # every row below, 1000 states each (about 1 min per row idle)
    python benchmarks/near_ties.py --env TrustComm/Highway-v1 --policy random --n-states 300
    python benchmarks/near_ties.py --env TrustComm/LaneMerge-v1 --config '{"terminate_on_any_crash": false}'
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from sb3_trustcomm.batched.equivalence import one_step_report

CRASHES_CONTINUE = {"terminate_on_any_crash": False}
MOBIL = {"traffic_lane_changes": True}
# (id, policy, config, seed): the rows of RESULTS.md sections 8, 8.1 and 8.3
ROWS = [
    ("TrustComm/Intersection-v0", "random", None, 101),
    ("TrustComm/Intersection8-v0", "random", None, 101),
    ("TrustComm/Intersection-v1", "random", None, 101),
    ("TrustComm/Intersection8-v1", "random", None, 101),
    ("TrustComm/Intersection-v1", "random", CRASHES_CONTINUE, 102),
    ("TrustComm/Intersection8-v1", "random", CRASHES_CONTINUE, 102),
    ("TrustComm/Intersection-v1", "planner", None, 101),
    ("TrustComm/Intersection8-v1", "planner", None, 101),
    *[
        (env_id, policy, config, 101)
        for env_id in ("TrustComm/Highway-v1", "TrustComm/LaneMerge-v1")
        for policy, config in (("random", None), ("planner", None), ("random", CRASHES_CONTINUE), ("planner", MOBIL))
    ],
    ("TrustComm/LaneMerge-v2", "planner", None, 101),
    ("TrustComm/Highway-v0", "random", None, 101),
    ("TrustComm/Highway-v0", "random", CRASHES_CONTINUE, 101),
    ("TrustComm/LaneMerge-v0", "random", None, 101),
    ("TrustComm/LaneMerge-v0", "random", CRASHES_CONTINUE, 101),
]


def run_row(env_id: str, policy: str, config: dict | None, seed: int, n_states: int) -> dict:
    start = time.perf_counter()
    rep = one_step_report(env_id, n_states=n_states, seed=seed, policy=policy, config=config)
    return {
        "env": env_id,
        "policy": policy,
        "config": config,
        "seed": seed,
        "n_states": rep.n_states,
        "flagged": rep.n_flagged,
        "flagged_2d": rep.n_flagged_2d,
        "flagged_agree": rep.n_flagged_agree,
        "mismatches": len(rep.mismatches),
        "contact_ties": rep.n_contact_ties,
        "contact_mismatches": len(rep.contact_mismatches),
        "locked_differs": len(rep.locked_differs),
        "max_pos_err": rep.max_err["pos"],
        "wall_s": time.perf_counter() - start,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--env", default=None, help="one id (default: every row of ROWS)")
    parser.add_argument("--policy", default="random", choices=("random", "planner"))
    parser.add_argument("--config", default=None, help="env config overrides, JSON")
    parser.add_argument("--seed", type=int, default=101)
    parser.add_argument("--n-states", type=int, default=1000)
    parser.add_argument("--json", default=None, help="also write the rows to this file")
    args = parser.parse_args()
    rows = ROWS if args.env is None else [(args.env, args.policy, json.loads(args.config) if args.config else None, args.seed)]
    print(f"load average at start: {os.getloadavg()}", flush=True)
    print(
        "| id | policy | config | seed | flagged | flagged (2-D jitter) | flagged agreeing | mismatches | "
        "contact ties / mismatches | locked not bit-identical | max pos err [m] | wall s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    out = []
    for env_id, policy, config, seed in rows:
        r = run_row(env_id, policy, config, seed, args.n_states)
        out.append(r)
        n = r["n_states"]
        print(
            f"| {env_id} | {policy} | {json.dumps(config) if config else '-'} | {seed} "
            f"| {r['flagged']} ({100 * r['flagged'] / n:.1f} %) | {r['flagged_2d']} ({100 * r['flagged_2d'] / n:.1f} %) "
            f"| {r['flagged_agree']} | {r['mismatches']} | {r['contact_ties']} / {r['contact_mismatches']} "
            f"| {r['locked_differs']} | {r['max_pos_err']:.1e} | {r['wall_s']:.0f} |",
            flush=True,
        )
    print(f"load average at end: {os.getloadavg()}", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
