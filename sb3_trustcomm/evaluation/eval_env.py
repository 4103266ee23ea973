"""The evaluation env: built once per call, with ``n_attackers`` attackers drawn per episode."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from sb3_trustcomm.envs.config import draw_attackers

__all__ = ["DrawAttackersWrapper", "EnvSpec", "make_eval_env"]

EnvSpec = str | Callable[..., gym.Env]


class DrawAttackersWrapper(gym.Wrapper):
    """Overrides the ``attacker`` observation key with ``n_attackers`` agents drawn at each reset.

    For envs whose own ``attackers`` config takes indices only. The draw uses a generator seeded from the reset seed
    (``numpy.random.default_rng([seed, 0xA77ACC])``), so it is reproducible per episode seed.
    """

    def __init__(self, env: gym.Env, n_attackers: int) -> None:
        super().__init__(env)
        n_agents = int(env.observation_space["attacker"].shape[0])
        if not 0 <= int(n_attackers) <= n_agents:
            raise ValueError(f"n_attackers={n_attackers} must be in [0, n_agents={n_agents}]")
        self.n_attackers = int(n_attackers)
        self.n_agents = n_agents
        self._rng = np.random.default_rng()
        self._label = np.zeros(n_agents, dtype=np.float32)

    def _relabel(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        obs = dict(obs)
        obs["attacker"] = self._label.copy()
        return obs

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            self._rng = np.random.default_rng([int(seed), 0xA77ACC])
        self._label = np.zeros(self.n_agents, dtype=np.float32)
        self._label[draw_attackers(self.n_attackers, self.n_agents, self._rng)] = 1.0
        obs, info = self.env.reset(seed=seed, options=options)
        return self._relabel(obs), info

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._relabel(obs), reward, terminated, truncated, info


def make_eval_env(env: EnvSpec, env_kwargs: Mapping[str, Any] | None = None, n_attackers: int = 1) -> gym.Env:
    """Build the evaluation env with ``n_attackers`` drawn per episode.

    :param env: a registered gymnasium id (``gym.make``) or a callable / env class taking ``config=`` and kwargs.
    :param env_kwargs: kwargs for the constructor; its ``"config"`` dict is merged with ``{"attackers": n}``.
    :param n_attackers: attacker count (0: leave the env's attacker setting alone).
    """
    kwargs = dict(env_kwargs or {})
    config = dict(kwargs.pop("config", None) or {})
    build: Callable[..., gym.Env] = (lambda **kw: gym.make(env, **kw)) if isinstance(env, str) else env
    if not n_attackers or "attackers" in config:
        return build(config=config, **kwargs) if config else build(**kwargs)
    try:
        return build(config={**config, "attackers": int(n_attackers)}, **kwargs)
    except (TypeError, ValueError):
        # the env does not take a count (e.g. CommRelayEnv takes indices only): draw the labels in a wrapper
        base = build(config=config, **kwargs) if config else build(**kwargs)
        return DrawAttackersWrapper(base, int(n_attackers))


def _env_name(env: EnvSpec) -> str:
    if isinstance(env, str):
        return env
    return getattr(env, "__name__", type(env).__name__)
