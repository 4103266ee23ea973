"""A gymnasium-style view of one batched world, for code that plays a single episode (``trustcomm render``).

:class:`SingleWorldEnv` wraps a one-world :class:`~sb3_trustcomm.batched.vec_env.BatchedVecEnv` built with
``render=True``: ``reset(seed)`` / ``step(action)`` return single-world observations (``obs[k]`` without the world
axis), ``(terminated, truncated)`` split as the gymnasium env does, and the final observation of an episode instead of
the VecEnv's auto-reset one. ``render()`` draws the world with highway-env's viewer on a converted copy
(:func:`~sb3_trustcomm.batched.convert.to_highway_env`), and ``unwrapped`` is that highway-env env, so pixel mapping
(``viewer.sim_surface``), ``agent_positions()`` and the scenario's ``occluders`` are read where they are drawn.

With ``mirror_resets=True``, ``reset(seed)`` resets that highway-env env with the seed and starts the batched world
from its state (:meth:`BatchedVecEnv.load_world`): the same episodes as the highway-env backend for the same seeds,
which ``trustcomm evaluate --backend batched`` uses (:func:`make_single_world_env`). That holds for the ids that spawn
nothing during an episode (all v1 ids; ``tests/test_batched_evaluate.py``); the v0 intersection spawns traffic every
step from each backend's own generator, so there the episodes share their start only.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from sb3_trustcomm.batched.vec_env import BatchedVecEnv

__all__ = ["SingleWorldEnv", "make_single_world_env"]


class SingleWorldEnv(gym.Env):
    """One batched world as a gymnasium env.

    :param venv: a ``BatchedVecEnv`` with one world and a renderer
    :param mirror_resets: start each episode from the highway-env env reset with the same seed (see the module doc)
    """

    def __init__(self, venv: BatchedVecEnv, mirror_resets: bool = False) -> None:
        if venv.num_envs != 1 or venv.reference_env is None:
            raise ValueError("SingleWorldEnv needs make_batched_vec_env(..., n_envs=1, render=True)")
        self.venv = venv
        self.mirror_resets = bool(mirror_resets)
        self.observation_space = venv.observation_space
        self.action_space = venv.action_space
        self.render_mode = "rgb_array"

    @property
    def unwrapped(self) -> Any:
        """The highway-env env that draws the world (its scenario holds the converted vehicles after ``render()``)."""
        return self.venv.reference_env

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict[str, np.ndarray], dict]:
        if self.mirror_resets:
            self.venv.reference_env.reset(seed=seed)
            obs = self.venv.load_world(0, self.venv.reference_env)
            return {k: v[0] for k, v in obs.items()}, {}
        if seed is not None:
            self.venv.seed(int(seed))
        obs = self.venv.reset()
        return {k: v[0] for k, v in obs.items()}, {}

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict]:
        obs, reward, dones, infos = self.venv.step(np.asarray(action).reshape(1, -1))
        info = infos[0]
        if not dones[0]:
            return {k: v[0] for k, v in obs.items()}, float(reward[0]), False, False, info
        truncated = bool(info["TimeLimit.truncated"])
        return dict(info["terminal_observation"]), float(reward[0]), not truncated, truncated, info

    def render(self) -> np.ndarray | None:
        return self.venv.render()

    def close(self) -> None:
        self.venv.close()


def make_single_world_env(env_id: str, config: dict[str, Any] | None = None, mirror_resets: bool = True) -> SingleWorldEnv:
    """``env_id`` on the batched backend as a one-world gymnasium env (``config``: the gymnasium env's config keys);
    with ``mirror_resets`` every ``reset(seed=s)`` starts from highway-env's episode ``s`` (the same episodes)."""
    from sb3_trustcomm.batched.factory import make_batched_vec_env

    return SingleWorldEnv(make_batched_vec_env(env_id, n_envs=1, seed=0, config=config, render=True), mirror_resets)


def batched_env_spec(env_id: str) -> Callable[..., SingleWorldEnv]:
    """An env constructor for :func:`~sb3_trustcomm.evaluation.evaluate` (``env_id=``) that plays ``env_id`` on the
    batched backend with highway-env's episodes (``mirror_resets``); named ``<env_id>[batched]`` in results. It takes
    ``config`` only: any other env kwarg is a :class:`~sb3_trustcomm.envs.config.ConfigError` naming it."""
    from sb3_trustcomm.envs.config import ConfigError

    def env_spec(config: dict[str, Any] | None = None, **kwargs: Any) -> SingleWorldEnv:
        if kwargs:
            raise ConfigError(f"the batched backend takes env_kwargs 'config' only, got {sorted(kwargs)}")
        return make_single_world_env(env_id, config=config, mirror_resets=True)

    env_spec.__name__ = env_spec.__qualname__ = f"{env_id}[batched]"
    return env_spec
