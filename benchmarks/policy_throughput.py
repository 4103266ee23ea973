"""Training throughput (timesteps/s of ``learn``) of the four communication policies on the same env, in one run.

Usage::

    .venv/bin/python benchmarks/policy_throughput.py                       # toy env: isolates the policy cost
    .venv/bin/python benchmarks/policy_throughput.py --env TrustComm/Intersection-v0 --timesteps 1024

Every policy is trained with TrustCommPPO and its default auxiliary coefficients (terms a policy lacks are no-ops),
so TrustComm's number includes its ToM / TrustNet / reconstruction losses. Target: TrustComm >= 0.7x MAGIC.

Learner settings side by side (issue 12 item 5), ``--learner-table``::

    .venv/bin/python benchmarks/policy_throughput.py --learner-table [--env TrustComm/Intersection-v0] [--backend batched]
    .venv/bin/python benchmarks/policy_throughput.py --learner-table --env TrustComm/Intersection-v1 --backend split

``--backend split`` is issue 12's own comparison on a driving env: today's rows on highway-env's VecEnv (what
training ran on before the batched backend), the large-batch rows on the batched backend, so ``x today`` is the
speed-up of the whole new training path (simulator and learner settings together).

TrustComm and MAGIC with the zoo configs' coefficients, each at today's settings (4 envs x 256 steps, minibatch
256, 10 epochs) and at large-batch settings (64 envs x 64 steps, minibatch 2048, 4 epochs, PGD messages reused from
the rollout), PGD off and on (attack from step 0, epsilon 0.5, 10 steps, beta 0.3). Per row: training steps/s, the
speed-up over today's settings with the same method and attack, and where the time goes: env stepping, the
rollout's policy forward, ``train()`` (µs per sample per epoch) and PGD (µs per attacked forward row).
"""

from __future__ import annotations

import argparse
import sys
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


TODAY = {"n_envs": 4, "n_steps": 256, "batch_size": 256, "n_epochs": 10, "reuse_attack_messages": False}
LARGE = {"n_envs": 64, "n_steps": 64, "batch_size": 2048, "n_epochs": 4, "reuse_attack_messages": True}
ZOO_COEFS = {"TrustCommPolicy": (0.1, 0.1, 0.1), "MagicPolicy": (0.0, 0.0, 0.0)}  # tom, trust, recon (zoo_configs/)
PGD = {"epsilon": 0.5, "alpha": 0.1, "steps": 10, "beta": 0.3}


def _timed(obj: object, name: str, bucket: dict[str, float]) -> None:
    """Wrap ``obj.name`` so its wall time accumulates in ``bucket[name]`` (and calls / rows in ``bucket``)."""
    inner = getattr(obj, name)

    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            bucket[name] = bucket.get(name, 0.0) + time.perf_counter() - t0
            if args and hasattr(args[0], "shape"):
                bucket[name + "_rows"] = bucket.get(name + "_rows", 0) + int(args[0].shape[0])

    setattr(obj, name, wrapper)


def measure_learner(policy: str, env_id: str, settings: dict, pgd: bool, timesteps: int, backend: str, seed: int) -> dict:
    """One row of the learner table: steps/s and the time split of ``learn(timesteps)``."""
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_trustcomm.attacks import make_attack
    from sb3_trustcomm.callbacks import AttackCallback
    from sb3_trustcomm.ppo_trustcomm import TrustCommPPO

    make_env(env_id)  # registers the ids
    n_envs = settings["n_envs"]
    if backend == "split":  # today's rows on highway-env, the large-batch rows on the batched backend
        backend = "batched" if settings is LARGE else "highway"
    env_kwargs = {"config": {"attackers": [0]}, "render_mode": None}
    if backend == "batched":
        try:
            from sb3_trustcomm import make_batched_vec_env
        except ImportError:
            raise SystemExit("--backend batched: this checkout has no sb3_trustcomm.make_batched_vec_env yet") from None

        env = make_batched_vec_env(env_id, n_envs=n_envs, seed=seed, config=env_kwargs["config"])
    else:
        env = make_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs)
    tom, trust, recon = ZOO_COEFS[policy]
    algo = {k: v for k, v in settings.items() if k != "n_envs"}
    model = TrustCommPPO(policy, env, tom_coef=tom, trust_coef=trust, recon_coef=recon, seed=seed, device="cpu", **algo)
    times: dict[str, float] = {}
    _timed(model, "train", times)
    _timed(model.env, "step_wait", times)
    _timed(model.policy, "forward", times)
    callback = []
    if pgd:
        attack = make_attack("pgd", **PGD)
        _timed(attack, "perturb", times)
        callback = [AttackCallback(attack, start_timestep=0)]
    steps = max(timesteps, 2 * n_envs * settings["n_steps"])  # at least two rollouts and updates
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model.learn(steps, callback=callback)
    wall = time.perf_counter() - start
    env.close()
    n = model.num_timesteps
    train_samples = n * settings["n_epochs"]
    return {
        "steps_per_s": n / wall,
        "wall_s": wall,
        "timesteps": n,
        "env_share": times.get("step_wait", 0.0) / wall,
        "forward_share": times.get("forward", 0.0) / wall,
        "train_share": times.get("train", 0.0) / wall,
        "train_us_per_sample": 1e6 * times.get("train", 0.0) / train_samples,
        "pgd_share": times.get("perturb", 0.0) / wall,
        "pgd_us_per_row": 1e6 * times.get("perturb", 0.0) / max(1, times.get("perturb_rows", 0)),
    }


def learner_table(args: argparse.Namespace) -> list[dict]:
    """Today's vs the large-batch settings, PGD off/on, TrustComm and MAGIC, one process (see module docstring)."""
    rows = []
    for policy in args.policies:
        for pgd in (False, True):
            for name, settings in (("today", TODAY), ("large-batch", LARGE)):
                r = measure_learner(policy, args.env, settings, pgd, args.timesteps, args.backend, args.seed)
                rows.append({"policy": policy, "settings": name, "pgd": pgd, **r})
                print(f"  {policy} {name} pgd={pgd}: {r['steps_per_s']:.0f} steps/s", flush=True)
    base = {(r["policy"], r["pgd"]): r["steps_per_s"] for r in rows if r["settings"] == "today"}
    today_clean = {r["policy"]: r["steps_per_s"] for r in rows if r["settings"] == "today" and not r["pgd"]}
    print(f"\nLearner settings on {args.env} ({args.backend} backend), threads={args.threads}")
    cols = ["method", "settings", "PGD", "steps/s", "x today", "x today clean", "env %", "rollout forward %"]
    cols += ["train() %", "train µs/sample/epoch", "PGD %", "PGD µs/row"]
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * 12)
    for r in rows:
        print(
            f"| {r['policy'].removesuffix('Policy')} | {r['settings']} | {'on' if r['pgd'] else 'off'} | "
            f"{r['steps_per_s']:.0f} | {r['steps_per_s'] / base[(r['policy'], r['pgd'])]:.2f} | "
            f"{r['steps_per_s'] / today_clean[r['policy']]:.2f} | {100 * r['env_share']:.0f} | "
            f"{100 * r['forward_share']:.0f} | {100 * r['train_share']:.0f} | {r['train_us_per_sample']:.0f} | "
            f"{100 * r['pgd_share']:.0f} | {r['pgd_us_per_row']:.0f} |"
        )
    return rows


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
    parser.add_argument("--learner-table", action="store_true", help="today's vs large-batch settings, PGD off/on")
    parser.add_argument(
        "--backend",
        choices=("highway", "batched", "split"),
        default="highway",
        help="--learner-table env (split: today's rows on highway-env, large-batch rows batched)",
    )
    parser.add_argument("--policies", nargs="+", default=["TrustCommPolicy", "MagicPolicy"], choices=sorted(ZOO_COEFS))
    args = parser.parse_args(argv)
    th.set_num_threads(args.threads)
    if args.learner_table:
        if argv is None and "--timesteps" not in sys.argv:
            args.timesteps = 8192
        learner_table(args)
        return {}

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
