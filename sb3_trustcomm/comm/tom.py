"""Theory-of-Mind predictor ``f_ToM`` (section IV.B, Fig. 2).

Receiver ``i`` imagines the message partner ``j`` should be sending from ``j``'s pose alone: an LSTM runs over
``j``'s recent pose history (the wrapper's ``pose_history`` window, oldest first) and a fully connected layer maps
its last hidden state to the predicted message ``m_ToM_j``. The LSTM's state over the window plays the role of
the paper's ``h_{j,ToM}``. All partners share the weights (homogeneous agents), and since every receiver sees
the same pose history of ``j``, the prediction is computed once per sender: ``(B, N, D)``.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

__all__ = ["ToMPredictor"]


class ToMPredictor(nn.Module):
    """LSTM + FC: partner pose history -> predicted message in ``(-1, 1)^D``.

    :param pose_dim: size of one pose row (4)
    :param msg_dim: message size ``D``
    :param hidden_dim: LSTM hidden size
    """

    def __init__(self, pose_dim: int, msg_dim: int, hidden_dim: int = 32) -> None:
        super().__init__()
        self.lstm = nn.LSTM(pose_dim, hidden_dim, batch_first=True)
        self.fc = nn.Linear(hidden_dim, msg_dim)

    def forward(self, pose_history: Tensor) -> Tensor:
        """:param pose_history: ``(B, N, Hist, pose_dim)``; :return: ``m_ToM`` ``(B, N, D)`` in ``(-1, 1)``"""
        b, n, t, p = pose_history.shape
        _, (h_last, _) = self.lstm(pose_history.reshape(b * n, t, p))
        return torch.tanh(self.fc(h_last[-1])).reshape(b, n, -1)
