"""Scenario ceilings (issue 9, item 5): reference planners over fixed seeds, success / crash / timeout per env id.

    python benchmarks/scenario_ceiling.py                                   # every id with planners, 200 seeds
    python benchmarks/scenario_ceiling.py --ids TrustComm/Intersection-v1 --planners full sensor --episodes 50
    python benchmarks/scenario_ceiling.py --ids TrustComm/Intersection-v1 --planners sensor --config '{"occluders": []}'

Planners come from :data:`sb3_trustcomm.planners.PLANNERS` (full-information, sensor-only) plus random and all-IDLE.
Seeds are ``0 .. episodes-1`` (the same for every planner). Prints one markdown row per (id, planner): success,
crash, timeout, the mean team return (the learners' training reward, comparable with ``trustcomm evaluate``'s return
column), the mean simulated episode length and the longest successful episode (what ``duration`` must allow).
"""

from __future__ import annotations

import argparse
import json

import sb3_trustcomm.envs  # noqa: F401  (registers the ids)
from sb3_trustcomm.planners import PLANNERS, evaluate_planner, make_planner

DEFAULT_PLANNERS = ["full", "sensor", "random", "idle"]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--ids", "--env-ids", dest="env_ids", nargs="+", default=sorted(PLANNERS), help="env ids (default: all with planners)"
    )
    parser.add_argument("--planners", nargs="+", default=DEFAULT_PLANNERS, help="planner names")
    parser.add_argument(
        "--episodes", "--seeds", dest="seeds", type=int, default=200, help="episodes per (id, planner): seeds 0 .. N-1"
    )
    parser.add_argument("--config", type=json.loads, default=None, help="JSON dict of env config overrides for every id")
    args = parser.parse_args(argv)
    if args.config is not None and not isinstance(args.config, dict):
        parser.error(f"--config must be a JSON object, got {args.config!r}")
    planners = {(e, p): make_planner(e, p) for e in args.env_ids for p in args.planners}  # bad names fail before work
    print("| env id | planner | success | crash | timeout | return | mean length | longest success | episodes | wall s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for (env_id, name), planner in planners.items():
        r = evaluate_planner(env_id, planner, range(args.seeds), config=args.config)
        print(
            f"| `{env_id}` | {name} | {100 * r['success']:.1f} % | {100 * r['crash']:.1f} % | "
            f"{100 * r['timeout']:.1f} % | {r['return']:.2f} | {r['mean_s']:.1f} s | {r['max_success_s']:.0f} s | "
            f"{r['episodes']} | {r['seconds']:.0f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
