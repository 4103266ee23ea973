"""Wall time of ``evaluate(..., n_envs=K)`` against the sequential ``n_envs=1``, per condition, measured side by side.

    python benchmarks/eval_n_envs.py                                      # shipped TrustComm, Intersection-v1
    python benchmarks/eval_n_envs.py --n-envs 1 8 17 34 --n-episodes 34 --baseline-episodes 8 \\
        --attacks clean pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.3 adaptive_pgd:epsilon=0.5

One seed block (``--seed``) per run, one torch thread. ``--baseline-episodes`` plays only the block's first episodes
for ``K = 1`` (the adaptive attacks cost minutes per episode on a loaded machine); the figure compared is therefore
milliseconds per decision step (one ``predict`` of every env that is still playing counts once per env), and
"same" says whether a run's result equals the ``K = 1`` one (only when both played the same episodes). Prints a
Markdown table and the load average before and after (the machine may be shared: say so next to any figure).
"""

from __future__ import annotations

import argparse
import json
import os
import time

import torch

import sb3_trustcomm  # noqa: F401
from sb3_trustcomm.config import parse_attack_spec
from sb3_trustcomm.evaluation import evaluate
from sb3_trustcomm.experiment.training import load_model

MODEL = "checkpoints/TrustComm-Intersection-v1/trustcomm_complete/s0/pretrain/model.zip"
ATTACKS = ["clean", "pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.3", "adaptive_pgd:epsilon=0.5"]


def _key(result: dict) -> str:
    result = {k: v for k, v in result.items() if k != "wall_time_s"}
    for block in result["per_seed"]:
        for name in ("calls", "last_rows_seen", "last_rows_attacked"):  # counts of batched calls
            block.get("attack_stats", {}).pop(name, None)
    return json.dumps(result, sort_keys=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--model", default=MODEL)
    p.add_argument("--env", default="TrustComm/Intersection-v1")
    p.add_argument("--n-agents", type=int, default=4)
    p.add_argument("--attacks", nargs="+", default=ATTACKS, help="'clean' or name[:k=v,...] (the campaign's syntax)")
    p.add_argument("--n-envs", nargs="+", type=int, default=[1, 8, 17, 34])
    p.add_argument("--n-episodes", type=int, default=34, help="episodes of the block for K > 1")
    p.add_argument("--baseline-episodes", type=int, help="episodes for K = 1 (default --n-episodes)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    torch.set_num_threads(1)
    model = load_model(args.model)
    kwargs = {"config": {"n_agents": args.n_agents}}
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}", flush=True)
    print("| condition | n_envs | episodes | steps | wall s | ms / step | x faster than K=1 | same as K=1 |")
    print("|---|---|---|---|---|---|---|---|", flush=True)
    for spec in args.attacks:
        attack = None if spec == "clean" else parse_attack_spec(spec).to_dict()
        base_ms = base_key = None
        for k in args.n_envs:
            episodes = (args.baseline_episodes or args.n_episodes) if k == 1 else args.n_episodes
            t0 = time.perf_counter()
            r = evaluate(model, args.env, attack=attack, n_episodes=episodes, seeds=[args.seed], env_kwargs=kwargs, n_envs=k)
            wall = time.perf_counter() - t0
            steps = round(r.episode_length_mean * episodes)
            ms = wall / steps * 1e3
            key = (episodes, _key(r.to_dict()))
            same = "-" if base_key is None or base_key[0] != episodes else ("yes" if base_key == key else "NO")
            if k == 1:
                base_ms, base_key, same = ms, key, "reference"
            faster = f"{base_ms / ms:.1f}" if base_ms else "-"
            print(f"| {spec} | {k} | {episodes} | {steps} | {wall:.1f} | {ms:.1f} | {faster} | {same} |", flush=True)
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}", flush=True)


if __name__ == "__main__":
    main()
