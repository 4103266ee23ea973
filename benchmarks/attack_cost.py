"""Cost per policy step of each message attack (issue 13): wall time of one greedy ``policy.predict`` with the attack
attached, against the clean forward, on a batch of ``--batch`` env rows.

    python benchmarks/attack_cost.py                                  # untrained TrustComm policy, LaneMerge-v0 spaces
    python benchmarks/attack_cost.py --model runs/x/model.zip --batch 1 8 --repeats 20

Prints a Markdown table (ms per step, and the ratio to the clean step). One thread (``torch.set_num_threads(1)``);
the observations are real env observations (one env reset per batch row), agent 0 is the attacker.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch

import sb3_trustcomm  # noqa: F401
from sb3_trustcomm.attacks import make_attack
from sb3_trustcomm.policies import TrustCommPolicy

ATTACKS = {
    "pgd": {"epsilon": 0.5, "alpha": 0.1, "steps": 10},
    "adaptive_pgd": {"epsilon": 0.5},
    "mimic": {"epsilon": 0.5},
    "selective": {"epsilon": 0.5},
    "gaussian": {"sigma": 0.5},
    "nan": {},
    "replay": {},
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env", default="TrustComm/LaneMerge-v0")
    p.add_argument("--model", help="a trained model zip (default: an untrained TrustCommPolicy, graph=complete)")
    p.add_argument("--batch", nargs="+", type=int, default=[1, 8])
    p.add_argument("--repeats", type=int, default=10)
    args = p.parse_args()
    torch.set_num_threads(1)
    env = gym.make(args.env, config={"attackers": [0]})
    if args.model:
        from sb3_trustcomm.experiment.training import load_model

        policy = load_model(args.model).policy
    else:
        policy = TrustCommPolicy(env.observation_space, env.action_space, lambda _: 3e-4, graph="complete")
    policy.set_training_mode(False)
    print("| attack | batch | ms / step | x clean |\n|---|---|---|---|")
    for b in args.batch:
        rows = [env.reset(seed=s)[0] for s in range(b)]
        obs = {k: np.stack([r[k] for r in rows]) for k in rows[0]}
        timings: dict[str, float] = {}
        for name in ["clean", *ATTACKS]:
            policy.set_attack(None if name == "clean" else make_attack(name, seed=0, **ATTACKS[name]))
            policy.predict(obs, deterministic=True)  # warm-up
            t0 = time.perf_counter()
            for _ in range(args.repeats):
                policy.predict(obs, deterministic=True)
            timings[name] = (time.perf_counter() - t0) / args.repeats * 1e3
            print(f"| {name} | {b} | {timings[name]:.1f} | {timings[name] / timings['clean']:.1f} |", flush=True)
        policy.set_attack(None)


if __name__ == "__main__":
    main()
