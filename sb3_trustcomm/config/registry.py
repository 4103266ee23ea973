"""What a config may name: methods, learners, zoo keys, and the algorithms, policies, attacks and envs behind them.

Also the introspection that turns those classes into the sets of accepted keyword arguments (constructor signatures along
the MRO, a comm network's ``config_defaults``, the attack registry, an env's ``default_config()``).
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Mapping
from typing import Any

__all__ = [
    "ATTACK_CALLBACK_NAMES",
    "LEARNERS",
    "METHODS",
    "POLICY_TO_METHOD",
    "RESERVED_ALGO_KEYS",
    "UNSUPPORTED_ZOO_KEYS",
    "ZOO_KEYS",
    "algo_class",
    "env_default_config",
    "policy_class",
]

#: method name -> policy alias (accepted by TrustCommPPO / TrustCommA2C)
METHODS: dict[str, str] = {
    "trustcomm": "TrustCommPolicy",
    "magic": "MagicPolicy",
    "ic3net": "IC3NetPolicy",
    "nocomm": "NoCommPolicy",
    "ame": "AMEPolicy",
}
POLICY_TO_METHOD = {v: k for k, v in METHODS.items()}
LEARNERS = ("ppo", "a2c")

#: dotted names under which the attack callback may appear in ``callback``
ATTACK_CALLBACK_NAMES = ("sb3_trustcomm.callbacks.AttackCallback", "sb3_trustcomm.AttackCallback")

#: keys consumed by rl-zoo itself (not passed to the algorithm)
ZOO_KEYS = {"n_timesteps", "n_envs", "policy", "policy_kwargs", "env_kwargs", "callback", "monitor_kwargs", "normalize"}
#: zoo keys we deliberately do not support (image stacking, wrappers around a Dict multi-agent env)
UNSUPPORTED_ZOO_KEYS = {"frame_stack", "env_wrapper", "vec_env_wrapper", "noise_type", "noise_std", "replay_buffer_class"}
#: constructor arguments a config may not set (the CLI owns them)
RESERVED_ALGO_KEYS = {"self", "policy", "env", "seed", "tensorboard_log", "verbose", "_init_setup_model", "device"}

# Known attack names and their parameters (used when sb3_trustcomm.attacks is not importable yet).
_FALLBACK_ATTACKS: dict[str, set[str]] = {
    "pgd": {"epsilon", "alpha", "steps", "beta", "random_start", "targets"},
    "gaussian": {"sigma", "std", "clip"},
    "uniform": {"epsilon", "low", "high"},
    "constant": {"value"},
    "huge": {"value", "scale"},
    "nan": {"value", "kind"},
    "inf": {"value", "sign"},
    "replay": {"delay", "buffer_size", "lag"},
    "sign_flip": {"scale"},
}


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


def algo_class(learner: str) -> type:
    """The algorithm class for a learner name (``ppo`` or ``a2c``)."""
    if learner == "ppo":
        from sb3_trustcomm.ppo_trustcomm import TrustCommPPO

        return TrustCommPPO
    if learner == "a2c":
        from sb3_trustcomm.a2c_trustcomm import TrustCommA2C

        return TrustCommA2C
    raise ValueError(f"unknown learner {learner!r}; expected one of {LEARNERS}")


def _algo_keys(learner: str) -> set[str]:
    try:
        names = _init_params(algo_class(learner))
    except ImportError:
        names = None
    if names is None:
        from stable_baselines3 import A2C, PPO

        names = (_init_params(PPO if learner == "ppo" else A2C) or set()) | {"tom_coef", "trust_coef", "recon_coef"}
    return names - RESERVED_ALGO_KEYS


def policy_class(policy: str) -> type | None:
    """Resolve a policy alias or dotted path; None if the policies module is not importable."""
    if "." in policy:
        module, _, name = policy.rpartition(".")
        return getattr(importlib.import_module(module), name)
    try:
        policies = importlib.import_module("sb3_trustcomm.policies")
    except ImportError:
        return None
    return getattr(policies, policy, None)


def _policy_params(pcls: type | None) -> tuple[set[str] | None, dict[str, Any]]:
    """Accepted policy kwargs (constructor args + the comm network's ``config_defaults``) and those defaults."""
    if pcls is None:
        return None, {}
    network = getattr(pcls, "network_class", None)
    defaults = dict(getattr(network, "config_defaults", {}) or {})
    names: set[str] = set(defaults)
    for klass in pcls.__mro__:
        if "__init__" in vars(klass):
            sig = inspect.signature(klass.__init__)
            names.update(p.name for p in sig.parameters.values() if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL))
            if not any(p.kind == p.VAR_KEYWORD for p in sig.parameters.values()):
                break
    if not defaults and any(
        p.kind == p.VAR_KEYWORD for p in inspect.signature(pcls.__init__).parameters.values()
    ):  # open-ended and not introspectable
        return None, {}
    return names - {"self", "observation_space", "action_space", "lr_schedule"}, defaults


def _attack_registry() -> dict[str, set[str] | None]:
    """Attack name -> accepted parameter names (None = not introspectable)."""
    try:
        registry = importlib.import_module("sb3_trustcomm.attacks.registry")
    except ImportError:
        return dict(_FALLBACK_ATTACKS)
    table = None
    for attr in ("ATTACKS", "REGISTRY", "_REGISTRY", "ATTACK_REGISTRY"):
        table = getattr(registry, attr, None)
        if isinstance(table, Mapping):
            break
    if not isinstance(table, Mapping):
        names = getattr(registry, "available_attacks", None)
        if callable(names):
            return dict.fromkeys(names(), None)
        return dict(_FALLBACK_ATTACKS)
    out: dict[str, set[str] | None] = {"none": set(), "clean": set()}
    for name, value in table.items():
        cls = value[0] if isinstance(value, tuple) else value
        out[name] = _init_params(cls) if isinstance(cls, type) else None
    return out


def _ensure_envs_registered() -> None:
    for module in ("sb3_trustcomm.envs",):
        try:
            importlib.import_module(module)
        except ImportError:
            pass
    try:
        from sb3_trustcomm.envs.toy import register_toy

        register_toy()
    except ImportError:
        pass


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
