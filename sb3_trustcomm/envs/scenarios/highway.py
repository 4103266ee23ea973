"""Multi-agent highway (highway-fast-like): N agents in a cluster behind slower traffic on a straight road.

Fixes over stock ``highway-v0``: reward and termination look at *every* agent
(stock: agent 0 only); 'arrival' = driving ``arrival_distance`` metres from the agent's own start; agents spawn as a
cluster (``agent_gap`` apart on round-robin lanes, so they are within communication range of their neighbours)
instead of being scattered between the traffic; few traffic cars (``vehicles_count``), traffic-traffic collisions
off like highway-fast; traffic uses the private :class:`HighwayIDMVehicle` class (immune to the stock intersection's
class-attribute mutation).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from highway_env.envs.highway_env import HighwayEnv
from highway_env.road.lane import AbstractLane
from highway_env.road.road import RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle

from sb3_trustcomm.envs.config import check_choice, check_float, check_int
from sb3_trustcomm.envs.fastsim import FastIDMVehicleMixin
from sb3_trustcomm.envs.scenarios.base import MultiAgentScenarioMixin

__all__ = ["FastHighwayIDMVehicle", "HighwayIDMVehicle", "HighwayScenario"]

_STOCK_UNUSED = (
    "initial_lane_id",
    "ego_spacing",
    "right_lane_reward",
    "high_speed_reward",
    "lane_change_reward",
    "normalize_reward",
    "offroad_terminal",
)


class HighwayIDMVehicle(IDMVehicle):
    """Highway traffic with the stock IDM constants, on a private class so no other scenario can change them."""

    DISTANCE_WANTED = IDMVehicle.DISTANCE_WANTED
    COMFORT_ACC_MAX = IDMVehicle.COMFORT_ACC_MAX
    COMFORT_ACC_MIN = IDMVehicle.COMFORT_ACC_MIN


class FastHighwayIDMVehicle(FastIDMVehicleMixin, HighwayIDMVehicle):
    """:class:`HighwayIDMVehicle` on the exact fast controllers (built instead of it when ``fast_sim`` is on)."""


class HighwayScenario(MultiAgentScenarioMixin, HighwayEnv):
    """Multi-agent highway (paper Fig. 4a). Ego features: lane position in [-1, 1], progress to the arrival distance."""

    SCENARIO_NAME: ClassVar[str] = "highway"
    MAX_AGENTS: ClassVar[int] = 16
    N_SCENARIO_FEATURES: ClassVar[int] = 2

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        for key in _STOCK_UNUSED:
            config.pop(key, None)
        config.update(
            {
                "n_agents": 4,
                "controlled_vehicles": 4,
                "duration": 25.0,  # [s]
                "lanes_count": 3,
                "vehicles_count": 10,  # traffic cars (highway-fast-v0: 20 for one ego)
                "vehicles_density": 1.0,
                "target_speeds": [15.0, 17.5, 20.0, 22.5, 25.0, 27.5, 30.0, 32.5, 35.0],
                "initial_speed_range": [20.0, 25.0],
                "traffic_speed_range": [20.0, 24.0],
                "reward_speed_range": [20.0, 30.0],
                "arrival_distance": 400.0,  # [m] from the agent's own start
                "agent_gap": 25.0,  # [m] between consecutive agents of the cluster (consecutive agents on different lanes)
                "spawn_jitter": 2.0,  # [m]
                "traffic_gap": 40.0,  # [m] from the cluster front to the first traffic car
                "traffic_collisions": False,  # collisions among traffic cars (highway-fast: off)
                "other_vehicles_type": "sb3_trustcomm.envs.scenarios.highway.HighwayIDMVehicle",
            }
        )
        return config

    def _validate_config(self) -> None:
        super()._validate_config()
        c = self.config
        check_int(c, "lanes_count", 1)
        check_int(c, "vehicles_count", 0)
        check_float(c, "vehicles_density", 0.0, strict=True)
        check_float(c, "arrival_distance", 0.0, strict=True)
        check_float(c, "agent_gap", 8.0)
        check_float(c, "spawn_jitter", 0.0, max(0.0, (c["agent_gap"] - 6.0) / 2))
        check_float(c, "traffic_gap", 8.0)
        check_choice(c, "traffic_collisions", [True, False])

    def _reset(self) -> None:
        self._create_road()
        self._create_vehicles()
        self._init_agent_status()

    def _create_road(self) -> None:
        net = RoadNetwork.straight_road_network(self.config["lanes_count"], speed_limit=30, net=self._network_class()())
        self.road = self._road_class()(
            network=net,
            np_random=self.np_random,
            record_history=self.config["show_trajectories"],
            neighbour_vehicles_connected_lanes=self.config["neighbour_vehicles_connected_lanes"],
        )

    def _create_vehicles(self) -> None:
        c = self.config
        lanes = c["lanes_count"]
        x = 50.0
        self.controlled_vehicles = []
        starts = []
        first_lane = int(self.np_random.integers(lanes))
        for i in range(c["n_agents"]):
            lane = self.road.network.get_lane(("0", "1", (first_lane + i) % lanes))  # round-robin: no same-lane neighbour
            s = x + i * c["agent_gap"] + self.np_random.uniform(-1, 1) * c["spawn_jitter"]
            speed = self._initial_speed()
            ego = self.action_type.vehicle_class(self.road, lane.position(s, 0.0), lane.heading_at(s), speed)
            self._set_target_speed(ego, speed)
            self.road.vehicles.append(ego)
            self.controlled_vehicles.append(ego)
            starts.append(s)
        self.agent_starts = np.asarray(starts)

        vehicle_type = self.traffic_class()
        s = x + (c["n_agents"] - 1) * c["agent_gap"] + c["traffic_gap"]
        lo, hi = c["traffic_speed_range"]
        for _ in range(c["vehicles_count"]):
            speed = float(self.np_random.uniform(lo, hi))
            lane = self.road.network.get_lane(("0", "1", int(self.np_random.integers(lanes))))
            v = vehicle_type(self.road, lane.position(s, 0.0), lane.heading_at(s), speed)
            v.randomize_behavior()
            v.check_collisions = bool(c["traffic_collisions"])
            self.road.vehicles.append(v)
            spacing = (12.0 + speed) * np.exp(-5 / 40 * lanes) / c["vehicles_density"]
            s += spacing * self.np_random.uniform(0.9, 1.1)

    def _agent_has_arrived(self, index: int, vehicle: Any) -> bool:
        return bool(vehicle.position[0] - self.agent_starts[index] >= self.config["arrival_distance"])

    def _pose_frame(self) -> tuple[np.ndarray, np.ndarray]:
        c = self.config
        span = (c["n_agents"] - 1) * c["agent_gap"] + c["arrival_distance"] + 100.0
        half_w = max(c["lanes_count"] * AbstractLane.DEFAULT_WIDTH / 2, 4.0)
        return np.array([50.0 + span / 2, (c["lanes_count"] - 1) * AbstractLane.DEFAULT_WIDTH / 2]), np.array(
            [span / 2, half_w]
        )

    def _scenario_features(self, index: int, vehicle: Any) -> np.ndarray:
        lanes = self.config["lanes_count"]
        lane_pos = vehicle.position[1] / AbstractLane.DEFAULT_WIDTH
        lane_feat = 2 * lane_pos / (lanes - 1) - 1 if lanes > 1 else 0.0
        progress = (vehicle.position[0] - self.agent_starts[index]) / self.config["arrival_distance"]
        return np.array([lane_feat, np.clip(progress, 0.0, 1.0)])
