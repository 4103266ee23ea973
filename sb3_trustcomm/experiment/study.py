"""Study configs of ``trustcomm tune`` (``tuning/*.yml``): :class:`StudyConfig`, its loader and checks, the default
search spaces, and how a trial's sampled values are drawn and applied to a zoo entry. The modes (``defence`` /
``attack``) and the objectives are described in :mod:`sb3_trustcomm.experiment.tuning`."""

from __future__ import annotations

import copy
import dataclasses
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from sb3_trustcomm.config import ConfigError, default_config_path, parse_attack_spec, validate_entry

__all__ = [
    "ATTACK_SEARCH_SPACE",
    "DEFAULT_SEARCH_SPACE",
    "StudyConfig",
    "apply_params",
    "check_search_space",
    "load_study_config",
    "sample_params",
]


DEFAULT_SEARCH_SPACE: dict[str, dict[str, Any]] = {
    "policy_kwargs.eta_trust": {"type": "float", "low": 0.05, "high": 0.95},
    "learning_rate": {"type": "float", "low": 1e-4, "high": 3e-3, "log": True},
    "ent_coef": {"type": "float", "low": 1e-4, "high": 0.05, "log": True},
    "tom_coef": {"type": "float", "low": 0.01, "high": 1.0, "log": True},
    "trust_coef": {"type": "float", "low": 0.01, "high": 1.0, "log": True},
}


ATTACK_SEARCH_SPACE: dict[str, dict[str, Any]] = {
    "attack.beta": {"type": "float", "low": 0.0, "high": 0.9},
    "attack.alpha": {"type": "float", "low": 0.01, "high": 0.5, "log": True},
    "attack.steps": {"type": "int", "low": 1, "high": 20},
}


_SPACE_KEYS = {"type", "low", "high", "log", "step", "choices"}


@dataclass(frozen=True)
class StudyConfig:
    """Everything a study needs; loaded from ``tuning/*.yml`` (unknown keys -> :class:`ConfigError`)."""

    study_name: str = "trustcomm-commrelay"
    mode: str = "defence"
    env_id: str = "TrustComm/CommRelay-v0"
    method: str = "trustcomm"
    learner: str = "ppo"
    config: str | None = None
    model: str | None = None
    n_timesteps: int | None = None
    storage: str | None = None
    seed: int = 0
    attack: dict[str, Any] | None = None
    n_eval_episodes: int = 10
    n_evaluations: int = 3
    eval_seeds: tuple[int, ...] = (10_000,)
    min_clean_success: float = 0.0
    sampler: dict[str, Any] = field(default_factory=lambda: {"name": "tpe", "n_startup_trials": 5})
    pruner: dict[str, Any] = field(default_factory=lambda: {"name": "median", "n_startup_trials": 3})
    search_space: dict[str, dict[str, Any]] | None = None
    source: str = "<defaults>"

    def replace(self, **changes: Any) -> StudyConfig:
        """A copy with ``changes`` applied and re-validated."""
        out = dataclasses.replace(self, **changes)
        out.validate()
        return out

    @property
    def direction(self) -> str:
        return "minimize" if self.mode == "attack" else "maximize"

    @property
    def space(self) -> dict[str, dict[str, Any]]:
        if self.search_space is not None:
            return self.search_space
        return ATTACK_SEARCH_SPACE if self.mode == "attack" else DEFAULT_SEARCH_SPACE

    def zoo_path(self) -> Path:
        return Path(self.config) if self.config else default_config_path(self.method, self.learner)

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the file, key and value of the first problem."""
        src = self.source
        if self.mode not in ("defence", "attack"):
            raise ConfigError(src, "mode", self.mode, "expected 'defence' or 'attack'")
        if self.mode == "attack" and not self.model:
            raise ConfigError(src, "model", self.model, "an attack study needs the trained model to attack")
        if self.n_timesteps is not None and (not isinstance(self.n_timesteps, int) or self.n_timesteps < 1):
            raise ConfigError(src, "n_timesteps", self.n_timesteps, "expected an integer >= 1")
        for key in ("n_eval_episodes", "n_evaluations"):
            v = getattr(self, key)
            if not isinstance(v, int) or v < 1:
                raise ConfigError(src, key, v, "expected an integer >= 1")
        seeds = list(self.eval_seeds)
        if not seeds or not all(isinstance(x, int) and not isinstance(x, bool) and x >= 0 for x in seeds):
            raise ConfigError(src, "eval_seeds", self.eval_seeds, "expected a non-empty list of integers >= 0")
        repeated = sorted({x for i, x in enumerate(seeds) if x in seeds[:i]})
        if repeated:
            raise ConfigError(src, "eval_seeds", self.eval_seeds, f"repeats {repeated}: give each seed once")
        if not 0.0 <= float(self.min_clean_success) <= 1.0:
            raise ConfigError(src, "min_clean_success", self.min_clean_success, "expected a success rate in [0, 1]")
        if self.attack is not None:
            parse_attack_spec(self.attack, src, "attack")
        if self.sampler.get("name", "tpe") not in ("tpe", "random"):
            raise ConfigError(src, "sampler.name", self.sampler.get("name"), "expected 'tpe' or 'random'")
        if self.pruner.get("name", "median") not in ("median", "none"):
            raise ConfigError(src, "pruner.name", self.pruner.get("name"), "expected 'median' or 'none'")
        for key, spec in self.space.items():
            _validate_space(src, key, spec, self.mode)


def _validate_space(src: str, key: str, spec: Any, mode: str) -> None:
    where = f"search_space.{key}"
    if not isinstance(spec, Mapping) or not set(spec) <= _SPACE_KEYS:
        raise ConfigError(src, where, spec, f"expected a mapping with keys from {sorted(_SPACE_KEYS)}")
    kind = spec.get("type")
    if kind in ("float", "int"):
        low, high = spec.get("low"), spec.get("high")
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (low, high)) or low > high:
            raise ConfigError(src, where, spec, "needs numeric low <= high")
        if spec.get("log") and low <= 0:
            raise ConfigError(src, f"{where}.low", low, "log scale needs low > 0")
        if key.endswith("eta_trust") and not (0.0 <= low and high <= 1.0):
            raise ConfigError(src, where, spec, "eta_trust lives in [0, 1]")
    elif kind == "categorical":
        if not isinstance(spec.get("choices"), list) or not spec["choices"]:
            raise ConfigError(src, f"{where}.choices", spec.get("choices"), "needs a non-empty list")
    else:
        raise ConfigError(src, f"{where}.type", kind, "expected 'float', 'int' or 'categorical'")
    if mode == "attack" and not key.startswith("attack."):
        raise ConfigError(src, where, spec, "an attack study only tunes attack.* parameters")


def load_study_config(path: str | os.PathLike) -> StudyConfig:
    """Read and validate a study config YAML."""
    source = str(path)
    if not os.path.isfile(source):
        raise ConfigError(source, "<file>", source, "no such study config")
    with open(source) as f:
        data = yaml.safe_load(f) or {}
    if not isinstance(data, Mapping):
        raise ConfigError(source, "<top level>", data, "expected a mapping")
    names = {f.name for f in dataclasses.fields(StudyConfig)} - {"source"}
    for k, v in data.items():
        if k not in names:
            import difflib

            close = difflib.get_close_matches(str(k), sorted(names), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ConfigError(source, str(k), v, f"unknown study key{hint}")
    data = dict(data)
    if "eval_seeds" in data:
        data["eval_seeds"] = tuple(data["eval_seeds"])
    if isinstance(data.get("n_timesteps"), float) and data["n_timesteps"].is_integer():
        data["n_timesteps"] = int(data["n_timesteps"])
    cfg = StudyConfig(**data, source=source)
    cfg.validate()
    return cfg


# ----------------------------------------------------------------------------------------------------------- sampling
def sample_params(trial: Any, space: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """Suggest one value per search-space entry; parameter names are the dotted keys."""
    out: dict[str, Any] = {}
    for key, spec in space.items():
        kind = spec["type"]
        if kind == "float":
            out[key] = trial.suggest_float(key, spec["low"], spec["high"], log=bool(spec.get("log")), step=spec.get("step"))
        elif kind == "int":
            out[key] = trial.suggest_int(key, spec["low"], spec["high"], log=bool(spec.get("log")), step=spec.get("step", 1))
        else:
            out[key] = trial.suggest_categorical(key, spec["choices"])
    return out


def apply_params(entry: Mapping[str, Any], params: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Write sampled ``params`` into a copy of a zoo entry (dotted paths, no shallow overwrite of policy_kwargs).

    ``attack.*`` keys go to the returned attack overrides instead (and into the entry's attack callback).
    """
    entry = copy.deepcopy(dict(entry))
    attack: dict[str, Any] = {}
    for key, value in params.items():
        parts = key.split(".")
        if parts[0] == "attack":
            attack[".".join(parts[1:])] = value
            continue
        node = entry
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = value
    if attack:
        for cb in entry.get("callback") or []:
            if isinstance(cb, Mapping):
                for kwargs in cb.values():
                    if isinstance(kwargs, dict) and isinstance(kwargs.get("attack"), dict):
                        kwargs["attack"].update(attack)
    return entry, attack


def check_search_space(cfg: StudyConfig, base_entry: Mapping[str, Any]) -> None:
    """Apply one value of every search-space key to the zoo entry and validate it, before trial 0: a typo'd key
    (``policy_kwargs.eta_trst``) is a :class:`ConfigError` naming ``search_space.<key>``, not a failed trial."""
    for key, spec in cfg.space.items():
        if spec["type"] == "categorical":
            values = list(spec["choices"])
        else:
            values = [spec["low"], spec["high"]]
            if spec["type"] == "int":
                values = [int(v) for v in values]
        for value in values:
            entry, attack = apply_params(base_entry, {key: value})
            try:
                if attack:
                    base = cfg.attack or {"name": "pgd"}
                    parse_attack_spec({**base, **attack}, cfg.source, "attack")
                else:
                    validate_entry(entry, cfg.env_id, str(cfg.zoo_path()), cfg.learner)
            except ConfigError as e:
                raise ConfigError(
                    cfg.source, f"search_space.{key}", value, f"does not fit {cfg.zoo_path()}: {e.key}: {e.reason}"
                ) from None
