"""LaneMerge v1: the lane merge of :mod:`.merge` with a noise barrier, a short merge window and a dense right lane.

Rules (all in :meth:`LaneMergeV1Scenario.default_config`, so a re-implementation can follow them one by one):

* **Road**: the stock ``merge-v0`` road (main road lanes 0 and 1 at y = 0 and 4 m, on-ramp ``j -> k -> b`` joining
  the parallel merge lane ``("b", "c", 2)`` at x = 230 m, y = 8 m) with the ramp-end obstacle moved from x = 310 m to
  ``merge_end`` (290 m): the merge window is 60 m (about 3 s at 20 m/s, three decisions at 1 Hz).
* **Noise barrier**: one static occluder (config ``occluders``, honoured by the lidar) between the right main lane and
  the ramp, y in [5.8, 6.2] m, from x = 0 to 225 m (:data:`NOISE_BARRIER`). Ramp agents and main-road vehicles cannot see each
  other until the ramp reaches the merge lane; their poses arrive only by message.
* **Right lane**: ``n_main_agents`` (2) agents and ``vehicles_count`` (4) IDM cars in random order on lane 1, the
  front one at ``main_front`` (180 m), each next one ``U(main_gap_range)`` = U(24, 36) m behind; ``left_vehicles_count``
  (2) IDM cars on lane 0 at ``main_front + 10 - k * left_gap`` (190 and 150 m). Traffic is :class:`MergeV1IDMVehicle`
  (stock IDM with jam distance 4 m and time gap 0.8 s, target speed = its initial speed clipped to the road's 20 m/s
  limit) and never changes lane (``traffic_lane_changes``).
* **Ramp**: ``n_ramp_agents`` agents, the front one at ``ramp_start`` along the ramp, then ``ramp_gap`` apart, each
  with uniform jitter ``ramp_jitter`` (which gap of the right lane is free at the merge point varies per episode).
* **Speeds**: set-points 10 to 30 m/s (a ramp agent cannot stop to wait, so it must plan its gap before it sees it);
  initial speeds U(19, 21) m/s (main-road agents and traffic), U(18, 22) m/s (ramp agents).
* **Time**: ``duration`` 20 s, policy 1 Hz, simulation 5 Hz.
* **Wrecks**: crashed vehicles leave the road at the end of the step (``remove_wrecks``).
* Arrival, merge bonus, rewards and success as in v0.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from highway_env.vehicle.behavior import IDMVehicle

from sb3_trustcomm.envs.config import ConfigError, check_choice, check_float, check_int
from sb3_trustcomm.envs.fastsim import FastIDMVehicleMixin
from sb3_trustcomm.envs.scenarios.merge import MERGE_END_X, LaneMergeScenario

__all__ = ["MERGE_LANE_START_X", "NOISE_BARRIER", "FastMergeV1IDMVehicle", "LaneMergeV1Scenario", "MergeV1IDMVehicle"]

MERGE_LANE_START_X = 230.0  # [m] start of the parallel merge lane ("b", "c", 2) on the stock road
MERGE_LANE_Y = 8.0  # [m]
NOISE_BARRIER = [[0.0, 5.8], [225.0, 5.8], [225.0, 6.2], [0.0, 6.2]]
"""Noise barrier between the right main lane (y = 4 m, edge 6 m) and the ramp, up to 5 m before the merge lane."""


class MergeV1IDMVehicle(IDMVehicle):
    """LaneMerge-v1 traffic: IDM with a short time gap, so a dense right lane is close to its equilibrium spacing
    (about 28 m centre to centre at 24 m/s) instead of braking hard at the start (stock wants about 51 m)."""

    DISTANCE_WANTED = 4.0  # [m] jam distance (stock 10 with the length)
    TIME_WANTED = 0.8  # [s] (stock 1.5)
    COMFORT_ACC_MAX = IDMVehicle.COMFORT_ACC_MAX
    COMFORT_ACC_MIN = IDMVehicle.COMFORT_ACC_MIN


class FastMergeV1IDMVehicle(FastIDMVehicleMixin, MergeV1IDMVehicle):
    """:class:`MergeV1IDMVehicle` on the exact fast controllers (built instead of it when ``fast_sim`` is on)."""


class LaneMergeV1Scenario(LaneMergeScenario):
    """``TrustComm/LaneMerge-v1`` (see the module docstring for the rules)."""

    SCENARIO_NAME: ClassVar[str] = "merge_v1"

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        config.update(
            {
                "duration": 20.0,  # [s]
                "vehicles_count": 4,  # IDM cars on the right lane (lane 1)
                "left_vehicles_count": 2,  # IDM cars on the left lane (lane 0)
                "target_speeds": [10.0, 12.5, 15.0, 17.5, 20.0, 22.5, 25.0, 27.5, 30.0],
                "initial_speed_range": [19.0, 21.0],  # main-road agents
                "traffic_speed_range": [19.0, 21.0],  # the merge road's speed limit (IDM target) is 20 m/s
                "ramp_speed_range": [18.0, 22.0],
                "merge_end": 290.0,  # [m] x of the obstacle that closes the merge lane
                "main_front": 180.0,  # [m] x of the front car of the right lane
                "main_gap_range": [24.0, 36.0],  # [m] centre-to-centre spacing on the right lane
                "left_gap": 40.0,  # [m] spacing on the left lane
                "ramp_start": 110.0,
                "ramp_gap": 30.0,
                "ramp_jitter": 8.0,  # [m]
                "traffic_lane_changes": False,
                "remove_wrecks": True,
                "other_vehicles_type": "sb3_trustcomm.envs.scenarios.merge_v1.MergeV1IDMVehicle",
                "occluders": [NOISE_BARRIER],  # static lidar occluders: polygons, world-frame vertices [m]
            }
        )
        return config

    def _validate_config(self) -> None:
        super()._validate_config()
        c = self.config
        check_int(c, "left_vehicles_count", 0)
        check_float(c, "merge_end", MERGE_LANE_START_X + 10.0, MERGE_END_X)
        check_float(c, "main_front", 10.0, MERGE_LANE_START_X - 10.0)
        check_float(c, "left_gap", 8.0)
        check_float(c, "ramp_jitter", 0.0, 15.0)
        check_choice(c, "traffic_lane_changes", [True, False])
        value = c["main_gap_range"]
        ok = isinstance(value, (list, tuple)) and len(value) == 2 and 8.0 <= float(value[0]) <= float(value[1])
        if not ok:
            raise ConfigError(
                f"config['main_gap_range'] = {value!r} is invalid: must be [low, high] with 8 <= low <= high [m]"
            )
        n_right = self.n_main_agents + c["vehicles_count"]
        if c["main_front"] - (n_right - 1) * float(value[1]) < 0:
            raise ConfigError(
                f"config['main_gap_range'] = {value!r} is too wide for {n_right} right-lane cars from "
                f"main_front={c['main_front']}: the last one could start before the road (x < 0)"
            )
        if c["main_front"] + 10.0 - (c["left_vehicles_count"] - 1) * c["left_gap"] < 0:
            raise ConfigError(
                f"config['left_gap'] = {c['left_gap']!r} is too wide for {c['left_vehicles_count']} left-lane cars from "
                f"main_front={c['main_front']}: the last one would start before the road (x < 0)"
            )
        if c["ramp_start"] - (self.n_ramp_agents - 1) * c["ramp_gap"] - c["ramp_jitter"] < 0:
            raise ConfigError(
                f"config['ramp_jitter'] = {c['ramp_jitter']!r} is invalid with {self.n_ramp_agents} ramp agents, "
                f"ramp_start={c['ramp_start']} and ramp_gap={c['ramp_gap']}: the last ramp agent could start before the ramp"
            )

    def _make_road(self) -> None:
        super()._make_road()
        self.road.objects[0].position = np.array([self.config["merge_end"], MERGE_LANE_Y])

    def _make_vehicles(self) -> None:
        """Right lane: agents and traffic shuffled; left lane: traffic; then the ramp agents."""
        c = self.config
        road = self.road
        traffic_cls = self.traffic_class()
        lo_t, hi_t = c["traffic_speed_range"]

        def traffic(lane_id: int, s: float) -> None:
            lane = road.network.get_lane(("a", "b", lane_id))
            v = traffic_cls(road, lane.position(s, 0.0), speed=float(self.np_random.uniform(lo_t, hi_t)))
            v.randomize_behavior()
            v.enable_lane_change = bool(c["traffic_lane_changes"])
            road.vehicles.append(v)

        kinds = np.array([0] * self.n_main_agents + [1] * c["vehicles_count"])
        self.np_random.shuffle(kinds)
        main_agents = []
        s = float(c["main_front"])
        lane = road.network.get_lane(("a", "b", 1))
        for kind in kinds:
            if kind == 0:
                speed = self._initial_speed()
                ego = self.action_type.vehicle_class(road, lane.position(s, 0.0), lane.heading_at(s), speed)
                self._set_target_speed(ego, speed)
                main_agents.append(ego)
                road.vehicles.append(ego)
            else:
                traffic(1, s)
            s -= float(self.np_random.uniform(*c["main_gap_range"]))
        for k in range(c["left_vehicles_count"]):
            traffic(0, c["main_front"] + 10.0 - k * c["left_gap"])
        self.controlled_vehicles = main_agents + self._spawn_ramp_agents(road, c["ramp_jitter"])
