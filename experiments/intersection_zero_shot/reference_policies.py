"""Success of trivial reference policies on 4-agent Intersection, on the evaluation harness's episodes.

    .venv/bin/python experiments/intersection_zero_shot/reference_policies.py [--n-episodes 50] [--seeds 0 1 2]

"random": uniform joint actions (seeded); "idle": every agent keeps its target speed (meta-action 4, IDLE).
Episodes are the ones `trustcomm evaluate` plays (episode e of seed s resets with SeedSequence([s, e])).
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import sb3_trustcomm  # noqa: F401  (registers the ids)
from sb3_trustcomm.envs.actions import ACTIONS
from sb3_trustcomm.evaluation import derive_seed

parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
parser.add_argument("--env", default="TrustComm/Intersection-v1")
parser.add_argument("--n-episodes", type=int, default=50)
parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
args = parser.parse_args()

env = gym.make(args.env)
idle = next(k for k, name in ACTIONS.items() if name == "IDLE")
for name in ("random", "idle"):
    per_seed = []
    for seed in args.seeds:
        rng = np.random.default_rng(seed)
        wins = []
        for ep in range(args.n_episodes):
            obs, info = env.reset(seed=derive_seed(seed, ep))
            done = False
            while not done:
                n = env.action_space.shape[0]
                action = rng.integers(0, env.action_space.nvec) if name == "random" else np.full(n, idle)
                obs, reward, terminated, truncated, info = env.step(action)
                done = terminated or truncated
            wins.append(bool(info["is_success"]))
        per_seed.append(np.mean(wins))
    print(
        f"{name:6s} success {100 * np.mean(per_seed):5.1f} ± {100 * np.std(per_seed, ddof=1):4.1f} %  "
        f"({len(args.seeds)} seeds x {args.n_episodes} episodes)"
    )
