"""B worlds of :class:`~sb3_trustcomm.envs.scenarios.intersection.IntersectionScenario`, stepped as arrays.

The procedures are the scenario's (and stock ``IntersectionEnv``'s): warm-up traffic (``initial_vehicle_count - 1``
spawn tries along the approaches, 3 s of simulation, a straight-going challenger), staggered agents with a uniform
reachable destination, removal of traffic within 20 m of an agent, one spawn try per policy step after despawning
traffic that leaves; arrival = ``exit_distance`` metres into the agent's own exit lane; the team reward, success and
termination rules of :class:`~sb3_trustcomm.envs.scenarios.base.MultiAgentScenarioMixin`.

Randomness comes from one ``numpy.random.Generator`` for all worlds (draws are vectorised), so worlds follow the same
distributions as the highway-env backend but not the same random streams. Fresh worlds (with their 3 s warm-up) are
simulated in blocks of ``pool_size`` and handed out on reset, so a reset costs a fraction of a policy step.
"""

from __future__ import annotations

from typing import Any

import numpy as np

import sb3_trustcomm.batched.dynamics as dynamics
import sb3_trustcomm.batched.rules as rules
from sb3_trustcomm.batched.dynamics import IDMParams
from sb3_trustcomm.batched.geometry import LaneArrays, wrap_to_pi
from sb3_trustcomm.batched.lidar import batched_lidar
from sb3_trustcomm.batched.state import VehicleState

__all__ = ["AgentState", "BatchedIntersection"]

_SPEED_STEPS = np.array([1, 2, -1, -2, 0, 0, 0])  # FASTER_MINOR, FASTER_MAJOR, SLOWER_MINOR, SLOWER_MAJOR, IDLE, L, R


class AgentState:
    """Per-world episode arrays: ``dest``/``corner`` ``(B, N)`` int, ``arrived``/``crashed``/``alive`` ``(B, N)`` bool,
    ``time (B,)`` [s]."""

    def __init__(self, n_worlds: int, n_agents: int) -> None:
        self.dest = np.zeros((n_worlds, n_agents), dtype=np.int64)
        self.corner = np.zeros((n_worlds, n_agents), dtype=np.int64)
        self.arrived = np.zeros((n_worlds, n_agents), dtype=bool)
        self.crashed = np.zeros((n_worlds, n_agents), dtype=bool)
        self.alive = np.ones((n_worlds, n_agents), dtype=bool)
        self.time = np.zeros(n_worlds)


class BatchedIntersection:
    """The intersection scenario for ``n_worlds`` worlds.

    :param geo: lanes of the scenario's road network
    :param config: the validated scenario config (``IntersectionScenario.config``)
    :param n_worlds: B
    :param rng: source of randomness
    :param traffic_slots: traffic capacity per world (a spawn with no free slot is skipped and counted)
    :param idm: traffic IDM constants
    """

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
        self.geo, self.config, self.rng = geo, config, rng
        self.n_worlds, self.n_agents = int(n_worlds), int(config["n_agents"])
        self.n_slots = self.n_agents + int(traffic_slots)
        self.idm = idm or IDMParams(7.0, 6.0, -3.0)
        self.dt = 1.0 / config["simulation_frequency"]
        self.frames = int(config["simulation_frequency"] // config["policy_frequency"])
        self.regulation_period = int(1 / self.dt / 2)  # RegulatedRoad.REGULATION_FREQUENCY = 2
        self.grid = np.asarray(config["target_speeds"], dtype=float)
        self.speed_scale = float(max(abs(self.grid[-1]), 1.0))
        self.cells, self.range = int(config["lidar_cells"]), float(config["lidar_range"])
        from sb3_trustcomm.envs.observations import occluder_segments

        edges = occluder_segments(config.get("occluders"))
        self.occluders: np.ndarray | None = edges if edges.shape[0] else None
        self.approach = np.array([geo.lane_id((f"o{c}", f"ir{c}", 0)) for c in range(4)])
        self.turn = np.array([[geo.lane_id((f"ir{a}", f"il{b}", 0)) if a != b else -1 for b in range(4)] for a in range(4)])
        self.exit = np.array([geo.lane_id((f"il{d}", f"o{d}", 0)) for d in range(4)])
        self.leaving = np.array(["il" in i[0] and "o" in i[1] for i in geo.index])
        self.overflow = 0  # spawns skipped for lack of a free traffic slot
        self.pool_size = int(pool_size)
        self._pool: tuple[VehicleState, AgentState] | None = None
        self._pool_next = 0
        self.state = VehicleState.empty(self.n_worlds, self.n_slots, self.n_agents, geo.n_lanes)
        self.agents = AgentState(self.n_worlds, self.n_agents)

    # ------------------------------------------------------------------ spawning
    def _plan(self, st: VehicleState, w: np.ndarray, v: np.ndarray, a: np.ndarray, b: np.ndarray) -> None:
        """``plan_route_to(o{b})`` from the vehicle's closest lane on approach ``a``."""
        st.route[w, v, 0] = st.lane[w, v]
        st.route[w, v, 1] = self.turn[a, b]
        st.route[w, v, 2] = self.exit[b]
        st.route_head[w, v] = 0
        st.route_len[w, v] = 3
        st.target_lane[w, v] = st.lane[w, v]

    def spawn(
        self,
        st: VehicleState,
        worlds: np.ndarray,
        longitudinal: float = 0.0,
        position_deviation: float = 1.0,
        speed_deviation: float = 1.0,
        spawn_probability: float = 0.6,
        go_straight: bool = False,
    ) -> None:
        """``IntersectionEnv._spawn_vehicle`` in each world of the index array ``worlds``."""
        k = worlds.size
        if k == 0 or spawn_probability <= 0.0:  # highway-env returns if uniform() > p: always at p = 0 (but for a 0.0 draw)
            return
        rng = self.rng
        go = rng.uniform(size=k) <= spawn_probability
        a = rng.integers(0, 4, size=k)
        b = (a + 2) % 4 if go_straight else (a + rng.integers(1, 4, size=k)) % 4
        lon = longitudinal + 5.0 + rng.normal(size=k) * position_deviation
        speed = 8.0 + rng.normal(size=k) * speed_deviation
        delta = rng.uniform(3.5, 4.5, size=k)
        lane = self.approach[a]
        pos = self.geo.position(lane, lon)
        head = self.geo.heading_at(lane, lon)
        d = st.pos[worlds] - pos[:, None, :]
        near = (st.present[worlds] & (np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2) < 15)).any(axis=1)
        go &= ~near
        free = ~st.present[worlds, self.n_agents :]
        has_free = free.any(axis=1)
        self.overflow += int((go & ~has_free).sum())
        go &= has_free
        if not go.any():
            return
        w, a, b = worlds[go], a[go], b[go]
        v = self.n_agents + np.argmax(free[go], axis=1)
        st.pos[w, v], st.heading[w, v], st.speed[w, v] = pos[go], head[go], speed[go]
        st.lane[w, v] = self.geo.closest(pos[go], head[go])
        self._plan(st, w, v, a, b)
        st.target_speed[w, v] = speed[go]
        st.delta[w, v] = delta[go]
        st.timer[w, v] = (pos[go].sum(axis=1) * np.pi) % 1.0
        st.present[w, v] = True
        st.order[w, v] = st.next_order[w]
        st.next_order[w] += 1
        st.yielding[w, v] = st.crashed[w, v] = st.has_impact[w, v] = False
        st.impact[w, v] = 0.0
        st.s_all[w, v], st.r_all[w, v] = self.geo.local_all(pos[go])

    def speed_to_index(self, speed: np.ndarray) -> np.ndarray:
        """``MDPVehicle.speed_to_index`` (round half to even, like ``np.round``)."""
        g = self.grid
        x = (speed - g[0]) / (g[-1] - g[0])
        return np.clip(np.round(x * (g.size - 1)), 0, g.size - 1).astype(np.int64)

    def _fresh(self, k: int) -> tuple[VehicleState, AgentState]:
        """``k`` freshly reset worlds: warm-up traffic, challenger, agents (``IntersectionScenario._make_vehicles``)."""
        c, rng, n = self.config, self.rng, self.n_agents
        st = VehicleState.empty(k, self.n_slots, n, self.geo.n_lanes)
        ag = AgentState(k, n)
        idx = np.arange(k)
        count = int(c["initial_vehicle_count"])
        for t in range(count - 1):
            self.spawn(st, idx, float(np.linspace(0, 80, count)[t]))
        everywhere = np.ones(k, dtype=bool)
        for _ in range(3 * int(c["simulation_frequency"])):
            self.substep(st, everywhere)
        if c.get("challenger", True):
            self.spawn(st, idx, 60.0, position_deviation=0.1, speed_deviation=0.0, spawn_probability=1.0, go_straight=True)
        for i in range(n):
            corner, row = i % 4, i // 4
            lane = np.full(k, self.approach[corner])
            s = c["spawn_longitudinal"] - row * c["spawn_gap"] + rng.uniform(-1, 1, size=k) * c["spawn_jitter"]
            if c["destination"] is None:
                dest = (corner + rng.integers(1, 4, size=k)) % 4
            else:
                dest = np.full(k, int(c["destination"][1]))
            lo, hi = c["initial_speed_range"]
            speed = rng.uniform(lo, hi, size=k)
            pos, head = self.geo.position(lane, s), self.geo.heading_at(lane, s)
            st.pos[:, i], st.heading[:, i], st.speed[:, i] = pos, head, speed
            st.lane[:, i] = self.geo.closest(pos, head)
            self._plan(st, idx, np.full(k, i), np.full(k, corner), dest)
            st.target_speed[:, i] = self.grid[self.speed_to_index(speed)]
            st.present[:, i] = True
            st.order[:, i] = st.next_order
            st.next_order += 1
            ag.dest[:, i], ag.corner[:, i] = dest, corner
            d = st.pos - pos[:, None, :]
            near = st.idm & (np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2) < 20)
            st.present &= ~near
        st.refresh(self.geo)
        return st, ag

    def reset_worlds(self, worlds: np.ndarray) -> None:
        """Reset the worlds of the index array ``worlds`` (fresh worlds come from the pre-simulated pool)."""
        for w in np.asarray(worlds, dtype=np.int64):
            if self._pool is None or self._pool_next >= self.pool_size:
                self._pool, self._pool_next = self._fresh(self.pool_size), 0
            st, ag = self._pool
            j = self._pool_next
            self._pool_next += 1
            self.state.put(np.array([w]), st.take(np.array([j])))
            for name in ("dest", "corner", "arrived", "crashed", "alive", "time"):
                getattr(self.agents, name)[w] = getattr(ag, name)[j]

    # ------------------------------------------------------------------ simulation
    def substep(self, st: VehicleState, worlds: np.ndarray) -> None:
        """One frame (``road.act(); road.step(dt)``) of the worlds flagged by ``worlds (B,)``; others are untouched."""
        if not st.present.any():  # empty roads (v1 warm-up without traffic): only the regulation clock runs
            st.road_steps = st.road_steps + worlds
            return
        used = np.nonzero(st.present.any(axis=0))[0]
        stop = int(used[-1]) + 1 if used.size else 1
        full, st = st, st.slots(stop)  # only the slots in use (spawns fill the lowest free slot)
        frozen = st.present & ~worlds[:, None]
        st.present = st.present & worlds[:, None]
        steer, acc = dynamics.act(st, self.geo, self.idm)
        st.road_steps = st.road_steps + worlds
        due = worlds & (st.road_steps % self.regulation_period == 0)
        if due.any():
            rules.enforce_road_rules(st, self.geo, due)
        dynamics.step(st, self.geo, steer, acc, self.dt)
        rules.handle_collisions(st, self.dt)
        st.present = st.present | frozen
        full.put_slots(st)

    def apply_actions(self, actions: np.ndarray) -> None:
        """The agents' meta-actions ``(B, N)`` (validated ints): set-point moves for alive agents."""
        st, n = self.state, self.n_agents
        moves = _SPEED_STEPS[actions]
        change = self.agents.alive & (moves != 0)
        idx = np.clip(self.speed_to_index(st.speed[:, :n]) + moves, 0, self.grid.size - 1)
        st.target_speed[:, :n] = np.where(change, self.grid[idx], st.target_speed[:, :n])

    def step(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        """One policy step of every world. :return: per-world arrays (reward, terminated, truncated, new events)"""
        st, ag, n, c = self.state, self.agents, self.n_agents, self.config
        alive_before = ag.alive.copy()
        ag.time += 1.0 / c["policy_frequency"]
        self.apply_actions(actions)
        everywhere = np.ones(self.n_worlds, dtype=bool)
        for _ in range(self.frames):
            self.substep(st, everywhere)
        new_crash = ag.alive & st.crashed[:, :n]
        s_exit = st.on(st.lane)[0][:, :n]
        at_exit = st.lane[:, :n] == self.exit[ag.dest]
        new_arr = ag.alive & ~new_crash & at_exit & (s_exit >= c["exit_distance"])
        st.present[:, :n] &= ~new_arr
        ag.crashed |= new_crash
        ag.arrived |= new_arr
        ag.alive = ~(ag.crashed | ag.arrived)
        out = self._rewards(alive_before, new_arr, new_crash)
        done = ag.arrived | ag.crashed
        terminated = done.all(axis=1) | (bool(c["terminate_on_any_crash"]) & ag.crashed.any(axis=1))
        out["terminated"] = terminated
        out["truncated"] = ~terminated & (ag.time >= c["duration"])
        out["obs"] = self.observe()
        if c.get("remove_wrecks", False):
            st.present &= ~st.crashed
        self.post_step()
        return out

    def _rewards(self, alive_before: np.ndarray, new_arr: np.ndarray, new_crash: np.ndarray) -> dict[str, Any]:
        c = self.config
        lo, hi = c["reward_speed_range"]
        speed_term = np.clip((self.state.speed[:, : self.n_agents] - lo) / (hi - lo), 0.0, 1.0)
        comps = {
            "arrival": c["arrival_reward"] * new_arr,
            "collision": c["collision_reward"] * new_crash,
            "time": c["time_penalty"] * alive_before,
            "speed": c["speed_reward"] * speed_term * (alive_before & ~new_crash),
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

    def post_step(self) -> None:
        """``_clear_vehicles`` (traffic in its last ``4 * LENGTH`` metres of an exit lane) + one spawn try per world."""
        st = self.state
        s, _ = st.on(st.lane)
        leave = st.idm & self.leaving[st.lane] & (s >= self.geo.length[st.lane] - 4 * dynamics.LENGTH)
        st.present &= ~leave
        self.spawn(st, np.arange(self.n_worlds), spawn_probability=float(self.config["spawn_probability"]))

    # ------------------------------------------------------------------ observation
    def observe(self, worlds: np.ndarray | None = None) -> np.ndarray:
        """``MultiAgentLidarObservation.observe`` of every world, or of the worlds of the index array ``worlds`` (the
        ones just reset by the VecEnv): ``(B, N, 2 * cells + 8)`` or ``(len(worlds), N, 2 * cells + 8)`` float32.
        Each world's rows depend on that world alone, so a subset gives the same rows as the full batch."""
        st, ag, n = self.state, self.agents, self.n_agents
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
        scale = float(self.config["closing_speed_scale"])
        out = np.zeros((b, n, 2 * self.cells + 8), dtype=np.float32)
        lid = np.stack([dist / self.range, np.clip(closing / scale, -1.0, 1.0)], axis=-1)
        out[..., : 2 * self.cells] = lid.reshape(b, n, -1)
        h, sp = head[:, :n], speed[:, :n]
        out[..., 2 * self.cells] = sp / self.speed_scale
        out[..., 2 * self.cells + 1] = st.target_speed[sel, :n] / self.speed_scale
        out[..., 2 * self.cells + 2] = np.cos(h)
        out[..., 2 * self.cells + 3] = np.sin(h)
        turn = (ag.dest[sel] - ag.corner[sel]) % 4  # 1 left, 2 straight, 3 right
        for k in range(3):
            out[..., 2 * self.cells + 4 + k] = turn == k + 1
        p = pos[:, :n]
        out[..., 2 * self.cells + 7] = np.sqrt(p[..., 0] ** 2 + p[..., 1] ** 2) / 100.0
        np.clip(out, -1.0, 1.0, out=out)
        out[~ag.alive[sel]] = 0.0
        return out

    def poses(self) -> np.ndarray:
        """``agent_poses()`` of every world: ``(B, N, 4)`` float32 ``[x/100, y/100, heading/pi, speed/scale]``."""
        st, n = self.state, self.n_agents
        pose = np.empty((self.n_worlds, n, 4), dtype=np.float32)
        pose[..., :2] = st.pos[:, :n] / 100.0
        pose[..., 2] = wrap_to_pi(st.heading[:, :n]) / np.pi
        pose[..., 3] = st.speed[:, :n] / self.speed_scale
        return np.clip(pose, -2.0, 2.0)
