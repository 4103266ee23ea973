"""Random message corruption: TrustNet's self-supervised training signal.

The paper claims *zero-shot* robustness: TrustNet never sees the PGD attacker during training. TrustNet is
therefore trained to detect messages that were corrupted on the fly by random perturbations of random size and
random type (this module), with target trust ``0`` for a corrupted and ``1`` for a clean message
(:func:`sb3_trustcomm.comm.losses.trust_bce`). This module deliberately knows nothing about
``sb3_trustcomm.attacks`` and must never import it.

Kinds of corruption, each with a magnitude ``mag ~ U[min_magnitude, max_magnitude]`` drawn per message:

* ``gaussian``:  ``m + mag * N(0, 1)``
* ``uniform``:   ``m + U(-mag, mag)``
* ``sign_flip``: ``-m``, then moved by ``mag`` if that is too close to ``m`` (``m`` near 0)
* ``constant``:  every dimension set to one constant ``c ~ U(-1, 1)`` (a "stuck" transmitter)
* ``swap``:      another random agent's message from the same sample (a plausible-looking but wrong message)
* ``scale``:     ``m * (1 + mag)`` or ``m * (1 - mag)`` (coin flip)

Results are clamped to ``[-1, 1]``. A flagged message is guaranteed to differ from the clean one by at least
``min_magnitude`` in l_inf: a corruption that happens to change it less (e.g. ``swap`` with an identical message)
is replaced by ``m - sign(m) * mag``, which stays inside ``[-1, 1]``.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["CORRUPTION_KINDS", "MessageCorruption"]

CORRUPTION_KINDS: tuple[str, ...] = ("gaussian", "uniform", "sign_flip", "constant", "swap", "scale")


class MessageCorruption:
    """Corrupt a random subset of messages with random perturbations of random size and type.

    :param p_corrupt: probability that a given message ``(b, j)`` is corrupted, in ``[0, 1]``
    :param kinds: corruption kinds to sample from uniformly, a non-empty subset of :data:`CORRUPTION_KINDS`
    :param max_magnitude: largest perturbation size, in ``(0, 2]`` (messages live in ``(-1, 1)``)
    :param min_magnitude: smallest perturbation size and the guaranteed l_inf change of a flagged message,
        in ``(0, min(1, max_magnitude)]``
    """

    def __init__(
        self,
        p_corrupt: float = 0.3,
        kinds: tuple[str, ...] = CORRUPTION_KINDS,
        max_magnitude: float = 1.0,
        min_magnitude: float = 0.05,
    ) -> None:
        if not 0.0 <= float(p_corrupt) <= 1.0:
            raise ValueError(f"p_corrupt must be in [0, 1], got {p_corrupt!r}")
        kinds = tuple(kinds)
        if not kinds:
            raise ValueError(f"kinds must be a non-empty subset of {CORRUPTION_KINDS}, got {kinds!r}")
        unknown = [k for k in kinds if k not in CORRUPTION_KINDS]
        if unknown:
            raise ValueError(f"unknown corruption kind(s) {unknown!r}; valid kinds are {CORRUPTION_KINDS}")
        if not 0.0 < float(max_magnitude) <= 2.0:
            raise ValueError(f"max_magnitude must be in (0, 2], got {max_magnitude!r}")
        if not 0.0 < float(min_magnitude) <= min(1.0, float(max_magnitude)):
            raise ValueError(f"min_magnitude must be in (0, min(1, max_magnitude={max_magnitude})], got {min_magnitude!r}")
        self.p_corrupt = float(p_corrupt)
        self.kinds = kinds
        self.max_magnitude = float(max_magnitude)
        self.min_magnitude = float(min_magnitude)

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(p_corrupt={self.p_corrupt}, kinds={self.kinds}, "
            f"max_magnitude={self.max_magnitude}, min_magnitude={self.min_magnitude})"
        )

    def _candidates(self, messages: Tensor, mag: Tensor, generator: torch.Generator | None) -> dict[str, Tensor]:
        """Every kind's corrupted version of every message, each ``(B, N, D)`` (cheap: messages are tiny)."""
        b, n, d = messages.shape
        kw = {"device": messages.device, "dtype": messages.dtype, "generator": generator}
        out: dict[str, Tensor] = {}
        if "gaussian" in self.kinds:
            out["gaussian"] = messages + mag * torch.randn(b, n, d, **kw)
        if "uniform" in self.kinds:
            out["uniform"] = messages + mag * (2.0 * torch.rand(b, n, d, **kw) - 1.0)
        if "sign_flip" in self.kinds:
            out["sign_flip"] = -messages
        if "constant" in self.kinds:
            out["constant"] = (2.0 * torch.rand(b, n, 1, **kw) - 1.0).expand(b, n, d)
        if "swap" in self.kinds:
            # partner index != j when N > 1: offset in [1, N-1]
            offset = torch.randint(1, max(n, 2), (b, n), device=messages.device, generator=generator)
            partner = (torch.arange(n, device=messages.device).unsqueeze(0) + offset) % n
            out["swap"] = torch.gather(messages, 1, partner.unsqueeze(-1).expand(b, n, d))
        if "scale" in self.kinds:
            sign = torch.where(torch.rand(b, n, 1, **kw) < 0.5, -1.0, 1.0)
            out["scale"] = messages * (1.0 + sign * mag)
        return out

    def __call__(self, messages: Tensor, generator: torch.Generator | None = None) -> tuple[Tensor, Tensor]:
        """Corrupt messages.

        :param messages: ``(B, N, D)`` clean messages in ``[-1, 1]``
        :param generator: optional torch generator (on the messages' device) for reproducible corruption;
            the global RNG is used otherwise
        :return: ``corrupted`` ``(B, N, D)`` in ``[-1, 1]`` (equal to ``messages`` where not flagged) and
            ``is_corrupted`` ``(B, N)`` bool
        """
        if messages.dim() != 3:
            raise ValueError(f"messages must be (B, N, D), got shape {tuple(messages.shape)}")
        b, n, _ = messages.shape
        kw = {"device": messages.device, "dtype": messages.dtype, "generator": generator}
        is_corrupted = torch.rand(b, n, **kw) < self.p_corrupt
        mag = self.min_magnitude + (self.max_magnitude - self.min_magnitude) * torch.rand(b, n, 1, **kw)
        kind = torch.randint(len(self.kinds), (b, n), device=messages.device, generator=generator)

        candidates = self._candidates(messages, mag, generator)
        corrupted = messages
        for index, name in enumerate(self.kinds):
            chosen = (is_corrupted & (kind == index)).unsqueeze(-1)
            corrupted = torch.where(chosen, candidates[name], corrupted)
        corrupted = corrupted.clamp(-1.0, 1.0)

        # guarantee: a flagged message moved by >= min_magnitude (l_inf); fallback stays inside [-1, 1]
        change = (corrupted - messages).abs().amax(dim=-1)
        too_small = (is_corrupted & (change < self.min_magnitude)).unsqueeze(-1)
        direction = torch.where(messages >= 0, -1.0, 1.0).to(messages.dtype)
        fallback = (messages + direction * mag).clamp(-1.0, 1.0)
        corrupted = torch.where(too_small, fallback, corrupted)
        return corrupted, is_corrupted
