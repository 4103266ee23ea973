"""Message sanitation: the first thing a receiver does with anything it is sent.

A received message may be anything an attacker chooses: NaN, +-inf, huge values. :func:`sanitize_messages` maps
it back into the message range ``[-1, 1]`` (NaN -> 0, everything else clamped) and flags every message with at
least one non-finite or out-of-range entry as *invalid*. TrustComm gives an invalid message trust 0, so it is
always blocked and reconstructed; the baselines just use the clamped value.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["MESSAGE_BOUND", "sanitize_messages"]

MESSAGE_BOUND = 1.0
"""Messages are tanh outputs: the valid range is ``[-MESSAGE_BOUND, MESSAGE_BOUND]`` per dimension."""


def sanitize_messages(messages: Tensor) -> tuple[Tensor, Tensor]:
    """Clamp received messages into the message range and flag the ones that were not in it.

    :param messages: ``(B, N, D)`` received messages, any values
    :return: ``m_clean`` ``(B, N, D)``, finite, in ``[-1, 1]`` (NaN -> 0, +-inf and out-of-range values clamped),
        and ``valid`` ``(B, N)`` bool, False where any entry of the message was NaN, infinite or outside
        ``[-1, 1]``
    """
    ok = torch.isfinite(messages) & (messages.abs() <= MESSAGE_BOUND)
    valid = ok.all(dim=-1)
    clean = torch.nan_to_num(messages, nan=0.0, posinf=MESSAGE_BOUND, neginf=-MESSAGE_BOUND)
    clean = clean.clamp(-MESSAGE_BOUND, MESSAGE_BOUND)
    return clean, valid
