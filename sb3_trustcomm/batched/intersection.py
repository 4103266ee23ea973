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
from sb3_trustcomm.batched.geometry import LaneArrays
from sb3_trustcomm.batched.scenario import AgentState as _AgentState
from sb3_trustcomm.batched.scenario import BatchedScenario
from sb3_trustcomm.batched.state import VehicleState

__all__ = ["AgentState", "BatchedIntersection"]


class AgentState(_AgentState):
    """:class:`~sb3_trustcomm.batched.scenario.AgentState` + ``dest``/``corner`` ``(B, N)`` int (exit and approach)."""

    def __init__(self, n_worlds: int, n_agents: int) -> None:
        super().__init__(n_worlds, n_agents)
        self.dest = np.zeros((n_worlds, n_agents), dtype=np.int64)
        self.corner = np.zeros((n_worlds, n_agents), dtype=np.int64)


class BatchedIntersection(BatchedScenario):
    """The intersection scenario for ``n_worlds`` worlds (parameters: :class:`BatchedScenario`; traffic IDM default:
    ``IntersectionIDMVehicle``'s 7 m jam distance, +6 / -3 m/s2)."""

    agent_state_class = AgentState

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
        super().__init__(geo, config, n_worlds, rng, traffic_slots, idm or IDMParams(7.0, 6.0, -3.0), pool_size)
        self.regulation_period = int(1 / self.dt / 2)  # RegulatedRoad.REGULATION_FREQUENCY = 2
        self.approach = np.array([geo.lane_id((f"o{c}", f"ir{c}", 0)) for c in range(4)])
        self.turn = np.array([[geo.lane_id((f"ir{a}", f"il{b}", 0)) if a != b else -1 for b in range(4)] for a in range(4)])
        self.exit = np.array([geo.lane_id((f"il{d}", f"o{d}", 0)) for d in range(4)])
        self.leaving = np.array(["il" in i[0] and "o" in i[1] for i in geo.index])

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
        self.substep(st, everywhere, 3 * int(c["simulation_frequency"]))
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

    # ------------------------------------------------------------------ simulation
    def substep(self, st: VehicleState, worlds: np.ndarray, frames: int = 1) -> None:
        """``frames`` frames (``road.act(); road.step(dt)`` each) of the worlds flagged by ``worlds (B,)``; others are
        untouched. Vehicles neither enter nor leave the road within the frames of one call, so the slots in use are
        cut out once for all of them."""
        if not st.present.any():  # empty roads (v1 warm-up without traffic): only the regulation clock runs
            for _ in range(frames):
                st.road_steps = st.road_steps + worlds
            return
        used = np.nonzero(st.present.any(axis=0))[0]
        stop = int(used[-1]) + 1 if used.size else 1
        full, st = st, st.slots(stop)  # only the slots in use (spawns fill the lowest free slot)
        frozen = st.present & ~worlds[:, None]
        st.present = st.present & worlds[:, None]
        for _ in range(frames):
            steer, acc = dynamics.act(st, self.geo, self.idm)
            st.road_steps = st.road_steps + worlds
            due = worlds & (st.road_steps % self.regulation_period == 0)
            if due.any():
                rules.enforce_road_rules(st, self.geo, due)
            dynamics.step(st, self.geo, steer, acc, self.dt)
            rules.handle_collisions(st, self.dt)
        st.present = st.present | frozen
        full.put_slots(st)

    def step(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        """One policy step of every world. :return: per-world arrays (reward, terminated, truncated, new events)"""
        st, ag, n, c = self.state, self.agents, self.n_agents, self.config
        alive_before = ag.alive.copy()
        ag.time += 1.0 / c["policy_frequency"]
        self.apply_speed_actions(actions)  # lane changes are no-ops on one-lane roads
        self.substep(st, np.ones(self.n_worlds, dtype=bool), self.frames)
        new_crash = ag.alive & st.crashed[:, :n]
        s_exit = st.on(st.lane)[0][:, :n]
        at_exit = st.lane[:, :n] == self.exit[ag.dest]
        new_arr = ag.alive & ~new_crash & at_exit & (s_exit >= c["exit_distance"])
        st.present[:, :n] &= ~new_arr
        ag.crashed |= new_crash
        ag.arrived |= new_arr
        ag.alive = ~(ag.crashed | ag.arrived)
        out = self.rewards(alive_before, new_arr, new_crash)
        done = ag.arrived | ag.crashed
        terminated = done.all(axis=1) | (bool(c["terminate_on_any_crash"]) & ag.crashed.any(axis=1))
        out["terminated"] = terminated
        out["truncated"] = ~terminated & (ag.time >= c["duration"])
        out["obs"] = self.observe()
        if c.get("remove_wrecks", False):
            st.present &= ~st.crashed
        self.post_step()
        return out

    def post_step(self) -> None:
        """``_clear_vehicles`` (traffic in its last ``4 * LENGTH`` metres of an exit lane) + one spawn try per world."""
        st = self.state
        s, _ = st.on(st.lane)
        leave = st.idm & self.leaving[st.lane] & (s >= self.geo.length[st.lane] - 4 * dynamics.LENGTH)
        st.present &= ~leave
        self.spawn(st, np.arange(self.n_worlds), spawn_probability=float(self.config["spawn_probability"]))

    # ------------------------------------------------------------------ observation
    def observe(self, worlds: np.ndarray | None = None) -> np.ndarray:
        """``MultiAgentLidarObservation.observe`` of every world, or of the worlds of the index array ``worlds``:
        ``(B, N, 2 * cells + 8)`` float32."""
        st, ag, n = self.state, self.agents, self.n_agents
        sel = slice(None) if worlds is None else np.asarray(worlds)
        lid = self.lidar_features(*self.lidar(worlds=worlds))
        out = np.zeros((lid.shape[0], n, self.obs_dim), dtype=np.float32)
        out[..., : 2 * self.cells] = lid
        h = st.heading[sel, :n]
        out[..., 2 * self.cells] = st.speed[sel, :n] / self.speed_scale
        out[..., 2 * self.cells + 1] = st.target_speed[sel, :n] / self.speed_scale
        out[..., 2 * self.cells + 2] = np.cos(h)
        out[..., 2 * self.cells + 3] = np.sin(h)
        turn = (ag.dest[sel] - ag.corner[sel]) % 4  # 1 left, 2 straight, 3 right
        for k in range(3):
            out[..., 2 * self.cells + 4 + k] = turn == k + 1
        p = st.pos[sel, :n]
        out[..., 2 * self.cells + 7] = np.sqrt(p[..., 0] ** 2 + p[..., 1] ** 2) / 100.0
        np.clip(out, -1.0, 1.0, out=out)
        out[~ag.alive[sel]] = 0.0
        return out

    # ------------------------------------------------------------------ highway-env conversion hooks
    def load_agents(self, scenario: Any, w: int) -> None:
        """The agent arrays of a running reference scenario into world ``w``."""
        super().load_agents(scenario, w)
        self.agents.dest[w], self.agents.corner[w] = scenario.agent_destinations, scenario.agent_corners

    def write_agents(self, w: int, scenario: Any) -> None:
        """World ``w``'s agent arrays into a reference scenario (drawing, planners)."""
        super().write_agents(w, scenario)
        scenario.agent_destinations = [int(d) for d in self.agents.dest[w]]
        scenario.agent_corners = [int(c) for c in self.agents.corner[w]]
