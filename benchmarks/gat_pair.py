"""The GAT's pair-level aggregation: multiply-and-sum against the ``einsum`` it replaced, side by side in one run.

Usage::

    .venv/bin/python benchmarks/gat_pair.py
    .venv/bin/python benchmarks/gat_pair.py --reps 40 --batch 1024

TrustComm's first GAT round aggregates pair-level senders (what receiver ``i`` reconstructed for sender ``j``):
``out[b, i, h] = sum_j alpha[b, i, j, h] * v[b, i, j, h]`` (:func:`sb3_trustcomm.comm.gat.aggregate_pairs`). The
reference row patches in ``einsum("bijh,bijho->biho")``, the code before the change. Both rows run the whole
``GraphAttention`` layer (projections, scores, masked softmax, self-loop) forward + backward at the training shape
(minibatch 2048 teams x 8 agents, 4 heads x 32, 16-dim messages), alternating, and report the median CPU time
(``time.process_time``: steadier than wall time on a shared machine) and the largest output difference.
"""

from __future__ import annotations

import argparse
import statistics
import time
from contextlib import contextmanager

import torch

from sb3_trustcomm.comm import gat as gat_mod


def _einsum_pairs(attention: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    return torch.einsum("bijh,bijho->biho", attention, v)


@contextmanager
def reference_path():
    """``GraphAttention`` with the pair-level aggregation as it was: ``einsum``."""
    current = gat_mod.aggregate_pairs
    gat_mod.aggregate_pairs = _einsum_pairs
    try:
        yield
    finally:
        gat_mod.aggregate_pairs = current


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=20, help="repetitions of each path (alternating)")
    parser.add_argument("--batch", type=int, default=2048, help="teams per minibatch")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    torch.manual_seed(0)
    b, n, hidden, msg = args.batch, 8, 64, 16
    layer = gat_mod.GraphAttention(hidden, 32, 4, concat=True, self_loop=True, sender_dim=msg)
    x = torch.randn(b, n, hidden, requires_grad=True)
    senders = torch.randn(b, n, n, msg, requires_grad=True)
    own = torch.randn(b, n, msg, requires_grad=True)  # the receiver's own message: the self-loop sender
    adj = (torch.rand(b, n, n) < 0.7).float()

    def step() -> tuple[float, torch.Tensor]:
        t0 = time.process_time()
        out = layer(x, adj, senders=senders, self_sender=own)
        out.sum().backward()
        return time.process_time() - t0, out.detach()

    times: dict[str, list[float]] = {"einsum (before)": [], "multiply + sum": []}
    outs = {}
    for _ in range(args.reps):
        with reference_path():
            t, outs["einsum (before)"] = step()
        times["einsum (before)"].append(t)
        t, outs["multiply + sum"] = step()
        times["multiply + sum"].append(t)
    ref = statistics.median(times["einsum (before)"])
    print(f"GraphAttention forward + backward, pair-level senders, ({b}, {n}, {n}, {msg}), {args.reps} reps each")
    print("| path | median CPU s | vs einsum |")
    print("|---|---|---|")
    for name, ts in times.items():
        print(f"| {name} | {statistics.median(ts):.4f} | {statistics.median(ts) / ref:.2f}x |")
    diff = (outs["einsum (before)"] - outs["multiply + sum"]).abs().max().item()
    print(f"largest output difference: {diff:.3g}")


if __name__ == "__main__":
    main()
