"""What limits a learner (issue 9 item 7): evaluate trained runs clean under env-config overrides, same seeds.

    python experiments/v1_learning_check/probe.py --env TrustComm/LaneMerge-v1 \
        --runs checkpoints/TrustComm-LaneMerge-v1/*/s0/* --set '{}' --set '{"duration": 40.0}'

Each ``--set`` is a JSON dict merged into the run's own env config (``n_agents``, ``attackers`` kept), so the same
policy meets the same scenario with one thing changed (a longer time limit, no occluders, ...). Deterministic actions,
``--n-episodes`` per seed. Prints one JSON line per (run, override): success, collisions, timeouts, length, return.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from sb3_trustcomm.evaluation import evaluate
from sb3_trustcomm.experiment.training import load_model


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", required=True, help="env id the runs were trained on")
    parser.add_argument("--runs", nargs="+", required=True, help="run folders (model.zip, config.yml)")
    parser.add_argument("--set", dest="overrides", action="append", type=json.loads, required=True,
                        help="JSON dict of env config overrides; repeat for several")  # fmt: skip
    parser.add_argument("--n-episodes", type=int, default=20)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    args = parser.parse_args(argv)
    for o in args.overrides:
        if not isinstance(o, dict):
            parser.error(f"--set must be a JSON object, got {o!r}")
    torch.set_num_threads(1)
    from sb3_trustcomm.config import load_config

    for run in map(Path, args.runs):
        if not (run / "model.zip").is_file():
            parser.error(f"--runs: {run} has no model.zip")
        meta = json.loads((run / "run.json").read_text())
        base = dict(load_config(run / "config.yml", args.env, meta.get("learner")).env_kwargs.get("config") or {})
        model = load_model(run / "model.zip")
        for override in args.overrides:
            r = evaluate(model, args.env, n_episodes=args.n_episodes, seeds=args.seeds,
                         env_kwargs={"config": {**base, **override}}).to_dict()  # fmt: skip
            print(json.dumps({"run": str(run), "override": override, "success": r["success_rate_mean"],
                              "collisions": r["collision_rate_mean"],
                              "timeouts": 1.0 - r["success_rate_mean"] - r["collision_rate_mean"],
                              "length": r["episode_length_mean"], "return": r["return_mean"]}), flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
