"""One validated zoo entry (:class:`RunConfig`) and how it builds its env, model and callbacks."""

from __future__ import annotations

import copy
import importlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from sb3_trustcomm.config.attack_spec import AttackSpec, parse_attack_spec
from sb3_trustcomm.config.checks import schedule_initial
from sb3_trustcomm.config.errors import ConfigError
from sb3_trustcomm.config.registry import ATTACK_CALLBACK_NAMES, algo_class
from sb3_trustcomm.config.schedules import LinearDecay

__all__ = ["RunConfig"]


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
    #: VecNormalize kwargs (the zoo's ``normalize`` mapping, validated safe) or None
    normalize: dict[str, Any] | None = None
    #: simulator: "highway-env" (gym envs under make_vec_env) or "batched" (sb3_trustcomm.batched)
    backend: str = "highway-env"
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
        """A VecEnv of this entry's env: ``make_vec_env`` with Monitor wrappers (``backend: highway-env``), or the
        batched backend's ``BatchedVecEnv`` under a ``VecMonitor`` (``backend: batched``)."""
        from stable_baselines3.common.env_util import make_vec_env

        env_kwargs = copy.deepcopy(self.env_kwargs)
        env_kwargs.setdefault("render_mode", None)  # make_vec_env would ask for rgb_array, which costs (or is refused)
        if overrides:
            env_kwargs.setdefault("config", {}).update(overrides)
        monitor_kwargs = {"info_keywords": ("is_success",), **self.monitor_kwargs}  # success per episode in the CSV
        if self.backend == "batched":
            venv = self._make_batched(n_envs or self.n_envs, seed, monitor_dir, env_kwargs, monitor_kwargs)
        else:
            venv = make_vec_env(
                self.env_id,
                n_envs=n_envs or self.n_envs,
                seed=seed,
                env_kwargs=env_kwargs,
                monitor_dir=monitor_dir,
                monitor_kwargs=monitor_kwargs,
            )
        if self.normalize is not None:
            import inspect

            from stable_baselines3.common.vec_env import VecNormalize

            default_gamma = inspect.signature(algo_class(self.learner).__init__).parameters["gamma"].default
            kwargs = {"gamma": self.algo_kwargs.get("gamma", default_gamma), **self.normalize}
            venv = VecNormalize(venv, **kwargs)
        return venv

    def _make_batched(self, n_envs: int, seed: int | None, monitor_dir: str | None, env_kwargs: dict, monitor_kwargs: dict):
        import os

        from stable_baselines3.common.vec_env import VecMonitor

        from sb3_trustcomm.batched import make_batched_vec_env

        venv = make_batched_vec_env(self.env_id, n_envs=n_envs, seed=seed, config=env_kwargs.get("config"), render=False)
        filename = None
        if monitor_dir is not None:
            os.makedirs(monitor_dir, exist_ok=True)
            filename = os.path.join(monitor_dir, "batched")
        keywords = tuple(monitor_kwargs.get("info_keywords", ("is_success",)))
        return VecMonitor(venv, filename=filename, info_keywords=keywords)

    def algo_kwargs_resolved(self) -> dict[str, Any]:
        """Algorithm kwargs with ``lin_<x>`` schedules turned into callables."""
        out = dict(self.algo_kwargs)
        for key in ("learning_rate", "clip_range", "clip_range_vf"):
            v = out.get(key)
            if isinstance(v, str):
                initial = schedule_initial(v)
                if initial is None or initial <= 0:
                    raise ConfigError(self.source, f"{self.env_id}.{key}", v, "expected 'lin_<x>' with a finite x > 0")
                out[key] = LinearDecay(initial)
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
