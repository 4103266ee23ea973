"""``BatchedVecEnv``: B worlds of a batched scenario as one native Stable-Baselines3 ``VecEnv``.

The contract is :class:`~sb3_trustcomm.envs.centralised.CentralisedEnv`'s, per world: the Dict observation
(``obs``, ``pose``, ``pose_history``, ``comm_mask``, ``alive``, ``attacker``), ``MultiDiscrete([7] * N)`` actions, the
team reward, per-step infos ``agents_rewards``/``arrived``/``crashed``/``alive``/``reward_components``, and on the last
step of an episode ``is_success``, ``terminal_observation``, ``TimeLimit.truncated`` and the monitor's ``episode``
(``r``, ``l``, ``t``) that SB3 logs as ``rollout/ep_rew_mean`` and ``rollout/success_rate``. Finished worlds reset
automatically, as in ``DummyVecEnv``.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from sb3_trustcomm.batched.scenario import BatchedScenario
from sb3_trustcomm.envs.actions import N_ACTIONS
from sb3_trustcomm.envs.spaces import comm_observation_space

__all__ = ["BatchedVecEnv"]


class BatchedVecEnv(VecEnv):
    """SB3 ``VecEnv`` over a :class:`~sb3_trustcomm.batched.scenario.BatchedScenario` simulator.

    :param sim: the batched simulator (its ``n_worlds`` is ``num_envs``)
    :param wrapper_config: the wrapper keys of :data:`~sb3_trustcomm.envs.centralised.WRAPPER_DEFAULTS`
    :param attackers: resolved attacker spec (None, a sorted index list, or a per-episode count)
    :param renderer: optional callable ``(sim, world) -> (H, W, 3) uint8`` used by :meth:`render` / :meth:`get_images`
    :param reference_env: the highway-env env the renderer draws with (``reference_env``; None without a renderer)
    """

    def __init__(
        self,
        sim: BatchedScenario,
        wrapper_config: dict[str, Any],
        attackers: Any,
        renderer: Any = None,
        seed: int = 0,
        reference_env: Any = None,
    ) -> None:
        self.sim = sim
        self.reference_env = reference_env
        n, b = sim.n_agents, sim.n_worlds
        self.n_agents = n
        self.comm_range = float(wrapper_config["comm_range"])
        self.history_length = int(wrapper_config["history_length"])
        self.attackers_resample = bool(wrapper_config["attackers_resample"])
        self._attackers_spec = attackers
        obs_dim = sim.obs_dim
        self._renderer = renderer
        self.render_mode = "rgb_array" if renderer is not None else None
        obs_space = comm_observation_space(n, obs_dim, self.history_length, pose_bound=2.0)
        super().__init__(b, obs_space, spaces.MultiDiscrete([N_ACTIONS] * n))
        self._history = np.zeros((b, n, self.history_length, 4), dtype=np.float32)
        self._attacker = np.zeros((b, n), dtype=np.float32)
        self._drawn = np.zeros(b, dtype=bool)
        self._actions: np.ndarray | None = None
        self._ep_return = np.zeros(b)
        self._ep_len = np.zeros(b, dtype=np.int64)
        self._t0 = time.time()
        self._eye = np.eye(n, dtype=bool)
        self._seed = seed
        # a simulator whose observe() takes ``worlds`` (an index array) can observe just the worlds that reset
        self._observe_subset = "worlds" in inspect.signature(sim.observe).parameters

    # ------------------------------------------------------------------ helpers
    def _draw_attackers(self, worlds: np.ndarray) -> None:
        spec, n = self._attackers_spec, self.n_agents
        for w in worlds:
            if spec is None:
                idx: list[int] = []
            elif isinstance(spec, list):
                idx = spec
            elif self._drawn[w] and not self.attackers_resample:
                continue
            else:
                idx = sorted(int(i) for i in self.sim.rng.choice(n, size=spec, replace=False))
            self._drawn[w] = True
            self._attacker[w] = 0.0
            self._attacker[w, idx] = 1.0

    def comm_mask(self) -> np.ndarray:
        """``(B, N, N)`` float32: 1 where i != j, both alive and within ``comm_range``."""
        pos = self.sim.state.pos[:, : self.n_agents]
        d = pos[:, :, None, :] - pos[:, None, :, :]
        close = np.einsum("bijk,bijk->bij", d, d) <= self.comm_range**2
        alive = self.sim.agents.alive
        return (close & alive[:, :, None] & alive[:, None, :] & ~self._eye).astype(np.float32)

    def _obs(self, lidar: np.ndarray) -> dict[str, np.ndarray]:
        return {
            "obs": lidar,
            "pose": self._history[:, :, -1].copy(),
            "pose_history": self._history.copy(),
            "comm_mask": self.comm_mask(),
            "alive": self.sim.agents.alive.astype(np.float32),
            "attacker": self._attacker.copy(),
        }

    def _reset_worlds(self, worlds: np.ndarray) -> None:
        self.sim.reset_worlds(worlds)
        self._draw_attackers(worlds)
        self._history[worlds] = self.sim.poses()[worlds][:, :, None, :]
        self._ep_return[worlds] = 0.0
        self._ep_len[worlds] = 0

    def load_world(self, world: int, env: Any) -> dict[str, np.ndarray]:
        """Start world ``world``'s episode from the current state of a highway-env backend env ``env`` (a
        :class:`~sb3_trustcomm.envs.centralised.CentralisedEnv` of the same id and config, just reset): its vehicles
        (:func:`~sb3_trustcomm.batched.convert.from_highway_env`), its attacker labels, a fresh pose history.
        Evaluating both backends on the same episodes starts here.

        :return: the observation of every world (``world``'s row: the episode's first observation)
        """
        from sb3_trustcomm.batched.convert import from_highway_env

        w = int(world)
        from_highway_env(env.scenario, self.sim, w)
        self._attacker[w] = 0.0
        self._attacker[w, list(env.attacker_indices)] = 1.0
        self._drawn[w] = True
        self._history[w] = self.sim.poses()[w][:, None, :]
        self._ep_return[w] = 0.0
        self._ep_len[w] = 0
        return self._obs(self.sim.observe())

    # ------------------------------------------------------------------ VecEnv API
    def reset(self) -> dict[str, np.ndarray]:
        seeds = [s for s in self._seeds if s is not None] if self._seeds else []
        if seeds:
            self.sim.rng = np.random.default_rng(seeds[0])
            self.sim._pool = None
        elif self._seed is not None:
            self.sim.rng = np.random.default_rng(self._seed)
            self.sim._pool = None
            self._seed = None
        self._reset_seeds()
        self._reset_options()
        everything = np.arange(self.num_envs)
        self._drawn[:] = False
        self._reset_worlds(everything)
        return self._obs(self.sim.observe())

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = self.check_actions(actions)

    def check_actions(self, actions: Any) -> np.ndarray:
        """Validate a joint action batch ``(B, N)``; NaN / non-integer / out-of-range -> ``ValueError`` naming the agent
        and the world."""
        a = np.asarray(actions)
        b, n = self.num_envs, self.n_agents
        if a.shape != (b, n):
            if a.size == b * n:
                a = a.reshape(b, n)
            else:
                raise ValueError(f"actions must have shape ({b}, {n}) (one meta-action per agent per world), got {a.shape}")
        if a.dtype.kind == "f":
            bad = ~np.isfinite(a) | (a != np.round(a))
            if bad.any():
                w, i = (int(x[0]) for x in np.nonzero(bad))
                raise ValueError(f"action {a[w, i]!r} of agent {i} in world {w} is not a finite integer meta-action")
        elif a.dtype.kind not in "iub":
            raise ValueError(f"actions must be integers, got dtype {a.dtype}")
        ai = a.astype(np.int64)
        bad = (ai < 0) | (ai >= N_ACTIONS)
        if bad.any():
            w, i = (int(x[0]) for x in np.nonzero(bad))
            raise ValueError(
                f"action {ai[w, i]} of agent {i} in world {w} is out of range, valid meta-actions are 0..{N_ACTIONS - 1}"
            )
        return ai

    def step_wait(self) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, list[dict]]:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        out = self.sim.step(self._actions)
        self._actions = None
        self._history[:, :, :-1] = self._history[:, :, 1:]
        self._history[:, :, -1] = self.sim.poses()
        obs = self._obs(out["obs"])
        rew = out["reward"].astype(np.float32)
        term, trunc = out["terminated"], out["truncated"]
        dones = term | trunc
        self._ep_return += out["reward"]
        self._ep_len += 1
        ag = self.sim.agents
        comps = out["components"]
        infos: list[dict[str, Any]] = []
        for w in range(self.num_envs):
            info = {
                "agents_rewards": out["agents_rewards"][w].copy(),
                "arrived": ag.arrived[w].copy(),
                "crashed": ag.crashed[w].copy(),
                "alive": ag.alive[w].copy(),
                "reward_components": {k: float(v[w]) for k, v in comps.items()},
                **self.sim.info(w),
            }
            if dones[w]:
                info["is_success"] = bool(ag.arrived[w].all() and not ag.crashed[w].any())
                info["TimeLimit.truncated"] = bool(trunc[w] and not term[w])
                info["terminal_observation"] = {k: v[w].copy() for k, v in obs.items()}
                info["episode"] = {
                    "r": float(self._ep_return[w]),
                    "l": int(self._ep_len[w]),
                    "t": round(time.time() - self._t0, 6),
                }
            infos.append(info)
        if dones.any():
            worlds = np.nonzero(dones)[0]
            self._reset_worlds(worlds)
            lidar = out["obs"]
            if self._observe_subset:  # the reset worlds only (a second lidar pass over all B worlds cost ~20 %)
                lidar[worlds] = self.sim.observe(worlds)
            else:
                lidar = self.sim.observe()
            fresh = self._obs(lidar)
            for k in obs:
                obs[k][worlds] = fresh[k][worlds]
        return obs, rew, dones, infos

    def close(self) -> None:
        return None

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """World 0 as an ``rgb_array`` frame (highway-env's viewer on a converted copy of the world)."""
        if self._renderer is None:
            return None
        return self._renderer(self.sim, 0)

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self._renderer is None:
            return [None] * self.num_envs
        return [self._renderer(self.sim, w) for w in range(self.num_envs)]

    # ------------------------------------------------------------------ attribute access (no sub-envs)
    def _indices(self, indices: VecEnvIndices) -> list[int]:
        return list(self._get_indices(indices))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        if attr_name == "render_mode":
            return [self.render_mode for _ in self._indices(indices)]
        value = getattr(self, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        method = getattr(self, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._indices(indices)]
