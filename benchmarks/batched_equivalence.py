"""Closed-loop equivalence of the batched backend with the highway-env backend (issue 12 item 3, level 3).

Both backends play ``--episodes`` episodes under the same policy; the script prints success and
crash rates with the 95 % confidence interval of their difference, mean episode lengths, and a two-sample
Kolmogorov-Smirnov test on episode length (asymptotic p-value). Policies:

* ``random``: uniform meta-actions;
* ``gap``: a scripted rule on the lidar, identical on both backends: brake hard when the front ray sees something
  within ``20 m``, brake softly within ``35 m``, else accelerate;
* ``planner`` / ``sensor``: the id's scripted reference planner (``sb3_trustcomm.planners.PLANNERS``: the
  intersection planner, or the lane-merge planner for Highway-v1 / LaneMerge-v1) with full information / with its own
  lidar only (issue 9). On the batched backend it reads each world through
  :func:`~sb3_trustcomm.batched.convert.to_highway_env` (poses, speeds, set-points, agent flags, the intersection's
  corners and destinations), so the planner code is the same; ``sensor`` then scans with highway-env's lidar on the
  converted world;
* ``model``: a trained policy (``--model run/model.zip``, deterministic ``predict``), with the env config of its run
  (``--config '{"attackers": [0]}'``, JSON) on both backends.

Usage::

    python benchmarks/batched_equivalence.py --episodes 2000 --policy gap     # the issue's size (long on 2 cores)
    python benchmarks/batched_equivalence.py --episodes 300 --policy random --env TrustComm/Intersection8-v0
    python benchmarks/batched_equivalence.py --episodes 500 --policy planner --env TrustComm/Intersection-v1
    python benchmarks/batched_equivalence.py --episodes 500 --policy planner --env TrustComm/Highway-v1
    python benchmarks/batched_equivalence.py --episodes 1000 --policy model --model RUN/model.zip \
        --env TrustComm/Intersection-v1 --config '{"n_agents": 4, "attackers": [0]}'
    python benchmarks/batched_equivalence.py --episodes 2000 --policy model --env TrustComm/LaneMerge-v2 \
        --model checkpoints/TrustComm-LaneMerge-v2/magic_complete/s0/pretrain/model.zip \
        --config '{"n_agents": 4, "attackers": [0]}' --hw-time-limit 2400 --out lanemerge_v2_magic.json

``--hw-time-limit`` stops the highway-env side early (the count it reached is printed; the batched side plays
``--episodes``); ``--out`` keeps every episode's outcome.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import gymnasium as gym
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import sb3_trustcomm  # noqa: F401  (registers the ids)
from sb3_trustcomm.batched import make_batched_vec_env
from sb3_trustcomm.batched.convert import to_highway_env
from sb3_trustcomm.batched.factory import reference_env
from sb3_trustcomm.planners import PLANNERS

POLICIES = ("random", "gap", "planner", "sensor", "model")
PLANNER_SENSING = {"planner": "full", "sensor": "sensor"}


def policy_action(name: str, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Meta-actions for ``obs["obs"]`` of shape ``(..., N, D)`` (lidar cell 0 = straight ahead)."""
    shape = obs.shape[:-1]
    if name == "random":
        return rng.integers(0, 7, size=shape)
    front = obs[..., 0] * 80.0  # lidar range 80 m
    return np.where(front < 20.0, 3, np.where(front < 35.0, 2, 0))


def run_highway_env(
    env_id: str,
    episodes: int,
    policy: str,
    seed: int,
    config: dict | None = None,
    model=None,
    time_limit: float | None = None,
) -> dict[str, np.ndarray]:
    """Episodes ``seed, seed + 1, ...`` on highway-env; with ``time_limit`` [s], stop after the episode that passes it
    (fewer than ``episodes``: the arrays say how many)."""
    env = gym.make(env_id, config=dict(config or {}))
    rng = np.random.default_rng(seed)
    planner = PLANNERS[env_id][PLANNER_SENSING[policy]]() if policy in PLANNER_SENSING else None
    out: dict[str, list] = {"success": [], "crash": [], "length": []}
    start = time.perf_counter()
    for ep in range(episodes):
        if time_limit is not None and time.perf_counter() - start > time_limit:
            break
        obs, _ = env.reset(seed=seed + ep)
        if planner is not None:
            planner.reset(env)
        done, n, info = False, 0, {}
        while not done:
            if model is not None:
                action = model.predict(obs, deterministic=True)[0]
            else:
                action = planner.act(env) if planner is not None else policy_action(policy, obs["obs"], rng)
            obs, _, term, trunc, info = env.step(action)
            done, n = term or trunc, n + 1
        out["success"].append(info["is_success"])
        out["crash"].append(bool(np.any(info["crashed"])))
        out["length"].append(n)
    return {k: np.asarray(v) for k, v in out.items()}


def run_batched(
    env_id: str, episodes: int, policy: str, seed: int, n_envs: int = 64, config: dict | None = None, model=None
) -> dict[str, np.ndarray]:
    venv = make_batched_vec_env(env_id, n_envs=n_envs, seed=seed, config=config, render=False)
    rng = np.random.default_rng(seed)
    act = _batched_planner(env_id, venv, PLANNER_SENSING[policy]) if policy in PLANNER_SENSING else None
    obs = venv.reset()
    if model is not None:

        def act() -> np.ndarray:
            return model.predict(obs, deterministic=True)[0]

    out: dict[str, list] = {"success": [], "crash": [], "length": []}
    started = np.zeros(n_envs, dtype=np.int64)  # count only episodes started before the quota (no bias to short ones)
    quota = episodes
    started[:] = np.arange(n_envs) < quota
    issued = n_envs
    while len(out["success"]) < episodes:
        obs, _, dones, infos = venv.step(act() if act is not None else policy_action(policy, obs["obs"], rng))
        for w in np.nonzero(dones)[0]:
            if started[w]:
                info = infos[w]
                out["success"].append(info["is_success"])
                out["crash"].append(bool(np.any(info["crashed"])))
                out["length"].append(info["episode"]["l"])
            started[w] = issued < quota
            issued += 1
    return {k: np.asarray(v)[:episodes] for k, v in out.items()}


def _batched_planner(env_id: str, venv, sensing: str):
    """Joint actions ``(B, N)`` of the reference planner, world by world on a highway-env proxy of each world."""
    proxy = reference_env(env_id)
    proxy.reset(seed=0)
    scenario = proxy.scenario
    planner = PLANNERS[env_id][sensing]()
    planner.reset(scenario)

    def act() -> np.ndarray:
        out = np.empty((venv.num_envs, venv.n_agents), dtype=np.int64)
        for w in range(venv.num_envs):
            to_highway_env(venv.sim, w, scenario)
            out[w] = planner.act(scenario)
        return out

    return act


def ks_2samp(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Two-sample KS statistic and its asymptotic p-value (Kolmogorov series)."""
    grid = np.union1d(a, b)
    fa = np.searchsorted(np.sort(a), grid, side="right") / a.size
    fb = np.searchsorted(np.sort(b), grid, side="right") / b.size
    d = float(np.abs(fa - fb).max())
    en = np.sqrt(a.size * b.size / (a.size + b.size))
    lam = (en + 0.12 + 0.11 / en) * d
    k = np.arange(1, 101)
    p = float(np.clip(2 * np.sum((-1) ** (k - 1) * np.exp(-2 * (k * lam) ** 2)), 0.0, 1.0)) if lam > 0 else 1.0
    return d, p


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="TrustComm/Intersection-v0")
    parser.add_argument("--episodes", type=int, default=300)
    parser.add_argument("--policy", choices=POLICIES, default="gap")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--model", help="trained model .zip (policy 'model')")
    parser.add_argument("--config", type=json.loads, default=None, help="env config on both backends (JSON)")
    parser.add_argument(
        "--hw-time-limit", type=float, default=None, help="stop the highway-env episodes after this many seconds"
    )
    parser.add_argument("--out", default=None, help="write the per-episode outcomes of both backends to this JSON file")
    args = parser.parse_args(argv)
    model = None
    if args.policy == "model":
        if not args.model:
            parser.error("--policy model needs --model PATH")
        import torch

        from sb3_trustcomm.experiment.training import load_model

        torch.set_num_threads(1)
        model = load_model(args.model, device="cpu")
    t0 = time.perf_counter()
    print(f"load average at start: {os.getloadavg()}", flush=True)
    hw = run_highway_env(args.env, args.episodes, args.policy, args.seed, args.config, model, args.hw_time_limit)
    t1 = time.perf_counter()
    bt = run_batched(args.env, args.episodes, args.policy, args.seed + 10**6, config=args.config, model=model)
    t2 = time.perf_counter()
    n, m = hw["success"].size, bt["success"].size
    print(f"{args.env}, policy {args.policy}, {n} episodes on highway-env ({t1 - t0:.0f} s), {m} batched ({t2 - t1:.0f} s)")
    print(f"load average at end: {os.getloadavg()}")
    print(f"{'metric':<10} {'highway-env':>12} {'batched':>10} {'diff':>8} {'95% CI of diff':>20}")
    for key in ("success", "crash"):
        p, q = hw[key].mean(), bt[key].mean()
        se = np.sqrt(p * (1 - p) / n + q * (1 - q) / m)
        print(f"{key:<10} {p:>12.3f} {q:>10.3f} {q - p:>+8.3f}   [{q - p - 1.96 * se:+.3f}, {q - p + 1.96 * se:+.3f}]")
    d, pval = ks_2samp(hw["length"].astype(float), bt["length"].astype(float))
    print(f"{'length':<10} {hw['length'].mean():>12.2f} {bt['length'].mean():>10.2f}   KS D = {d:.3f}, p = {pval:.3f}")
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"args": vars(args), "highway_env": _lists(hw), "batched": _lists(bt)}, f)


def _lists(result: dict[str, np.ndarray]) -> dict[str, list]:
    return {k: v.astype(float if k == "length" else bool).tolist() for k, v in result.items()}


if __name__ == "__main__":
    main()
