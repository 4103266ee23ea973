"""The team's success when every message is blocked, next to the team that does not communicate (issue 25).

A blocked sender is what an attacker can always force (a NaN, or a message TrustNet rejects): its receivers fall back
to ``f_Rec(m_ToM_j, h_i)`` for round 1 and drop it from round 2. If that fallback costs more than not communicating,
getting blocked on purpose is an attack. Each TrustComm-family model is evaluated clean and with ``eta_trust = 1.0``
(TrustNet's sigmoid is below 1, so every sender is blocked; the table's ``blocked`` column checks it), each NoComm
model clean, all on the same episodes::

    python benchmarks/all_blocked.py --models checkpoints/TrustComm-Intersection-v1/trustcomm_complete/s0/pretrain/model.zip \\
        --nocomm checkpoints/TrustComm-Intersection-v1/nocomm/s0/pretrain/model.zip --n-episodes 17 --seeds 20 21

Batched backend (the same episodes as highway-env's v1 ids), 17 envs in lockstep, one thread. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import time

import torch

import sb3_trustcomm  # noqa: F401
from sb3_trustcomm.batched import batched_env_spec
from sb3_trustcomm.evaluation import evaluate
from sb3_trustcomm.experiment.training import load_model


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env", default="TrustComm/Intersection-v1")
    p.add_argument("--models", nargs="+", required=True, help="TrustComm / TrustCommRobust model zips")
    p.add_argument("--nocomm", nargs="*", default=[], help="NoComm model zips")
    p.add_argument("--n-episodes", type=int, default=17)
    p.add_argument("--seeds", nargs="+", type=int, default=[20, 21])
    p.add_argument("--n-agents", type=int, default=4)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    env_id = args.env

    env_spec = batched_env_spec(env_id)
    env_kwargs = {"config": {"n_agents": args.n_agents, "attackers": [0]}}
    kw = {"n_episodes": args.n_episodes, "seeds": args.seeds, "env_kwargs": env_kwargs, "n_envs": args.n_episodes}
    print(f"{env_id}, {args.n_episodes} episodes x seeds {args.seeds}\n")
    print("| model | condition | success % | blocked | wall s |\n|---|---|---|---|---|")
    for path in [*args.models, *args.nocomm]:
        model = load_model(path)
        conditions = ["clean"] if path in args.nocomm else ["clean", "every message blocked"]
        for condition in conditions:
            policy = model.policy
            eta = getattr(policy, "eta_trust", None)
            if condition != "clean":
                policy.eta_trust = 1.0
            t0 = time.perf_counter()
            result = evaluate(model, env_spec, None, **kw)
            wall = time.perf_counter() - t0
            if condition != "clean":
                policy.eta_trust = eta
            blocked = result.comm_stats.get("blocked_frac", float("nan"))
            name = type(policy).__name__.removesuffix("Policy")
            print(f"| {name} `{path}` | {condition} | {100 * result.success_rate_mean:.1f} | {blocked:.3f} | {wall:.0f} |")


if __name__ == "__main__":
    main()
