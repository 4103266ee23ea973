"""Variants of the large-batch learner settings, one row each, in one process (issue 12 item 5).

Usage::

    .venv/bin/python benchmarks/learner_variants.py [--policy TrustCommPolicy] [--timesteps 8192]

Rows: minibatch 2048 x 4 epochs (``policy_throughput.LARGE``), 4096 x 3 epochs, and 2048 x 4 with 2 torch threads;
clean training on the CommRelay toy env (the learner's cost), as measured by ``policy_throughput.measure_learner``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch as th

sys.path.insert(0, str(Path(__file__).resolve().parent))
import policy_throughput as pt


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", default="TrustCommPolicy", choices=sorted(pt.ZOO_COEFS))
    parser.add_argument("--env", default="TrustComm/CommRelay-v0")
    parser.add_argument("--timesteps", type=int, default=8192)
    args = parser.parse_args(argv)
    variants = [
        ("2048 x 4 epochs, 1 thread", pt.LARGE, 1),
        ("4096 x 3 epochs, 1 thread", {**pt.LARGE, "batch_size": 4096, "n_epochs": 3}, 1),
        ("2048 x 4 epochs, 2 threads", pt.LARGE, 2),
    ]
    print(f"| {args.policy} on {args.env} | steps/s | train µs/sample/epoch | train() % |\n|---|---|---|---|")
    for name, settings, threads in variants:
        th.set_num_threads(threads)
        r = pt.measure_learner(args.policy, args.env, settings, False, args.timesteps, "highway", 0)
        cells = f"{r['steps_per_s']:.0f} | {r['train_us_per_sample']:.0f} | {100 * r['train_share']:.0f}"
        print(f"| {name} | {cells} |", flush=True)


if __name__ == "__main__":
    main()
