"""Attacks by name: ``make_attack("pgd", epsilon=0.2, beta=0.3)``.

Names (``available_attacks()``)::

    pgd        PGDAttack(epsilon, alpha, steps, beta, beta_reduce, random_start)
    adaptive_pgd  AdaptivePGDAttack(epsilon, steps, alpha, restarts, penalty, margin, threat_model, objective, gate,
               gate_temperature)                      white-box: needs TrustNet + ToM (TrustComm policies)
    mimic      MimicAttack(epsilon, rounds, candidates, jitter, threat_model, objective, gate, gate_temperature)
    selective  SelectiveAttack(epsilon, steps, alpha, restarts, penalty, margin, block_steps, threat_model, ...)
    gaussian   GaussianNoiseAttack(sigma, clip)
    uniform    UniformNoiseAttack(epsilon, replace, clip)
    constant   ConstantAttack(value)
    huge       HugeValueAttack(value, sign)
    nan        NonFiniteAttack(value="nan", fraction)
    inf        NonFiniteAttack(value="inf", fraction)
    nonfinite  NonFiniteAttack(value, fraction)
    replay     ReplayAttack(delay)
    sign_flip  SignFlipAttack(scale)

Every attack also takes ``track_flips`` and ``seed``. Aliases: ``none``/``clean`` give ``None`` (no attack).
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from typing import Any

from sb3_trustcomm.attacks.adaptive import AdaptivePGDAttack
from sb3_trustcomm.attacks.base import MessageAttack
from sb3_trustcomm.attacks.mimic import MimicAttack, SelectiveAttack
from sb3_trustcomm.attacks.noise import (
    ConstantAttack,
    GaussianNoiseAttack,
    HugeValueAttack,
    NonFiniteAttack,
    ReplayAttack,
    SignFlipAttack,
    UniformNoiseAttack,
)
from sb3_trustcomm.attacks.pgd import PGDAttack

__all__ = [
    "ATTACK_REGISTRY",
    "NO_ATTACK",
    "AttackLike",
    "available_attacks",
    "make_attack",
    "register_attack",
    "resolve_attack",
]

# name -> (class, default parameters applied before the user's)
ATTACK_REGISTRY: dict[str, tuple[type[MessageAttack], dict[str, Any]]] = {
    "pgd": (PGDAttack, {}),
    "adaptive_pgd": (AdaptivePGDAttack, {}),
    "mimic": (MimicAttack, {}),
    "selective": (SelectiveAttack, {}),
    "gaussian": (GaussianNoiseAttack, {}),
    "uniform": (UniformNoiseAttack, {}),
    "constant": (ConstantAttack, {}),
    "huge": (HugeValueAttack, {}),
    "nan": (NonFiniteAttack, {"value": "nan"}),
    "inf": (NonFiniteAttack, {"value": "inf"}),
    "nonfinite": (NonFiniteAttack, {}),
    "replay": (ReplayAttack, {}),
    "sign_flip": (SignFlipAttack, {}),
}

NO_ATTACK = ("none", "clean")
"""Names that mean "no attack" (``resolve_attack`` returns None)."""

AttackLike = None | str | MessageAttack | tuple[str, Mapping[str, Any]] | Mapping[str, Any]
"""What ``resolve_attack`` accepts: None, a name, an instance, ``(name, params)`` or ``{"name": ..., "params"/**}``."""


def available_attacks() -> list[str]:
    """Registered attack names, sorted."""
    return sorted(ATTACK_REGISTRY)


def register_attack(name: str, cls: type[MessageAttack], **defaults: Any) -> None:
    """Register a :class:`MessageAttack` subclass under ``name`` (with optional default parameters).

    :raises TypeError: if ``cls`` is not a ``MessageAttack`` subclass.
    :raises ValueError: if ``name`` is already taken.
    """
    if not (isinstance(cls, type) and issubclass(cls, MessageAttack)):
        raise TypeError(f"cls must be a MessageAttack subclass, got {cls!r}")
    if name in ATTACK_REGISTRY or name in NO_ATTACK:
        raise ValueError(f"attack name {name!r} is already registered")
    ATTACK_REGISTRY[name] = (cls, dict(defaults))


def _valid_params(cls: type[MessageAttack]) -> list[str]:
    sig = inspect.signature(cls.__init__)
    return [p for p in sig.parameters if p != "self"]


def make_attack(name: str, **params: Any) -> MessageAttack:
    """Build a registered attack.

    :raises ValueError: for an unknown name (listing the valid ones), or naming unknown parameters (listing the
        valid ones); the constructors raise ``ValueError`` naming out-of-range values.
    """
    key = str(name).lower().replace("-", "_")
    if key not in ATTACK_REGISTRY:
        raise ValueError(f"unknown attack {name!r}; valid names: {', '.join(available_attacks())}")
    cls, defaults = ATTACK_REGISTRY[key]
    valid = _valid_params(cls)
    unknown = sorted(set(params) - set(valid))
    if unknown:
        raise ValueError(f"attack {key!r} got unknown parameter(s) {unknown}; valid parameters: {', '.join(valid)}")
    return cls(**{**defaults, **params})


def resolve_attack(spec: AttackLike) -> MessageAttack | None:
    """Turn any :data:`AttackLike` into an attack instance (or ``None`` for no attack).

    Accepted: ``None``; ``"none"``/``"clean"``; a registered name; a :class:`MessageAttack` (returned as is);
    ``(name, params)``; a mapping ``{"name": name, "params": {...}}`` or ``{"name": name, **params}``.

    :raises TypeError: for any other type.
    """
    if spec is None:
        return None
    if isinstance(spec, MessageAttack):
        return spec
    if isinstance(spec, str):
        return None if spec.lower() in NO_ATTACK else make_attack(spec)
    if isinstance(spec, tuple) and len(spec) == 2 and isinstance(spec[0], str):
        name, params = spec
        if spec[0].lower() in NO_ATTACK:
            return None
        return make_attack(name, **dict(params or {}))
    if isinstance(spec, Mapping):
        if "name" not in spec:
            raise ValueError(f"attack mapping needs a 'name' key, got keys {sorted(spec)}")
        rest = {k: v for k, v in spec.items() if k != "name"}
        params = dict(rest.pop("params", None) or {})
        params.update(rest)
        if str(spec["name"]).lower() in NO_ATTACK:
            return None
        return make_attack(spec["name"], **params)
    raise TypeError(
        f"attack must be None, a name, a MessageAttack, (name, params) or a mapping with 'name', got {type(spec).__name__}"
    )
