"""Zoo-style YAML configs: loading, validation, and turning an entry into a model.

File scheme (``zoo_configs/``): one file per *zoo algorithm*, named ``<method>_<learner>.yml``
(``trustcomm_ppo.yml``, ``magic_ppo.yml``, ``ic3net_ppo.yml``, ``nocomm_ppo.yml``, ``trustcomm_a2c.yml``), each keyed by
gymnasium env id exactly as rl-baselines3-zoo expects. In rl-zoo an entry is selected by ``(--algo, --env)`` only, so the
communication method is part of the algorithm name: ``sb3_trustcomm.zoo`` registers ``trustcomm_ppo``, ``magic_ppo``,
... as aliases of :class:`TrustCommPPO` (and ``*_a2c`` of :class:`TrustCommA2C`). This keeps every file loadable by the
zoo's own trainer, keeps the zoo's log folders (``logs/<algo>/<env>_<n>``) apart per method, and gives each method its
own Optuna sampler.

An entry uses the zoo keys (``n_timesteps``, ``n_envs``, ``policy``, ``policy_kwargs`` as a YAML mapping, ``env_kwargs``,
``callback``, ``monitor_kwargs``); every other key goes to the algorithm constructor (``learning_rate``, ``tom_coef``...).
The attack is configured *inside* the attack callback's kwargs, because the zoo passes any unknown top-level key to the
algorithm constructor::

    callback:
      - sb3_trustcomm.callbacks.AttackCallback:
          start_timestep: 4000
          attack: {name: pgd, epsilon: 0.5, alpha: 0.1, steps: 10, beta: 0.3}

Every problem is reported as :class:`ConfigError` naming the file, the key path and the offending value.
"""

from __future__ import annotations

import copy
import difflib
import importlib
import inspect
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from sb3_trustcomm.envs.config import ConfigError as _EnvConfigError

__all__ = [
    "ATTACK_CALLBACK_NAMES",
    "METHODS",
    "ConfigError",
    "RunConfig",
    "default_config_path",
    "load_config",
    "load_zoo_file",
    "parse_attack_spec",
    "validate_entry",
    "validate_file",
]

#: method name -> policy alias (accepted by TrustCommPPO / TrustCommA2C)
METHODS: dict[str, str] = {
    "trustcomm": "TrustCommPolicy",
    "magic": "MagicPolicy",
    "ic3net": "IC3NetPolicy",
    "nocomm": "NoCommPolicy",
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


class ConfigError(_EnvConfigError):
    """A config problem: names the file, the key path and the value.

    A subclass of the envs' ``ConfigError`` (what ``sb3_trustcomm.ConfigError`` exports), so one ``except`` catches
    both bad YAML entries and bad env configs.
    """

    def __init__(self, source: str | os.PathLike | None, key: str, value: Any, reason: str):
        self.source = str(source) if source is not None else "<config>"
        self.key = key
        self.value = value
        self.reason = reason
        super().__init__(f"{self.source}: {key}={value!r}: {reason}")


# --------------------------------------------------------------------------------------------------------------- types
def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _schedule(v: Any) -> bool:
    """A float or an rl-zoo linear schedule string ``lin_<float>``."""
    if _is_number(v):
        return True
    if isinstance(v, str) and v.startswith("lin_"):
        try:
            float(v[4:])
        except ValueError:
            return False
        return True
    return False


_Check = tuple[Callable[[Any], bool], str]

ALGO_CHECKS: dict[str, _Check] = {
    "learning_rate": (lambda v: _schedule(v) and (not _is_number(v) or v > 0), "a positive float or 'lin_<float>'"),
    "n_steps": (lambda v: _is_int(v) and v >= 1, "an integer >= 1"),
    "batch_size": (lambda v: _is_int(v) and v >= 1, "an integer >= 1"),
    "n_epochs": (lambda v: _is_int(v) and v >= 1, "an integer >= 1"),
    "gamma": (lambda v: _is_number(v) and 0.0 <= v <= 1.0, "a float in [0, 1]"),
    "gae_lambda": (lambda v: _is_number(v) and 0.0 <= v <= 1.0, "a float in [0, 1]"),
    "clip_range": (lambda v: _schedule(v) and (not _is_number(v) or v > 0), "a positive float or 'lin_<float>'"),
    "clip_range_vf": (lambda v: v is None or _schedule(v), "null, a float or 'lin_<float>'"),
    "normalize_advantage": (lambda v: isinstance(v, bool), "a bool"),
    "ent_coef": (lambda v: _is_number(v) and v >= 0, "a float >= 0"),
    "vf_coef": (lambda v: _is_number(v) and v >= 0, "a float >= 0"),
    "max_grad_norm": (lambda v: _is_number(v) and v > 0, "a float > 0"),
    "target_kl": (lambda v: v is None or (_is_number(v) and v > 0), "null or a float > 0"),
    "use_sde": (lambda v: v is False, "false (discrete actions)"),
    "stats_window_size": (lambda v: _is_int(v) and v >= 1, "an integer >= 1"),
    "rms_prop_eps": (lambda v: _is_number(v) and v > 0, "a float > 0"),
    "use_rms_prop": (lambda v: isinstance(v, bool), "a bool"),
    "tom_coef": (lambda v: _is_number(v) and v >= 0, "a float >= 0"),
    "trust_coef": (lambda v: _is_number(v) and v >= 0, "a float >= 0"),
    "recon_coef": (lambda v: _is_number(v) and v >= 0, "a float >= 0"),
}

POLICY_KWARG_CHECKS: dict[str, _Check] = {
    "eta_trust": (lambda v: _is_number(v) and 0.0 <= v <= 1.0, "a float in [0, 1]"),
    "msg_dim": (lambda v: _is_int(v) and v >= 1, "an integer >= 1"),
    "hidden_dim": (lambda v: _is_int(v) and v >= 1, "an integer >= 1"),
    "n_heads": (lambda v: _is_int(v) and v >= 1, "an integer >= 1"),
    "gat_heads": (lambda v: _is_int(v) and v >= 1, "an integer >= 1"),
    "tom_hidden": (lambda v: _is_int(v) and v >= 1, "an integer >= 1"),
    "gumbel_tau": (lambda v: _is_number(v) and v > 0, "a float > 0"),
    "init_trust": (lambda v: _is_number(v) and 0.0 < v < 1.0, "a float in (0, 1)"),
    "p_corrupt": (lambda v: _is_number(v) and 0.0 <= v <= 1.0, "a probability in [0, 1]"),
    "comm_passes": (lambda v: _is_int(v) and v >= 1, "an integer >= 1"),
    "ortho_init": (lambda v: isinstance(v, bool), "a bool"),
}

ATTACK_CHECKS: dict[str, _Check] = {
    "epsilon": (lambda v: _is_number(v) and v >= 0, "a float >= 0 (l_inf budget in message units)"),
    "alpha": (lambda v: _is_number(v) and v >= 0, "a float >= 0"),
    "steps": (lambda v: _is_int(v) and v >= 0, "an integer >= 0"),
    "beta": (lambda v: _is_number(v) and 0.0 <= v <= 1.0, "a float in [0, 1] (c = max pi - min pi lies in [0, 1])"),
    "sigma": (lambda v: _is_number(v) and v >= 0, "a float >= 0"),
    "std": (lambda v: _is_number(v) and v >= 0, "a float >= 0"),
    "random_start": (lambda v: isinstance(v, bool), "a bool"),
    "delay": (lambda v: _is_int(v) and v >= 1, "an integer >= 1"),
    "lag": (lambda v: _is_int(v) and v >= 1, "an integer >= 1"),
}


def _check(checks: Mapping[str, _Check], source: str, prefix: str, key: str, value: Any) -> None:
    if key in checks:
        ok, expected = checks[key]
        if not ok(value):
            raise ConfigError(source, f"{prefix}{key}", value, f"expected {expected}")


# ------------------------------------------------------------------------------------------------------- introspection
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


@dataclass(frozen=True)
class LinearSchedule:
    """rl-zoo's ``lin_<x>``: ``progress_remaining * initial`` (picklable, unlike a closure)."""

    initial: float

    def __call__(self, progress_remaining: float) -> float:
        return progress_remaining * self.initial


# --------------------------------------------------------------------------------------------------------- attack spec
@dataclass
class AttackSpec:
    """An attack by registry name plus its parameters (``make_attack(name, **params)``)."""

    name: str
    params: dict[str, Any] = field(default_factory=dict)

    def build(self) -> Any:
        """Instantiate via :func:`sb3_trustcomm.attacks.make_attack` (None for ``none``/``clean``)."""
        if self.name in ("none", "clean"):
            return None
        from sb3_trustcomm.attacks import make_attack

        return make_attack(self.name, **self.params)

    def label(self) -> str:
        """Short human label, e.g. ``pgd(epsilon=0.5,beta=0.3)``."""
        inner = ",".join(f"{k}={v}" for k, v in self.params.items())
        return f"{self.name}({inner})" if inner else self.name

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, **self.params}


def parse_attack_spec(spec: Any, source: str = "<attack>", key: str = "attack") -> AttackSpec:
    """Validate an attack given as ``"pgd"``, ``{name: pgd, epsilon: 0.5}`` or ``"pgd:epsilon=0.5,steps=10"``."""
    if isinstance(spec, AttackSpec):
        return spec
    if isinstance(spec, str):
        name, _, rest = spec.partition(":")
        params: dict[str, Any] = {}
        for item in filter(None, (s.strip() for s in rest.split(","))):
            k, sep, v = item.partition("=")
            if not sep or not k:
                raise ConfigError(source, key, spec, f"cannot parse {item!r}; write name:key=value,key=value")
            params[k.strip()] = yaml.safe_load(v)
        spec = {"name": name.strip(), **params}
    if not isinstance(spec, Mapping) or "name" not in spec:
        raise ConfigError(source, key, spec, "expected an attack name or a mapping with 'name'")
    name = spec["name"]
    params = {k: v for k, v in spec.items() if k != "name"}
    registry = _attack_registry()
    if name not in registry:
        close = difflib.get_close_matches(str(name), list(registry), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ConfigError(source, f"{key}.name", name, f"unknown attack; known: {sorted(registry)}{hint}")
    accepted = registry[name]
    for k, v in params.items():
        if accepted is not None and k not in accepted:
            raise ConfigError(source, f"{key}.{k}", v, f"unknown parameter for attack {name!r}; known: {sorted(accepted)}")
        _check(ATTACK_CHECKS, source, f"{key}.", k, v)
    if _is_number(params.get("alpha")) and _is_number(params.get("epsilon")) and params["alpha"] > 2 * params["epsilon"] > 0:
        raise ConfigError(source, f"{key}.alpha", params["alpha"], "step size alpha larger than the ball diameter 2*epsilon")
    return AttackSpec(str(name), dict(params))


# ------------------------------------------------------------------------------------------------------------- configs
@dataclass
class RunConfig:
    """One validated zoo entry (env id x method x learner), ready to build a model from."""

    env_id: str
    learner: str
    method: str
    policy: str
    n_timesteps: int
    n_envs: int = 1
    policy_kwargs: dict[str, Any] = field(default_factory=dict)
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    algo_kwargs: dict[str, Any] = field(default_factory=dict)
    callbacks: list[tuple[str, dict[str, Any]]] = field(default_factory=list)
    attack: AttackSpec | None = None
    attack_start: int | None = None
    monitor_kwargs: dict[str, Any] = field(default_factory=dict)
    source: str = "<config>"
    raw: dict[str, Any] = field(default_factory=dict)

    @property
    def n_agents(self) -> int | None:
        """Number of agents from env_kwargs.config (None = the env's default)."""
        return (self.env_kwargs.get("config") or {}).get("n_agents")

    def to_entry(self) -> dict[str, Any]:
        """Back to a zoo entry (a plain dict, e.g. to write a config.yml of a run)."""
        return copy.deepcopy(self.raw)

    def make_env(self, n_envs: int | None = None, seed: int | None = None, monitor_dir: str | None = None, **overrides: Any):
        """A VecEnv of this entry's env (``make_vec_env`` with Monitor wrappers)."""
        from stable_baselines3.common.env_util import make_vec_env

        env_kwargs = copy.deepcopy(self.env_kwargs)
        env_kwargs.setdefault("render_mode", None)  # make_vec_env would ask for rgb_array, which costs (or is refused)
        if overrides:
            env_kwargs.setdefault("config", {}).update(overrides)
        monitor_kwargs = {"info_keywords": ("is_success",), **self.monitor_kwargs}  # success per episode in the CSV
        return make_vec_env(
            self.env_id,
            n_envs=n_envs or self.n_envs,
            seed=seed,
            env_kwargs=env_kwargs,
            monitor_dir=monitor_dir,
            monitor_kwargs=monitor_kwargs,
        )

    def algo_kwargs_resolved(self) -> dict[str, Any]:
        """Algorithm kwargs with ``lin_<x>`` schedules turned into callables."""
        out = dict(self.algo_kwargs)
        for key in ("learning_rate", "clip_range", "clip_range_vf"):
            v = out.get(key)
            if isinstance(v, str) and v.startswith("lin_"):
                out[key] = LinearSchedule(float(v[4:]))
        return out

    def build_model(self, env: Any, seed: int | None = None, tensorboard_log: str | None = None, verbose: int = 0):
        """Instantiate TrustCommPPO/TrustCommA2C for this entry on ``env``."""
        cls = algo_class(self.learner)
        return cls(
            self.policy,
            env,
            policy_kwargs=copy.deepcopy(self.policy_kwargs),
            seed=seed,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            **self.algo_kwargs_resolved(),
        )

    def build_callbacks(self) -> list[Any]:
        """Instantiate the entry's callbacks (attack callbacks get their attack built from the spec)."""
        out = []
        for path, kwargs in self.callbacks:
            module, _, name = path.rpartition(".")
            cls = getattr(importlib.import_module(module), name)
            kwargs = dict(kwargs)
            if path in ATTACK_CALLBACK_NAMES and isinstance(kwargs.get("attack"), (Mapping, str)):
                kwargs["attack"] = parse_attack_spec(kwargs["attack"], self.source).build()
            out.append(cls(**kwargs))
        return out


def default_config_path(method: str, learner: str = "ppo") -> Path:
    """``zoo_configs/<method>_<learner>.yml`` next to the package (source checkout / editable install)."""
    return Path(__file__).resolve().parent.parent / "zoo_configs" / f"{method}_{learner}.yml"


def load_zoo_file(path: str | os.PathLike) -> dict[str, dict[str, Any]]:
    """Read a zoo YAML file (``yaml.safe_load``, as rl-zoo does): ``{env_id: entry}``."""
    source = str(path)
    if not os.path.isfile(source):
        raise ConfigError(source, "<file>", source, "no such config file")
    try:
        with open(source) as f:
            data = yaml.safe_load(f)
    except yaml.YAMLError as e:
        raise ConfigError(source, "<yaml>", str(e).splitlines()[0], "not valid YAML") from e
    if not isinstance(data, Mapping):
        raise ConfigError(source, "<top level>", type(data).__name__, "expected a mapping {env_id: hyperparameters}")
    for env_id, entry in data.items():
        if not isinstance(entry, Mapping):
            raise ConfigError(source, str(env_id), entry, "expected a mapping of hyperparameters")
    return dict(data)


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
        out.append((path, dict(kwargs)))
    return out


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


def _validate_env_kwargs(source: str, env_id: str, env_kwargs: Any) -> None:
    where = f"{env_id}.env_kwargs"
    if not isinstance(env_kwargs, Mapping):
        raise ConfigError(source, where, env_kwargs, "expected a mapping (gym.make kwargs, e.g. {config: {...}})")
    cfg = env_kwargs.get("config", {}) or {}
    if not isinstance(cfg, Mapping):
        raise ConfigError(source, f"{where}.config", cfg, "expected a mapping of env config keys")
    defaults = env_default_config(env_id)
    for k, v in cfg.items():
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
    if entry.get("normalize", False) not in (False, None):
        raise ConfigError(source, f"{env_id}.normalize", entry["normalize"], "VecNormalize is not supported on Dict comm obs")
    if learner == "ppo":
        n_steps, batch, n_envs = entry.get("n_steps", 2048), entry.get("batch_size", 64), entry.get("n_envs", 1)
        if _is_int(n_steps) and _is_int(batch) and _is_int(n_envs) and batch > n_steps * n_envs:
            raise ConfigError(source, f"{env_id}.batch_size", batch, f"larger than n_steps * n_envs = {n_steps * n_envs}")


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
    accepted, defaults = _policy_params(pcls)
    for k, v in policy_kwargs.items():
        key = f"{env_id}.policy_kwargs.{k}"
        if accepted is not None and k not in accepted:
            raise ConfigError(source, key, v, f"unknown argument of {short}{_hint(k, accepted)}")
        _check(POLICY_KWARG_CHECKS, source, f"{env_id}.policy_kwargs.", k, v)
        if k in defaults:
            default = defaults[k]
            ok = isinstance(v, type(default)) and isinstance(v, bool) == isinstance(default, bool)
            ok = ok or (isinstance(default, float) and _is_number(v))
            if not ok:
                raise ConfigError(source, key, v, f"expected {type(default).__name__} (default {default!r})")
    return policy, POLICY_TO_METHOD[short], dict(policy_kwargs)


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
        attack = parse_attack_spec(kwargs["attack"], source, f"{where}.attack")
        attack_start = start
    return callbacks, attack, attack_start


def validate_entry(entry: Mapping[str, Any], env_id: str, source: str = "<config>", learner: str | None = None) -> RunConfig:
    """Validate one zoo entry and return it as a :class:`RunConfig`."""
    learner = learner or _learner_from_path(source)
    if learner not in LEARNERS:
        raise ConfigError(source, "<learner>", learner, f"expected one of {LEARNERS}")
    _validate_env_id(source, env_id)
    entry = dict(entry)
    _validate_algo_keys(source, env_id, entry, learner)
    n_timesteps, n_envs = _validate_counts(source, env_id, entry)
    policy, method, policy_kwargs = _validate_policy(source, env_id, entry)
    env_kwargs = entry.get("env_kwargs", {}) or {}
    _validate_env_kwargs(source, env_id, env_kwargs)
    monitor_kwargs = entry.get("monitor_kwargs", {}) or {}
    if not isinstance(monitor_kwargs, Mapping):
        raise ConfigError(source, f"{env_id}.monitor_kwargs", monitor_kwargs, "expected a mapping")
    callbacks, attack, attack_start = _validate_callbacks(source, env_id, entry)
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
        source=source,
        raw=copy.deepcopy(entry),
    )


def load_config(path: str | os.PathLike, env_id: str, learner: str | None = None) -> RunConfig:
    """Load ``path`` and validate the entry for ``env_id`` (falling back to ``default`` like rl-zoo)."""
    source = str(path)
    data = load_zoo_file(source)
    if env_id in data:
        entry = data[env_id]
    elif "default" in data:
        entry = data["default"]
    else:
        close = difflib.get_close_matches(env_id, [str(k) for k in data], n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ConfigError(source, env_id, env_id, f"no entry for this env id; entries: {sorted(map(str, data))}{hint}")
    return validate_entry(entry, env_id, source, learner)


def validate_file(path: str | os.PathLike, learner: str | None = None) -> list[RunConfig]:
    """Validate every entry of a zoo file (used by tests and ``trustcomm train --check``)."""
    data = load_zoo_file(path)
    return [
        validate_entry(entry, str(env_id), str(path), learner)
        for env_id, entry in data.items()
        if not str(env_id).startswith("_") and env_id != "default"
    ]
