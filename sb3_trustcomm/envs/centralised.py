"""CentralisedEnv: the gymnasium env SB3 trains on (one Dict observation / MultiDiscrete action for the whole team).

Observation (docs/ARCHITECTURE.md), ``N = n_agents``, ``D = obs_dim = 2 * lidar_cells + n_ego_features``, float32:

=================  ===============  ==========================================================================
key                shape            meaning
=================  ===============  ==========================================================================
``obs``            ``(N, D)``       ego-frame lidar (distance, closing speed) + ego features; zeros when dead
``pose``           ``(N, 4)``       ``[x, y, heading, speed]`` normalised to about [-1, 1]
``pose_history``   ``(N, H, 4)``    last ``H = history_length`` poses, oldest first, last row = ``pose``
``comm_mask``      ``(N, N)``       1 where i != j, both alive and within ``comm_range`` metres
``alive``          ``(N,)``         1 while driving (not arrived, not crashed)
``attacker``       ``(N,)``         1 for this episode's adversarial agents (read by the attack module only)
=================  ===============  ==========================================================================

Action: ``MultiDiscrete([7] * N)``; actions of dead agents are ignored. Reward: the scenario's team reward. Info each
step: ``agents_rewards (N,)``, ``arrived (N,)``, ``crashed (N,)``, ``alive (N,)``, ``reward_components``; on the last
step ``is_success`` (every agent arrived and none crashed).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded

from sb3_trustcomm.envs.actions import N_ACTIONS, check_joint_action
from sb3_trustcomm.envs.config import (
    ConfigError,
    check_choice,
    check_float,
    check_int,
    check_keys,
    draw_attackers,
    resolve_attackers,
)
from sb3_trustcomm.envs.scenarios import MultiAgentScenarioMixin, get_scenario_class
from sb3_trustcomm.envs.spaces import comm_observation_space

__all__ = ["WRAPPER_DEFAULTS", "CentralisedEnv"]

WRAPPER_DEFAULTS: dict[str, Any] = {
    "comm_range": 60.0,  # [m] DSRC-like range (paper section V.A)
    "history_length": 8,  # pose_history window H
    "attackers": None,  # None | list of agent indices | int count drawn per episode
    "attackers_resample": True,  # with an int count: redraw every episode (True) or once (False)
}
"""Keys handled by the wrapper; every other config key goes to the scenario."""


class CentralisedEnv(gym.Env):
    """Centralised multi-agent driving env over a TrustComm scenario.

    :param scenario: scenario name (``"intersection"``, ``"highway"``, ``"merge"``), class, or instance
    :param config: overrides: wrapper keys (:data:`WRAPPER_DEFAULTS`) and scenario keys (its ``default_config()``)
    :param render_mode: ``None``, ``"rgb_array"`` or ``"human"`` (delegated to highway-env)
    :param base_config: defaults applied under ``config`` (used by registered ids, e.g. ``{"n_agents": 8}``)
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 2}

    def __init__(
        self,
        scenario: str | type | MultiAgentScenarioMixin = "intersection",
        config: dict[str, Any] | None = None,
        render_mode: str | None = None,
        base_config: dict[str, Any] | None = None,
    ) -> None:
        super().__init__()
        if config is not None and not isinstance(config, dict):
            raise ConfigError(f"config must be a dict, got {type(config).__name__}: {config!r}")
        merged = {**(base_config or {}), **(config or {})}
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(
                f"render_mode={render_mode!r} is invalid: must be None or one of {self.metadata['render_modes']}"
            )
        self.render_mode = render_mode
        wrapper_cfg = {k: merged.pop(k) for k in list(merged) if k in WRAPPER_DEFAULTS}

        if isinstance(scenario, MultiAgentScenarioMixin):
            self.scenario = scenario
            if merged:
                scenario.configure(merged)
            self.render_mode = scenario.render_mode
        else:
            cls = scenario if isinstance(scenario, type) else get_scenario_class(scenario)
            if not (isinstance(cls, type) and issubclass(cls, MultiAgentScenarioMixin)):
                raise ConfigError(f"scenario={scenario!r} is invalid: must be a scenario name, class or instance")
            check_keys(merged, set(cls.default_config()) | set(WRAPPER_DEFAULTS), cls.__name__)
            self.scenario = cls(config=merged, render_mode=render_mode)

        self.config: dict[str, Any] = {**WRAPPER_DEFAULTS, **wrapper_cfg}
        self.n_agents: int = self.scenario.n_agents
        self.obs_dim: int = self.scenario.obs_dim
        self._validate_config()
        self.comm_range = float(self.config["comm_range"])
        self.history_length = int(self.config["history_length"])
        self._attackers_spec = resolve_attackers(self.config["attackers"], self.n_agents)

        n, h = self.n_agents, self.history_length
        self.observation_space = comm_observation_space(n, self.obs_dim, h, pose_bound=2.0)
        self.action_space = spaces.MultiDiscrete([N_ACTIONS] * n)
        self.metadata = {**self.metadata, "render_fps": 2 * int(self.scenario.config["policy_frequency"])}

        self._eye = np.eye(n, dtype=bool)
        self._history = np.zeros((n, h, 4), dtype=np.float32)
        self._attacker = np.zeros(n, dtype=np.float32)
        self.attacker_indices: list[int] = []
        self._attackers_drawn = False
        self._needs_reset = True

    def _validate_config(self) -> None:
        c = self.config
        check_float(c, "comm_range", 0.0)
        check_int(c, "history_length", 1)
        check_choice(c, "attackers_resample", [True, False])

    # ------------------------------------------------------------------ helpers
    def _draw_attackers(self) -> None:
        spec = self._attackers_spec
        if isinstance(spec, int) and self._attackers_drawn and not self.config["attackers_resample"]:
            idx = self.attacker_indices
        else:
            idx = draw_attackers(spec, self.n_agents, self.np_random)
        self._attackers_drawn = True
        self.attacker_indices = list(idx)
        self._attacker = np.zeros(self.n_agents, dtype=np.float32)
        self._attacker[idx] = 1.0

    def comm_mask(self) -> np.ndarray:
        """``(N, N)`` float32: 1 where i != j, both alive and ``||p_i - p_j|| <= comm_range``."""
        pos = self.scenario.agent_positions()
        diff = pos[:, None, :] - pos[None, :, :]
        close = np.einsum("ijk,ijk->ij", diff, diff) <= self.comm_range**2
        alive = self.scenario.agent_alive
        mask = close & alive[:, None] & alive[None, :] & ~self._eye
        return mask.astype(np.float32)

    def _observation(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        return {
            "obs": np.asarray(obs, dtype=np.float32).copy(),
            "pose": self._history[:, -1].copy(),
            "pose_history": self._history.copy(),
            "comm_mask": self.comm_mask(),
            "alive": self.scenario.agent_alive.astype(np.float32),
            "attacker": self._attacker.copy(),
        }

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict[str, np.ndarray], dict]:
        super().reset(seed=seed)
        if options and "config" in options:
            raise ConfigError(
                f"options['config'] = {options['config']!r} is not supported: build a new env to change its config"
            )
        obs, _ = self.scenario.reset(seed=seed, options=options)
        self._draw_attackers()
        pose = self.scenario.agent_poses()
        self._history[:] = pose[:, None, :]
        self._needs_reset = False
        info = {
            "arrived": self.scenario.agent_arrived.copy(),
            "crashed": self.scenario.agent_crashed.copy(),
            "alive": self.scenario.agent_alive.copy(),
            "attackers": list(self.attacker_indices),
        }
        return self._observation(obs), info

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict]:
        if self._needs_reset:
            raise ResetNeeded(
                "CentralisedEnv.step() called on a finished episode (or before the first reset): the previous step "
                "returned terminated or truncated; call reset() before stepping again"
            )
        joint = check_joint_action(action, self.n_agents)
        obs, reward, terminated, truncated, info = self.scenario.step(joint)
        self._history[:, :-1] = self._history[:, 1:]
        self._history[:, -1] = self.scenario.agent_poses()
        info["alive"] = self.scenario.agent_alive.copy()
        if terminated or truncated:
            self._needs_reset = True
            info.setdefault("is_success", self.scenario.is_success())
        return self._observation(obs), float(reward), bool(terminated), bool(truncated), info

    def render(self) -> np.ndarray | None:
        """Delegate to highway-env (``rgb_array``: ``(H, W, 3)`` uint8)."""
        if self.render_mode is None:
            gym.logger.warn("CentralisedEnv.render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        return self.scenario.render()

    def close(self) -> None:
        self.scenario.close()
