"""Duck-typed access to a policy's attack slot, trust threshold ``eta_trust`` and per-sender trust scores."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

__all__ = ["get_policy_attack", "policy_eta_trust", "policy_trust_scores"]


def _policy_of(model: Any) -> Any:
    return getattr(model, "policy", model)


def get_policy_attack(policy: Any) -> Any:
    """The attack currently attached to ``policy`` (None if none or unknown)."""
    for name in ("attack", "_attack"):
        value = getattr(policy, name, None)
        if value is not None and callable(getattr(value, "perturb", None)):
            return value
    for module in getattr(policy, "modules", lambda: [])():
        if module is policy:
            continue
        value = module.__dict__.get("_attack")
        if value is not None:
            return value
    return None


def _set_policy_attack(policy: Any, attack: Any) -> None:
    setter = getattr(policy, "set_attack", None)
    if setter is None:
        if attack is None:
            return
        raise TypeError(f"{type(policy).__name__} has no set_attack(...): it cannot be evaluated under a message attack")
    setter(attack)


def policy_eta_trust(policy: Any) -> float | None:
    """The policy's trust threshold ``eta_trust`` (searched on the policy and its sub-modules), or None."""
    value = getattr(policy, "eta_trust", None)
    if isinstance(value, int | float):
        return float(value)
    for module in getattr(policy, "modules", lambda: [])():
        value = getattr(module, "eta_trust", None)
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
    return None


def _as_numpy(x: Any) -> np.ndarray | None:
    if x is None:
        return None
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().float().numpy()
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        return None
    return arr if arr.ndim >= 1 else None


def policy_trust_scores(policy: Any, n_agents: int) -> np.ndarray | None:
    """Per-sender trust ``eta_j`` of the policy's last forward, ``(N,)`` (first batch row), or None.

    Looked up, in order: ``policy.last_trust``; ``policy.last_comm["trust"]`` (our ``CommActorCriticPolicy``);
    ``policy.last_output.trust`` (a ``CommOutput``); the same on
    sub-modules; ``policy.last_stats["trust"]`` / ``["trust_per_sender"]`` (arrays); ``last_stats["trust_<j>"]`` /
    ``["trust_sender_<j>"]`` floats. Shapes ``(N,)``, ``(B, N)`` or receiver x sender ``(B, N, N)`` / ``(N, N)``
    (averaged over receivers that are not the sender) are accepted.
    """
    candidates: list[Any] = [getattr(policy, "last_trust", None), (getattr(policy, "last_comm", None) or {}).get("trust")]
    out = getattr(policy, "last_output", None)
    candidates.append(getattr(out, "trust", None))
    for module in getattr(policy, "modules", lambda: [])():
        if module is not policy:
            candidates.append(module.__dict__.get("last_trust"))
            candidates.append(getattr(module.__dict__.get("last_output"), "trust", None))
    stats = getattr(policy, "last_stats", None) or {}
    candidates += [stats.get("trust"), stats.get("trust_per_sender")]
    for prefix in ("trust_sender_", "trust_"):
        keys = [f"{prefix}{j}" for j in range(n_agents)]
        if all(k in stats for k in keys):
            candidates.append([stats[k] for k in keys])
    for cand in candidates:
        arr = _as_numpy(cand)
        if arr is None:
            continue
        if arr.shape == (n_agents,):
            return arr.astype(np.float64)
        if arr.ndim == 2 and arr.shape == (n_agents, n_agents):
            arr = arr[None]
        if arr.ndim == 2 and arr.shape[1] == n_agents:
            return arr[0].astype(np.float64)
        if arr.ndim == 3 and arr.shape[1:] == (n_agents, n_agents):
            m = arr[0].astype(np.float64)
            off = ~np.eye(n_agents, dtype=bool)
            return np.array([m[:, j][off[:, j]].mean() for j in range(n_agents)])
    return None
