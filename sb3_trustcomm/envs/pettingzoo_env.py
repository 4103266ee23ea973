"""ParallelView: a PettingZoo ``ParallelEnv`` over the same scenarios and dynamics as :class:`CentralisedEnv`.

Agents ``agent_0 .. agent_{N-1}`` (same order as the centralised env). Per-agent observation, either a Dict

* ``obs`` ``(D,)``: the agent's row of the centralised ``obs`` (lidar + ego features),
* ``pose`` ``(4,)``: its normalised ``[x, y, heading, speed]``,
* ``neighbours`` ``(N,)``: its row of ``comm_mask`` (who is within communication range),

or with ``flat=True`` one ``Box`` of the three concatenated (``D + 4 + N``; what SuperSuit wrappers need). Action:
``Discrete(7)`` meta-actions. Reward: the team reward to every live agent (``shared_reward=True``) or each agent's own
share (``info["agents_rewards"]``). An agent leaves ``agents`` when it crashes or arrives (``terminations`` True);
everybody leaves when the episode terminates or is truncated. ``state()`` is the flattened global
``[obs, pose, alive]`` for centralised critics.

SuperSuit / SB3 (``pad_dead=True``, usually with ``flat=True``): agents never leave before the episode ends. A dead
agent (arrived or crashed) gets a zero observation, reward 0 and ``infos[a]["alive"] = False``, its actions are
ignored, and at the end *every* agent gets ``terminations`` and ``truncations`` both True (the real cause is in
``infos[a]["episode_end"]``: ``"terminated"`` or ``"truncated"``). This is what the standard recipe needs::

    env = ParallelView("intersection", flat=True, pad_dead=True)
    env = ss.black_death_v3(env)                       # optional here: nobody leaves
    venv = ss.pettingzoo_env_to_vec_env_v1(env)
    venv = ss.concat_vec_envs_v1(venv, 2, num_cpus=0, base_class="stable_baselines3")
    PPO("MlpPolicy", venv).learn(...)                  # examples/supersuit_ppo.py

Why both flags: SuperSuit 3.11's ``pettingzoo_env_to_vec_env_v1`` refuses a changing agent set unless
``black_death=True``, and ``black_death_v3`` ends an episode only when ``(terminations & truncations).all()``; an env
that ends with terminations alone (the default mode here, and every episode that ends by arrival or crash) is never
seen to end, and the next step reaches a finished env. SuperSuit's SB3 wrapper ORs the two flags into ``dones``
anyway, so both-True changes nothing for learning (no bootstrap either way). Black death also needs a ``Box``
observation: use ``flat=True``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from sb3_trustcomm.envs.actions import ACTION_INDEX, N_ACTIONS, check_agent_action
from sb3_trustcomm.envs.centralised import CentralisedEnv

__all__ = ["ParallelView"]


class ParallelView(ParallelEnv):
    """PettingZoo parallel view of a TrustComm scenario.

    :param scenario: scenario name, class or instance (as for :class:`CentralisedEnv`)
    :param config: wrapper + scenario config overrides
    :param render_mode: None or ``"rgb_array"`` / ``"human"``
    :param flat: per-agent ``Box`` observation instead of a ``Dict``
    :param shared_reward: give every live agent the team reward (True) or its own share (False)
    :param base_config: defaults under ``config``
    :param pad_dead: keep dead agents until the episode ends, with zero observations (SuperSuit / SB3, see above)
    """

    metadata = {"render_modes": ["human", "rgb_array"], "name": "trustcomm_parallel_v0", "is_parallelizable": True}

    def __init__(
        self,
        scenario: Any = "intersection",
        config: dict[str, Any] | None = None,
        render_mode: str | None = None,
        flat: bool = False,
        shared_reward: bool = True,
        base_config: dict[str, Any] | None = None,
        pad_dead: bool = False,
    ) -> None:
        self.env = CentralisedEnv(scenario, config=config, render_mode=render_mode, base_config=base_config)
        self.render_mode = render_mode
        self.flat = bool(flat)
        self.pad_dead = bool(pad_dead)
        self._dead: set[str] = set()
        self.shared_reward = bool(shared_reward)
        n, d = self.env.n_agents, self.env.obs_dim
        self.n_agents = n
        self.possible_agents = [f"agent_{i}" for i in range(n)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        if self.flat:
            low = np.concatenate([-np.ones(d), -2 * np.ones(4), np.zeros(n)]).astype(np.float32)
            high = np.concatenate([np.ones(d), 2 * np.ones(4), np.ones(n)]).astype(np.float32)
            make_obs = lambda: spaces.Box(low, high, dtype=np.float32)  # noqa: E731
        else:
            make_obs = lambda: spaces.Dict(  # noqa: E731
                {
                    "obs": spaces.Box(-1.0, 1.0, (d,), np.float32),
                    "pose": spaces.Box(-2.0, 2.0, (4,), np.float32),
                    "neighbours": spaces.Box(0.0, 1.0, (n,), np.float32),
                }
            )
        self.observation_spaces = {a: make_obs() for a in self.possible_agents}
        self.action_spaces = {a: spaces.Discrete(N_ACTIONS) for a in self.possible_agents}
        self.state_space = spaces.Box(-2.0, 2.0, (n * (d + 4 + 1),), np.float32)
        self._last: dict[str, np.ndarray] | None = None

    def observation_space(self, agent: str) -> spaces.Space:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self.action_spaces[agent]

    def _agent_obs(self, d: dict[str, np.ndarray], i: int) -> Any:
        if self.flat:
            return np.concatenate([d["obs"][i], d["pose"][i], d["comm_mask"][i]]).astype(np.float32)
        return {"obs": d["obs"][i].copy(), "pose": d["pose"][i].copy(), "neighbours": d["comm_mask"][i].copy()}

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict[str, Any], dict[str, dict]]:
        d, _ = self.env.reset(seed=seed, options=options)
        self._last = d
        self.agents = list(self.possible_agents)
        self._dead = set()
        obs = {a: self._agent_obs(d, i) for a, i in self._index.items()}
        infos = {a: {"attacker": bool(d["attacker"][i])} for a, i in self._index.items()}
        return obs, infos

    def step(
        self, actions: dict[str, Any]
    ) -> tuple[dict[str, Any], dict[str, float], dict[str, bool], dict[str, bool], dict[str, dict]]:
        """Step the live agents; agents missing from ``actions`` keep their set-point (IDLE)."""
        if not self.agents:
            raise RuntimeError("ParallelView.step() called with no live agents: call reset() first")
        joint = np.full(self.n_agents, ACTION_INDEX["IDLE"], dtype=np.int64)
        for agent, action in actions.items():
            if agent not in self._index:
                raise ValueError(f"action for unknown agent {agent!r}; agents are {self.possible_agents}")
            if agent in self.agents:
                joint[self._index[agent]] = check_agent_action(action, repr(agent))
        d, reward, terminated, truncated, info = self.env.step(joint)
        self._last = d
        if self.pad_dead:
            return self._padded_step(d, reward, terminated, truncated, info)
        live = self.agents
        obs, rewards, terms, truncs, infos = {}, {}, {}, {}, {}
        for agent in live:
            i = self._index[agent]
            obs[agent] = self._agent_obs(d, i)
            rewards[agent] = float(reward) if self.shared_reward else float(info["agents_rewards"][i])
            terms[agent] = bool(terminated or info["arrived"][i] or info["crashed"][i])
            truncs[agent] = bool(truncated and not terms[agent])
            infos[agent] = {"arrived": bool(info["arrived"][i]), "crashed": bool(info["crashed"][i])}
            if "is_success" in info:
                infos[agent]["is_success"] = bool(info["is_success"])
        self.agents = [a for a in live if not (terms[a] or truncs[a])]
        return obs, rewards, terms, truncs, infos

    def _zero_obs(self, agent: str) -> Any:
        space = self.observation_spaces[agent]
        if isinstance(space, spaces.Dict):
            return {k: np.zeros(s.shape, dtype=s.dtype) for k, s in space.spaces.items()}
        return np.zeros(space.shape, dtype=space.dtype)

    def _padded_step(
        self, d: dict[str, np.ndarray], reward: float, terminated: bool, truncated: bool, info: dict[str, Any]
    ) -> tuple[dict[str, Any], dict[str, float], dict[str, bool], dict[str, bool], dict[str, dict]]:
        """``pad_dead`` step: every agent reported, dead ones zeroed; both end flags for everybody at the end."""
        end = bool(terminated or truncated)
        obs, rewards, terms, truncs, infos = {}, {}, {}, {}, {}
        for agent in self.possible_agents:
            i = self._index[agent]
            was_dead = agent in self._dead
            obs[agent] = self._zero_obs(agent) if was_dead else self._agent_obs(d, i)
            own = float(reward) if self.shared_reward else float(info["agents_rewards"][i])
            rewards[agent] = 0.0 if was_dead else own
            terms[agent] = truncs[agent] = end
            infos[agent] = {"arrived": bool(info["arrived"][i]), "crashed": bool(info["crashed"][i]), "alive": not was_dead}
            if info["arrived"][i] or info["crashed"][i]:
                self._dead.add(agent)
            if end:
                infos[agent]["episode_end"] = "terminated" if terminated else "truncated"
                if "is_success" in info:
                    infos[agent]["is_success"] = bool(info["is_success"])
        if end:
            self.agents = []
        return obs, rewards, terms, truncs, infos

    def state(self) -> np.ndarray:
        """Global state ``(N * (D + 4 + 1),)``: all agents' obs, poses and alive flags."""
        if self._last is None:
            raise RuntimeError("ParallelView.state() called before reset()")
        d = self._last
        return np.concatenate([d["obs"].ravel(), d["pose"].ravel(), d["alive"]]).astype(np.float32)

    def render(self) -> np.ndarray | None:
        return self.env.render()

    def close(self) -> None:
        self.env.close()
