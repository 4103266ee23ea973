"""B worlds of ``TrustComm/Highway-v0`` (:class:`~sb3_trustcomm.envs.scenarios.highway.HighwayScenario`), as arrays.

The simulation is the lane-merge family's (:class:`~sb3_trustcomm.batched.merge.BatchedLaneMerge`: agents' lane
changes, MOBIL traffic, collisions); what differs is the scenario:

* **Reset** (``_create_vehicles``): the agents in a cluster from x = 50 m, ``agent_gap`` apart (+- ``spawn_jitter``) on
  round-robin lanes from a uniform first lane; then ``vehicles_count`` IDM cars from ``traffic_gap`` ahead of the
  cluster front, each on a uniform lane, spaced ``(12 + speed) exp(-5 lanes / 40) / vehicles_density`` x U(0.9, 1.1);
  traffic ``check_collisions = traffic_collisions`` (off: traffic-traffic pairs are skipped, agent-traffic pairs
  are not); MOBIL on.
* **Arrival**: ``arrival_distance`` metres past the agent's own start (x); no merge bonus.
* **Ego features**: lane position ``2 (y / 4) / (lanes - 1) - 1`` and progress ``(x - start) / arrival_distance``
  clipped to [0, 1].
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_trustcomm.batched.dynamics import IDMParams
from sb3_trustcomm.batched.geometry import LaneArrays
from sb3_trustcomm.batched.merge import BatchedLaneMerge, MergeAgentState
from sb3_trustcomm.batched.scenario import BatchedScenario
from sb3_trustcomm.batched.state import VehicleState

__all__ = ["BatchedHighway", "HighwayAgentState"]

LANE_WIDTH = 4.0  # AbstractLane.DEFAULT_WIDTH


class HighwayAgentState(MergeAgentState):
    """+ ``start (B, N)``: each agent's spawn x (``agent_starts``)."""

    def __init__(self, n_worlds: int, n_agents: int) -> None:
        super().__init__(n_worlds, n_agents)
        self.start = np.zeros((n_worlds, n_agents))


class BatchedHighway(BatchedLaneMerge):
    """Highway-v0 for ``n_worlds`` worlds (parameters: :class:`~sb3_trustcomm.batched.scenario.BatchedScenario`)."""

    agent_state_class = HighwayAgentState
    n_ego_features = 6

    def __init__(
        self,
        geo: LaneArrays,
        config: dict[str, Any],
        n_worlds: int,
        rng: np.random.Generator,
        idm: IDMParams | None = None,
        pool_size: int = 64,
    ) -> None:
        BatchedScenario.__init__(self, geo, config, n_worlds, rng, int(config["vehicles_count"]), idm, pool_size)
        self.n_ramp, self.n_main = 0, self.n_agents
        self.objects = (np.zeros((0, 2)), np.zeros((0, 2)))
        self.main = np.ones(geo.n_lanes, dtype=bool)
        self.is_ramp = np.zeros(self.n_agents, dtype=bool)
        self.lanes = np.array([geo.lane_id(("0", "1", k)) for k in range(int(config["lanes_count"]))])

    def _fresh(self, k: int) -> tuple[VehicleState, HighwayAgentState]:
        c, rng, n = self.config, self.rng, self.n_agents
        st = VehicleState.empty(k, self.n_slots, n, self.geo.n_lanes)
        ag = HighwayAgentState(k, n)
        every = np.arange(k)
        lanes = self.lanes.size
        first = rng.integers(0, lanes, size=k)
        lo, hi = c["initial_speed_range"]
        for i in range(n):
            s = 50.0 + i * c["agent_gap"] + rng.uniform(-1, 1, size=k) * c["spawn_jitter"]
            self._place(st, every, np.full(k, i), self.lanes[(first + i) % lanes], s, rng.uniform(lo, hi, size=k), True)
            ag.start[:, i] = s
        s = np.full(k, 50.0 + (n - 1) * c["agent_gap"] + c["traffic_gap"])
        lo_t, hi_t = c["traffic_speed_range"]
        for j in range(int(c["vehicles_count"])):
            speed = rng.uniform(lo_t, hi_t, size=k)
            self._place(st, every, np.full(k, n + j), self.lanes[rng.integers(0, lanes, size=k)], s, speed, False)
            st.check[:, n + j] = bool(c["traffic_collisions"])
            spacing = (12.0 + speed) * np.exp(-5 / 40 * lanes) / c["vehicles_density"]
            s = s + spacing * rng.uniform(0.9, 1.1, size=k)
        st.refresh(self.geo)
        return st, ag

    def _arrived(self) -> np.ndarray:
        return self.state.pos[:, : self.n_agents, 0] - self.agents.start >= self.config["arrival_distance"]

    def _extra_rewards(self, alive_before: np.ndarray, new_crash: np.ndarray) -> dict[str, np.ndarray]:
        return {}

    def info(self, world: int) -> dict[str, Any]:
        return {}

    def _scenario_features(self, out: np.ndarray, sel: Any) -> None:
        """``HighwayScenario._scenario_features`` of the worlds ``sel`` into ``out (B, N, 2)``."""
        p, lanes = self.state.pos[sel, : self.n_agents], self.lanes.size
        out[..., 0] = 2 * (p[..., 1] / LANE_WIDTH) / (lanes - 1) - 1 if lanes > 1 else 0.0
        progress = (p[..., 0] - self.agents.start[sel]) / self.config["arrival_distance"]
        out[..., 1] = np.clip(progress, 0.0, 1.0)

    def load_agents(self, scenario: Any, w: int) -> None:
        """The shared agent arrays, the spawn x and the crash flag (Highway-v0 has no ``agent_merged``)."""
        BatchedScenario.load_agents(self, scenario, w)
        self.agents.start[w] = scenario.agent_starts
        self.agents.any_crash[w] = scenario._any_crash_ever

    def write_agents(self, w: int, scenario: Any) -> None:
        """World ``w``'s shared agent arrays, spawn x and crash flag into a reference scenario."""
        BatchedScenario.write_agents(self, w, scenario)
        scenario.agent_starts = self.agents.start[w].copy()
        scenario._any_crash_ever = bool(self.agents.any_crash[w])
