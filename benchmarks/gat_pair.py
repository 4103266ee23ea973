"""The GAT's pair-level senders: materialised ``W_s s_ij`` against the factored form, side by side in one run.

Usage::

    .venv/bin/python benchmarks/gat_pair.py                  # the layer, then TrustComm training on Intersection8-v1
    .venv/bin/python benchmarks/gat_pair.py --timesteps 0    # the layer only (seconds)

TrustComm's first GAT round has pair-level senders ``s_ij`` (what receiver ``i`` reconstructed for sender ``j``,
16-dim). The attention scores ``a_s . W_s s_ij`` and the output ``sum_j alpha_ij W_s s_ij`` were computed by
projecting every pair first: a ``(B, N, N, h, o)`` tensor, 16.7 M numbers at the training shape, then an
``einsum`` (before session 9) or a multiply-and-sum over it. ``GraphAttention`` now uses ``W_s``'s linearity (no
bias): scores as ``s_ij . (W_s^T a_s)``, the output as one projection of ``sum_j alpha_ij s_ij``. The rows:

* ``materialised, einsum``: the code before session 9;
* ``materialised, multiply + sum``: the same tensor, aggregated by a broadcast multiply and a sum;
* ``factored``: today's ``GraphAttention``.

Each row runs the whole layer (projections, scores, masked softmax, self-loop) forward + backward at the training
shape (minibatch 2048 teams x 8 agents, 4 heads x 32, 16-dim messages), the rows alternating, and reports the median
CPU time (``time.process_time``: steadier than wall time on a shared machine) and the largest difference of the
output and of the input gradient against the first row. Then ``trustcomm train`` of TrustComm on
``TrustComm/Intersection8-v1`` (batched backend, large-batch learner: 64 worlds x 64 steps, minibatch 2048, 4 epochs)
for ``--timesteps`` steps, once before and once now (the same seed).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from contextlib import contextmanager

import torch

from sb3_trustcomm.comm.gat import GraphAttention


def _materialised_scores(self: GraphAttention, senders: torch.Tensor) -> torch.Tensor:
    return (self._project(self.w_send, senders) * self.a_send).sum(-1)


def _materialised_einsum(self: GraphAttention, attention: torch.Tensor, senders: torch.Tensor) -> torch.Tensor:
    return torch.einsum("bijh,bijho->biho", attention, self._project(self.w_send, senders))


def _materialised_mul_sum(self: GraphAttention, attention: torch.Tensor, senders: torch.Tensor) -> torch.Tensor:
    return (attention.unsqueeze(-1) * self._project(self.w_send, senders)).sum(dim=2)


@contextmanager
def path(name: str):
    """``GraphAttention`` with the pair-level senders computed as row ``name`` says (every row but the last is a
    patch of the two pair-level methods; the last is today's code)."""
    scores, aggregate = GraphAttention._pair_scores, GraphAttention._pair_aggregate
    if name != FACTORED:
        GraphAttention._pair_scores = _materialised_scores  # type: ignore[method-assign]
        GraphAttention._pair_aggregate = _materialised_einsum if "einsum" in name else _materialised_mul_sum
    try:
        yield
    finally:
        GraphAttention._pair_scores, GraphAttention._pair_aggregate = scores, aggregate  # type: ignore[method-assign]


BEFORE, MUL_SUM, FACTORED = "materialised, einsum (before)", "materialised, multiply + sum", "factored (now)"


def train_row(timesteps: int, name: str) -> tuple[float, float]:
    """``trustcomm train`` of TrustComm on Intersection8-v1 (batched, large batch) with path ``name``: wall, CPU s."""
    from sb3_trustcomm.config import load_config, validate_entry
    from sb3_trustcomm.experiment.training import train

    cfg = load_config("experiments/intersection_zero_shot/trustcomm_complete_ppo.yml", "TrustComm/Intersection8-v1", "ppo")
    large = {"backend": "batched", "n_envs": 64, "n_steps": 64, "batch_size": 2048, "n_epochs": 4}
    cfg = validate_entry({**cfg.raw, **large}, cfg.env_id, cfg.source, cfg.learner)
    with tempfile.TemporaryDirectory() as tmp, path(name):
        t0, c0 = time.perf_counter(), time.process_time()
        train(cfg, tmp, seed=0, total_timesteps=timesteps, checkpoint_freq=10**9, force=True)
        return time.perf_counter() - t0, time.process_time() - c0


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=20, help="repetitions of each row (alternating)")
    parser.add_argument("--batch", type=int, default=2048, help="teams per minibatch")
    parser.add_argument("--timesteps", type=int, default=8192, help="training steps per path (0: the layer only)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    torch.manual_seed(0)
    b, n, hidden, msg = args.batch, 8, 64, 16
    dims = dict(in_dim=hidden, out_dim=32, n_heads=4, concat=True, self_loop=True, sender_dim=msg)
    layer = GraphAttention(**dims)
    x = torch.randn(b, n, hidden)
    senders = torch.randn(b, n, n, msg)
    own = torch.randn(b, n, msg)  # the receiver's own message: the self-loop sender
    adj = (torch.rand(b, n, n) < 0.7).float()

    def step() -> tuple[float, torch.Tensor, torch.Tensor]:
        s = senders.clone().requires_grad_(True)
        t0 = time.process_time()
        out = layer(x, adj, senders=s, self_sender=own)
        out.square().sum().backward()
        return time.process_time() - t0, out.detach(), s.grad

    names = (BEFORE, MUL_SUM, FACTORED)
    times: dict[str, list[float]] = {name: [] for name in names}
    results = {}
    for _ in range(args.reps):
        for name in names:
            with path(name):
                t, out, grad = step()
            times[name].append(t)
            results[name] = (out, grad)
    ref = statistics.median(times[BEFORE])
    print(f"GraphAttention forward + backward, pair-level senders ({b}, {n}, {n}, {msg}), 4 heads x 32, {args.reps} reps")
    print("| path | median CPU s | vs before | max output diff | max sender-gradient diff |")
    print("|---|---|---|---|---|")
    for name in names:
        out, grad = results[name]
        d_out = (out - results[BEFORE][0]).abs().max().item()
        d_grad = (grad - results[BEFORE][1]).abs().max().item()
        med = statistics.median(times[name])
        print(f"| {name} | {med:.4f} | {med / ref:.2f}x | {d_out:.2g} | {d_grad:.2g} |")
    if args.timesteps > 0:
        print(f"\nTrustComm training, Intersection8-v1, batched, 64 x 64, minibatch 2048, 4 epochs, {args.timesteps} steps")
        print("| path | wall s | CPU s | steps per CPU s |\n|---|---|---|---|")
        cpu = {}
        for name in (BEFORE, FACTORED):
            wall, cpu[name] = train_row(args.timesteps, name)
            print(f"| {name} | {wall:.1f} | {cpu[name]:.1f} | {args.timesteps / cpu[name]:.0f} |")
        print(f"training: the factored GAT takes {100 * (1 - cpu[FACTORED] / cpu[BEFORE]):.0f} % less CPU time")


if __name__ == "__main__":
    main()
