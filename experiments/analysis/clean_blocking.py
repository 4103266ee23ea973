"""What TrustNet's blocking costs a TrustComm team on clean episodes: its threshold against no blocking at all.

For each TrustComm model given (``experiments/operating_point/eval/<scenario>.trustcomm.s<seed>[.<variant>].model.zip``
and its ``config.yml``), greedy clean success on the same fresh episodes (eval seeds 20-29 x 50, disjoint from the
stopping episodes 1000-1003; batched backend) with the model's own ``eta_trust`` and with ``eta_trust = 0`` (no sender
is ever blocked for low trust; invalid messages still are). Prints the paired table: both success rates with their
Wilson 95 % intervals, the episodes that one setting wins and the other loses, and the share of sender-steps blocked
on the clean episodes. Writes one JSON per model (per-episode outcomes of both runs) under ``--out``.

    python experiments/analysis/clean_blocking.py experiments/operating_point/eval/*.trustcomm.s0*.model.zip
"""

from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path

import torch
import yaml

from sb3_trustcomm.batched import batched_env_spec
from sb3_trustcomm.evaluation import episode_successes, evaluate
from sb3_trustcomm.evaluation.metrics import wilson_interval
from sb3_trustcomm.experiment.training import load_model
from sb3_trustcomm.io import atomic_write_json

SEEDS = list(range(20, 30))


def _pct(wins: list[bool]) -> str:
    low, high = wilson_interval(sum(wins), len(wins))
    return f"{100 * sum(wins) / len(wins):.1f} % ({100 * low:.1f}-{100 * high:.1f})"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("models", nargs="+", type=Path, help="TrustComm model zips with a <tag>.config.yml beside each")
    parser.add_argument("--episodes", type=int, default=50, help="episodes per seed block (default 50: 500 in all)")
    parser.add_argument("--out", type=Path, default=Path("experiments/analysis/clean_blocking"))
    args = parser.parse_args(argv)
    configs = {}
    for path in args.models:  # every file checked before any episode
        cfg_path = path.with_name(path.name.removesuffix(".model.zip") + ".config.yml")
        if not path.is_file() or not cfg_path.is_file():
            parser.error(f"{path}: expected a <tag>.model.zip with its <tag>.config.yml beside it")
        env_id, entry = next(iter(yaml.safe_load(cfg_path.read_text()).items()))
        if entry.get("policy") not in ("TrustCommPolicy", "TrustCommRobustPolicy"):
            parser.error(f"{path}: a {entry.get('policy')} has no TrustNet threshold")
        configs[path] = (env_id, entry)
    torch.set_num_threads(1)
    print("| model | eta | clean, own eta | clean, eta 0 | won by eta 0 | lost by eta 0 | blocked sender-steps (own eta) |")
    print("|---|---|---|---|---|---|---|")
    for path, (env_id, entry) in configs.items():
        model = load_model(path)
        env_kwargs = copy.deepcopy(entry.get("env_kwargs") or {})
        (env_kwargs.get("config") or {}).pop("attackers", None)
        eta = float(model.policy.mlp_extractor.eta_trust)
        runs = {}
        for name, value in (("own", None), ("zero", 0.0)):
            result = evaluate(model, batched_env_spec(env_id), n_episodes=args.episodes,
                              seeds=SEEDS, env_kwargs=env_kwargs, eta_trust=value, n_envs=args.episodes,
                              label=f"clean, eta {eta if value is None else value}")  # fmt: skip
            runs[name] = result.to_dict()
        own, zero = episode_successes(runs["own"]), episode_successes(runs["zero"])
        won = sum(z and not o for o, z in zip(own, zero, strict=True))
        lost = sum(o and not z for o, z in zip(own, zero, strict=True))
        blocked = (runs["own"].get("comm_stats") or {}).get("blocked_frac")
        tag = path.name.removesuffix(".model.zip")
        print(f"| {tag} | {eta:.2f} | {_pct(own)} | {_pct(zero)} | {won} | {lost} | "
              f"{'-' if blocked is None else f'{100 * blocked:.2f} %'} |", flush=True)  # fmt: skip
        atomic_write_json(args.out / f"{tag}.json", {"model": str(path), "eta_trust": eta, "results": runs})
    return 0


if __name__ == "__main__":
    sys.exit(main())
