"""Attacks by name: ``make_attack("pgd", epsilon=0.2, beta=0.3)``.

Names (``available_attacks()``)::

    pgd        PGDAttack(epsilon, alpha, steps, beta, beta_reduce, random_start)
    adaptive_pgd  AdaptivePGDAttack(epsilon, steps, alpha, restarts, penalty, margin, threat_model, objective, gate,
               gate_temperature)                      white-box: needs TrustNet + ToM (TrustComm policies)
    mimic      MimicAttack(epsilon, rounds, candidates, jitter, threat_model, objective, gate, gate_temperature)
    selective  SelectiveAttack(epsilon, steps, alpha, restarts, penalty, margin, block_steps, threat_model, ...)
    hybrid     HybridAttack(same parameters as selective)   block-or-steer per attacker, 40 steps x 4 restarts
    ablation_trigger  AblationTriggerAttack(same parameters as adaptive_pgd)   against TrustCommRobust's sender ablation
    worst_case WorstCaseEnsemble(epsilon)   per-episode worst case over a fixed list; played by the evaluation harness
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
import numbers
import types
import typing
from collections.abc import Mapping
from typing import Any

import numpy as np

from sb3_trustcomm.attacks.adaptive import AdaptivePGDAttack
from sb3_trustcomm.attacks.base import MessageAttack
from sb3_trustcomm.attacks.ensemble import WorstCaseEnsemble
from sb3_trustcomm.attacks.hybrid import HybridAttack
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
from sb3_trustcomm.attacks.trigger import AblationTriggerAttack

__all__ = [
    "ATTACK_REGISTRY",
    "NO_ATTACK",
    "AttackLike",
    "available_attacks",
    "check_param_types",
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
    "hybrid": (HybridAttack, {}),
    "ablation_trigger": (AblationTriggerAttack, {}),
    "worst_case": (WorstCaseEnsemble, {}),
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


_TYPE_WORDS = {float: "a float (a real number)", int: "an int", bool: "a bool (true/false)", str: "a string"}


def _accepts(kind: Any, value: Any) -> bool:
    """Whether ``value`` has the constructor annotation's type (``float`` takes ints, no type takes a bool but
    ``bool``; numpy scalars count as their Python type)."""
    if kind is Any or kind is inspect.Parameter.empty:
        return True
    if typing.get_origin(kind) in (typing.Union, types.UnionType):
        return any(_accepts(k, value) for k in typing.get_args(kind))
    if kind is type(None):
        return value is None
    if kind is bool:
        return isinstance(value, bool | np.bool_)
    if isinstance(value, bool | np.bool_):
        return False
    if kind is float:
        return isinstance(value, numbers.Real)
    if kind is int:
        return isinstance(value, numbers.Integral)
    if isinstance(kind, type):
        return isinstance(value, kind)
    return True


def _describe(kind: Any) -> str:
    if typing.get_origin(kind) in (typing.Union, types.UnionType):
        return " or ".join(_describe(k) for k in typing.get_args(kind))
    if kind is type(None):
        return "null"
    return _TYPE_WORDS.get(kind, getattr(kind, "__name__", str(kind)))


def check_param_types(name: str, cls: type[MessageAttack], params: Mapping[str, Any]) -> None:
    """Check every parameter against the type annotation of ``cls.__init__`` (the class of all attacks: a string
    ``epsilon`` is refused by name, never turned into a bare conversion error).

    :raises ValueError: ``attack 'pgd': epsilon must be a float (a real number), got 'abc' (str)``.
    """
    try:
        hints = typing.get_type_hints(cls.__init__)
    except Exception:  # an annotation that cannot be resolved: leave the checks to the constructor
        return
    for key, value in params.items():
        kind = hints.get(key, Any)
        if not _accepts(kind, value):
            raise ValueError(f"attack {name!r}: {key} must be {_describe(kind)}, got {key}={value!r} ({type(value).__name__})")


def make_attack(name: str, **params: Any) -> MessageAttack:
    """Build a registered attack.

    :raises ValueError: for an unknown name (listing the valid ones), naming unknown parameters (listing the
        valid ones), naming a parameter of the wrong type (:func:`check_param_types`); the constructors raise
        ``ValueError`` naming out-of-range values.
    """
    key = str(name).lower().replace("-", "_")
    if key not in ATTACK_REGISTRY:
        raise ValueError(f"unknown attack {name!r}; valid names: {', '.join(available_attacks())}")
    cls, defaults = ATTACK_REGISTRY[key]
    valid = _valid_params(cls)
    unknown = sorted(set(params) - set(valid))
    if unknown:
        raise ValueError(f"attack {key!r} got unknown parameter(s) {unknown}; valid parameters: {', '.join(valid)}")
    check_param_types(key, cls, params)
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
