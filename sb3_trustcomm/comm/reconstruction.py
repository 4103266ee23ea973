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
    messages: Tensor,
    trust: Tensor,
    reconstructed: Tensor,
    eta_trust: float,
    valid: Tensor | None = None,
    mode: str = "hard",
    temperature: float = 0.05,
) -> tuple[Tensor, Tensor]:
    """Eq. 3: replace every untrusted (``eta_j < eta_trust``) or invalid sender's message by its reconstruction.

    :param messages: ``(B, N, D)`` sanitised received messages ``m_j``
    :param trust: ``(B, N)`` ``eta_j``
    :param reconstructed: ``(B, N, N, D)`` ``f_Rec`` output, ``[b, receiver i, sender j]``
    :param eta_trust: trust threshold in ``[0, 1]``
    :param valid: ``(B, N)`` bool from sanitation; invalid messages are always blocked
    :param mode: how the gate is differentiated (the policy itself always uses ``"hard"``; the others exist for
        gradient attacks, :data:`sb3_trustcomm.comm.view.GATE_MODES`): ``"hard"`` exact; ``"bpda"`` same value,
        gradient w.r.t. ``m_j`` as if no sender were blocked; ``"straight_through"`` same value, gradient of the soft
        gate ``w m_j + (1 - w) f_Rec`` with ``w = sigmoid((eta_j - eta_trust) / temperature)`` (so the gradient also
        flows through ``eta_j``); ``"soft"`` the soft gate's value and gradient (a surrogate)
    :param temperature: ``T`` of the soft gate, > 0
    :return: ``received`` ``(B, N, N, D)`` (``[b, i, j]`` = what ``i`` uses for ``j``) and ``blocked`` ``(B, N)``
        bool (per sender, the hard decision in every mode)
    """
    blocked = trust < eta_trust
    if valid is not None:
        blocked = blocked | ~valid
    passed = messages.unsqueeze(1).expand_as(reconstructed)
    received = torch.where(blocked[:, None, :, None], reconstructed, passed)
    if mode == "hard":
        return received, blocked
    if mode == "bpda":
        mask = blocked[:, None, :, None].to(messages.dtype)
        return received + (passed - passed.detach()) * mask, blocked
    if mode not in ("soft", "straight_through"):
        raise ValueError(f"gate mode must be one of hard, bpda, straight_through, soft; got mode={mode!r}")
    if not temperature > 0:
        raise ValueError(f"gate temperature must be > 0, got temperature={temperature!r}")
    w = torch.sigmoid((trust - eta_trust) / temperature)
    if valid is not None:
        w = w * valid.to(w.dtype)
    w = w[:, None, :, None]
    soft = w * passed + (1.0 - w) * reconstructed
    if mode == "soft":
        return soft, blocked
    return received + (soft - soft.detach()), blocked
