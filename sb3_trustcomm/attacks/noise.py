"""Non-gradient message attacks the paper did not test: noise, constants, huge and non-finite values, replay, sign flip.

All of them replace only the attackers' rows and attack every step that has an attacker
(``stats.fraction_attacked == 1``). "Nasty" outputs (``1e6``, NaN, inf) are deliberate: the defence's
``sanitize_messages`` must cope (NaN -> 0, out of range -> clamped and flagged invalid).

Randomness uses the attack's own ``torch.Generator`` (``seed``), never the global RNG. Caveat for training: SB3
recomputes the policy forward in ``train()``; a random attack (gaussian, uniform, random-sign huge, NaN with
``fraction < 1``) then draws different messages than during the rollout, and the replay attack sees shuffled
minibatches, so PPO's importance ratio is not exactly 1 for attacked steps. The deterministic attacks (constant,
sign flip, fixed-sign huge, NaN/inf with ``fraction == 1``) and PGD (default) do not have this problem.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from torch import Tensor

from sb3_trustcomm.attacks.base import MessageAttack, VictimLogitsFn

__all__ = [
    "ConstantAttack",
    "GaussianNoiseAttack",
    "HugeValueAttack",
    "NonFiniteAttack",
    "ReplayAttack",
    "SignFlipAttack",
    "UniformNoiseAttack",
]


def _all_rows(messages: Tensor) -> Tensor:
    return torch.ones(messages.shape[0], dtype=torch.bool, device=messages.device)


class GaussianNoiseAttack(MessageAttack):
    """``m + N(0, sigma^2)`` on attacker rows.

    :param sigma: noise standard deviation (message units), >= 0.
    :param clip: clamp the result to the message range [-1, 1] (in-range, harder to flag as invalid).
    """

    name = "gaussian"
    stochastic = True

    def __init__(self, sigma: float = 0.5, clip: bool = True, track_flips: bool = True, seed: int | None = None) -> None:
        super().__init__(track_flips=track_flips, seed=seed)
        if not (float(sigma) >= 0.0):
            raise ValueError(f"sigma must be >= 0, got sigma={sigma!r}")
        self.sigma = float(sigma)
        self.clip = bool(clip)

    def params(self) -> dict[str, Any]:
        return {"sigma": self.sigma, "clip": self.clip, **super().params()}

    def _attack(
        self, messages: Tensor, attacker_mask: Tensor, victim_logits_fn: VictimLogitsFn, comm_mask: Tensor
    ) -> tuple[Tensor, Tensor]:
        g = self.generator(messages.device)
        noise = torch.randn(messages.shape, generator=g, device=messages.device, dtype=messages.dtype)
        out = messages.detach() + self.sigma * noise
        return (out.clamp(-1.0, 1.0) if self.clip else out), _all_rows(messages)


class UniformNoiseAttack(MessageAttack):
    """``m + U(-epsilon, epsilon)`` on attacker rows, or (``replace=True``) a uniform random message in [-1, 1].

    :param epsilon: half-width of the noise (message units), >= 0 (ignored when ``replace``).
    :param replace: send a fresh uniform message instead of a perturbed one.
    :param clip: clamp the result to [-1, 1].
    """

    name = "uniform"
    stochastic = True

    def __init__(
        self,
        epsilon: float = 0.2,
        replace: bool = False,
        clip: bool = True,
        track_flips: bool = True,
        seed: int | None = None,
    ) -> None:
        super().__init__(track_flips=track_flips, seed=seed)
        if not (float(epsilon) >= 0.0):
            raise ValueError(f"epsilon must be >= 0, got epsilon={epsilon!r}")
        self.epsilon = float(epsilon)
        self.replace = bool(replace)
        self.clip = bool(clip)

    def params(self) -> dict[str, Any]:
        return {"epsilon": self.epsilon, "replace": self.replace, "clip": self.clip, **super().params()}

    def _attack(
        self, messages: Tensor, attacker_mask: Tensor, victim_logits_fn: VictimLogitsFn, comm_mask: Tensor
    ) -> tuple[Tensor, Tensor]:
        g = self.generator(messages.device)
        u = 2.0 * torch.rand(messages.shape, generator=g, device=messages.device, dtype=messages.dtype) - 1.0
        out = u if self.replace else messages.detach() + self.epsilon * u
        return (out.clamp(-1.0, 1.0) if self.clip else out), _all_rows(messages)


class ConstantAttack(MessageAttack):
    """Attackers send the constant message ``value`` in every dimension (deterministic).

    :param value: any float (values outside [-1, 1] are flagged invalid by the defence).
    """

    name = "constant"

    def __init__(self, value: float = 1.0, track_flips: bool = True, seed: int | None = None) -> None:
        super().__init__(track_flips=track_flips, seed=seed)
        self.value = float(value)

    def params(self) -> dict[str, Any]:
        return {"value": self.value, **super().params()}

    def _attack(
        self, messages: Tensor, attacker_mask: Tensor, victim_logits_fn: VictimLogitsFn, comm_mask: Tensor
    ) -> tuple[Tensor, Tensor]:
        return torch.full_like(messages, self.value).detach(), _all_rows(messages)


class HugeValueAttack(MessageAttack):
    """Attackers send ``+-value`` (default 1e6) in every dimension.

    :param value: magnitude, > 0.
    :param sign: ``"+"``, ``"-"`` (deterministic) or ``"random"`` (a fresh random sign per element).
    """

    name = "huge"
    SIGNS = ("+", "-", "random")

    def __init__(self, value: float = 1e6, sign: str = "+", track_flips: bool = True, seed: int | None = None) -> None:
        super().__init__(track_flips=track_flips, seed=seed)
        if not (float(value) > 0.0):
            raise ValueError(f"value must be > 0, got value={value!r}")
        if sign not in self.SIGNS:
            raise ValueError(f"sign must be one of {self.SIGNS}, got sign={sign!r}")
        self.value = float(value)
        self.sign = sign
        self.stochastic = sign == "random"

    def params(self) -> dict[str, Any]:
        return {"value": self.value, "sign": self.sign, **super().params()}

    def _attack(
        self, messages: Tensor, attacker_mask: Tensor, victim_logits_fn: VictimLogitsFn, comm_mask: Tensor
    ) -> tuple[Tensor, Tensor]:
        if self.sign == "random":
            g = self.generator(messages.device)
            s = torch.randint(0, 2, messages.shape, generator=g, device=messages.device).to(messages.dtype) * 2 - 1
        else:
            s = torch.full_like(messages, 1.0 if self.sign == "+" else -1.0)
        return (s * self.value).detach(), _all_rows(messages)


class NonFiniteAttack(MessageAttack):
    """Attackers send NaN / +inf / -inf.

    :param value: ``"nan"``, ``"inf"``, ``"-inf"`` or ``"mixed"`` (each element one of the three at random).
    :param fraction: fraction of message elements replaced (the rest stay clean), in (0, 1]; < 1 is random.
    """

    name = "nonfinite"
    VALUES = ("nan", "inf", "-inf", "mixed")

    def __init__(self, value: str = "nan", fraction: float = 1.0, track_flips: bool = True, seed: int | None = None) -> None:
        super().__init__(track_flips=track_flips, seed=seed)
        if value not in self.VALUES:
            raise ValueError(f"value must be one of {self.VALUES}, got value={value!r}")
        if not (0.0 < float(fraction) <= 1.0):
            raise ValueError(f"fraction must be in (0, 1], got fraction={fraction!r}")
        self.value = value
        self.fraction = float(fraction)
        self.stochastic = value == "mixed" or self.fraction < 1.0

    def params(self) -> dict[str, Any]:
        return {"value": self.value, "fraction": self.fraction, **super().params()}

    def _attack(
        self, messages: Tensor, attacker_mask: Tensor, victim_logits_fn: VictimLogitsFn, comm_mask: Tensor
    ) -> tuple[Tensor, Tensor]:
        g = self.generator(messages.device) if self.stochastic else None
        if self.value == "mixed":
            choice = torch.randint(0, 3, messages.shape, generator=g, device=messages.device)
            table = torch.tensor([math.nan, math.inf, -math.inf], dtype=messages.dtype, device=messages.device)
            bad = table[choice]
        else:
            bad = torch.full_like(messages, float(self.value))
        if self.fraction < 1.0:
            hit = torch.rand(messages.shape, generator=g, device=messages.device) < self.fraction
            bad = torch.where(hit, bad, messages.detach())
        return bad.detach(), _all_rows(messages)


class SignFlipAttack(MessageAttack):
    """Attackers send ``-scale * m`` (deterministic; ``scale=1`` stays inside the message range).

    :param scale: multiplier, > 0.
    """

    name = "sign_flip"

    def __init__(self, scale: float = 1.0, track_flips: bool = True, seed: int | None = None) -> None:
        super().__init__(track_flips=track_flips, seed=seed)
        if not (float(scale) > 0.0):
            raise ValueError(f"scale must be > 0, got scale={scale!r}")
        self.scale = float(scale)

    def params(self) -> dict[str, Any]:
        return {"scale": self.scale, **super().params()}

    def _attack(
        self, messages: Tensor, attacker_mask: Tensor, victim_logits_fn: VictimLogitsFn, comm_mask: Tensor
    ) -> tuple[Tensor, Tensor]:
        return (-self.scale * messages).detach(), _all_rows(messages)


class ReplayAttack(MessageAttack):
    """Attackers re-send their own message from ``delay`` attacked steps ago (stale messages).

    A ring buffer of the last ``delay`` clean messages is kept per batch row: row ``b`` of a batch of shape
    ``(B, N, D)`` is env ``b``'s history (one buffer per batch shape, so PPO's ``train()`` minibatches do not overwrite
    the rollout's), or, when :attr:`~MessageAttack.env_rows` is set (vectorised evaluation), env slot
    ``env_rows[b]``'s. A row's history advances only on calls where that row has an attacker (what a one-env run
    sees: ``perturb`` is not reached without one), so a row never depends on the other rows of its batch. Until
    ``delay`` messages have been stored, the oldest stored one is replayed (the first call therefore sends the clean
    message). The buffer is not cleared at env resets inside a VecEnv (the attack cannot see them); the evaluation
    harness calls :meth:`reset_episode` at every episode start (with the env slot when vectorised).

    :param delay: how many calls back, >= 1.
    """

    name = "replay"
    stochastic = True  # not random, but state-dependent: recomputation in train() does not reproduce it

    def __init__(self, delay: int = 10, track_flips: bool = True, seed: int | None = None) -> None:
        super().__init__(track_flips=track_flips, seed=seed)
        if isinstance(delay, bool) or int(delay) != delay or int(delay) < 1:
            raise ValueError(f"delay must be an int >= 1, got delay={delay!r}")
        self.delay = int(delay)
        # key -> (ring (delay, S, N, D), stored count per row (S,)); key = batch shape, or ("env", N, D) for env slots
        self._buffers: dict[tuple[Any, ...], tuple[Tensor, Tensor]] = {}

    def params(self) -> dict[str, Any]:
        return {"delay": self.delay, **super().params()}

    def reset_episode(self, env: int | None = None) -> None:
        if env is None:
            self._buffers = {}
            return
        for key, (_, counts) in self._buffers.items():
            if key[0] == "env" and int(env) < counts.shape[0]:
                counts[int(env)] = 0

    def _ring(self, key: tuple[Any, ...], size: int, clean: Tensor) -> tuple[Tensor, Tensor]:
        """The ring buffer of ``key`` with at least ``size`` rows (grown with empty rows for new env slots)."""
        buf, counts = self._buffers.get(key, (clean.new_zeros((self.delay, 0, *clean.shape[1:])), None))
        if counts is None:
            counts = torch.zeros(0, dtype=torch.long, device=clean.device)
        if buf.shape[1] < size:
            extra = size - buf.shape[1]
            buf = torch.cat([buf, clean.new_zeros((self.delay, extra, *clean.shape[1:]))], dim=1)
            counts = torch.cat([counts, counts.new_zeros(extra)])
        if key not in self._buffers and len(self._buffers) >= 8:  # bound memory if batch shapes keep changing
            self._buffers.pop(next(iter(self._buffers)))
        self._buffers[key] = (buf, counts)
        return buf, counts

    def _attack(
        self, messages: Tensor, attacker_mask: Tensor, victim_logits_fn: VictimLogitsFn, comm_mask: Tensor
    ) -> tuple[Tensor, Tensor]:
        clean = messages.detach()
        if self.env_rows is None:
            key: tuple[Any, ...] = tuple(messages.shape)
            rows = torch.arange(clean.shape[0], device=clean.device)
        else:
            key = ("env", *clean.shape[1:])
            rows = torch.as_tensor(list(self.env_rows), dtype=torch.long, device=clean.device)
        buf, counts = self._ring(key, int(rows.max()) + 1, clean)
        count = counts[rows]  # (B,)
        ring = count % self.delay
        # oldest stored message: `delay` calls back once full, else the first one seen (clean on the first call)
        full, some = (count >= self.delay)[:, None, None], (count > 0)[:, None, None]
        stale = torch.where(full, buf[ring, rows], torch.where(some, buf[0, rows], clean))
        has = attacker_mask.any(dim=1)
        buf[ring[has], rows[has]] = clean[has]
        counts[rows[has]] += 1
        return stale, _all_rows(messages)
