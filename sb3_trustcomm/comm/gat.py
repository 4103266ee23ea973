"""Graph attention message processor (GAT, as in MAGIC; Fig. 2 "GAT").

Receiver ``i`` attends over the senders ``j`` with ``G_ij = 1``:
``e_ij = LeakyReLU(a_r . W_r x_i + a_s . W_s s_ij)``, ``alpha_ij = softmax_j(e_ij)`` over the neighbourhood
(non-edges set to ``-inf`` before the softmax), ``out_i = sum_j alpha_ij W_s s_ij``. Sender features ``s`` may be
node-level ``(B, N, S)`` (everyone receives the same thing from ``j``) or pair-level ``(B, N, N, S)`` (what ``i``
uses for ``j``, e.g. after TrustComm's per-receiver reconstruction).

Details that matter:

* a row with no neighbour (isolated or dead agent, no self-loop) gives exactly zero output, not NaN;
* non-neighbours get exactly zero attention;
* the attention is multiplied by the (straight-through) adjacency after the softmax, so gradients reach the
  scheduler's logits (MAGIC does the same); in the forward pass this multiplies by 1 on edges;
* ``self_loop=True`` adds the receiver itself as one more, always present, sender.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = ["GraphAttention"]


def aggregate_pairs(attention: Tensor, v: Tensor) -> Tensor:
    """``out[b, i, h] = sum_j attention[b, i, j, h] * v[b, i, j, h]`` for pair-level senders ``(B, N, N, h, o)``.

    A broadcast multiply and a sum, not ``einsum("bijh,bijho->biho")``: the same sums in less CPU time for forward +
    backward at the training shape (``benchmarks/gat_pair.py`` runs both side by side).
    """
    return (attention.unsqueeze(-1) * v).sum(dim=2)


class GraphAttention(nn.Module):
    """Multi-head masked graph attention layer.

    :param in_dim: receiver feature size
    :param out_dim: output size per head
    :param n_heads: number of heads
    :param concat: concatenate heads (output ``n_heads * out_dim``) or average them (output ``out_dim``)
    :param self_loop: add the receiver as an always-present sender
    :param sender_dim: sender feature size; ``None`` means senders are the receivers' own features (standard
        GAT, one shared projection)
    :param negative_slope: LeakyReLU slope of the attention scores
    """

    def __init__(
        self,
        in_dim: int,
        out_dim: int,
        n_heads: int = 1,
        concat: bool = True,
        self_loop: bool = False,
        sender_dim: int | None = None,
        negative_slope: float = 0.2,
    ) -> None:
        super().__init__()
        self.out_dim, self.n_heads, self.concat, self.self_loop = out_dim, n_heads, concat, self_loop
        self.negative_slope = negative_slope
        self.w_recv = nn.Linear(in_dim, n_heads * out_dim, bias=False)
        self.w_send = self.w_recv if sender_dim is None else nn.Linear(sender_dim, n_heads * out_dim, bias=False)
        self.a_recv = nn.Parameter(torch.empty(n_heads, out_dim))
        self.a_send = nn.Parameter(torch.empty(n_heads, out_dim))
        self.bias = nn.Parameter(torch.zeros(n_heads * out_dim if concat else out_dim))
        nn.init.xavier_normal_(self.a_recv, gain=nn.init.calculate_gain("relu"))
        nn.init.xavier_normal_(self.a_send, gain=nn.init.calculate_gain("relu"))

    @property
    def output_dim(self) -> int:
        """Size of the output features."""
        return self.n_heads * self.out_dim if self.concat else self.out_dim

    def _project(self, linear: nn.Linear, x: Tensor) -> Tensor:
        return linear(x).reshape(*x.shape[:-1], self.n_heads, self.out_dim)

    def forward(
        self,
        x: Tensor,
        adj: Tensor,
        senders: Tensor | None = None,
        self_sender: Tensor | None = None,
        return_attention: bool = False,
    ) -> Tensor | tuple[Tensor, Tensor]:
        """Aggregate the neighbours' features.

        :param x: ``(B, N, in_dim)`` receiver features
        :param adj: ``(B, N, N)`` adjacency ``[b, i, j]`` = ``i`` receives from ``j``; values in ``{0, 1}``
            (float, may carry straight-through gradients)
        :param senders: ``(B, N, S)`` node-level or ``(B, N, N, S)`` pair-level sender features; ``x`` if None
        :param self_sender: ``(B, N, S)`` features of the self-loop sender; ``x`` if None (needs ``S == in_dim``)
        :param return_attention: also return the attention weights
        :return: ``(B, N, output_dim)``, and optionally the attention ``(B, N, N[+1], n_heads)`` (the last column
            is the self-loop when ``self_loop``)
        """
        senders = x if senders is None else senders
        b, n = x.shape[:2]
        q = self._project(self.w_recv, x)  # (B, N, h, o)
        v = self._project(self.w_send, senders)  # (B, N, h, o) or (B, N, N, h, o)
        pair_level = v.dim() == 5
        score_recv = (q * self.a_recv).sum(-1).unsqueeze(2)  # (B, N, 1, h)
        score_send = (v * self.a_send).sum(-1)
        scores = score_recv + (score_send if pair_level else score_send.unsqueeze(1))  # (B, N, N, h)
        weights = adj
        if self.self_loop:
            v_self = self._project(self.w_send, x if self_sender is None else self_sender)  # (B, N, h, o)
            scores = torch.cat([scores, score_recv + (v_self * self.a_send).sum(-1).unsqueeze(2)], dim=2)
            weights = torch.cat([adj, torch.ones(b, n, 1, dtype=adj.dtype, device=adj.device)], dim=2)
        scores = F.leaky_relu(scores, self.negative_slope)

        edge = weights > 0  # (B, N, N[+1])
        # rows without any neighbour: softmax over all (finite) entries, then zeroed below -> no NaN anywhere
        safe = edge | ~edge.any(dim=2, keepdim=True)
        scores = scores.masked_fill(~safe.unsqueeze(-1), float("-inf"))
        attention = F.softmax(scores, dim=2) * weights.unsqueeze(-1)  # exact zeros off-graph, ST gradient on G

        if pair_level:
            out = aggregate_pairs(attention[:, :, :n], v)
        else:
            out = torch.einsum("bijh,bjho->biho", attention[:, :, :n], v)
        if self.self_loop:
            out = out + attention[:, :, n].unsqueeze(-1) * v_self
        out = out.reshape(b, n, -1) if self.concat else out.mean(dim=2)
        # isolated rows stay exactly zero (no bias)
        out = out + self.bias * edge.any(dim=2, keepdim=True).to(out.dtype)
        return (out, attention) if return_attention else out
