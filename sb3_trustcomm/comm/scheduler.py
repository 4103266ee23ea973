"""Hard-attention communication scheduler (MAGIC-style, section IV.B after eq. 3).

For every ordered pair (receiver ``i``, sender ``j``) a small MLP over ``[h_i, m_{j->i}]`` gives two logits
(``off``, ``on``); a hard Gumbel-softmax with straight-through gradients turns them into the adjacency
``G_ij in {0, 1}``, which is finally multiplied by the wrapper's ``comm_mask`` (60 m range, alive agents, no self
edge), so ``G`` is always a subset of ``comm_mask``.

Determinism. SB3 collects rollouts in eval mode under ``no_grad`` and recomputes log-probabilities in ``train()``;
noise outside the action distribution would make PPO's first ratio differ from 1. The Gumbel noise is therefore
a *deterministic function of the observation*: ``gumbel_noise="obs_hash"`` hashes the observation's float bits
(a counter-based integer mixer, no RNG state) per sample, pair and channel into a uniform, then to Gumbel noise.
The rollout pass and the training pass see the same observation and so the same noise, in train and eval mode
alike; different observations get different, well-mixed noise (exploration over graphs). ``"none"`` uses no
noise (plain straight-through argmax).
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from sb3_trustcomm.comm.encoder import make_activation

__all__ = [
    "GUMBEL_NOISE",
    "HardAttentionScheduler",
    "edge_price",
    "hashed_gumbel",
    "observation_key",
    "straight_through_gumbel",
]

GUMBEL_NOISE = ("obs_hash", "none")
_MASK32 = 0xFFFFFFFF
_MUL = 0x45D9F3B  # < 2**27: products of 32-bit values stay below 2**63 in int64
_GOLDEN = 0x9E3779B9


def _mix32(x: Tensor) -> Tensor:
    """Integer avalanche mixer on 32-bit values held in int64 (no overflow)."""
    x = x & _MASK32
    x = x ^ (x >> 16)
    x = (x * _MUL) & _MASK32
    x = x ^ (x >> 16)
    x = (x * _MUL) & _MASK32
    return x ^ (x >> 16)


@lru_cache(maxsize=64)
def _mixed_counter(start: int, count: int, device: torch.device) -> Tensor:
    """``mix32((start + arange(count)) * golden)``: constant per shape, so computed once (fewer ops per forward)."""
    counter = torch.arange(start, start + count, device=device, dtype=torch.int64)
    return _mix32(counter * _GOLDEN)


def observation_key(tensors: Sequence[Tensor]) -> Tensor:
    """A 32-bit hash per sample of the exact float32 bits of the given tensors.

    :param tensors: tensors with a common leading batch dimension ``B`` (any trailing shapes)
    :return: ``(B,)`` int64 in ``[0, 2**32)``
    """
    flat = torch.cat([t.detach().reshape(t.shape[0], -1).to(torch.float32) for t in tensors], dim=1)
    flat = flat + 0.0  # -0.0 -> +0.0
    bits = flat.contiguous().view(torch.int32).to(torch.int64) & _MASK32
    mixed = _mix32(bits ^ _mixed_counter(1, bits.shape[1], bits.device))
    return _mix32(mixed.sum(dim=1))


def hashed_gumbel(key: Tensor, shape: Sequence[int], salt: int = 0) -> Tensor:
    """Deterministic standard Gumbel noise from a per-sample key.

    :param key: ``(B,)`` int64 from :func:`observation_key`
    :param shape: trailing shape of the noise per sample
    :param salt: distinguishes independent noise streams drawn from the same key
    :return: ``(B, *shape)`` float32 Gumbel(0, 1) samples
    """
    count = 1
    for size in shape:
        count *= int(size)
    x = _mix32(key.unsqueeze(1) ^ _mixed_counter((salt + 1) * count, count, key.device).unsqueeze(0))
    x = _mix32(x + key.unsqueeze(1))
    uniform = ((x.to(torch.float64) + 0.5) / 2.0**32).clamp(1e-12, 1.0 - 1e-12)
    return (-torch.log(-torch.log(uniform))).to(torch.float32).reshape(key.shape[0], *shape)


def straight_through_gumbel(logits: Tensor, tau: float = 1.0, noise: Tensor | None = None) -> Tensor:
    """Hard one-hot over the last dimension with straight-through gradients of the (noisy) softmax.

    :param logits: ``(..., K)``
    :param tau: softmax temperature (> 0), only shapes the gradient
    :param noise: optional Gumbel noise, same shape as ``logits``
    :return: ``(..., K)`` exactly one-hot in the forward pass, ``d softmax((logits + noise) / tau)`` backward
    """
    scores = logits if noise is None else logits + noise
    soft = F.softmax(scores / tau, dim=-1)
    hard = F.one_hot(scores.argmax(dim=-1), logits.shape[-1]).to(soft.dtype)
    return hard + (soft - soft.detach())  # exactly `hard` forward, d soft backward


class _EdgePrice(torch.autograd.Function):
    """Identity on ``edges``; the backward pass adds ``cost * sigmoid(d) * mask / sum(mask)`` to the gradient of the
    log-odds ``d`` (the gradient of ``cost * mean over mask of softplus(d)``)."""

    @staticmethod
    def forward(ctx, edges: Tensor, log_odds: Tensor, mask: Tensor, cost: float) -> Tensor:  # type: ignore[override]
        ctx.save_for_backward(log_odds.detach(), mask)
        ctx.cost = cost
        return edges.view_as(edges)

    @staticmethod
    def backward(ctx, grad: Tensor) -> tuple[Tensor, Tensor, None, None]:  # type: ignore[override]
        log_odds, mask = ctx.saved_tensors
        return grad, ctx.cost * torch.sigmoid(log_odds) * mask / mask.sum().clamp(min=1.0), None, None


def edge_price(edges: Tensor, log_odds: Tensor, mask: Tensor, cost: float) -> Tensor:
    """``edges`` unchanged; the backward pass adds the gradient of ``cost * mean_{mask} softplus(log_odds)`` to the
    gates' log-odds of opening (``-log P(closed)``, a prior toward closed gates, averaged over the in-range pairs).

    Not the gradient of the expected density (``cost * sigmoid(d)``, whose gradient ``p (1 - p)`` vanishes once a gate
    saturates open): this one stays ``cost * p`` on an open gate, so a gate is held open only while the task's
    gradient pays for it, and it fades on a closed gate (no drift to ``-inf``). Only what is upstream of
    ``log_odds`` (the scheduler) sees it; nothing is added to the loss value.

    :param edges: ``(B, N, N)`` the scheduled graph (carries the task's gradient)
    :param log_odds: ``(B, N, N)`` ``logit_on - logit_off``
    :param mask: ``(B, N, N)`` in-range pairs
    :param cost: the price (>= 0)
    """
    return _EdgePrice.apply(edges, log_odds, mask.detach(), float(cost))


class HardAttentionScheduler(nn.Module):
    """Pair MLP -> 2 logits -> hard Gumbel-softmax (straight-through) -> adjacency ``G`` ⊆ ``comm_mask``.

    :param hidden_dim: receiver feature size ``H`` (``h_i``)
    :param msg_dim: message size ``D``
    :param sched_hidden: hidden width of the pair MLP
    :param tau: Gumbel-softmax temperature
    :param gumbel_noise: ``"obs_hash"`` (deterministic, observation-keyed noise) or ``"none"``
    :param activation: activation name
    :param cost: price on open gates in training mode (:func:`edge_price`; gradient only, 0: none)
    """

    def __init__(
        self,
        hidden_dim: int,
        msg_dim: int,
        sched_hidden: int = 32,
        tau: float = 1.0,
        gumbel_noise: str = "obs_hash",
        activation: str = "relu",
        cost: float = 0.0,
    ) -> None:
        super().__init__()
        if not cost >= 0:
            raise ValueError(f"cost must be >= 0, got {cost!r}")
        self.cost = float(cost)
        #: False inside an attack's forward passes (the price is a training surrogate, see ``GraphAttention``)
        self.surrogate_gradients = True
        if gumbel_noise not in GUMBEL_NOISE:
            raise ValueError(f"gumbel_noise must be one of {GUMBEL_NOISE}, got {gumbel_noise!r}")
        if not tau > 0:
            raise ValueError(f"tau must be > 0, got {tau!r}")
        self.tau = float(tau)
        self.gumbel_noise = gumbel_noise
        self.from_receiver = nn.Linear(hidden_dim, sched_hidden)
        self.from_message = nn.Linear(msg_dim, sched_hidden, bias=False)
        self.mlp = nn.Sequential(
            make_activation(activation),
            nn.Linear(sched_hidden, sched_hidden),
            make_activation(activation),
            nn.Linear(sched_hidden, 2),
        )

    def logits(self, h: Tensor, messages: Tensor) -> Tensor:
        """:param h: ``(B, N, H)``; :param messages: ``(B, N_send, D)`` (same for every receiver) or
        ``(B, N_recv, N_send, D)`` (per receiver); :return: ``(B, N, N, 2)`` (off, on) logits"""
        from_msg = self.from_message(messages)
        if from_msg.dim() == 3:
            from_msg = from_msg.unsqueeze(1)
        return self.mlp(self.from_receiver(h).unsqueeze(2) + from_msg)

    def forward(self, h: Tensor, messages: Tensor, comm_mask: Tensor, key: Tensor | None = None) -> Tensor:
        """Schedule who listens to whom.

        :param h: ``(B, N, H)`` receivers' encodings
        :param messages: ``(B, N, D)`` or ``(B, N, N, D)`` received messages
        :param comm_mask: ``(B, N, N)`` float 0/1, ``[b, i, j] = 1`` if ``i`` can hear ``j``
        :param key: ``(B,)`` observation key (:func:`observation_key`), needed for ``gumbel_noise="obs_hash"``
        :return: ``G`` ``(B, N, N)`` float, values in ``{0, 1}``, ``G <= comm_mask``, straight-through gradients
        """
        logits = self.logits(h, messages)
        noise = None
        if self.gumbel_noise == "obs_hash":
            if key is None:
                raise ValueError("gumbel_noise='obs_hash' needs the observation key (observation_key(...))")
            noise = hashed_gumbel(key, logits.shape[1:]).to(logits.dtype)
        edges = straight_through_gumbel(logits, self.tau, noise)[..., 1] * comm_mask
        if self.cost > 0 and self.training and self.surrogate_gradients and edges.requires_grad:
            edges = edge_price(edges, logits[..., 1] - logits[..., 0], comm_mask, self.cost)
        return edges
