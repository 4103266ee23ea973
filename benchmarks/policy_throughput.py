"""Training throughput (timesteps/s of ``learn``) of the four communication policies on the same env, in one run.

Usage::

    .venv/bin/python benchmarks/policy_throughput.py                       # toy env: isolates the policy cost
    .venv/bin/python benchmarks/policy_throughput.py --env TrustComm/Intersection-v0 --timesteps 1024

Every policy is trained with TrustCommPPO and its default auxiliary coefficients (terms a policy lacks are no-ops),
so TrustComm's number includes its ToM / TrustNet / reconstruction losses. Target: TrustComm >= 0.7x MAGIC.
"""

from __future__ import annotations

import argparse
import time
import warnings

import gymnasium as gym
import torch as th

POLICIES = ("TrustCommPolicy", "MagicPolicy", "IC3NetPolicy", "NoCommPolicy")


def make_env(env_id: str) -> gym.Env:
    if env_id == "TrustComm/CommRelay-v0":
        from sb3_trustcomm.envs.toy import register_toy

        register_toy()
    else:
        import sb3_trustcomm  # noqa: F401  (registers the driving scenarios)
    return gym.make(env_id)


def measure(policy: str, env_id: str, timesteps: int, n_steps: int, batch_size: int, seed: int, algo: str) -> float:
    """Timesteps per second of ``learn(timesteps)`` (model construction excluded)."""
    from sb3_trustcomm.a2c_trustcomm import TrustCommA2C
    from sb3_trustcomm.ppo_trustcomm import TrustCommPPO

    env = make_env(env_id)
    if algo == "ppo":
        model = TrustCommPPO(policy, env, n_steps=n_steps, batch_size=batch_size, seed=seed, device="cpu")
    else:
        model = TrustCommA2C(policy, env, n_steps=min(n_steps, 16), seed=seed, device="cpu")
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "policy does not provide aux term" for the baselines
        model.learn(timesteps)
    elapsed = time.perf_counter() - start
    env.close()
    return model.num_timesteps / elapsed


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="TrustComm/CommRelay-v0", help="gymnasium id (default: the toy env)")
    parser.add_argument("--algo", choices=("ppo", "a2c"), default="ppo")
    parser.add_argument("--timesteps", type=int, default=2048)
    parser.add_argument("--n-steps", type=int, default=256)
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--repeats", type=int, default=1, help="best of this many runs per policy")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads (1 is fastest on 2 cores)")
    args = parser.parse_args(argv)
    th.set_num_threads(args.threads)

    fps: dict[str, float] = {}
    for policy in POLICIES:
        fps[policy] = max(
            measure(policy, args.env, args.timesteps, args.n_steps, args.batch_size, args.seed + r, args.algo)
            for r in range(args.repeats)
        )
    magic = fps["MagicPolicy"]
    print(f"\n{args.algo.upper()} training throughput on {args.env} ({args.timesteps} timesteps, best of {args.repeats})")
    print(f"{'policy':<16} {'timesteps/s':>12} {'x MAGIC':>8}")
    for policy, value in fps.items():
        print(f"{policy:<16} {value:>12.0f} {value / magic:>8.2f}")
    ratio = fps["TrustCommPolicy"] / magic
    print(f"\nTrustComm / MAGIC = {ratio:.2f} (target >= 0.70: {'met' if ratio >= 0.7 else 'NOT met'})")
    return fps


if __name__ == "__main__":
    main()
