"""One frozen dataclass of hyper-parameters per communication network (BenchMARL's ``ModelConfig`` pattern).

Every field is JSON-able (int, float, str), so a config round-trips through ``policy_kwargs``, YAML and SB3's saved
``data``. All validation happens in one place, :meth:`CommNetConfig.__post_init__`:

* the type of each value must be the field's type (an int is accepted for a float field and stored as a float; a
  bool is never a number);
* every int field must be ``> 0``;
* a field may add a range or a set of choices through ``field(metadata={"check": (predicate, "what is valid")})``.

:meth:`CommNetConfig.from_kwargs` is the entry point (unknown names raise, listing the valid ones). The networks
read their config as attributes (``self.config.msg_dim``); ``config/`` reads the fields of these classes to check a
YAML file's ``policy_kwargs`` before anything is built.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, TypeVar

from sb3_trustcomm.comm.encoder import ACTIVATIONS
from sb3_trustcomm.comm.scheduler import GUMBEL_NOISE

__all__ = ["CommNetConfig", "MagicConfig", "TrustCommConfig"]

_C = TypeVar("_C", bound="CommNetConfig")
_TYPES = {"int": int, "float": float, "str": str}


def _check(predicate: Callable[[Any], bool], expected: str) -> dict[str, Any]:
    return {"check": (predicate, expected)}


def _choice(*choices: str) -> dict[str, Any]:
    return _check(lambda v: v in choices, f"one of {list(choices)}")


@dataclass(frozen=True)
class CommNetConfig:
    """What every network has: encoder, message head and actor / critic heads."""

    hidden_dim: int = 64  # H, encoder output
    msg_dim: int = 16  # D, message size
    latent_dim: int = 64  # L, per-agent actor latent
    critic_dim: int = 64  # Lv, critic latent
    activation: str = field(default="relu", metadata=_choice(*sorted(ACTIVATIONS)))

    def __post_init__(self) -> None:
        name = type(self).__name__
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            kind = _TYPES[f.type if isinstance(f.type, str) else f.type.__name__]
            if kind is float and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
                object.__setattr__(self, f.name, value)
            if type(value) is not kind:
                raise ValueError(f"{name}: option {f.name!r} must be {kind.__name__}, got {value!r}")
            if kind is int and value <= 0:
                raise ValueError(f"{name}: option {f.name!r} must be > 0, got {value!r}")
            if "check" in f.metadata:
                predicate, expected = f.metadata["check"]
                if not predicate(value):
                    raise ValueError(f"{name}: option {f.name!r} must be {expected}, got {value!r}")

    @classmethod
    def from_kwargs(cls: type[_C], kwargs: Mapping[str, Any]) -> _C:
        """Defaults overridden by ``kwargs``; an unknown name or a bad value raises ``ValueError`` naming it."""
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(kwargs) - set(names))
        if unknown:
            raise ValueError(f"{cls.__name__}: unknown option(s) {unknown}; valid options: {sorted(names)}")
        return cls(**kwargs)

    def to_dict(self) -> dict[str, Any]:
        """``{name: value}``, JSON-able (what SB3 saves as the policy's constructor parameters)."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class MagicConfig(CommNetConfig):
    """MAGIC: hard-attention scheduler + 2 rounds of GAT."""

    sched_hidden: int = 32
    gat_hidden: int = 32  # per head, round 1
    gat_heads: int = 4  # round 1 heads (concatenated); round 2 has 1 head
    gumbel_tau: float = field(default=1.0, metadata=_check(lambda v: v > 0, "a float > 0"))
    gumbel_noise: str = field(default="obs_hash", metadata=_choice(*GUMBEL_NOISE))
    # "learned": the Gumbel scheduler picks G within comm_mask; "complete": G = comm_mask (every agent in range is
    # heard; MAGIC's own setting on Traffic Junction, where its scheduler is disabled)
    graph: str = field(default="learned", metadata=_choice("learned", "complete"))


@dataclass(frozen=True)
class TrustCommConfig(MagicConfig):
    """TrustCommNet: MAGIC + ToM predictor + TrustNet + blocking / reconstruction (eq. 3)."""

    tom_hidden: int = 32  # LSTM hidden size of f_ToM
    trust_hidden: int = 32
    rec_hidden: int = 64
    eta_trust: float = field(default=0.5, metadata=_check(lambda v: 0.0 <= v <= 1.0, "a float in [0, 1]"))
    init_trust: float = field(default=0.9, metadata=_check(lambda v: 0.0 < v < 1.0, "a float in (0, 1)"))
    # share of messages corrupted in TrustNet's self-supervised side pass
    p_corrupt: float = field(default=0.3, metadata=_check(lambda v: 0.0 <= v <= 1.0, "a probability in [0, 1]"))
