"""What every batched scenario shares: the agents' episode arrays, the pool of fresh worlds, the agents' set-point
meta-actions, the team reward of :class:`~sb3_trustcomm.envs.scenarios.base.MultiAgentScenarioMixin`, the lidar part
of the observation and the agents' poses.

A scenario module (``intersection``, ``merge``) subclasses :class:`BatchedScenario` and implements ``_fresh`` (``k``
freshly reset worlds), ``step`` and ``observe``; :class:`~sb3_trustcomm.batched.vec_env.BatchedVecEnv` only uses the
interface defined here. Shapes: ``B`` worlds, ``N`` agents, ``V`` vehicle slots.
"""

from __future__ import annotations

from typing import Any

import numpy as np

import sb3_trustcomm.batched.dynamics as dynamics
from sb3_trustcomm.batched.dynamics import IDMParams
from sb3_trustcomm.batched.geometry import LaneArrays, wrap_to_pi
from sb3_trustcomm.batched.lidar import batched_lidar
from sb3_trustcomm.batched.state import VehicleState

__all__ = ["SPEED_STEPS", "AgentState", "BatchedScenario"]

SPEED_STEPS = np.array([1, 2, -1, -2, 0, 0, 0])  # FASTER_MINOR, FASTER_MAJOR, SLOWER_MINOR, SLOWER_MAJOR, IDLE, L, R


class AgentState:
    """Per-world episode arrays: ``arrived``/``crashed``/``alive`` ``(B, N)`` bool, ``time (B,)`` [s]; scenarios add
    their own (every array attribute is copied on reset)."""

    def __init__(self, n_worlds: int, n_agents: int) -> None:
        self.arrived = np.zeros((n_worlds, n_agents), dtype=bool)
        self.crashed = np.zeros((n_worlds, n_agents), dtype=bool)
        self.alive = np.ones((n_worlds, n_agents), dtype=bool)
        self.time = np.zeros(n_worlds)


class BatchedScenario:
    """Base of the batched scenarios for ``n_worlds`` worlds.

    :param geo: lanes of the scenario's road network
    :param config: the validated scenario config (the reference scenario's ``config``)
    :param n_worlds: B
    :param rng: source of randomness (one generator for all worlds: same distributions as highway-env, other streams)
    :param traffic_slots: traffic capacity per world
    :param idm: traffic IDM constants
    :param pool_size: fresh worlds simulated per block (handed out on reset)
    """

    agent_state_class: type[AgentState] = AgentState
    pose_centre = np.zeros(2)
    pose_scale = np.full(2, 100.0)

    def __init__(
        self,
        geo: LaneArrays,
        config: dict[str, Any],
        n_worlds: int,
        rng: np.random.Generator,
        traffic_slots: int = 20,
        idm: IDMParams | None = None,
        pool_size: int = 64,
    ) -> None:
        from sb3_trustcomm.envs.observations import occluder_segments

        self.geo, self.config, self.rng = geo, config, rng
        self.n_worlds, self.n_agents = int(n_worlds), int(config["n_agents"])
        self.n_slots = self.n_agents + int(traffic_slots)
        self.idm = idm or IDMParams()
        self.dt = 1.0 / config["simulation_frequency"]
        self.frames = int(config["simulation_frequency"] // config["policy_frequency"])
        self.grid = np.asarray(config["target_speeds"], dtype=float)
        self.speed_scale = float(max(abs(self.grid[-1]), 1.0))
        self.cells, self.range = int(config["lidar_cells"]), float(config["lidar_range"])
        edges = occluder_segments(config.get("occluders"))
        self.occluders: np.ndarray | None = edges if edges.shape[0] else None
        self.overflow = 0  # spawns skipped for lack of a free traffic slot
        self.pool_size = int(pool_size)
        self._pool: tuple[VehicleState, AgentState] | None = None
        self._pool_next = 0
        self.state = VehicleState.empty(self.n_worlds, self.n_slots, self.n_agents, geo.n_lanes)
        self.agents = self.agent_state_class(self.n_worlds, self.n_agents)

    n_ego_features = 8

    @property
    def obs_dim(self) -> int:
        """Per-agent observation size: ``2 * cells`` lidar values + the ego features."""
        return 2 * self.cells + self.n_ego_features

    # ------------------------------------------------------------------ to implement
    def _fresh(self, k: int) -> tuple[VehicleState, AgentState]:
        raise NotImplementedError

    def step(self, actions: np.ndarray) -> dict[str, Any]:
        raise NotImplementedError

    def observe(self, worlds: np.ndarray | None = None) -> np.ndarray:
        """``(B, N, obs_dim)`` float32 observations, or those of the worlds of the index array ``worlds`` (the VecEnv
        passes the worlds it just reset; a subclass whose ``observe`` takes no ``worlds`` is observed in full)."""
        raise NotImplementedError

    def load_agents(self, scenario: Any, w: int) -> None:
        """Read the agent arrays of a running reference scenario into world ``w`` (:mod:`~sb3_trustcomm.batched.convert`):
        the ones every scenario has; subclasses add theirs after ``super()``."""
        ag = self.agents
        ag.arrived[w], ag.crashed[w], ag.alive[w] = scenario.agent_arrived, scenario.agent_crashed, scenario.agent_alive
        ag.time[w] = scenario.time

    def write_agents(self, w: int, scenario: Any) -> None:
        """Write world ``w``'s agent arrays into a reference scenario (drawing, planners); subclasses extend it."""
        ag = self.agents
        scenario.agent_arrived, scenario.agent_crashed = ag.arrived[w].copy(), ag.crashed[w].copy()
        scenario.agent_alive = ag.alive[w].copy()
        scenario.time = float(ag.time[w])

    def info(self, world: int) -> dict[str, Any]:
        """Scenario-specific per-step info entries of one world (the gymnasium scenario's ``_info`` extras)."""
        return {}

    # ------------------------------------------------------------------ shared
    def reset_worlds(self, worlds: np.ndarray) -> None:
        """Reset the worlds of the index array ``worlds`` (fresh worlds come from the pre-simulated pool)."""
        worlds = np.asarray(worlds, dtype=np.int64).reshape(-1)
        done = 0
        while done < worlds.size:  # as many worlds at once as the pool has left (the pool's draws stay the same)
            if self._pool is None or self._pool_next >= self.pool_size:
                self._pool, self._pool_next = self._fresh(self.pool_size), 0
            st, ag = self._pool
            k = min(worlds.size - done, self.pool_size - self._pool_next)
            w, j = worlds[done : done + k], np.arange(self._pool_next, self._pool_next + k)
            self.state.put(w, st.take(j))
            for name, value in vars(ag).items():
                getattr(self.agents, name)[w] = value[j]
            self._pool_next += k
            done += k

    def speed_to_index(self, speed: np.ndarray) -> np.ndarray:
        """``MDPVehicle.speed_to_index`` (round half to even, like ``np.round``)."""
        g = self.grid
        x = (speed - g[0]) / (g[-1] - g[0])
        return np.clip(np.round(x * (g.size - 1)), 0, g.size - 1).astype(np.int64)

    def apply_speed_actions(self, actions: np.ndarray) -> None:
        """The set-point moves of the meta-actions ``(B, N)`` (validated ints) for alive agents."""
        st, n = self.state, self.n_agents
        moves = SPEED_STEPS[actions]
        change = self.agents.alive & (moves != 0)
        idx = np.clip(self.speed_to_index(st.speed[:, :n]) + moves, 0, self.grid.size - 1)
        st.target_speed[:, :n] = np.where(change, self.grid[idx], st.target_speed[:, :n])

    def rewards(
        self, alive_before: np.ndarray, new_arr: np.ndarray, new_crash: np.ndarray, extra: dict | None = None
    ) -> dict[str, Any]:
        """``_compute_rewards``: per-agent components (+ the scenario's ``extra`` ones), team reward by aggregation."""
        c = self.config
        lo, hi = c["reward_speed_range"]
        speed_term = np.clip((self.state.speed[:, : self.n_agents] - lo) / (hi - lo), 0.0, 1.0)
        comps = {
            "arrival": c["arrival_reward"] * new_arr,
            "collision": c["collision_reward"] * new_crash,
            "time": c["time_penalty"] * alive_before,
            "speed": c["speed_reward"] * speed_term * (alive_before & ~new_crash),
            **(extra or {}),
        }
        agent_rewards = np.zeros(new_arr.shape)
        for v in comps.values():
            agent_rewards = agent_rewards + v
        agg = np.sum if c["reward_aggregation"] == "sum" else np.mean
        return {
            "reward": agg(agent_rewards, axis=1),
            "agents_rewards": agent_rewards,
            "components": {k: agg(v, axis=1) for k, v in comps.items()},
            "new_arr": new_arr,
            "new_crash": new_crash,
        }

    def lidar(
        self, objects: tuple[np.ndarray, np.ndarray] | None = None, worlds: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The agents' raw lidar ``(B, N, C)`` distances and closing speeds against every present vehicle and the
        static road ``objects`` (``positions (K, 2)``, ``half sizes (K, 2)``, heading 0, at rest; after the vehicles
        in highway-env's obstacle list, so a vehicle wins an exact tie). ``worlds``: an index array to scan only those
        worlds (``(len(worlds), N, C)``; each world's rows depend on that world alone, so they equal the full scan's)."""
        st, n = self.state, self.n_agents
        sel = slice(None) if worlds is None else np.asarray(worlds)
        present = st.present[sel]
        b = present.shape[0]
        used = np.nonzero(present.any(axis=0))[0]
        m = max(int(used[-1]) + 1 if used.size else 1, n)
        pos, head, speed = st.pos[sel, :m], st.heading[sel, :m], st.speed[sel, :m]
        vel = speed[..., None] * np.stack([np.cos(head), np.sin(head)], axis=-1)
        valid = np.broadcast_to(present[:, None, :m], (b, n, m)).copy()
        valid[:, np.arange(n), np.arange(n)] = False
        dist, closing = batched_lidar(
            pos[:, :n], head[:, :n], vel[:, :n], pos, head, vel,
            dynamics.LENGTH / 2, dynamics.WIDTH / 2, valid, self.cells, self.range, self.occluders,
        )  # fmt: skip
        if objects is None:
            return dist, closing
        for p, half in zip(*objects, strict=True):  # one call per object, in the worlds where an agent is in range
            d = pos[:, :n] - p
            near = np.nonzero((np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2) <= self.range).any(axis=1))[0]
            if near.size == 0:  # out of range of every agent: it cannot be nearer than what the rays already have
                continue
            k = near.size
            d_o, c_o = batched_lidar(
                pos[near, :n], head[near, :n], vel[near, :n], np.broadcast_to(p, (k, 1, 2)), np.zeros((k, 1)),
                np.zeros((k, 1, 2)), float(half[0]), float(half[1]), np.ones((k, n, 1), dtype=bool), self.cells,
                self.range, self.occluders,
            )  # fmt: skip
            nearer = d_o < dist[near]
            dist[near] = np.where(nearer, d_o, dist[near])
            closing[near] = np.where(nearer, c_o, closing[near])
        return dist, closing

    def lidar_features(self, dist: np.ndarray, closing: np.ndarray) -> np.ndarray:
        """The observation's lidar part ``(B, N, 2 C)`` (B: the rows given): normalised distance and clipped closing
        speed per ray."""
        scale = float(self.config["closing_speed_scale"])
        lid = np.stack([dist / self.range, np.clip(closing / scale, -1.0, 1.0)], axis=-1)
        return lid.reshape(dist.shape[0], self.n_agents, -1)

    def poses(self) -> np.ndarray:
        """``agent_poses()`` of every world: ``(B, N, 4)`` float32 ``[(x, y) - centre) / scale, heading/pi, speed/scale]``
        (``_pose_frame`` of the reference scenario)."""
        st, n = self.state, self.n_agents
        pose = np.empty((self.n_worlds, n, 4), dtype=np.float32)
        pose[..., :2] = (st.pos[:, :n] - self.pose_centre) / self.pose_scale
        pose[..., 2] = wrap_to_pi(st.heading[:, :n]) / np.pi
        pose[..., 3] = st.speed[:, :n] / self.speed_scale
        return np.clip(pose, -2.0, 2.0)
