"""IC3Net gated mean communication (Singh et al., ICLR 2019), one communication pass.

Each agent decides from its own hidden state whether to talk: a hard gate ``g_j in {0, 1}`` (straight-through
sigmoid, deterministic so PPO's rollout and training passes agree). Receiver ``i`` averages the messages of the
gated-on senders it can hear (``comm_mask``) and adds a linear map of that mean to its hidden state::

    c_i = sum_j comm_ij g_j m_j / max(1, sum_j comm_ij g_j),     h'_i = h_i + C c_i

The original samples the gate as an extra action and lags communication by one step (LSTM core); here the gate
is part of the (deterministic) forward pass and agents communicate within the step, as in MAGIC.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

__all__ = ["GatedMeanComm"]


class GatedMeanComm(nn.Module):
    """Gate + masked mean of received messages + linear merge into the hidden state.

    :param hidden_dim: hidden size ``H``
    :param msg_dim: message size ``D``
    """

    def __init__(self, hidden_dim: int, msg_dim: int) -> None:
        super().__init__()
        self.gate = nn.Linear(hidden_dim, 1)
        self.merge = nn.Linear(msg_dim, hidden_dim)

    def gates(self, h: Tensor) -> Tensor:
        """:param h: ``(B, N, H)``; :return: ``g`` ``(B, N)`` in ``{0, 1}`` with straight-through gradients"""
        soft = torch.sigmoid(self.gate(h).squeeze(-1))
        hard = (soft > 0.5).to(soft.dtype)
        return hard + (soft - soft.detach())  # exactly `hard` forward, d soft backward

    def forward(self, h: Tensor, messages: Tensor, comm_mask: Tensor) -> tuple[Tensor, Tensor]:
        """:param h: ``(B, N, H)``; :param messages: ``(B, N, D)`` sanitised; :param comm_mask: ``(B, N, N)``;
        :return: ``h'`` ``(B, N, H)`` and the effective adjacency ``comm_ij g_j`` ``(B, N, N)``"""
        adjacency = comm_mask * self.gates(h).unsqueeze(1)
        count = adjacency.sum(dim=2, keepdim=True).clamp_min(1.0)
        mean = torch.bmm(adjacency, messages) / count
        return h + self.merge(mean), adjacency
