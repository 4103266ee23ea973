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
* ``adj_gradient`` picks what that gradient is (the forward pass is the same for both):

  - ``"masked"`` (MAGIC's reference): ``d out_i / d G_ij = alpha_ij v_j``. It reaches only open edges (a closed
    edge has ``alpha_ij = 0``) and acts there as a gain: the output's norm, not the edge's worth against the
    other senders. A closed edge never learns to reopen.
  - ``"marginal"``: the gradient of the renormalised attention ``G_ij p_ij / sum_k G_ik p_ik`` (``p`` the
    softmax over every sender), ``r_ij (v_j - out_i)``, with ``r_ij = alpha_ij`` on an open edge (the tangent)
    and, on a closed one, ``r_ij = exp(e_ij) / (exp(e_ij) + sum_open exp(e_ik))``, the attention ``j`` would get
    if opened (the secant: exactly ``out_i`` opened minus ``out_i`` closed, bounded in ``[0, 1]``). The
    attention still sums to 1 under the perturbation, so there is no common gain; every edge is pushed by how
    much better its sender is than what the receiver already hears. Built as zero-valued terms
    ``(G - sg(G)) * ...`` added to the masked softmax, so the forward values are bit-identical to ``"masked"``
    and a closed sender's message still has no effect on any output. Training mode only: in eval mode (rollouts,
    evaluation, the attacks' gradients) the layer is the masked one;
* ``self_loop=True`` adds the receiver itself as one more, always present, sender.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = ["ADJ_GRADIENTS", "GraphAttention"]

#: how the attention is differentiated with respect to the adjacency (see the module docstring)
ADJ_GRADIENTS = ("masked", "marginal")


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
    :param adj_gradient: ``"masked"`` or ``"marginal"``: the gradient with respect to ``adj`` (module docstring)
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
        adj_gradient: str = "masked",
    ) -> None:
        super().__init__()
        if adj_gradient not in ADJ_GRADIENTS:
            raise ValueError(f"adj_gradient must be one of {ADJ_GRADIENTS}, got {adj_gradient!r}")
        self.adj_gradient = adj_gradient
        #: False inside an attack's forward passes (:meth:`~sb3_trustcomm.policies.networks.CommNetwork.attack_pass`):
        #: the marginal gradient is a training surrogate for the scheduler, and an attack must differentiate the same
        #: function in a rollout (eval mode) and in train()'s recomputation (train mode)
        self.surrogate_gradients = True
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

    def _send_weight(self) -> Tensor:
        """The sender projection as ``(h, o, S)``: ``W_s s`` reshaped to ``(h, o)`` is ``einsum("hos,s->ho")``."""
        return self.w_send.weight.reshape(self.n_heads, self.out_dim, -1)

    def _pair_scores(self, senders: Tensor) -> Tensor:
        """``a_s . W_s s_ij`` per head for pair-level senders ``(B, N, N, S)`` -> ``(B, N, N, h)``.

        Computed as ``s_ij . (W_s^T a_s)``, never forming ``W_s s_ij`` (``(B, N, N, h, o)``: 16.7 M numbers at the
        training shape, the largest tensor of a TrustComm update); the projection has no bias, so this is exact up
        to float rounding (``benchmarks/gat_pair.py`` compares it with the materialised form).
        """
        u = torch.einsum("ho,hos->hs", self.a_send, self._send_weight())  # (h, S)
        return senders @ u.t()

    def _pair_aggregate(self, attention: Tensor, senders: Tensor) -> Tensor:
        """``sum_j alpha_ij W_s s_ij`` per head -> ``(B, N, h, o)``: the attention-weighted sum of the raw sender
        features first (a batched matmul in the S-dim space), then one projection per head (linearity of ``W_s``)."""
        mixed = attention.transpose(2, 3) @ senders  # (B, N, h, N) @ (B, N, N, S) -> (B, N, h, S)
        return torch.einsum("bihs,hos->biho", mixed, self._send_weight())

    @staticmethod
    def _marginal(softmax: Tensor, scores: Tensor, edge: Tensor, weights: Tensor) -> Tensor:
        """The attention ``softmax * weights`` (same forward values) with the ``"marginal"`` gradient w.r.t. ``weights``.

        :param softmax: ``(B, N, M, h)`` softmax over the open senders (rows without any: over all, zeroed by
            ``weights``); :param scores: ``(B, N, M, h)`` scores of every sender; :param edge: ``(B, N, M)`` open
            edges; :param weights: ``(B, N, M)`` adjacency (straight-through), self-loop column included
        """
        attention = softmax * weights.detach().unsqueeze(-1)  # no gain gradient on G
        alpha = attention.detach()
        # the attention a closed sender would get if opened: sigmoid(e_ij - logsumexp over the open senders); 1 in a
        # row without any open sender (opening the edge makes it the only one)
        open_lse = torch.logsumexp(scores.masked_fill(~edge.unsqueeze(-1), float("-inf")), dim=2, keepdim=True)
        would_be = torch.sigmoid(scores.detach() - open_lse.detach()).nan_to_num(nan=0.0)
        rate = torch.where(edge.unsqueeze(-1), alpha, would_be)
        delta = (weights - weights.detach()).unsqueeze(-1) * rate  # exactly 0 forward, d delta_ij / d G_ij = r_ij
        return attention + delta - alpha * delta.sum(dim=2, keepdim=True)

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
        pair_level = senders.dim() == 4
        q = self._project(self.w_recv, x)  # (B, N, h, o)
        score_recv = (q * self.a_recv).sum(-1).unsqueeze(2)  # (B, N, 1, h)
        if pair_level:
            score_send = self._pair_scores(senders)  # (B, N, N, h)
        else:
            v = self._project(self.w_send, senders)  # (B, N, h, o)
            score_send = (v * self.a_send).sum(-1).unsqueeze(1)
        scores = score_recv + score_send  # (B, N, N, h)
        weights = adj
        if self.self_loop:
            v_self = self._project(self.w_send, x if self_sender is None else self_sender)  # (B, N, h, o)
            scores = torch.cat([scores, score_recv + (v_self * self.a_send).sum(-1).unsqueeze(2)], dim=2)
            weights = torch.cat([adj, torch.ones(b, n, 1, dtype=adj.dtype, device=adj.device)], dim=2)
        scores = F.leaky_relu(scores, self.negative_slope)

        edge = weights > 0  # (B, N, N[+1])
        # rows without any neighbour: softmax over all (finite) entries, then zeroed below -> no NaN anywhere
        safe = edge | ~edge.any(dim=2, keepdim=True)
        softmax = F.softmax(scores.masked_fill(~safe.unsqueeze(-1), float("-inf")), dim=2)
        if self.adj_gradient == "marginal" and self.training and self.surrogate_gradients and weights.requires_grad:
            attention = self._marginal(softmax, scores, edge, weights)
        else:
            attention = softmax * weights.unsqueeze(-1)  # exact zeros off-graph, ST gradient (a gain) on G

        if pair_level:
            out = self._pair_aggregate(attention[:, :, :n], senders)
        else:
            out = torch.einsum("bijh,bjho->biho", attention[:, :, :n], v)
        if self.self_loop:
            out = out + attention[:, :, n].unsqueeze(-1) * v_self
        out = out.reshape(b, n, -1) if self.concat else out.mean(dim=2)
        # isolated rows stay exactly zero (no bias)
        out = out + self.bias * edge.any(dim=2, keepdim=True).to(out.dtype)
        return (out, attention) if return_attention else out
