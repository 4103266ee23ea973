"""B worlds of the lane-merge family (``TrustComm/LaneMerge-v1``, ``TrustComm/Highway-v1``, ``TrustComm/LaneMerge-v0``),
stepped as arrays.

The procedures are :class:`~sb3_trustcomm.envs.scenarios.merge_v1.LaneMergeV1Scenario`'s (Highway-v1 is the same
scenario on another road with other config values, all read from the reference env):

* **Reset** (``_make_vehicles``): ``n_main`` agents and ``vehicles_count`` IDM cars shuffled on lane ``("a", "b", 1)``
  from ``main_front`` backwards, ``U(main_gap_range)`` apart; ``left_vehicles_count`` IDM cars on lane 0 at
  ``main_front + 10 - k left_gap``; ``n_ramp`` agents on ``("j", "k", 0)`` at ``ramp_start - k ramp_gap +-
  ramp_jitter``. Agents' set-points snap to the grid; traffic cruises at its initial speed (IDM target, clipped to
  the lane's limit), ``DELTA ~ U(3.5, 4.5)``, and changes lanes with MOBIL (:mod:`~sb3_trustcomm.batched.mobil`)
  only with ``traffic_lane_changes`` (v1 default: off). LaneMerge-v0 (:meth:`BatchedLaneMerge._fresh_v0`): the stock
  road, agents and MOBIL traffic shuffled ``main_gap`` apart on random main lanes, no left-lane cars.
* **Agents**: ``MDPVehicle7``: set-point moves, and ``LANE_LEFT`` / ``LANE_RIGHT`` (``ControlledVehicle.act``: after
  ``follow_road``, the side lane of the *target* lane, clipped to the road, taken when not ``forbidden`` and
  ``is_reachable_from`` the position: ``|lateral| <= 2 width`` and ``0 <= s < length + 5``).
* **Road objects**: the obstacle closing the merge lane (``road.objects``, read from the reference road): solid for
  collisions (``handle_collisions`` with an ``Obstacle``: the vehicle takes the whole translation; the pair comes last
  for each vehicle, as in ``Road.step``) and seen by the lidar, but not in the IDM front search: traffic, the only IDM
  user, stays on lanes 0 and 1, where the obstacle is never ``on_lane`` (4 m off a lane centre, margin 3 m).
* **Events**: arrival at ``x >= arrival_x`` on a main-road lane (``(a, b)``, ``(b, c)``, ``(c, d)``, id <= 1); the
  merge bonus ``merge_reward`` once per ramp agent reaching a main-road lane if nobody ever crashed; the ego features
  read the merged flags *before* this step's update (the scenario observes before it rewards); ``remove_wrecks``.

No traffic spawns during an episode, so the traffic slot count is the scenario's car count.
"""

from __future__ import annotations

from typing import Any

import numpy as np

import sb3_trustcomm.batched.dynamics as dynamics
import sb3_trustcomm.batched.rules as rules
from sb3_trustcomm.batched.dynamics import IDMParams
from sb3_trustcomm.batched.geometry import VEHICLE_LENGTH, LaneArrays
from sb3_trustcomm.batched.scenario import AgentState as _AgentState
from sb3_trustcomm.batched.scenario import BatchedScenario
from sb3_trustcomm.batched.state import VehicleState
from sb3_trustcomm.envs.scenarios.merge import MERGE_END_X

__all__ = ["BatchedLaneMerge", "MergeAgentState"]

_MAIN_ROADS = {("a", "b"), ("b", "c"), ("c", "d")}


class MergeAgentState(_AgentState):
    """+ ``merged (B, N)`` (``agent_merged``) and ``any_crash (B,)`` (``_any_crash_ever``)."""

    def __init__(self, n_worlds: int, n_agents: int) -> None:
        super().__init__(n_worlds, n_agents)
        self.merged = np.zeros((n_worlds, n_agents), dtype=bool)
        self.any_crash = np.zeros(n_worlds, dtype=bool)


class BatchedLaneMerge(BatchedScenario):
    """The v1 merge family for ``n_worlds`` worlds.

    :param objects: static road objects ``(positions (K, 2), half sizes (K, 2))`` (heading 0, at rest)
    :param n_ramp: ramp agents (``LaneMergeScenario.n_ramp_agents``); other parameters: :class:`BatchedScenario`
    """

    agent_state_class = MergeAgentState

    def __init__(
        self,
        geo: LaneArrays,
        config: dict[str, Any],
        n_worlds: int,
        rng: np.random.Generator,
        objects: tuple[np.ndarray, np.ndarray],
        n_ramp: int,
        idm: IDMParams | None = None,
        pool_size: int = 64,
    ) -> None:
        traffic = int(config["vehicles_count"]) + int(config.get("left_vehicles_count", 0))
        super().__init__(geo, config, n_worlds, rng, traffic, idm, pool_size)
        self.n_ramp = int(n_ramp)
        self.n_main = self.n_agents - self.n_ramp
        self.objects = (np.asarray(objects[0], dtype=float).reshape(-1, 2), np.asarray(objects[1], dtype=float).reshape(-1, 2))
        self.main = np.array([i[:2] in _MAIN_ROADS and i[2] <= 1 for i in geo.index])
        self.right = geo.lane_id(("a", "b", 1))
        self.left = geo.lane_id(("a", "b", 0))
        self.ramp = geo.lane_id(("j", "k", 0))
        self.is_ramp = np.arange(self.n_agents) >= self.n_main

    # ------------------------------------------------------------------ reset
    def _place(
        self,
        st: VehicleState,
        w: np.ndarray,
        v: np.ndarray,
        lane: int | np.ndarray,
        s: np.ndarray,
        speed: np.ndarray,
        agent: bool,
    ) -> None:
        """Put one vehicle into slot ``v[j]`` of world ``w[j]`` at ``s[j]`` on ``lane`` (an id or ``(k,)`` ids; the
        vehicle comes next in the road's list)."""
        if w.size == 0:
            return
        lanes = np.broadcast_to(lane, w.shape)
        pos = self.geo.position(lanes, s)
        head = self.geo.heading_at(lanes, s) if agent else np.zeros(w.shape)  # IDMVehicle(road, position): heading 0
        st.pos[w, v], st.heading[w, v], st.speed[w, v] = pos, head, speed
        st.lane[w, v] = st.target_lane[w, v] = self.geo.closest(pos, head)
        st.route_len[w, v] = 0
        st.present[w, v] = True
        st.order[w, v] = st.next_order[w]
        st.next_order[w] += 1
        if agent:
            st.target_speed[w, v] = self.grid[self.speed_to_index(speed)]
        else:
            st.target_speed[w, v] = speed
            st.delta[w, v] = self.rng.uniform(3.5, 4.5, size=w.shape)  # randomize_behavior (DELTA_RANGE)
            st.mobil[w, v] = bool(self.config.get("traffic_lane_changes", True))  # enable_lane_change
            st.timer[w, v] = (pos.sum(axis=1) * np.pi) % 1.0  # LANE_CHANGE_DELAY

    def _fresh(self, k: int) -> tuple[VehicleState, MergeAgentState]:
        """``k`` freshly reset worlds (``LaneMergeV1Scenario._make_vehicles``; v0: :meth:`_fresh_v0`)."""
        if "left_vehicles_count" not in self.config:
            return self._fresh_v0(k)
        c, rng, n = self.config, self.rng, self.n_agents
        st = VehicleState.empty(k, self.n_slots, n, self.geo.n_lanes)
        ag = MergeAgentState(k, n)
        ag.merged[:, : self.n_main] = True
        cars = int(c["vehicles_count"])
        n_right = self.n_main + cars
        kinds = rng.permuted(np.tile(np.r_[np.zeros(self.n_main, dtype=int), np.ones(cars, dtype=int)], (k, 1)), axis=1)
        gaps = rng.uniform(*c["main_gap_range"], size=(k, n_right - 1))
        s = float(c["main_front"]) - np.c_[np.zeros(k), np.cumsum(gaps, axis=1)]  # front at main_front, U(gap) apart
        agent_no = np.cumsum(kinds == 0, axis=1) - 1
        car_no = np.cumsum(kinds == 1, axis=1) - 1
        lo, hi = c["initial_speed_range"]
        lo_t, hi_t = c["traffic_speed_range"]
        for j in range(n_right):
            a = kinds[:, j] == 0
            wa, wt = np.nonzero(a)[0], np.nonzero(~a)[0]
            self._place(st, wa, agent_no[wa, j], self.right, s[wa, j], rng.uniform(lo, hi, size=wa.size), agent=True)
            self._place(st, wt, n + car_no[wt, j], self.right, s[wt, j], rng.uniform(lo_t, hi_t, size=wt.size), agent=False)
        every = np.arange(k)
        for i in range(int(c["left_vehicles_count"])):
            s_i = np.full(k, c["main_front"] + 10.0 - i * c["left_gap"])
            self._place(st, every, np.full(k, n + cars + i), self.left, s_i, rng.uniform(lo_t, hi_t, size=k), agent=False)
        lo_r, hi_r = c["ramp_speed_range"]
        for i in range(self.n_ramp):
            s_i = c["ramp_start"] - i * c["ramp_gap"] + rng.uniform(-1, 1, size=k) * c["ramp_jitter"]
            self._place(st, every, np.full(k, self.n_main + i), self.ramp, s_i, rng.uniform(lo_r, hi_r, size=k), agent=True)
        st.refresh(self.geo)
        return st, ag

    def _fresh_v0(self, k: int) -> tuple[VehicleState, MergeAgentState]:
        """``k`` fresh LaneMerge-v0 worlds (``LaneMergeScenario._make_vehicles``): agents and traffic shuffled
        ``main_gap`` apart from ``5 + (count - 1) main_gap`` backwards, each on a uniform main lane, ``+- spawn_jitter``;
        then the ramp agents (jitter ``spawn_jitter``)."""
        c, rng, n = self.config, self.rng, self.n_agents
        st = VehicleState.empty(k, self.n_slots, n, self.geo.n_lanes)
        ag = MergeAgentState(k, n)
        ag.merged[:, : self.n_main] = True
        cars = int(c["vehicles_count"])
        count = self.n_main + cars
        kinds = rng.permuted(np.tile(np.r_[np.zeros(self.n_main, dtype=int), np.ones(cars, dtype=int)], (k, 1)), axis=1)
        agent_no = np.cumsum(kinds == 0, axis=1) - 1
        car_no = np.cumsum(kinds == 1, axis=1) - 1
        main = np.array([self.left, self.right])
        lo, hi = c["initial_speed_range"]
        lo_t, hi_t = c["traffic_speed_range"]
        s = 5.0 + (count - 1) * c["main_gap"]
        for j in range(count):
            lane = main[rng.integers(0, 2, size=k)]
            s_j = s + rng.uniform(-1, 1, size=k) * c["spawn_jitter"]
            a = kinds[:, j] == 0
            wa, wt = np.nonzero(a)[0], np.nonzero(~a)[0]
            self._place(st, wa, agent_no[wa, j], lane[wa], s_j[wa], rng.uniform(lo, hi, size=wa.size), agent=True)
            self._place(st, wt, n + car_no[wt, j], lane[wt], s_j[wt], rng.uniform(lo_t, hi_t, size=wt.size), agent=False)
            s -= c["main_gap"]
        every = np.arange(k)
        lo_r, hi_r = c["ramp_speed_range"]
        for i in range(self.n_ramp):
            s_i = c["ramp_start"] - i * c["ramp_gap"] + rng.uniform(-1, 1, size=k) * c["spawn_jitter"]
            self._place(st, every, np.full(k, self.n_main + i), self.ramp, s_i, rng.uniform(lo_r, hi_r, size=k), agent=True)
        st.refresh(self.geo)
        return st, ag

    # ------------------------------------------------------------------ simulation
    def substep(self, st: VehicleState) -> None:
        """One frame: ``road.act(); road.step(dt)``."""
        steer, acc = dynamics.act(st, self.geo, self.idm)
        dynamics.step(st, self.geo, steer, acc, self.dt)
        rules.handle_collisions(st, self.dt, self.objects)  # the road objects' pairs come last

    def apply_actions(self, actions: np.ndarray) -> None:
        """``MultiAgentAction7.act`` for alive agents: set-points, ``follow_road``, then the lane changes."""
        st, geo, n = self.state, self.geo, self.n_agents
        self.apply_speed_actions(actions)
        alive = np.zeros(st.present.shape, dtype=bool)
        alive[:, :n] = self.agents.alive & st.present[:, :n]
        dynamics.follow_road(st, geo, alive)
        for action, col in ((5, 0), (6, 1)):
            want = alive[:, :n] & (actions == action)
            if not want.any():
                continue
            w, i = np.nonzero(want)
            cand = geo.side[st.target_lane[w, i], col]
            s, r = geo.local(cand, st.pos[w, i])
            ok = ~geo.forbidden[cand] & (np.abs(r) <= 2 * geo.width[cand]) & (0 <= s) & (s < geo.length[cand] + VEHICLE_LENGTH)
            st.target_lane[w[ok], i[ok]] = cand[ok]

    def step(self, actions: np.ndarray) -> dict[str, Any]:
        """One policy step of every world. :return: per-world arrays (reward, terminated, truncated, obs, events)"""
        st, ag, n, c = self.state, self.agents, self.n_agents, self.config
        alive_before = ag.alive.copy()
        ag.time += 1.0 / c["policy_frequency"]
        self.apply_actions(actions)
        for _ in range(self.frames):
            self.substep(st)
        new_crash = ag.alive & st.crashed[:, :n]
        new_arr = ag.alive & ~new_crash & self._arrived()
        st.present[:, :n] &= ~new_arr
        ag.crashed |= new_crash
        ag.arrived |= new_arr
        ag.alive = ~(ag.crashed | ag.arrived)
        ag.any_crash |= new_crash.any(axis=1)
        obs = self.observe()
        out = self.rewards(alive_before, new_arr, new_crash, self._extra_rewards(alive_before, new_crash))
        done = ag.arrived | ag.crashed
        terminated = done.all(axis=1) | (bool(c["terminate_on_any_crash"]) & ag.crashed.any(axis=1))
        out["terminated"] = terminated
        out["truncated"] = ~terminated & (ag.time >= c["duration"])
        out["obs"] = obs
        if c["remove_wrecks"]:
            st.present &= ~st.crashed
        return out

    def _arrived(self) -> np.ndarray:
        """``_agent_has_arrived`` ``(B, N)``: ``x >= arrival_x`` on a main-road lane."""
        st, n = self.state, self.n_agents
        return (st.pos[:, :n, 0] >= self.config["arrival_x"]) & self.main[st.lane[:, :n]]

    def _extra_rewards(self, alive_before: np.ndarray, new_crash: np.ndarray) -> dict[str, np.ndarray]:
        """The merge bonus (``_extra_rewards``), after the observation (so the ego features see last step's flags)."""
        ag = self.agents
        new_merge = self.is_ramp & alive_before & ~new_crash & ~ag.merged & self.main[self.state.lane[:, : self.n_agents]]
        ag.merged |= new_merge
        bonus = np.where(ag.any_crash, 0.0, float(self.config["merge_reward"]))[:, None]
        return {"merge": bonus * new_merge}

    def info(self, world: int) -> dict[str, Any]:
        return {"merged": self.agents.merged[world].copy()}

    # ------------------------------------------------------------------ observation
    def observe(self, worlds: np.ndarray | None = None) -> np.ndarray:
        """``MultiAgentLidarObservation.observe`` of every world: ``(B, N, 2 * cells + 8)`` float32 (lidar, speed,
        set-point, cos/sin heading, ramp agent, merged, ``(x - 310) / 310``, ``(y - 7) / 10``); ``worlds``: an index array
        to observe those worlds only."""
        st, ag, n, k = self.state, self.agents, self.n_agents, 2 * self.cells
        sel = slice(None) if worlds is None else np.asarray(worlds)
        lid = self.lidar_features(*self.lidar(self.objects, worlds=worlds))
        out = np.zeros((lid.shape[0], n, self.obs_dim), dtype=np.float32)
        out[..., :k] = lid
        h = st.heading[sel, :n]
        out[..., k] = st.speed[sel, :n] / self.speed_scale
        out[..., k + 1] = st.target_speed[sel, :n] / self.speed_scale
        out[..., k + 2] = np.cos(h)
        out[..., k + 3] = np.sin(h)
        self._scenario_features(out[..., k + 4 :], sel)
        np.clip(out, -1.0, 1.0, out=out)
        out[~ag.alive[sel]] = 0.0
        return out

    def _scenario_features(self, out: np.ndarray, sel: Any) -> None:
        """``LaneMergeScenario._scenario_features`` of the worlds ``sel`` into ``out (B, N, 4)``."""
        p = self.state.pos[sel, : self.n_agents]
        out[..., 0] = self.is_ramp
        out[..., 1] = self.agents.merged[sel]
        out[..., 2] = np.clip((p[..., 0] - MERGE_END_X) / MERGE_END_X, -1.0, 1.0)
        out[..., 3] = np.clip((p[..., 1] - 7.0) / 10.0, -1.0, 1.0)

    # ------------------------------------------------------------------ highway-env conversion hooks
    def load_agents(self, scenario: Any, w: int) -> None:
        """The agent flags of a running reference scenario into world ``w``."""
        super().load_agents(scenario, w)
        self.agents.merged[w] = scenario.agent_merged
        self.agents.any_crash[w] = scenario._any_crash_ever

    def write_agents(self, w: int, scenario: Any) -> None:
        """World ``w``'s agent flags into a reference scenario (drawing, planners)."""
        super().write_agents(w, scenario)
        scenario.agent_merged = self.agents.merged[w].copy()
        scenario._any_crash_ever = bool(self.agents.any_crash[w])
