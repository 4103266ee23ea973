"""Highway v1: a three-lane highway whose right lane runs behind a median barrier and then drops (issue 9).

A thin subclass of :class:`~.merge_v1.LaneMergeV1Scenario`: the agents, traffic, spawn rules, planners' lane ids,
arrival, merge bonus, rewards and success are the LaneMerge-v1 ones; the road, the speeds and the times differ.

Rules (everything else as in :mod:`.merge_v1`):

* **Road** (all lanes straight, 4 m wide, speed limit 30 m/s): left lane y = 0 and middle lane y = 4 m from x = 0 to
  the end (``a -> b -> c -> d``, nodes at x = 230 and 310 m, end at 460 m); the right lane y = 8 m (``j -> k -> b``,
  node ``k`` at 150 m) joins edge ``b -> c`` as its lane 2 at x = 230 m and is closed by an obstacle at
  ``merge_end`` (300 m): a 70 m zipper zone, under 3 s at 25 m/s.
* **Median barrier**: the LaneMerge-v1 occluder (:data:`~.merge_v1.NOISE_BARRIER`, y in [5.8, 6.2] m, x in
  [0, 225] m) between the middle and the right lane: right-lane agents and middle-lane vehicles cannot see each other
  until the zipper zone, although they drive side by side for 200 m; a partner's pose history predicts where it will be.
* **Traffic**: 4 IDM cars (:class:`~.merge_v1.MergeV1IDMVehicle`, no lane changes) shuffled with the 2 middle-lane
  agents, the front one at 200 m, each next one U(28, 40) m behind; 3 on the left lane at 210, 165 and 120 m; initial
  speeds U(24, 26) m/s (their IDM target speed).
* **Speeds**: set-points 15 to 35 m/s; middle-lane agents start at 24 to 26 m/s, right-lane agents at 23 to 27 m/s.
* **Time**: ``duration`` 17 s; arrival at x >= 400 m on the left or middle lane.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from highway_env.road.lane import LineType, StraightLane
from highway_env.vehicle.objects import Obstacle

from sb3_trustcomm.envs.scenarios.merge_v1 import MERGE_LANE_START_X, MERGE_LANE_Y, LaneMergeV1Scenario

__all__ = ["HIGHWAY_END_X", "HighwayV1Scenario"]

HIGHWAY_END_X = 460.0  # [m]
SPEED_LIMIT = 30.0  # [m/s]


class HighwayV1Scenario(LaneMergeV1Scenario):
    """``TrustComm/Highway-v1`` (see the module docstring for the rules)."""

    SCENARIO_NAME: ClassVar[str] = "highway_v1"

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        config.update(
            {
                "duration": 17.0,  # [s]
                "vehicles_count": 4,
                "left_vehicles_count": 3,
                "target_speeds": [15.0, 17.5, 20.0, 22.5, 25.0, 27.5, 30.0, 32.5, 35.0],
                "initial_speed_range": [24.0, 26.0],
                "traffic_speed_range": [24.0, 26.0],
                "ramp_speed_range": [23.0, 27.0],
                "reward_speed_range": [20.0, 30.0],
                "merge_end": 300.0,
                "arrival_x": 400.0,
                "main_front": 200.0,
                "main_gap_range": [28.0, 40.0],
                "left_gap": 45.0,
            }
        )
        return config

    def _make_road(self) -> None:
        """Two through lanes, a right lane behind the barrier that drops at ``merge_end`` (edge names of the merge road)."""
        net = self._network_class()()
        c, s, n = LineType.CONTINUOUS_LINE, LineType.STRIPED, LineType.NONE
        nodes = [("a", "b", 0.0, MERGE_LANE_START_X), ("b", "c", MERGE_LANE_START_X, 310.0), ("c", "d", 310.0, HIGHWAY_END_X)]
        for start, end, x0, x1 in nodes:
            for lane, y in enumerate((0.0, 4.0)):
                sides = [c, s] if lane == 0 else [n, s if start == "b" else c]
                net.add_lane(start, end, StraightLane([x0, y], [x1, y], line_types=sides, speed_limit=SPEED_LIMIT))
        net.add_lane(
            "j", "k", StraightLane([0.0, MERGE_LANE_Y], [150.0, MERGE_LANE_Y], line_types=[c, c], speed_limit=SPEED_LIMIT)
        )
        net.add_lane(
            "k",
            "b",
            StraightLane(
                [150.0, MERGE_LANE_Y], [MERGE_LANE_START_X, MERGE_LANE_Y], line_types=[c, c], speed_limit=SPEED_LIMIT
            ),
        )
        net.add_lane(
            "b",
            "c",
            StraightLane(
                [MERGE_LANE_START_X, MERGE_LANE_Y],
                [310.0, MERGE_LANE_Y],
                line_types=[n, c],
                forbidden=True,
                speed_limit=SPEED_LIMIT,
            ),
        )
        road = self._road_class()(
            network=net,
            np_random=self.np_random,
            record_history=self.config["show_trajectories"],
            neighbour_vehicles_connected_lanes=self.config["neighbour_vehicles_connected_lanes"],
        )
        road.objects.append(Obstacle(road, np.array([self.config["merge_end"], MERGE_LANE_Y])))
        self.road = road
