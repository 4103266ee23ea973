"""One frozen dataclass of hyper-parameters per communication network (BenchMARL's ``ModelConfig`` pattern).

Every field is JSON-able (int, float, str), so a config round-trips through ``policy_kwargs``, YAML and SB3's saved
``data``. All validation happens in one place, :meth:`CommNetConfig.__post_init__`:

* the type of each value must be the field's type (an int is accepted for a float field and stored as a float; a
  bool is never a number);
* every int field must be ``> 0``;
* a field may add a range or a set of choices through ``field(metadata={"check": (predicate, "what is valid")})``.

:meth:`CommNetConfig.from_kwargs` is the entry point (unknown names raise, listing the valid ones);
:func:`from_sb3_kwargs` first turns SB3's ``activation_fn`` / ``net_arch`` into these fields where they mean the same.
The networks read their config as attributes (``self.config.msg_dim``); ``config/`` reads the fields of these
classes to check a YAML file's ``policy_kwargs`` before anything is built.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, TypeVar

from sb3_trustcomm.comm.encoder import ACTIVATIONS
from sb3_trustcomm.comm.gat import ADJ_GRADIENTS
from sb3_trustcomm.comm.scheduler import GUMBEL_NOISE

__all__ = [
    "SB3_POLICY_KWARGS",
    "CommNetConfig",
    "MagicConfig",
    "TrustCommConfig",
    "TrustCommRobustConfig",
    "from_sb3_kwargs",
]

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
    # how the GAT rounds differentiate the learned G in training (same forward pass; sb3_trustcomm/comm/gat.py):
    # "marginal" (every in-range edge gets the effect of opening / closing it, renormalised) or "masked" (MAGIC's
    # reference: a gain on open edges, nothing on closed ones, which let the graph close for good:
    # docs/notes/learned-scheduler.md, the default by that measurement)
    sched_gradient: str = field(default="marginal", metadata=_choice(*ADJ_GRADIENTS))
    # price on open gates in training: a softplus prior toward closed gates, gradient only (scheduler.py edge_price)
    sched_cost: float = field(default=0.0, metadata=_check(lambda v: v >= 0, "a float >= 0"))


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


@dataclass(frozen=True)
class TrustCommRobustConfig(TrustCommConfig):
    """TrustComm with a bound on what a trusted sender can make a receiver believe, and message dropout in training
    (:mod:`sb3_trustcomm.policies.robust`)."""

    # l_inf radius around the ToM prediction m_ToM_j (from j's observed pose history) onto which every received
    # message is projected before TrustNet and the GAT read it; 2.0 (the box's diameter) bounds nothing
    tom_radius: float = field(default=0.5, metadata=_check(lambda v: 0.0 < v <= 2.0, "a float in (0, 2]"))
    # share of senders blocked at random (hashed per observation) in the training passes (rollout forward and
    # train()), never when acting (predict) or under evaluation
    message_dropout: float = field(default=0.0, metadata=_check(lambda v: 0.0 <= v < 1.0, "a probability in [0, 1)"))
    # when acting greedily: "fallback" ablates each other sender in turn (blocked, as TrustNet blocks) and a receiver
    # whose greedy action any single sender decides acts as with every sender blocked (robust.sender_ablation_actions:
    # against one attacker its action is one of two the attacker's message cannot change); "off" acts on the pass
    sender_ablation: str = field(default="off", metadata=_choice("off", "fallback"))


#: SB3's ``policy_kwargs`` that :func:`from_sb3_kwargs` maps onto the fields of :class:`CommNetConfig`
SB3_POLICY_KWARGS = ("activation_fn", "net_arch")
_NET_ARCH_HELP = (
    "these networks have an encoder of hidden_dim units, then communication, then an actor of one layer of latent_dim "
    "units and a critic of two layers of critic_dim units: set latent_dim / critic_dim / hidden_dim, or give "
    "net_arch=dict(pi=[latent_dim], vf=[critic_dim, critic_dim])"
)


def _activation_name(value: Any) -> str:
    """``nn.ReLU`` (the class, or the string ``"nn.ReLU"`` / ``"torch.nn.ReLU"`` / ``"ReLU"``) -> ``"relu"``."""
    if isinstance(value, type):
        for name, cls in ACTIVATIONS.items():
            if value is cls:
                return name
    elif isinstance(value, str):
        name = value.removeprefix("torch.").removeprefix("nn.").lower()
        if name in ACTIVATIONS:
            return name
    shown = getattr(value, "__name__", value)
    raise ValueError(
        f"activation_fn={shown!r} is not one of these networks' activations; use activation: one of "
        f"{sorted(ACTIVATIONS)} (activation_fn nn.ReLU / nn.Tanh / nn.ELU / nn.GELU map onto it)"
    )


def _net_arch_sizes(value: Any) -> dict[str, int]:
    """SB3's ``net_arch`` -> ``{latent_dim, critic_dim}`` where it describes these heads exactly, else ValueError."""

    def sizes(v: Any) -> list[int] | None:
        ok = isinstance(v, (list, tuple)) and all(isinstance(n, int) and not isinstance(n, bool) and n > 0 for n in v)
        return list(v) if ok else None

    if isinstance(value, dict) and value and set(value) <= {"pi", "vf"}:
        out: dict[str, int] = {}
        pi, vf = sizes(value.get("pi", [0])), sizes(value.get("vf", [0, 0]))
        if "pi" in value:
            if pi is None or len(pi) != 1:
                raise ValueError(f"net_arch pi={value['pi']!r}: the actor is one layer; {_NET_ARCH_HELP}")
            out["latent_dim"] = pi[0]
        if "vf" in value:
            if vf is None or len(vf) != 2 or vf[0] != vf[1]:
                raise ValueError(f"net_arch vf={value['vf']!r}: the critic is two equal layers; {_NET_ARCH_HELP}")
            out["critic_dim"] = vf[0]
        return out
    raise ValueError(f"net_arch={value!r} does not describe these networks; {_NET_ARCH_HELP}")


def from_sb3_kwargs(kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """``kwargs`` with SB3's ``activation_fn`` and ``net_arch`` replaced by the fields they mean here.

    ``activation_fn=nn.ReLU`` -> ``activation="relu"`` (any of :data:`ACTIVATIONS`); ``net_arch=dict(pi=[L],
    vf=[Lv, Lv])`` -> ``latent_dim=L, critic_dim=Lv`` (either key alone maps its half). Anything these networks do
    not have (a two-layer actor, a shared list ``[64, 64]``, another activation) raises ``ValueError`` naming the
    SB3 key and the keys to use, as does a value that contradicts the same field given directly.
    """
    out = {k: v for k, v in kwargs.items() if k not in SB3_POLICY_KWARGS}
    mapped: dict[str, tuple[str, Any]] = {}
    if "activation_fn" in kwargs:
        mapped["activation"] = ("activation_fn", _activation_name(kwargs["activation_fn"]))
    if "net_arch" in kwargs:
        mapped.update({k: ("net_arch", v) for k, v in _net_arch_sizes(kwargs["net_arch"]).items()})
    for field_name, (sb3_key, value) in mapped.items():
        if field_name in out and out[field_name] != value:
            raise ValueError(f"{sb3_key} means {field_name}={value!r} but {field_name}={out[field_name]!r} is also given")
        out[field_name] = value
    return out
