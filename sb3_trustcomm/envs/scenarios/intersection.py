"""Four-way intersection with N connected automated vehicles (4 by default, 8 for the scaling study).

Fixes over stock ``intersection-multi-agent``:

* staggered spawn: agent ``i`` starts on approach ``i % 4`` in slot ``i // 4``; slot ``k`` is ``spawn_gap`` metres
  behind slot ``k - 1`` (uniform jitter ``spawn_jitter``), so 8 agents never spawn on top of each other (stock: 95/100
  first-step crashes);
* destination drawn uniformly among the three exits reachable from the approach (stock: biased, sometimes a U-turn);
* arrival = ``exit_distance`` metres into the agent's *own* destination exit lane (stock: any exit lane);
* traffic uses the private :class:`IntersectionIDMVehicle` class, so creating this env does not change the global
  ``IDMVehicle`` class attributes that every later highway/merge env would inherit (stock mutates them).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from highway_env.envs.intersection_env import IntersectionEnv
from highway_env.vehicle.behavior import IDMVehicle

from sb3_trustcomm.envs.config import ConfigError, check_choice, check_float, check_int
from sb3_trustcomm.envs.fastsim import FastIDMVehicleMixin
from sb3_trustcomm.envs.scenarios.base import MultiAgentScenarioMixin

__all__ = ["FastIntersectionIDMVehicle", "IntersectionIDMVehicle", "IntersectionScenario"]


class IntersectionIDMVehicle(IDMVehicle):
    """Intersection traffic: the IDM constants stock ``IntersectionEnv`` writes onto ``IDMVehicle`` itself."""

    DISTANCE_WANTED = 7.0  # [m] low jam distance
    COMFORT_ACC_MAX = 6.0  # [m/s2]
    COMFORT_ACC_MIN = -3.0  # [m/s2]


class FastIntersectionIDMVehicle(FastIDMVehicleMixin, IntersectionIDMVehicle):
    """:class:`IntersectionIDMVehicle` on the exact fast controllers (built instead of it when ``fast_sim`` is on)."""


class IntersectionScenario(MultiAgentScenarioMixin, IntersectionEnv):
    """Multi-agent intersection (paper Fig. 4b). Ego features: turn one-hot (left, straight, right) + distance to centre."""

    SCENARIO_NAME: ClassVar[str] = "intersection"
    MAX_AGENTS: ClassVar[int] = 12
    N_SCENARIO_FEATURES: ClassVar[int] = 4

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        config.update(
            {
                "n_agents": 4,
                "controlled_vehicles": 4,
                "duration": 25.0,  # [s] (stock 13 s is too short for the second spawn row)
                "target_speeds": [0.0, 1.5, 3.0, 4.5, 6.0, 7.5, 9.0],  # lane speed limit is 10 m/s
                "initial_speed_range": [4.5, 9.0],
                "reward_speed_range": [4.5, 9.0],
                "other_vehicles_type": "sb3_trustcomm.envs.scenarios.intersection.IntersectionIDMVehicle",
                "initial_vehicle_count": 10,
                "spawn_probability": 0.6,
                "challenger": True,  # one extra straight-driving traffic car spawned after the warm-up (stock)
                "spawn_longitudinal": 60.0,  # [m] along the 100 m approach lane (40 m before the junction)
                "spawn_gap": 25.0,  # [m] between spawn slots on the same approach
                "spawn_jitter": 3.0,  # [m] uniform +- jitter of each spawn position
                "exit_distance": 25.0,  # [m] into the destination exit lane counts as arrived
                "destination": None,  # None: uniform reachable exit per agent; or "o0".."o3" for all agents
            }
        )
        return config

    def _validate_config(self) -> None:
        super()._validate_config()
        c = self.config
        check_float(c, "spawn_longitudinal", 0.0, 100.0)
        check_float(c, "spawn_gap", 6.0)
        check_float(c, "spawn_jitter", 0.0)
        check_float(c, "exit_distance", 0.0, 100.0)
        check_int(c, "initial_vehicle_count", 0)
        check_float(c, "spawn_probability", 0.0, 1.0)
        check_choice(c, "challenger", [True, False])
        rows = (c["n_agents"] - 1) // 4
        if c["spawn_longitudinal"] - rows * c["spawn_gap"] - c["spawn_jitter"] < 0:
            raise ConfigError(
                f"config['spawn_gap'] = {c['spawn_gap']!r} is invalid with n_agents={c['n_agents']} and "
                f"spawn_longitudinal={c['spawn_longitudinal']}: the last spawn row would start before the approach lane"
            )
        dest = c["destination"]
        if dest is not None and dest not in ("o0", "o1", "o2", "o3"):
            raise ConfigError(f"config['destination'] = {dest!r} is invalid: must be None or one of 'o0', 'o1', 'o2', 'o3'")

    def _reset(self) -> None:
        self._make_road()
        self._make_vehicles(self.config["initial_vehicle_count"])
        self._init_agent_status()

    def _make_road(self) -> None:
        """The stock junction (``IntersectionEnv._make_road``, a ``RegulatedRoad``), on the fast classes with ``fast_sim``."""
        super()._make_road()
        self._fast_stock_road()

    def _make_vehicles(self, n_vehicles: int = 10) -> None:
        """Warm-up traffic (stock procedure, private IDM class), a challenger, then the staggered agents."""
        freq = self.config["simulation_frequency"]
        for t in range(n_vehicles - 1):
            self._spawn_vehicle(np.linspace(0, 80, n_vehicles)[t])
        for _ in range(3 * freq):  # 3 s of traffic warm-up
            self.road.act()
            self.road.step(1 / freq)
        if self.config["challenger"]:
            self._spawn_vehicle(60, spawn_probability=1.0, go_straight=True, position_deviation=0.1, speed_deviation=0.0)

        c = self.config
        self.controlled_vehicles = []
        self.agent_destinations: list[int] = []
        self.agent_corners: list[int] = []
        for i in range(c["n_agents"]):
            corner = i % 4
            slot = i // 4
            lane = self.road.network.get_lane((f"o{corner}", f"ir{corner}", 0))
            s = c["spawn_longitudinal"] - slot * c["spawn_gap"] + self.np_random.uniform(-1, 1) * c["spawn_jitter"]
            if c["destination"] is None:
                dest = int((corner + self.np_random.integers(1, 4)) % 4)
            else:
                dest = int(c["destination"][1])
            speed = self._initial_speed()
            ego = self.action_type.vehicle_class(self.road, lane.position(s, 0.0), speed=speed, heading=lane.heading_at(s))
            ego.plan_route_to(f"o{dest}")
            self._set_target_speed(ego, speed)
            self.road.vehicles.append(ego)
            self.controlled_vehicles.append(ego)
            self.agent_destinations.append(dest)
            self.agent_corners.append(corner)
            for v in list(self.road.vehicles):  # prevent early collisions with traffic
                if v not in self.controlled_vehicles and np.linalg.norm(v.position - ego.position) < 20:
                    self.road.vehicles.remove(v)

    def _spawn_vehicle(
        self,
        longitudinal: float = 0,
        position_deviation: float = 1.0,
        speed_deviation: float = 1.0,
        spawn_probability: float = 0.6,
        go_straight: bool = False,
    ) -> Any:
        """Stock ``IntersectionEnv._spawn_vehicle`` (same random draws in the same order), building
        :meth:`traffic_class` (the fast class with ``fast_sim``) instead of the class named in the config."""
        if self.np_random.uniform() > spawn_probability:
            return None
        route = self.np_random.choice(range(4), size=2, replace=False)
        route[1] = (route[0] + 2) % 4 if go_straight else route[1]
        vehicle = self.traffic_class().make_on_lane(
            self.road,
            ("o" + str(route[0]), "ir" + str(route[0]), 0),
            longitudinal=(longitudinal + 5.0 + self.np_random.normal() * position_deviation),
            speed=8.0 + self.np_random.normal() * speed_deviation,
        )
        for v in self.road.vehicles:
            if np.linalg.norm(v.position - vehicle.position) < 15:
                return None
        vehicle.plan_route_to("o" + str(route[1]))
        vehicle.randomize_behavior()
        self.road.vehicles.append(vehicle)
        return vehicle

    def _post_step(self) -> None:
        self._clear_vehicles()
        self._spawn_vehicle(spawn_probability=self.config["spawn_probability"])

    def _agent_has_arrived(self, index: int, vehicle: Any) -> bool:
        dest = self.agent_destinations[index]
        lane_index = vehicle.lane_index
        return (
            lane_index[0] == f"il{dest}"
            and lane_index[1] == f"o{dest}"
            and vehicle.lane.local_coordinates(vehicle.position)[0] >= self.config["exit_distance"]
        )

    def has_arrived(self, vehicle: Any, exit_distance: float = 25) -> bool:
        """Destination-aware arrival for a controlled vehicle (stock: any exit lane); stock check for traffic."""
        for i, v in enumerate(self.controlled_vehicles):
            if v is vehicle:
                return bool(self.agent_arrived[i]) if hasattr(self, "agent_arrived") else self._agent_has_arrived(i, v)
        return super().has_arrived(vehicle, exit_distance)

    def _scenario_features(self, index: int, vehicle: Any) -> np.ndarray:
        turn = (self.agent_destinations[index] - self.agent_corners[index]) % 4  # 1 left, 2 straight, 3 right
        feats = np.zeros(4)
        feats[turn - 1] = 1.0
        feats[3] = np.linalg.norm(vehicle.position) / 100.0
        return feats
