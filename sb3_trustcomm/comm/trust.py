"""TrustNet ``f_Trust(m_j, m_ToM_j) -> eta_j`` (section IV.B, Fig. 3).

TrustNet compares the message a sender actually sent with the one the ToM predictor expected and outputs a
trust probability ``eta_j`` in ``(0, 1)``. Features per sender: ``[m_j, m_ToM_j, |m_j - m_ToM_j|, m_j * m_ToM_j]``
(the explicit discrepancy makes "close to the prediction" easy to learn). Shared across senders.

Training signal (see :mod:`sb3_trustcomm.comm.corruption`): self-supervised detection of randomly corrupted
messages, never the PGD attacker, so robustness to PGD is zero-shot.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from sb3_trustcomm.comm.encoder import make_activation

__all__ = ["TrustNet"]


class TrustNet(nn.Module):
    """MLP over message/prediction features -> trust probability.

    :param msg_dim: message size ``D``
    :param hidden_dim: hidden width
    :param activation: activation name
    :param init_trust: initial trust of every message (see :meth:`reset_output_layer`), so that an untrained
        TrustNet does not block half the messages at ``eta_trust = 0.5``
    """

    def __init__(self, msg_dim: int, hidden_dim: int = 32, activation: str = "relu", init_trust: float = 0.9) -> None:
        super().__init__()
        if not 0.0 < init_trust < 1.0:
            raise ValueError(f"init_trust must be in (0, 1), got {init_trust!r}")
        self.init_trust = float(init_trust)
        self.net = nn.Sequential(
            nn.Linear(4 * msg_dim, hidden_dim),
            make_activation(activation),
            nn.Linear(hidden_dim, hidden_dim),
            make_activation(activation),
        )
        self.out = nn.Linear(hidden_dim, 1)
        self.reset_output_layer()

    def reset_output_layer(self) -> None:
        """Small output weights (orthogonal, gain 0.01) and bias ``logit(init_trust)``: every message starts with
        trust close to ``init_trust``. Call again after an external re-initialisation."""
        with torch.no_grad():
            nn.init.orthogonal_(self.out.weight, gain=0.01)
            self.out.bias.fill_(float(torch.logit(torch.tensor(self.init_trust))))

    def logits(self, messages: Tensor, predicted: Tensor) -> Tensor:
        """:param messages: ``(B, N, D)``; :param predicted: ``(B, N, D)``; :return: trust logits ``(B, N)``"""
        features = torch.cat([messages, predicted, (messages - predicted).abs(), messages * predicted], dim=-1)
        return self.out(self.net(features)).squeeze(-1)

    def forward(self, messages: Tensor, predicted: Tensor) -> Tensor:
        """:param messages: ``(B, N, D)`` (sanitised); :param predicted: ``(B, N, D)`` ``m_ToM``;
        :return: ``eta`` ``(B, N)`` in ``(0, 1)``"""
        return torch.sigmoid(self.logits(messages, predicted))
