"""Observation encoder and message head (first boxes of Fig. 2).

Every agent ``i`` encodes its local observation ``o_i`` together with its ego pose ``phi_i`` into a hidden state
``h_i``; the message head turns ``h_i`` into the message ``m_i`` it broadcasts. All agents share the weights: the
modules act on the last dimension of ``(B, N, .)`` tensors.

Message range: messages are ``tanh`` outputs, so they lie in the open box ``(-1, 1)^D``. An attack budget
``epsilon`` is an l_inf distance inside that box, and :func:`sb3_trustcomm.comm.sanitize.sanitize_messages`
flags anything received outside ``[-1, 1]`` as invalid.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

__all__ = ["ACTIVATIONS", "MessageHead", "ObservationEncoder", "make_activation"]

ACTIVATIONS: dict[str, type[nn.Module]] = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU, "gelu": nn.GELU}


def make_activation(name: str) -> nn.Module:
    """Activation module from its (JSON-able) name, one of :data:`ACTIVATIONS`."""
    try:
        return ACTIVATIONS[name]()
    except KeyError:
        raise ValueError(f"unknown activation {name!r}; choose one of {sorted(ACTIVATIONS)}") from None


class ObservationEncoder(nn.Module):
    """Two-layer MLP over ``[o_i, phi_i]`` -> ``h_i``.

    :param obs_dim: size of the local observation ``o_i``
    :param pose_dim: size of the ego pose ``phi_i`` (4: ``[x, y, heading, speed]``)
    :param hidden_dim: size ``H`` of ``h_i``
    :param activation: activation name
    """

    def __init__(self, obs_dim: int, pose_dim: int, hidden_dim: int, activation: str = "relu") -> None:
        super().__init__()
        self.obs_dim, self.pose_dim, self.hidden_dim = obs_dim, pose_dim, hidden_dim
        self.net = nn.Sequential(
            nn.Linear(obs_dim + pose_dim, hidden_dim),
            make_activation(activation),
            nn.Linear(hidden_dim, hidden_dim),
            make_activation(activation),
        )

    def forward(self, obs: Tensor, pose: Tensor) -> Tensor:
        """:param obs: ``(B, N, obs_dim)``; :param pose: ``(B, N, pose_dim)``; :return: ``h`` ``(B, N, H)``"""
        return self.net(torch.cat([obs, pose], dim=-1))


class MessageHead(nn.Module):
    """Message policy ``xi``: ``m_i = tanh(W h_i + b)`` in ``(-1, 1)^D``.

    :param hidden_dim: size ``H`` of ``h_i``
    :param msg_dim: message size ``D``
    """

    def __init__(self, hidden_dim: int, msg_dim: int) -> None:
        super().__init__()
        self.msg_dim = msg_dim
        self.linear = nn.Linear(hidden_dim, msg_dim)

    def forward(self, h: Tensor) -> Tensor:
        """:param h: ``(B, N, H)``; :return: messages ``(B, N, D)`` in ``(-1, 1)``"""
        return torch.tanh(self.linear(h))
