"""The per-episode worst case over harmless members: how far the ``worst_case`` score falls from chaos alone.

``worst_case`` scores an episode a success only if it succeeds under all 8 members. When small changes of the
messages change a trajectory (a near-tied greedy action flips), the minimum over 8 perturbed replays of an episode
lies below its clean outcome even if no member is harmful on average. This plays ``--members`` copies of Gaussian
noise of ``--sigma`` (seeds 0, 1, ...) on the same episodes as ``worst_case`` and prints each member, their
per-episode worst case and the clean row::

    python benchmarks/null_ensemble.py runs/robust/robust_s0/model.zip --sigma 0.05 --members 8 --seeds 20 21

Batched backend, 17 envs in lockstep, attacker agent 0, one thread. A method without messages (NoComm) has no such
floor: its every member is its clean run.
"""

from __future__ import annotations

import argparse

import torch

import sb3_trustcomm  # noqa: F401
from sb3_trustcomm.attacks import make_attack
from sb3_trustcomm.batched import batched_env_spec
from sb3_trustcomm.evaluation import evaluate
from sb3_trustcomm.evaluation.ensemble import combine_worst_case
from sb3_trustcomm.experiment.training import load_model


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("model")
    p.add_argument("--env", default="TrustComm/Intersection-v1")
    p.add_argument("--sigma", type=float, default=0.05)
    p.add_argument("--members", type=int, default=8)
    p.add_argument("--n-episodes", type=int, default=17)
    p.add_argument("--seeds", nargs="+", type=int, default=[20, 21])
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    env_id = args.env

    env_spec = batched_env_spec(env_id)
    kw = {"n_episodes": args.n_episodes, "seeds": args.seeds, "env_kwargs": {"config": {"n_agents": 4, "attackers": [0]}},
          "n_envs": args.n_episodes}  # fmt: skip
    model = load_model(args.model)
    clean = evaluate(model, env_spec, None, **kw)
    members = [
        evaluate(
            model,
            env_spec,
            make_attack("gaussian", sigma=args.sigma, seed=k),
            label=f"gaussian:sigma={args.sigma},seed={k}",
            **kw,
        )
        for k in range(args.members)
    ]
    worst = combine_worst_case(members, f"worst of {args.members}", None, {})
    print(f"{args.model}, {env_id}, {args.n_episodes} episodes x seeds {args.seeds}\n")
    print("| run | success % |\n|---|---|")
    for r in [clean, *members, worst]:
        print(f"| {r.label} | {100 * r.success_rate_mean:.1f} |")


if __name__ == "__main__":
    main()
