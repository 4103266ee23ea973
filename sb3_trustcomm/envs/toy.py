"""CommRelayEnv: a tiny, fast multi-agent environment where communication genuinely matters.

It has exactly the Dict observation and ``MultiDiscrete([7] * N)`` action contract of the driving scenarios
(``docs/ARCHITECTURE.md``), so every policy, attack and algorithm can be unit-tested and smoke-trained on it in
seconds (pure numpy, several thousand steps per second).

The task. At every step one random alive agent, the *scout*, privately sees a random symbol ``s`` in
``{0, ..., 6}``. Every alive agent is rewarded ``1`` for choosing action ``s``, ``0`` otherwise; the team reward
is the mean over alive agents. Only the scout can see the symbol, so the others must read it from the scout's
message: without communication the best team accuracy is ``(1 + (N - 1) / 7) / N`` (0.36 for N = 4), with it up
to the fraction of agents within communication range of the scout. The episode lasts ``horizon`` steps and
``is_success`` is True when the episode's mean team accuracy reaches ``success_threshold`` (default 0.7, so a
no-communication policy never succeeds and a random one essentially never does).

Poses ``[x, y, heading, speed]`` follow a smooth random walk in the box ``[-1, 1]^2`` (reflecting walls), and
``comm_mask`` connects agents closer than ``comm_range``. Every agent's local observation carries its own pose,
so messages depend on poses and the ToM predictor has something to predict from a partner's pose history.

Local observation of agent ``i`` (``obs_dim = 12``): ``[is_scout, one_hot(s) if scout else 0 (7), pose (4)]``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_trustcomm.envs.actions import check_joint_action
from sb3_trustcomm.envs.spaces import comm_observation_space

__all__ = ["ENV_ID", "N_SYMBOLS", "CommRelayEnv", "register_toy"]

ENV_ID = "TrustComm/CommRelay-v0"
N_SYMBOLS = 7  # = the 7 meta-actions of the driving scenarios


class CommRelayEnv(gym.Env):
    """Relay a privately seen symbol to the team (see module docstring).

    :param config: overrides of :meth:`default_config`; an unknown key or a bad value raises ``ValueError``
        naming it
    :param render_mode: None or ``"rgb_array"`` (what SB3's ``make_vec_env`` asks for): :meth:`render` draws the
        box, the communication links and the agents (scout green, attackers red, others blue, dead grey)
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 4}
    #: side of the square image :meth:`render` returns, in pixels
    RENDER_SIZE = 128

    @staticmethod
    def default_config() -> dict[str, Any]:
        """Default configuration; ``CommRelayEnv(config)`` merges ``config`` into it."""
        return {
            "n_agents": 4,
            "horizon": 16,  # steps per episode
            "history": 8,  # H, rows of pose_history
            "comm_range": 2.0,  # in normalised box units, the box is [-1, 1]^2
            "speed": 0.1,  # max distance moved per step
            "turn_std": 0.5,  # std of the heading change per step, radians
            "success_threshold": 0.7,  # episode mean team accuracy for is_success
            "dead_prob": 0.0,  # per-episode probability that an agent is dead from the start (never all)
            "attackers": (),  # agent indices whose messages are adversarial (only the attack module reads it)
        }

    def __init__(self, config: dict[str, Any] | None = None, render_mode: str | None = None) -> None:
        super().__init__()
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode {render_mode!r} is not supported by CommRelayEnv: None or one of {self.metadata['render_modes']}"
            )
        self.render_mode = render_mode
        self.config = self._validate(config or {})
        cfg = self.config
        self.n_agents: int = cfg["n_agents"]
        self.horizon: int = cfg["horizon"]
        self.history: int = cfg["history"]
        self.obs_dim = 1 + N_SYMBOLS + 4
        n, h = self.n_agents, self.history
        self.observation_space = comm_observation_space(n, self.obs_dim, h, pose_bound=1.0)
        self.action_space = spaces.MultiDiscrete([N_SYMBOLS] * n)
        self._attacker = np.zeros(n, dtype=np.float32)
        self._attacker[list(cfg["attackers"])] = 1.0
        self._pos = np.zeros((n, 2))
        self._heading = np.zeros(n)
        self._speed = np.zeros(n)
        self._alive = np.ones(n, dtype=bool)
        self._pose_history = np.zeros((n, h, 4), dtype=np.float32)
        self._scout = 0
        self._symbol = 0
        self._t = 0
        self._correct_sum = 0.0

    def _validate(self, config: dict[str, Any]) -> dict[str, Any]:
        cfg = self.default_config()
        unknown = sorted(set(config) - set(cfg))
        if unknown:
            raise ValueError(f"unknown CommRelayEnv config key(s) {unknown}; valid keys are {sorted(cfg)}")
        cfg.update(config)
        for key in ("n_agents", "horizon", "history"):
            if not isinstance(cfg[key], (int, np.integer)) or cfg[key] < (2 if key == "n_agents" else 1):
                raise ValueError(f"config[{key!r}] must be an int >= {2 if key == 'n_agents' else 1}, got {cfg[key]!r}")
        for key in ("comm_range", "speed", "turn_std"):
            if not float(cfg[key]) >= 0.0:
                raise ValueError(f"config[{key!r}] must be a float >= 0, got {cfg[key]!r}")
        for key in ("success_threshold", "dead_prob"):
            if not 0.0 <= float(cfg[key]) <= 1.0:
                raise ValueError(f"config[{key!r}] must be in [0, 1], got {cfg[key]!r}")
        attackers = tuple(int(a) for a in cfg["attackers"])
        bad = [a for a in attackers if not 0 <= a < cfg["n_agents"]]
        if bad:
            raise ValueError(f"config['attackers'] has indices {bad} outside [0, {cfg['n_agents']})")
        cfg["attackers"] = attackers
        return cfg

    # ------------------------------------------------------------------ dynamics
    def _pose(self) -> np.ndarray:
        """``(N, 4)`` normalised poses ``[x, y, heading / pi, speed / max_speed]``, zeros for dead agents."""
        max_speed = max(self.config["speed"], 1e-8)
        pose = np.concatenate(
            [self._pos, (self._heading / np.pi)[:, None], (self._speed / max_speed)[:, None]], axis=1
        ).astype(np.float32)
        pose[~self._alive] = 0.0
        return np.clip(pose, -1.0, 1.0)

    def _move(self) -> None:
        self._heading = self._heading + self.np_random.normal(0.0, self.config["turn_std"], self.n_agents)
        self._heading = (self._heading + np.pi) % (2 * np.pi) - np.pi
        step = self._speed[:, None] * np.stack([np.cos(self._heading), np.sin(self._heading)], axis=1)
        pos = self._pos + step
        # reflect at the walls of [-1, 1]^2 and mirror the heading accordingly
        over_x, over_y = np.abs(pos[:, 0]) > 1.0, np.abs(pos[:, 1]) > 1.0
        pos[:, 0] = np.where(over_x, np.sign(pos[:, 0]) * 2.0 - pos[:, 0], pos[:, 0])
        pos[:, 1] = np.where(over_y, np.sign(pos[:, 1]) * 2.0 - pos[:, 1], pos[:, 1])
        self._heading = np.where(over_x, np.pi - self._heading, self._heading)
        self._heading = np.where(over_y, -self._heading, self._heading)
        self._heading = (self._heading + np.pi) % (2 * np.pi) - np.pi
        self._pos = np.clip(pos, -1.0, 1.0)

    def _new_symbol(self) -> None:
        self._scout = int(self.np_random.choice(np.flatnonzero(self._alive)))
        self._symbol = int(self.np_random.integers(N_SYMBOLS))

    def _observation(self) -> dict[str, np.ndarray]:
        n = self.n_agents
        pose = self._pose()
        obs = np.zeros((n, self.obs_dim), dtype=np.float32)
        obs[self._scout, 0] = 1.0
        obs[self._scout, 1 + self._symbol] = 1.0
        obs[:, 1 + N_SYMBOLS :] = pose
        obs[~self._alive] = 0.0
        dist = np.linalg.norm(self._pos[:, None, :] - self._pos[None, :, :], axis=-1)
        comm = (dist <= self.config["comm_range"]) & self._alive[:, None] & self._alive[None, :]
        np.fill_diagonal(comm, False)
        return {
            "obs": obs,
            "pose": pose,
            "pose_history": self._pose_history.copy(),
            "comm_mask": comm.astype(np.float32),
            "alive": self._alive.astype(np.float32),
            "attacker": self._attacker.copy(),
        }

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        n = self.n_agents
        self._pos = self.np_random.uniform(-1.0, 1.0, (n, 2))
        self._heading = self.np_random.uniform(-np.pi, np.pi, n)
        self._speed = self.np_random.uniform(0.5, 1.0, n) * self.config["speed"]
        self._alive = self.np_random.random(n) >= self.config["dead_prob"]
        if not self._alive.any():
            self._alive[self.np_random.integers(n)] = True
        self._pose_history = np.repeat(self._pose()[:, None, :], self.history, axis=1)
        self._t = 0
        self._correct_sum = 0.0
        self._new_symbol()
        return self._observation(), {}

    def step(self, action: np.ndarray):
        action = check_joint_action(np.asarray(action).reshape(-1), self.n_agents)
        correct = (action == self._symbol) & self._alive
        agents_rewards = correct.astype(np.float32)
        reward = float(agents_rewards[self._alive].mean())
        self._correct_sum += reward
        self._t += 1

        self._move()
        self._pose_history = np.concatenate([self._pose_history[:, 1:], self._pose()[:, None, :]], axis=1)
        self._new_symbol()
        terminated = self._t >= self.horizon
        info: dict[str, Any] = {
            "agents_rewards": agents_rewards,
            "arrived": np.zeros(self.n_agents, dtype=bool),
            "crashed": np.zeros(self.n_agents, dtype=bool),
        }
        if terminated:
            info["team_accuracy"] = self._correct_sum / self.horizon
            info["is_success"] = bool(info["team_accuracy"] >= self.config["success_threshold"])
        return self._observation(), reward, terminated, False, info

    def render(self) -> np.ndarray | None:
        """An ``(S, S, 3)`` uint8 image of the current state with ``render_mode="rgb_array"``, else None."""
        if self.render_mode != "rgb_array":
            return None
        size = self.RENDER_SIZE
        img = np.full((size, size, 3), 255, dtype=np.uint8)
        px = np.clip(((self._pos + 1.0) / 2.0 * (size - 1)).round().astype(int), 0, size - 1)
        comm = self._observation()["comm_mask"] > 0
        for i, j in zip(*np.nonzero(np.triu(comm)), strict=True):  # links as grey dotted lines
            for t in np.linspace(0.0, 1.0, 2 * size)[::3]:
                x, y = (px[i] + t * (px[j] - px[i])).round().astype(int)
                img[y, x] = (190, 190, 190)
        for i in range(self.n_agents):
            colour = (150, 150, 150) if not self._alive[i] else (40, 90, 220)
            if self._alive[i] and self._attacker[i]:
                colour = (220, 40, 40)
            if self._alive[i] and i == self._scout:
                colour = (30, 170, 60)
            x, y = px[i]
            img[max(0, y - 3) : y + 4, max(0, x - 3) : x + 4] = colour
        return img


def register_toy() -> None:
    """Register :class:`CommRelayEnv` as ``TrustComm/CommRelay-v0`` (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="sb3_trustcomm.envs.toy:CommRelayEnv")
