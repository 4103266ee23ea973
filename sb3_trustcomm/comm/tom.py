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
        """:param pose_history: ``(B, N, Hist, pose_dim)``; :return: ``m_ToM`` ``(B, N, D)`` in ``(-1, 1)``

        Under autograd the window is unrolled with ``torch.lstm_cell`` on ``self.lstm``'s own weights (the same
        function and state dict as ``self.lstm(x)``, to float rounding: ``tests/test_comm_modules.py``). Written out for
        speed: on CPU, ``nn.LSTM``'s backward (``mkldnn_rnn_layer_backward``) costs 1.7x the unrolled cells' at the
        training shape (2048 x 8 senders x 8 steps), and a TrustComm minibatch update on 8 agents takes 17 % less CPU
        time with it (RESULTS 14). Without autograd (rollouts, evaluation) ``nn.LSTM`` is the faster one and is used.
        """
        b, n, t, p = pose_history.shape
        lstm = self.lstm
        if not torch.is_grad_enabled():
            _, (h_last, _) = lstm(pose_history.reshape(b * n, t, p))
            return torch.tanh(self.fc(h_last[-1])).reshape(b, n, -1)
        x = pose_history.reshape(b * n, t, p).transpose(0, 1)  # (Hist, B*N, pose_dim): one slice per step
        h = c = x.new_zeros(b * n, lstm.hidden_size)
        for k in range(t):
            h, c = torch.lstm_cell(x[k], (h, c), lstm.weight_ih_l0, lstm.weight_hh_l0, lstm.bias_ih_l0, lstm.bias_hh_l0)
        return torch.tanh(self.fc(h)).reshape(b, n, -1)
