"""Reusing the rollout's attacked messages in ``train()`` instead of re-running the attack on every minibatch.

SB3 recomputes the whole forward pass in ``train()``; with an attack attached that includes the attack itself (PGD:
``steps`` forward + backward passes through the victims' policies per minibatch and epoch, 47-70 % of PGD-on
training time, issue 12). With ``TrustCommPPO(reuse_attack_messages=True)``:

* the rollout buffer (:class:`SentMessageRolloutBuffer`) stores, next to every observation, the messages the
  policy's rollout forward actually sent (``policy.rollout_sent``, ``(N, D)`` per env) and whether an attack was
  attached on that step;
* ``train()`` swaps the policy's attack for :class:`ReplaySentMessages`, which hands back those stored messages for
  the minibatch's attacker rows: the value is exactly the rollout's (so the first minibatch's PPO ratio is exactly 1,
  for every attack, also the random ones that a re-run could not reproduce), the gradient flows to the clean message
  straight through (``sent + (m - stopgrad(m))``), as PGD's own ``m + stopgrad(m_adv - m)`` does.

The policy therefore learns from the messages that were really sent when the actions were taken (the attack is part
of the environment); the re-run alternative evaluated later minibatches against messages re-optimised for the
updated policy. Steps without an attack (a clean rollout) are not replayed, so clean training is unchanged.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch as th
from stable_baselines3.common.buffers import DictRolloutBuffer
from stable_baselines3.common.type_aliases import TensorDict

__all__ = ["ReplaySentMessages", "SentMessageRolloutBuffer", "SentRolloutBufferSamples"]


class SentRolloutBufferSamples(NamedTuple):
    """SB3's ``DictRolloutBufferSamples`` plus the rollout's sent messages."""

    observations: TensorDict
    actions: th.Tensor
    old_values: th.Tensor
    old_log_prob: th.Tensor
    advantages: th.Tensor
    returns: th.Tensor
    sent_messages: th.Tensor  # (batch, N, D); rows of steps without an attack are unused
    sent_valid: th.Tensor  # (batch,) bool: an attack was attached on that step


class SentMessageRolloutBuffer(DictRolloutBuffer):
    """``DictRolloutBuffer`` that also keeps the messages sent on every step (see the module docstring).

    :param sent_source: called in :meth:`add` right after SB3's rollout forward; returns the sent messages
        ``(n_envs, N, D)`` of that forward (a tensor or array) or None when no attack was attached.
    """

    def __init__(self, *args: Any, sent_source: Any = None, **kwargs: Any) -> None:
        self.sent_source = sent_source
        self.sent_messages: np.ndarray | None = None
        self.sent_valid = np.zeros(0, dtype=bool)
        super().__init__(*args, **kwargs)

    @property
    def has_sent(self) -> bool:
        """True if any step of the stored rollout was collected under an attack."""
        return self.sent_messages is not None and bool(self.sent_valid.any())

    def reset(self) -> None:
        super().reset()
        self.sent_messages = None  # allocated at the first attacked step (the message size comes from the policy)
        self.sent_valid = np.zeros((self.buffer_size, self.n_envs), dtype=bool)

    def add(self, *args: Any, **kwargs: Any) -> None:  # type: ignore[override]
        pos = self.pos
        sent = self.sent_source() if self.sent_source is not None else None
        super().add(*args, **kwargs)
        if sent is None:
            return
        sent = sent.detach().cpu().numpy() if isinstance(sent, th.Tensor) else np.asarray(sent)
        if self.sent_messages is None:
            self.sent_messages = np.zeros((self.buffer_size, *sent.shape), dtype=np.float32)
        self.sent_messages[pos] = sent
        self.sent_valid[pos] = True

    def get(self, batch_size: int | None = None):  # type: ignore[override]
        if not self.generator_ready:
            if self.sent_messages is not None:
                self.sent_messages = self.swap_and_flatten(self.sent_messages)
            self.sent_valid = self.sent_valid.swapaxes(0, 1).reshape(-1)
        yield from super().get(batch_size)

    def _get_samples(self, batch_inds: np.ndarray, env: Any = None) -> SentRolloutBufferSamples:  # type: ignore[override]
        base = super()._get_samples(batch_inds, env)
        if self.sent_messages is not None:
            sent = self.to_torch(self.sent_messages[batch_inds])
        else:
            sent = th.zeros((len(batch_inds), 0, 0), device=self.device)
        valid = th.as_tensor(self.sent_valid[batch_inds], device=self.device)
        return SentRolloutBufferSamples(*base, sent_messages=sent, sent_valid=valid)


class ReplaySentMessages:
    """An attack stand-in for ``train()``: returns the stored rollout messages for the current minibatch.

    :meth:`load` sets the minibatch's ``(B, N, D)`` messages and ``(B,)`` validity; :meth:`perturb` (the attack
    contract) returns them where valid and finite, with the gradient passed straight through to the clean messages,
    and the clean messages elsewhere. Only attacker rows of the result are used by the network.
    """

    name = "replay_sent"
    recording = False

    def __init__(self) -> None:
        self._sent: th.Tensor | None = None
        self._valid: th.Tensor | None = None

    def load(self, sent: th.Tensor, valid: th.Tensor) -> None:
        self._sent, self._valid = sent, valid

    def perturb(self, messages: th.Tensor, attacker_mask: th.Tensor, victim_logits_fn: Any, comm_mask: th.Tensor):
        if self._sent is None or self._valid is None or self._sent.shape != messages.shape:
            raise RuntimeError("ReplaySentMessages.perturb called without the minibatch's stored messages")
        sent = self._sent.to(messages.dtype)
        through = sent + (messages - messages.detach())  # value: exactly sent (x - x == 0); gradient: identity
        return th.where(self._valid[:, None, None], th.where(th.isfinite(sent), through, sent), messages)
