"""A gymnasium-style view of one batched world, for code that plays a single episode (``trustcomm render``).

:class:`SingleWorldEnv` wraps a one-world :class:`~sb3_trustcomm.batched.vec_env.BatchedVecEnv` built with
``render=True``: ``reset(seed)`` / ``step(action)`` return single-world observations (``obs[k]`` without the world
axis), ``(terminated, truncated)`` split as the gymnasium env does, and the final observation of an episode instead of
the VecEnv's auto-reset one. ``render()`` draws the world with highway-env's viewer on a converted copy
(:func:`~sb3_trustcomm.batched.convert.to_highway_env`), and ``unwrapped`` is that highway-env env, so pixel mapping
(``viewer.sim_surface``), ``agent_positions()`` and the scenario's ``occluders`` are read where they are drawn.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_trustcomm.batched.vec_env import BatchedVecEnv

__all__ = ["SingleWorldEnv"]


class SingleWorldEnv:
    """One batched world as a gymnasium-like env. :param venv: a ``BatchedVecEnv`` with one world and a renderer"""

    def __init__(self, venv: BatchedVecEnv) -> None:
        if venv.num_envs != 1 or venv.reference_env is None:
            raise ValueError("SingleWorldEnv needs make_batched_vec_env(..., n_envs=1, render=True)")
        self.venv = venv
        self.observation_space = venv.observation_space
        self.action_space = venv.action_space

    @property
    def unwrapped(self) -> Any:
        """The highway-env env that draws the world (its scenario holds the converted vehicles after ``render()``)."""
        return self.venv.reference_env

    def reset(self, seed: int | None = None) -> tuple[dict[str, np.ndarray], dict]:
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
