"""Scenario ceilings: every reference planner on every scenario id over fixed seeds (issue 9).

    python benchmarks/scenario_ceiling.py                                  # every planner x every id, 200 seeds
    python benchmarks/scenario_ceiling.py --ids TrustComm/Intersection-v1 --planners full_info sensor_only --episodes 50

Episode ``k`` uses ``env.reset(seed=k)`` and planner seed ``k``, so rows are reproducible. Prints one row per
(id, planner): success (every agent arrived, none crashed), crash (any agent crashed), timeout (the rest) in percent,
mean episode length [s] and the 95th percentile of the time the successful episodes took [s].
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym

import sb3_trustcomm.envs  # noqa: F401  (registers the ids)
from sb3_trustcomm.envs import ENV_IDS
from sb3_trustcomm.planners import evaluate_planner, planner_names

DEFAULT_PLANNERS = ["full_info", "sensor_only", "random", "idle"]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--ids", nargs="+", default=sorted(ENV_IDS), help="env ids (default: every registered id)")
    parser.add_argument("--planners", nargs="+", default=DEFAULT_PLANNERS)
    parser.add_argument("--episodes", type=int, default=200, help="fixed seeds 0..episodes-1 per (id, planner)")
    args = parser.parse_args(argv)
    unknown = [i for i in args.ids if i not in ENV_IDS]
    if unknown:
        parser.error(f"unknown --ids {unknown}: registered ids are {sorted(ENV_IDS)}")
    if args.episodes < 1:
        parser.error(f"--episodes {args.episodes} must be >= 1")
    print(f"{'env id':<30} {'planner':<12} {'success %':>9} {'crash %':>8} {'timeout %':>9} {'mean s':>7} "
          f"{'p95 succ s':>10} {'max succ s':>10} {'wall s':>7}")  # fmt: skip
    for env_id in args.ids:
        env = gym.make(env_id)
        available = planner_names(env)
        env.close()
        for name in args.planners:
            if name not in available:
                print(f"{env_id:<30} {name:<12} (no such planner for this scenario; available: {available})")
                continue
            t0 = time.perf_counter()
            r = evaluate_planner(env_id, name, args.episodes)
            print(
                f"{env_id:<30} {name:<12} {r['success']:9.1f} {r['crash']:8.1f} {r['timeout']:9.1f} {r['mean_s']:7.1f} "
                f"{r['p95_success_s']:10.1f} {r['max_success_s']:10.1f} {time.perf_counter() - t0:7.1f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
