"""Multi-agent lane merge: agents on the two-lane main road and on the on-ramp must let the ramp agents in.

Stock ``merge-v0`` has one ego, agent-0 reward, no time limit. Here: ``n_agents`` agents,
``n_ramp_agents`` of them (default ``n_agents // 2``) start on the ramp, the others on the main road, interleaved with
``vehicles_count`` IDM cars (private :class:`MergeIDMVehicle` class). A ramp agent *merges* when its lane becomes a
main-road lane; the team gets ``merge_reward`` once per merged ramp agent if nobody has crashed so far (the cooperative
merge bonus). Arrival: ``x >= arrival_x`` (past the merge section, which ends at x = 310 m with an obstacle at the end
of the ramp lane) on the main road. Time limit ``duration``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from highway_env.envs.merge_env import MergeEnv
from highway_env.vehicle.behavior import IDMVehicle

from sb3_trustcomm.envs.config import ConfigError, check_float, check_int
from sb3_trustcomm.envs.fastsim import FastIDMVehicleMixin
from sb3_trustcomm.envs.scenarios.base import MultiAgentScenarioMixin

__all__ = ["FastMergeIDMVehicle", "LaneMergeScenario", "MergeIDMVehicle"]

_STOCK_UNUSED = ("right_lane_reward", "high_speed_reward", "merging_speed_reward", "lane_change_reward")
_MAIN_ROADS = {("a", "b"), ("b", "c"), ("c", "d")}
MERGE_END_X = 310.0  # [m] end of the parallel merge lane (stock road geometry: 150 + 80 + 80)


class MergeIDMVehicle(IDMVehicle):
    """Merge traffic with the stock IDM constants, on a private class so no other scenario can change them."""

    DISTANCE_WANTED = IDMVehicle.DISTANCE_WANTED
    COMFORT_ACC_MAX = IDMVehicle.COMFORT_ACC_MAX
    COMFORT_ACC_MIN = IDMVehicle.COMFORT_ACC_MIN


class FastMergeIDMVehicle(FastIDMVehicleMixin, MergeIDMVehicle):
    """:class:`MergeIDMVehicle` on the exact fast controllers (built instead of it when ``fast_sim`` is on)."""


class LaneMergeScenario(MultiAgentScenarioMixin, MergeEnv):
    """Multi-agent lane merging (paper Fig. 4c). Ego features: ramp agent, merged, distance to merge end, lateral y."""

    SCENARIO_NAME: ClassVar[str] = "merge"
    MAX_AGENTS: ClassVar[int] = 10
    N_SCENARIO_FEATURES: ClassVar[int] = 4

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        for key in _STOCK_UNUSED:
            config.pop(key, None)
        config.update(
            {
                "n_agents": 4,
                "controlled_vehicles": 4,
                "n_ramp_agents": None,  # None: n_agents // 2
                "duration": 20.0,  # [s]
                "vehicles_count": 3,  # IDM cars on the main road
                "target_speeds": [10.0, 12.5, 15.0, 17.5, 20.0, 22.5, 25.0, 27.5, 30.0],
                "initial_speed_range": [22.0, 26.0],  # main-road agents
                "ramp_speed_range": [17.0, 21.0],  # ramp agents
                "traffic_speed_range": [22.0, 26.0],
                "reward_speed_range": [20.0, 30.0],
                "merge_reward": 0.5,
                "arrival_x": 370.0,  # [m]
                "main_gap": 30.0,  # [m] between consecutive main-road cars (agents and traffic) at spawn
                "ramp_start": 110.0,  # [m] along the ramp of the front ramp agent
                "ramp_gap": 30.0,  # [m] between ramp agents
                "spawn_jitter": 2.0,  # [m]
                "other_vehicles_type": "sb3_trustcomm.envs.scenarios.merge.MergeIDMVehicle",
            }
        )
        return config

    @property
    def n_ramp_agents(self) -> int:
        k = self.config["n_ramp_agents"]
        return self.config["n_agents"] // 2 if k is None else int(k)

    def _validate_config(self) -> None:
        super()._validate_config()
        c = self.config
        if c["n_ramp_agents"] is not None:
            check_int(c, "n_ramp_agents", 0, c["n_agents"])
        check_int(c, "vehicles_count", 0)
        check_float(c, "merge_reward")
        check_float(c, "arrival_x", MERGE_END_X, 450.0)
        check_float(c, "main_gap", 8.0)
        check_float(c, "ramp_gap", 8.0)
        check_float(c, "spawn_jitter", 0.0, 3.0)
        check_float(c, "ramp_start", 0.0, 150.0)
        value = c["ramp_speed_range"]
        if not (isinstance(value, (list, tuple)) and len(value) == 2 and value[0] < value[1]):
            raise ConfigError(f"config['ramp_speed_range'] = {value!r} is invalid: must be [low, high] with low < high")
        if c["ramp_start"] - (self.n_ramp_agents - 1) * c["ramp_gap"] - c["spawn_jitter"] < 0:
            raise ConfigError(
                f"config['ramp_gap'] = {c['ramp_gap']!r} is invalid with {self.n_ramp_agents} ramp agents and "
                f"ramp_start={c['ramp_start']}: the last ramp agent would start before the ramp"
            )

    def _reset(self) -> None:
        self._make_road()
        self._make_vehicles()
        self._init_agent_status()
        n = len(self.controlled_vehicles)
        self.agent_merged = np.zeros(n, dtype=bool)
        self.agent_merged[: self.n_main_agents] = True  # main-road agents are on the main road from the start

    def _make_road(self) -> None:
        """The stock merge road (``MergeEnv._make_road``), on the fast classes with ``fast_sim``."""
        super()._make_road()
        self._fast_stock_road()

    @property
    def n_main_agents(self) -> int:
        return self.config["n_agents"] - self.n_ramp_agents

    def _make_vehicles(self) -> None:
        """Agents 0..n_main-1 on the main road (interleaved with traffic), then the ramp agents."""
        c = self.config
        road = self.road
        jit = c["spawn_jitter"]
        # main road: shuffle agents and traffic over slots
        kinds = np.array([0] * self.n_main_agents + [1] * c["vehicles_count"])
        self.np_random.shuffle(kinds)
        traffic_cls = self.traffic_class()
        main_agents = []
        s = 5.0 + (len(kinds) - 1) * c["main_gap"]
        for kind in kinds:
            lane = road.network.get_lane(("a", "b", int(self.np_random.integers(2))))
            pos = lane.position(s + self.np_random.uniform(-1, 1) * jit, 0.0)
            if kind == 0:
                speed = self._initial_speed()
                ego = self.action_type.vehicle_class(road, pos, lane.heading_at(s), speed)
                self._set_target_speed(ego, speed)
                main_agents.append(ego)
                road.vehicles.append(ego)
            else:
                lo, hi = c["traffic_speed_range"]
                v = traffic_cls(road, pos, speed=float(self.np_random.uniform(lo, hi)))
                v.randomize_behavior()
                road.vehicles.append(v)
            s -= c["main_gap"]
        self.controlled_vehicles = main_agents + self._spawn_ramp_agents(road, jit)

    def _spawn_ramp_agents(self, road, jitter: float) -> list:
        """The ``n_ramp_agents`` ramp agents, front one at ``ramp_start``, then ``ramp_gap`` apart +- ``jitter`` [m],
        initial speed uniform in ``ramp_speed_range`` (added to ``road.vehicles``; shared by v0 and v1)."""
        c = self.config
        ramp_agents = []
        ramp = road.network.get_lane(("j", "k", 0))
        lo, hi = c["ramp_speed_range"]
        for k in range(self.n_ramp_agents):
            s = c["ramp_start"] - k * c["ramp_gap"] + self.np_random.uniform(-1, 1) * jitter
            speed = float(self.np_random.uniform(lo, hi))
            ego = self.action_type.vehicle_class(road, ramp.position(s, 0.0), ramp.heading_at(s), speed)
            self._set_target_speed(ego, speed)
            ramp_agents.append(ego)
            road.vehicles.append(ego)
        return ramp_agents

    @staticmethod
    def _on_main_road(vehicle: Any) -> bool:
        lane_index = vehicle.lane_index
        return lane_index[:2] in _MAIN_ROADS and lane_index[2] <= 1

    def _extra_rewards(self, alive_before: np.ndarray, new_arr: np.ndarray, new_crash: np.ndarray) -> dict[str, np.ndarray]:
        new_merge = np.zeros(len(self.controlled_vehicles), dtype=bool)
        for i in range(self.n_main_agents, len(self.controlled_vehicles)):
            if alive_before[i] and not new_crash[i] and not self.agent_merged[i]:
                if self._on_main_road(self.controlled_vehicles[i]):
                    new_merge[i] = True
        self.agent_merged |= new_merge
        bonus = 0.0 if self._any_crash_ever else self.config["merge_reward"]
        return {"merge": bonus * new_merge}

    def _agent_has_arrived(self, index: int, vehicle: Any) -> bool:
        if vehicle.position[0] < self.config["arrival_x"]:
            return False
        return self._on_main_road(vehicle)

    def _pose_frame(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array([230.0, 7.0]), np.array([230.0, 10.0])

    def _scenario_features(self, index: int, vehicle: Any) -> np.ndarray:
        return np.array(
            [
                float(index >= self.n_main_agents),
                float(self.agent_merged[index]) if hasattr(self, "agent_merged") else float(index < self.n_main_agents),
                np.clip((vehicle.position[0] - MERGE_END_X) / MERGE_END_X, -1.0, 1.0),
                np.clip((vehicle.position[1] - 7.0) / 10.0, -1.0, 1.0),
            ]
        )

    def _info(self, obs: Any, action: Any = None) -> dict:
        info = super()._info(obs, action)
        if hasattr(self, "agent_merged"):
            info["merged"] = self.agent_merged.copy()
        return info
