"""What a config may name: methods, learners, zoo keys, and the algorithms, policies, attacks and envs behind them.

Also the introspection that turns those classes into the sets of accepted keyword arguments (constructor signatures along
the MRO, a comm network's config dataclass, the attack registry, an env's ``default_config()``).
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
from typing import Any

from sb3_trustcomm.a2c_trustcomm import TrustCommA2C
from sb3_trustcomm.attacks.registry import ATTACK_REGISTRY, NO_ATTACK
from sb3_trustcomm.envs.toy import register_toy
from sb3_trustcomm.policies import POLICY_ALIASES
from sb3_trustcomm.policies.configs import CommNetConfig
from sb3_trustcomm.ppo_trustcomm import TrustCommPPO

__all__ = [
    "ATTACK_CALLBACK_NAMES",
    "GRAPH_VARIANTS",
    "LEARNERS",
    "METHODS",
    "METHOD_LABELS",
    "POLICY_TO_METHOD",
    "RESERVED_ALGO_KEYS",
    "UNSUPPORTED_ZOO_KEYS",
    "ZOO_KEYS",
    "algo_class",
    "base_method",
    "env_default_config",
    "method_of",
    "policy_class",
]

#: method name -> policy alias (accepted by TrustCommPPO / TrustCommA2C)
METHODS: dict[str, str] = {
    "trustcomm": "TrustCommPolicy",
    "magic": "MagicPolicy",
    "ic3net": "IC3NetPolicy",
    "nocomm": "NoCommPolicy",
    "ame": "AMEPolicy",
    "trustcomm_robust": "TrustCommRobustPolicy",
    "trustcomm_complete": "TrustCommPolicy",
    "magic_complete": "MagicPolicy",
}
#: method -> (the method it is a variant of, the ``policy_kwargs.graph`` it fixes). ``trustcomm`` and ``magic`` are the
#: paper's architectures, the learned Gumbel scheduler (the config default, ``graph: learned``); their complete-graph
#: variants (every pair in comm range talks) are ablations with method keys of their own, so that no table, record or
#: checkpoint folder calls a complete-graph cell by the paper's name. The method of a config or a model follows from
#: its policy and its graph (:func:`method_of`), and ``--method`` / a campaign's method key must agree with it.
GRAPH_VARIANTS: dict[str, tuple[str, str]] = {
    "trustcomm_complete": ("trustcomm", "complete"),
    "magic_complete": ("magic", "complete"),
}
#: policy alias -> its method (the base method: the variants of :data:`GRAPH_VARIANTS` share their base's policy)
POLICY_TO_METHOD = {v: k for k, v in METHODS.items() if k not in GRAPH_VARIANTS}
#: method name -> the name tables and figures print
METHOD_LABELS: dict[str, str] = {
    "trustcomm": "TrustComm",
    "magic": "MAGIC",
    "ic3net": "IC3Net",
    "nocomm": "NoComm",
    "ame": "AME",
    "trustcomm_robust": "TrustCommRobust",
    "trustcomm_complete": "TrustComm (complete graph)",
    "magic_complete": "MAGIC (complete graph)",
}
LEARNERS = ("ppo", "a2c")

#: dotted names under which the attack callback may appear in ``callback``
ATTACK_CALLBACK_NAMES = ("sb3_trustcomm.callbacks.AttackCallback", "sb3_trustcomm.AttackCallback")

#: keys consumed by rl-zoo itself or by our env construction (not passed to the algorithm)
ZOO_KEYS = {
    "n_timesteps", "n_envs", "policy", "policy_kwargs", "env_kwargs", "callback", "monitor_kwargs", "normalize", "backend",
    "recipe",
}  # fmt: skip
#: simulator backends an entry may name with ``backend:`` (default highway-env; batched: sb3_trustcomm.batched)
BACKENDS = ("highway-env", "batched")
#: zoo keys we deliberately do not support (image stacking, wrappers around a Dict multi-agent env)
UNSUPPORTED_ZOO_KEYS = {"frame_stack", "env_wrapper", "vec_env_wrapper", "noise_type", "noise_std", "replay_buffer_class"}
#: constructor arguments a config may not set (the CLI owns them)
RESERVED_ALGO_KEYS = {"self", "policy", "env", "seed", "tensorboard_log", "verbose", "_init_setup_model", "device"}


def _init_params(cls: type) -> set[str] | None:
    """Named ``__init__`` parameters along the MRO until one without ``**kwargs``; None if open-ended."""
    names: set[str] = set()
    for klass in cls.__mro__:
        if "__init__" not in vars(klass):
            continue
        try:
            sig = inspect.signature(klass.__init__)
        except (TypeError, ValueError):
            return None
        names.update(
            p.name for p in sig.parameters.values() if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL) and p.name != "self"
        )
        if not any(p.kind == p.VAR_KEYWORD for p in sig.parameters.values()):
            return names
    return None


def method_of(policy: str, graph: str | None = None) -> str:
    """The method of a policy alias (or a dotted path ending in one) and its ``graph``: ``("TrustCommPolicy",
    "complete")`` -> ``"trustcomm_complete"``; ``graph=None`` means the config default (``learned``)."""
    base = POLICY_TO_METHOD[policy.rpartition(".")[2]]
    for variant, (of, fixed) in GRAPH_VARIANTS.items():
        if of == base and graph == fixed:
            return variant
    return base


def base_method(method: str) -> str:
    """The method a graph variant belongs to (``magic_complete`` -> ``magic``); any other method is its own."""
    return GRAPH_VARIANTS[method][0] if method in GRAPH_VARIANTS else method


def algo_class(learner: str) -> type:
    """The algorithm class for a learner name (``ppo`` or ``a2c``)."""
    if learner == "ppo":
        return TrustCommPPO
    if learner == "a2c":
        return TrustCommA2C
    raise ValueError(f"unknown learner {learner!r}; expected one of {LEARNERS}")


def _algo_keys(learner: str) -> set[str]:
    """Constructor arguments of the learner's algorithm that a config may set."""
    names = _init_params(algo_class(learner))
    assert names is not None, f"{algo_class(learner).__name__}.__init__ must name its arguments"
    return names - RESERVED_ALGO_KEYS


def policy_class(policy: str) -> type:
    """Resolve a policy alias (``"TrustCommPolicy"``) or a dotted path.

    :raises ImportError, AttributeError: for a dotted path that does not import
    :raises ValueError: for an unknown alias
    """
    if "." in policy:
        module, _, name = policy.rpartition(".")
        return getattr(importlib.import_module(module), name)
    if policy not in POLICY_ALIASES:
        raise ValueError(f"unknown policy {policy!r}; expected one of {sorted(POLICY_ALIASES)}")
    return POLICY_ALIASES[policy]


def _policy_params(pcls: type) -> tuple[set[str] | None, type[CommNetConfig] | None]:
    """Accepted policy kwargs (the network config's fields + the policy constructor's named arguments) and the
    network's config dataclass, which validates the values; ``(None, None)`` for a policy that is not ours and takes
    ``**kwargs`` (not introspectable)."""
    network = getattr(pcls, "network_class", None)
    config_class = getattr(network, "config_class", None)
    names = {f.name for f in dataclasses.fields(config_class)} if config_class is not None else set()
    for klass in pcls.__mro__:
        if "__init__" in vars(klass):
            sig = inspect.signature(klass.__init__)
            names.update(p.name for p in sig.parameters.values() if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL))
            if not any(p.kind == p.VAR_KEYWORD for p in sig.parameters.values()):
                break
    if config_class is None and any(p.kind == p.VAR_KEYWORD for p in inspect.signature(pcls.__init__).parameters.values()):
        return None, None
    return names - {"self", "observation_space", "action_space", "lr_schedule"}, config_class


def _attack_registry() -> dict[str, set[str] | None]:
    """Attack name -> accepted parameter names (constructor arguments along the MRO; None = not introspectable)."""
    out: dict[str, set[str] | None] = {name: set() for name in NO_ATTACK}
    for name, (cls, _defaults) in ATTACK_REGISTRY.items():
        out[name] = _init_params(cls)
    return out


def _ensure_envs_registered() -> None:
    """Register the gymnasium ids (idempotent). Importing any ``sb3_trustcomm`` module already does: this is for
    callers that look an id up right after a ``gym.registry`` reset, as tests do."""
    import sb3_trustcomm.envs  # noqa: F401  (registers the TrustComm/* driving ids)

    register_toy()


def env_default_config(env_id: str) -> dict[str, Any] | None:
    """The highway-env style ``default_config()`` of a registered env, or None if it has none."""
    import gymnasium as gym

    spec = gym.spec(env_id)
    entry = spec.entry_point
    try:
        if isinstance(entry, str):
            module, _, name = entry.partition(":")
            cls = getattr(importlib.import_module(module), name)
        else:
            cls = entry
        default = getattr(cls, "default_config", None)
        if not callable(default):
            return None
        cfg = dict(default())
    except Exception:  # an env without a class-level default config
        return None
    cfg.update((spec.kwargs or {}).get("config", {}) or {})
    return cfg
