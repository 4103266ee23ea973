"""Auxiliary losses of TrustCommNet (section IV.C of the paper): ToM KL (eq. 4), TrustNet BCE, reconstruction MSE.

Pure torch, no SB3. Every loss is a weighted mean that is exactly ``0`` (with a gradient path, no NaN) when the
weights sum to zero, so an empty batch (no agent has a receiver) is safe.

How a message is read as a distribution (eq. 4). A message ``m`` lies in ``(-1, 1)^D`` (tanh head). We read it as
``D`` independent Bernoulli variables with success probabilities ``p = (1 + m) / 2``. The map ``m -> p`` is a
bijection of ``(-1, 1)`` onto ``(0, 1)``, so ``KL(p(m_j) || q(m_ToM_j)) = 0`` if and only if ``m_ToM_j == m_j``;
the KL of the product distribution is the sum of the ``D`` per-dimension Bernoulli KLs. The target ``p(m_j)`` is
detached: the ToM predictor learns to imitate the message head, the message head is not pulled towards the
predictor (the message head is trained only by the actor-critic loss, as in the paper).
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["PROB_EPS", "message_to_prob", "recon_mse", "tom_kl", "trust_bce", "weighted_mean"]

PROB_EPS = 1e-6
"""Probabilities are clamped to ``[PROB_EPS, 1 - PROB_EPS]`` so logs stay finite."""


def weighted_mean(values: Tensor, weight: Tensor) -> Tensor:
    """Weighted mean ``sum(w * v) / sum(w)`` over all elements; ``0`` (keeping the graph) when ``sum(w) == 0``.

    :param values: any shape
    :param weight: same shape as ``values`` (bool or float, non-negative)
    :return: scalar tensor
    """
    if values.shape != weight.shape:
        raise ValueError(f"values shape {tuple(values.shape)} and weight shape {tuple(weight.shape)} differ")
    weight = weight.to(values.dtype)
    total = weight.sum()
    # where() instead of a Python branch: no host sync, and the 0-weight case is exactly 0 with zero gradients
    numerator = (values * weight).sum()
    return torch.where(total > 0, numerator / total.clamp_min(torch.finfo(values.dtype).tiny), numerator * 0.0)


def message_to_prob(messages: Tensor) -> Tensor:
    """Read messages in ``(-1, 1)`` as Bernoulli probabilities ``p = (1 + m) / 2``, clamped away from 0 and 1.

    :param messages: ``(..., D)``
    :return: ``(..., D)`` probabilities in ``[PROB_EPS, 1 - PROB_EPS]``
    """
    return ((1.0 + messages) * 0.5).clamp(PROB_EPS, 1.0 - PROB_EPS)


def _check_bn(name: str, tensor: Tensor, reference: Tensor) -> None:
    if tensor.shape != reference.shape[:2]:
        raise ValueError(f"{name} must have shape (B, N) = {tuple(reference.shape[:2])}, got {tuple(tensor.shape)}")


def tom_kl(messages: Tensor, predicted: Tensor, weight: Tensor) -> Tensor:
    """ToM loss of eq. 4: ``KL(p(m_j) || q(m_ToM_j))``, weighted mean over senders ``j``.

    :param messages: ``(B, N, D)`` actual messages ``m_j`` in ``(-1, 1)`` (detached here: the target)
    :param predicted: ``(B, N, D)`` ToM-predicted messages ``m_ToM_j`` in ``(-1, 1)``
    :param weight: ``(B, N)`` sender weight, e.g. ``alive & has a receiver`` (bool), or the number of receivers
        ``i != j`` to reproduce the double sum of eq. 4 exactly
    :return: scalar, ``>= 0``; ``0`` iff the predictions equal the messages wherever ``weight > 0``
    """
    if messages.shape != predicted.shape or messages.dim() != 3:
        raise ValueError(
            f"messages and predicted must both be (B, N, D), got {tuple(messages.shape)} and {tuple(predicted.shape)}"
        )
    _check_bn("weight", weight, messages)
    p = message_to_prob(messages.detach())
    q = message_to_prob(predicted)
    kl = p * (torch.log(p) - torch.log(q)) + (1.0 - p) * (torch.log1p(-p) - torch.log1p(-q))
    # clamp_min: the per-element KL is >= 0 mathematically; rounding may give -1e-9
    return weighted_mean(kl.sum(dim=-1).clamp_min(0.0), weight)


def trust_bce(trust: Tensor, is_corrupted: Tensor, weight: Tensor) -> Tensor:
    """TrustNet's self-supervised detection loss: BCE of ``eta_j`` against ``target = not corrupted``.

    :param trust: ``(B, N)`` trust probabilities ``eta_j`` in ``(0, 1)``
    :param is_corrupted: ``(B, N)`` bool, True where sender ``j``'s message was corrupted (target trust 0)
    :param weight: ``(B, N)`` sender weight (bool or float)
    :return: scalar, ``>= 0``
    """
    if trust.dim() != 2:
        raise ValueError(f"trust must be (B, N), got {tuple(trust.shape)}")
    _check_bn("is_corrupted", is_corrupted, trust)
    _check_bn("weight", weight, trust)
    eta = trust.clamp(PROB_EPS, 1.0 - PROB_EPS)
    target = (~is_corrupted.bool()).to(trust.dtype)
    bce = -(target * torch.log(eta) + (1.0 - target) * torch.log1p(-eta))
    return weighted_mean(bce, weight)


def recon_mse(reconstructed: Tensor, target: Tensor, pair_mask: Tensor) -> Tensor:
    """Reconstruction loss of ``f_Rec`` (eq. 3): MSE between receiver ``i``'s reconstruction of sender ``j``'s
    message and ``j``'s clean message, averaged over the message dimension, weighted mean over pairs.

    :param reconstructed: ``(B, N, N, D)`` indexed ``[b, receiver i, sender j]``
    :param target: ``(B, N, D)`` clean sender messages (detached here)
    :param pair_mask: ``(B, N, N)`` pair weight (bool or float), e.g. ``comm_mask``
    :return: scalar, ``>= 0``
    """
    if reconstructed.dim() != 4 or target.dim() != 3:
        raise ValueError(
            f"reconstructed must be (B, N, N, D) and target (B, N, D), got {tuple(reconstructed.shape)} "
            f"and {tuple(target.shape)}"
        )
    b, n, _, d = reconstructed.shape
    if reconstructed.shape != (b, n, n, d) or target.shape != (b, n, d):
        raise ValueError(
            f"shapes do not match: reconstructed {tuple(reconstructed.shape)}, target {tuple(target.shape)} "
            f"(expected (B, N, N, D) and (B, N, D))"
        )
    if pair_mask.shape != (b, n, n):
        raise ValueError(f"pair_mask must have shape {(b, n, n)}, got {tuple(pair_mask.shape)}")
    mse = (reconstructed - target.detach().unsqueeze(1)).pow(2).mean(dim=-1)
    return weighted_mean(mse, pair_mask)
