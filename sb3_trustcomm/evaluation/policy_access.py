"""What the evaluation reads from a policy: its attack slot, its trust threshold and its trust scores.

Our :class:`~sb3_trustcomm.policies.CommActorCriticPolicy` provides all of it as public attributes: ``attack`` /
``set_attack(...)``, ``eta_trust`` (None without TrustNet) and ``trust_scores`` (per-sender ``eta_j`` of the last
forward pass, None without TrustNet). Any other policy (a plain SB3 one, a test double) is evaluated with what it has:
without ``set_attack`` it cannot be attacked, without ``trust_scores`` there are no detection metrics.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

__all__ = ["check_attack_fits", "get_policy_attack", "policy_eta_trust", "policy_trust_scores"]


def _policy_of(model: Any) -> Any:
    return getattr(model, "policy", model)


def get_policy_attack(policy: Any) -> Any:
    """``policy.attack`` (None if the policy has no attack slot)."""
    return getattr(policy, "attack", None)


def _set_policy_attack(policy: Any, attack: Any) -> None:
    setter = getattr(policy, "set_attack", None)
    if setter is None:
        if attack is None:
            return
        raise TypeError(f"{type(policy).__name__} has no set_attack(...): it cannot be evaluated under a message attack")
    setter(attack)


def check_attack_fits(model: Any, attack: Any) -> None:
    """Attach ``attack`` to ``model``'s policy and put the previous one back: raises, before any episode is played,
    what the evaluation would raise at its start (``MissingModuleError``: the attack needs modules the policy lacks,
    e.g. ``adaptive_pgd`` on MAGIC; ``TypeError``: the policy has no attack slot)."""
    policy = _policy_of(model)
    previous = get_policy_attack(policy)
    try:
        _set_policy_attack(policy, attack)
    finally:
        _set_policy_attack(policy, previous)


def policy_eta_trust(policy: Any) -> float | None:
    """``policy.eta_trust`` as a float, or None for a policy without a trust gate."""
    value = getattr(policy, "eta_trust", None)
    return None if value is None else float(value)


def policy_trust_scores(policy: Any, n_agents: int, all_rows: bool = False) -> np.ndarray | None:
    """First batch row of ``policy.trust_scores`` (per-sender ``eta_j`` of the last forward pass), ``(N,)`` float64;
    with ``all_rows`` every row, ``(B, N)`` (the vectorised evaluation: one row per env).

    :return: None when the policy has no trust scores
    :raises ValueError: when ``trust_scores`` is not ``(B, N)`` with ``N = n_agents``
    """
    scores = getattr(policy, "trust_scores", None)
    if scores is None:
        return None
    arr = scores.detach().cpu().double().numpy() if isinstance(scores, torch.Tensor) else np.asarray(scores, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != n_agents:
        raise ValueError(f"{type(policy).__name__}.trust_scores must have shape (B, N={n_agents}), got {tuple(arr.shape)}")
    return arr if all_rows else arr[0]
