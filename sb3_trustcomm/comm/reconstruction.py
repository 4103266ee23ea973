"""Blocking and reconstruction, eq. 3 of the paper (Fig. 3).

For receiver ``i`` and sender ``j``::

    m_{j,new} = f_Rec(m_ToM_j, o_i)   if eta_j < eta_trust   (or the message was invalid)
                m_j                    otherwise

:class:`Reconstructor` is ``f_Rec``; it conditions on the receiver's encoded observation ``h_i`` (the encoder's
view of ``o_i``), so each receiver rebuilds a blocked message from what it sees itself. :func:`apply_trust_gate`
applies the rule, giving a per-receiver set of received messages ``(B, N_recv, N_send, D)``.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from sb3_trustcomm.comm.encoder import make_activation

__all__ = ["Reconstructor", "apply_trust_gate"]


class Reconstructor(nn.Module):
    """``f_Rec(m_ToM_j, h_i)``: pair MLP -> reconstructed message in ``(-1, 1)^D``.

    The first layer is split, ``W [m_ToM_j, h_i] = W_m m_ToM_j + W_h h_i``, so it costs ``O(N)`` matmuls and an
    ``O(N^2)`` broadcast add.

    :param msg_dim: message size ``D``
    :param hidden_dim: encoder hidden size ``H`` (input ``h_i``)
    :param rec_hidden: hidden width
    :param activation: activation name
    """

    def __init__(self, msg_dim: int, hidden_dim: int, rec_hidden: int = 64, activation: str = "relu") -> None:
        super().__init__()
        self.from_tom = nn.Linear(msg_dim, rec_hidden)
        self.from_receiver = nn.Linear(hidden_dim, rec_hidden, bias=False)
        self.act = make_activation(activation)
        self.out = nn.Linear(rec_hidden, msg_dim)

    def forward(self, predicted: Tensor, h: Tensor) -> Tensor:
        """:param predicted: ``m_ToM`` ``(B, N_send, D)``; :param h: receivers' ``h`` ``(B, N_recv, H)``;
        :return: reconstructed ``(B, N_recv, N_send, D)`` in ``(-1, 1)``, indexed ``[b, receiver i, sender j]``"""
        pair = self.from_receiver(h).unsqueeze(2) + self.from_tom(predicted).unsqueeze(1)
        return torch.tanh(self.out(self.act(pair)))


def apply_trust_gate(
    messages: Tensor, trust: Tensor, reconstructed: Tensor, eta_trust: float, valid: Tensor | None = None
) -> tuple[Tensor, Tensor]:
    """Eq. 3: replace every untrusted (``eta_j < eta_trust``) or invalid sender's message by its reconstruction.

    :param messages: ``(B, N, D)`` sanitised received messages ``m_j``
    :param trust: ``(B, N)`` ``eta_j``
    :param reconstructed: ``(B, N, N, D)`` ``f_Rec`` output, ``[b, receiver i, sender j]``
    :param eta_trust: trust threshold in ``[0, 1]``
    :param valid: ``(B, N)`` bool from sanitation; invalid messages are always blocked
    :return: ``received`` ``(B, N, N, D)`` (``[b, i, j]`` = what ``i`` uses for ``j``) and ``blocked`` ``(B, N)``
        bool (per sender)
    """
    blocked = trust < eta_trust
    if valid is not None:
        blocked = blocked | ~valid
    received = torch.where(blocked[:, None, :, None], reconstructed, messages.unsqueeze(1))
    return received, blocked
