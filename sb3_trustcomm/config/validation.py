"""Validation of one zoo entry, key group by key group, into a :class:`~sb3_trustcomm.config.RunConfig`."""

from __future__ import annotations

import copy
import dataclasses
import difflib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from sb3_trustcomm.config.attack_spec import AttackSpec, parse_attack_spec
from sb3_trustcomm.config.checks import ALGO_CHECKS, POLICY_KWARG_CHECKS, _check, _is_int, _is_number
from sb3_trustcomm.config.errors import ConfigError
from sb3_trustcomm.config.registry import (
    ATTACK_CALLBACK_NAMES,
    BACKENDS,
    LEARNERS,
    POLICY_TO_METHOD,
    RESERVED_ALGO_KEYS,
    UNSUPPORTED_ZOO_KEYS,
    ZOO_KEYS,
    _algo_keys,
    _ensure_envs_registered,
    _policy_params,
    env_default_config,
    method_of,
    policy_class,
)
from sb3_trustcomm.config.run_config import RunConfig
from sb3_trustcomm.policies.configs import SB3_POLICY_KWARGS, from_sb3_kwargs

__all__ = ["validate_entry"]


def _learner_from_path(path: str) -> str:
    stem = Path(path).stem
    for learner in LEARNERS:
        if stem.endswith(f"_{learner}") or stem == learner:
            return learner
    return "ppo"


def _parse_callbacks(source: str, env_id: str, value: Any) -> list[tuple[str, dict[str, Any]]]:
    items = value if isinstance(value, list) else [value]
    out: list[tuple[str, dict[str, Any]]] = []
    for i, item in enumerate(items):
        where = f"{env_id}.callback[{i}]"
        if isinstance(item, str):
            path, kwargs = item, {}
        elif isinstance(item, Mapping) and len(item) == 1:
            path, kwargs = next(iter(item.items()))
            kwargs = kwargs or {}
            if not isinstance(kwargs, Mapping):
                raise ConfigError(source, f"{where}.{path}", kwargs, "callback kwargs must be a mapping")
        else:
            raise ConfigError(source, where, item, "expected 'dotted.Name' or {dotted.Name: {kwargs}}")
        if not isinstance(path, str) or "." not in path:
            raise ConfigError(
                source, where, path, "callback must be a dotted path such as sb3_trustcomm.callbacks.AttackCallback"
            )
        _check_callback_class(source, where, path, kwargs)
        out.append((path, dict(kwargs)))
    return out


def _check_callback_class(source: str, where: str, path: str, kwargs: Mapping[str, Any]) -> None:
    """Import ``path`` now (a typo must not wait until the envs are built) and check its keyword arguments."""
    import importlib
    import inspect

    module_name, _, name = path.rpartition(".")
    try:
        module = importlib.import_module(module_name)
    except ImportError as e:
        raise ConfigError(source, where, path, f"cannot import module {module_name!r}: {e}") from None
    cls = getattr(module, name, None)
    if cls is None:
        names = [n for n in dir(module) if not n.startswith("_") and isinstance(getattr(module, n), type)]
        raise ConfigError(source, where, path, f"module {module_name!r} has no {name!r}{_hint(name, names)}")
    if not callable(cls):
        raise ConfigError(source, where, path, "is not a callback class")
    try:
        params = inspect.signature(cls).parameters
    except (TypeError, ValueError):
        return
    if any(p.kind == p.VAR_KEYWORD for p in params.values()):
        return
    for k, v in kwargs.items():
        if k not in params:
            raise ConfigError(source, f"{where}.{path}.{k}", v, f"unknown argument of {name}{_hint(k, params)}")


def _hint(word: str, choices: Any) -> str:
    close = difflib.get_close_matches(str(word), sorted(map(str, choices)), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _validate_attackers(source: str, key: str, attackers: Any, n_agents: Any) -> None:
    if _is_int(attackers):
        count, indices = attackers, []
        if attackers < 0:
            raise ConfigError(source, key, attackers, "number of attackers must be >= 0")
    elif isinstance(attackers, (list, tuple)) and all(_is_int(a) for a in attackers):
        count, indices = len(attackers), list(attackers)
        if len(set(indices)) != len(indices):
            raise ConfigError(source, key, attackers, "duplicate attacker index")
    else:
        raise ConfigError(source, key, attackers, "expected a count (int) or a list of agent indices")
    if not _is_int(n_agents):
        return
    if count > n_agents:
        raise ConfigError(source, key, attackers, f"more attackers than agents (n_agents={n_agents})")
    bad = [a for a in indices if not 0 <= a < n_agents]
    if bad:
        raise ConfigError(source, key, attackers, f"indices {bad} out of range for n_agents={n_agents}")


def _validate_backend(source: str, env_id: str, backend: Any) -> str:
    """``backend:`` must be one of :data:`BACKENDS`; the batched one only simulates some ids."""
    if backend not in BACKENDS:
        raise ConfigError(source, f"{env_id}.backend", backend, f"expected one of {list(BACKENDS)}")
    if backend == "batched":
        from sb3_trustcomm.batched import BATCHED_ENV_IDS

        if env_id not in BATCHED_ENV_IDS:
            raise ConfigError(
                source, f"{env_id}.backend", backend, f"the batched backend simulates {list(BATCHED_ENV_IDS)} only"
            )
    return str(backend)


def _validate_env_kwargs(source: str, env_id: str, env_kwargs: Any, backend: str = "highway-env") -> None:
    from sb3_trustcomm.envs.config import BATCHED_ONLY_KEYS

    where = f"{env_id}.env_kwargs"
    if not isinstance(env_kwargs, Mapping):
        raise ConfigError(source, where, env_kwargs, "expected a mapping (gym.make kwargs, e.g. {config: {...}})")
    cfg = env_kwargs.get("config", {}) or {}
    if not isinstance(cfg, Mapping):
        raise ConfigError(source, f"{where}.config", cfg, "expected a mapping of env config keys")
    defaults = env_default_config(env_id)
    for k, v in cfg.items():
        if k in BATCHED_ONLY_KEYS and backend != "batched":
            raise ConfigError(source, f"{where}.config.{k}", v, "only supported by the batched backend (backend: batched)")
        if k in BATCHED_ONLY_KEYS:
            continue
        if defaults is not None and k not in defaults:
            raise ConfigError(source, f"{where}.config.{k}", v, f"unknown config key for {env_id}{_hint(k, defaults)}")
    if "n_agents" in cfg and not (_is_int(cfg["n_agents"]) and cfg["n_agents"] >= 1):
        raise ConfigError(source, f"{where}.config.n_agents", cfg["n_agents"], "expected an integer >= 1")
    if cfg.get("attackers") is not None:
        n_agents = cfg.get("n_agents", (defaults or {}).get("n_agents"))
        _validate_attackers(source, f"{where}.config.attackers", cfg["attackers"], n_agents)


def _validate_env_id(source: str, env_id: str) -> None:
    import gymnasium as gym

    _ensure_envs_registered()
    if env_id not in gym.registry:
        ours = [k for k in gym.registry if k.startswith("TrustComm/")] or list(gym.registry)
        raise ConfigError(source, env_id, env_id, f"unknown env id{_hint(env_id, ours)}")


def _validate_algo_keys(source: str, env_id: str, entry: Mapping[str, Any], learner: str) -> None:
    algo_keys = _algo_keys(learner)
    for key, value in entry.items():
        if key in UNSUPPORTED_ZOO_KEYS:
            raise ConfigError(source, f"{env_id}.{key}", value, "not supported for multi-agent Dict observations")
        if key in ZOO_KEYS:
            continue
        if key in RESERVED_ALGO_KEYS:
            raise ConfigError(source, f"{env_id}.{key}", value, "set by the command line, not by the config")
        if key not in algo_keys:
            raise ConfigError(source, f"{env_id}.{key}", value, f"unknown key for {learner}{_hint(key, algo_keys | ZOO_KEYS)}")
        _check(ALGO_CHECKS, source, f"{env_id}.", key, value)
    if learner == "ppo":
        n_steps, batch, n_envs = entry.get("n_steps", 2048), entry.get("batch_size", 64), entry.get("n_envs", 1)
        if _is_int(n_steps) and _is_int(batch) and _is_int(n_envs) and batch > n_steps * n_envs:
            raise ConfigError(source, f"{env_id}.batch_size", batch, f"larger than n_steps * n_envs = {n_steps * n_envs}")


#: VecNormalize arguments a config may set (``venv`` comes from the env; ``gamma`` defaults to the algorithm's)
_VEC_NORMALIZE_KEYS = ("training", "norm_obs", "norm_reward", "clip_obs", "clip_reward", "gamma", "epsilon", "norm_obs_keys")
_SAFE_NORMALIZE = "normalize: {norm_obs_keys: [obs]}"


def _validate_normalize(source: str, env_id: str, value: Any) -> dict[str, Any] | None:
    """The zoo's ``normalize`` key as VecNormalize kwargs (None = off). Only forms that leave the 0/1 keys
    (``comm_mask``, ``alive``, ``attacker``) alone are accepted: SB3's default normalises every Dict key, which silently
    switches the attack off and collapses communication."""
    from sb3_trustcomm.envs.spaces import BINARY_OBS_KEYS

    where = f"{env_id}.normalize"
    if value is None or value is False:
        return None
    if value is True:
        raise ConfigError(
            source, where, value, f"normalises every Dict key, the 0/1 masks and attacker labels too; write {_SAFE_NORMALIZE}"
        )
    if isinstance(value, str):
        raise ConfigError(source, where, value, f"write the VecNormalize kwargs as a YAML mapping, e.g. {_SAFE_NORMALIZE}")
    if not isinstance(value, Mapping):
        raise ConfigError(source, where, value, f"expected false or a mapping of VecNormalize kwargs, e.g. {_SAFE_NORMALIZE}")
    for k, v in value.items():
        if k not in _VEC_NORMALIZE_KEYS:
            raise ConfigError(source, f"{where}.{k}", v, f"unknown VecNormalize argument{_hint(k, _VEC_NORMALIZE_KEYS)}")
    if value.get("norm_obs", True):
        keys = value.get("norm_obs_keys")
        if not isinstance(keys, list) or not keys or not all(isinstance(k, str) for k in keys):
            raise ConfigError(
                source, f"{where}.norm_obs_keys", keys, f"needed with norm_obs (the default is every key); {_SAFE_NORMALIZE}"
            )
        bad = [k for k in keys if k in BINARY_OBS_KEYS]
        if bad:
            raise ConfigError(source, f"{where}.norm_obs_keys", keys, f"{bad} are 0/1 masks / labels; {_SAFE_NORMALIZE}")
    return dict(value)


def _validate_counts(source: str, env_id: str, entry: Mapping[str, Any]) -> tuple[int, int]:
    if "n_timesteps" not in entry:
        raise ConfigError(source, f"{env_id}.n_timesteps", None, "required")
    n_timesteps = entry["n_timesteps"]
    if not _is_number(n_timesteps) or n_timesteps < 1 or float(n_timesteps) != int(n_timesteps):
        hint = " (write !!float 1e5: YAML reads 1e5 as a string)" if isinstance(n_timesteps, str) else ""
        raise ConfigError(source, f"{env_id}.n_timesteps", n_timesteps, f"expected a whole number >= 1{hint}")
    n_envs = entry.get("n_envs", 1)
    if not _is_int(n_envs) or n_envs < 1:
        raise ConfigError(source, f"{env_id}.n_envs", n_envs, "expected an integer >= 1")
    return int(n_timesteps), int(n_envs)


def _validate_policy(source: str, env_id: str, entry: Mapping[str, Any]) -> tuple[str, str, dict[str, Any]]:
    policy = entry.get("policy")
    short = policy.rpartition(".")[2] if isinstance(policy, str) else None
    if short not in POLICY_TO_METHOD:
        raise ConfigError(source, f"{env_id}.policy", policy, f"unknown policy; expected one of {sorted(POLICY_TO_METHOD)}")
    try:
        pcls = policy_class(policy)
    except (ImportError, AttributeError) as e:
        raise ConfigError(source, f"{env_id}.policy", policy, f"cannot import: {e}") from e
    policy_kwargs = entry.get("policy_kwargs", {}) or {}
    if not isinstance(policy_kwargs, Mapping):
        raise ConfigError(source, f"{env_id}.policy_kwargs", policy_kwargs, "expected a YAML mapping (not a string)")
    accepted, config_class = _policy_params(pcls)
    fields = {f.name for f in dataclasses.fields(config_class)} if config_class is not None else set()
    if config_class is not None and any(k in policy_kwargs for k in SB3_POLICY_KWARGS):  # SB3's names: ours, or why not
        for k in SB3_POLICY_KWARGS:
            try:
                from_sb3_kwargs({k: policy_kwargs[k]} if k in policy_kwargs else {})
            except ValueError as e:
                raise ConfigError(source, f"{env_id}.policy_kwargs.{k}", policy_kwargs[k], str(e)) from None
        try:
            policy_kwargs = from_sb3_kwargs(policy_kwargs)
        except ValueError as e:  # the SB3 key contradicts the field given directly
            raise ConfigError(source, f"{env_id}.policy_kwargs", dict(policy_kwargs), str(e)) from None
    for k, v in policy_kwargs.items():
        key = f"{env_id}.policy_kwargs.{k}"
        if accepted is not None and k not in accepted:
            raise ConfigError(source, key, v, f"unknown argument of {short}{_hint(k, accepted)}")
        if k in fields:  # the network's own dataclass validates its hyper-parameters, one at a time to name the key
            assert config_class is not None
            try:
                config_class.from_kwargs({k: v})
            except ValueError as e:
                raise ConfigError(source, key, v, str(e)) from None
        _check(POLICY_KWARG_CHECKS, source, f"{env_id}.policy_kwargs.", k, v)
    graph = policy_kwargs.get("graph") if "graph" in fields else None
    return policy, method_of(short, graph), dict(policy_kwargs)


def _validate_callbacks(
    source: str, env_id: str, entry: Mapping[str, Any]
) -> tuple[list[tuple[str, dict[str, Any]]], AttackSpec | None, int | None]:
    callbacks = _parse_callbacks(source, env_id, entry["callback"]) if entry.get("callback") else []
    attack: AttackSpec | None = None
    attack_start: int | None = None
    for i, (path, kwargs) in enumerate(callbacks):
        if path not in ATTACK_CALLBACK_NAMES:
            continue
        where = f"{env_id}.callback[{i}].{path}"
        start = kwargs.get("start_timestep", 4000)
        if not _is_int(start) or start < 0:
            raise ConfigError(source, f"{where}.start_timestep", start, "expected an integer >= 0")
        if "attack" not in kwargs:
            raise ConfigError(source, f"{where}.attack", None, "the attack callback needs an attack: {name: pgd, ...}")
        attack = parse_attack_spec(kwargs["attack"], source, f"{where}.attack", per_step=True)
        attack_start = start
    return callbacks, attack, attack_start


def _expand_recipe(source: str, env_id: str, entry: Mapping[str, Any], learner: str) -> dict[str, Any]:
    """The entry with its ``recipe:`` (:mod:`sb3_trustcomm.config.recipes`) expanded under its own keys."""
    from sb3_trustcomm.config.recipes import RECIPES, apply_recipe

    name = entry.get("recipe")
    if name is None:
        return dict(entry)
    if not isinstance(name, str) or name not in RECIPES:
        raise ConfigError(
            source, f"{env_id}.recipe", name, f"unknown recipe{_hint(str(name), RECIPES)}; known: {sorted(RECIPES)}"
        )
    if learner != "ppo":
        raise ConfigError(
            source, f"{env_id}.recipe", name, f"recipes set PPO hyper-parameters; this config's learner is {learner}"
        )
    return apply_recipe(entry)


def validate_entry(entry: Mapping[str, Any], env_id: str, source: str = "<config>", learner: str | None = None) -> RunConfig:
    """Validate one zoo entry and return it as a :class:`RunConfig`."""
    learner = learner or _learner_from_path(source)
    if learner not in LEARNERS:
        raise ConfigError(source, "<learner>", learner, f"expected one of {LEARNERS}")
    _validate_env_id(source, env_id)
    entry = _expand_recipe(source, env_id, entry, learner)
    _validate_algo_keys(source, env_id, entry, learner)
    n_timesteps, n_envs = _validate_counts(source, env_id, entry)
    policy, method, policy_kwargs = _validate_policy(source, env_id, entry)
    env_kwargs = entry.get("env_kwargs", {}) or {}
    backend = _validate_backend(source, env_id, entry.get("backend", "highway-env"))
    _validate_env_kwargs(source, env_id, env_kwargs, backend)
    monitor_kwargs = entry.get("monitor_kwargs", {}) or {}
    if not isinstance(monitor_kwargs, Mapping):
        raise ConfigError(source, f"{env_id}.monitor_kwargs", monitor_kwargs, "expected a mapping")
    callbacks, attack, attack_start = _validate_callbacks(source, env_id, entry)
    normalize = _validate_normalize(source, env_id, entry.get("normalize"))
    return RunConfig(
        env_id=env_id,
        learner=learner,
        method=method,
        policy=policy,
        n_timesteps=n_timesteps,
        n_envs=n_envs,
        policy_kwargs=policy_kwargs,
        env_kwargs=copy.deepcopy(dict(env_kwargs)),
        algo_kwargs={k: v for k, v in entry.items() if k not in ZOO_KEYS},
        callbacks=callbacks,
        attack=attack,
        attack_start=attack_start,
        monitor_kwargs=dict(monitor_kwargs),
        normalize=normalize,
        backend=backend,
        source=source,
        raw=copy.deepcopy(entry),
    )
