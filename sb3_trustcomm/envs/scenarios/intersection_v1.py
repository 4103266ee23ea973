"""Intersection v1 (``TrustComm/Intersection-v1``, ``TrustComm/Intersection8-v1``): a junction whose ceiling is ~100 %
and where messages carry what the lidar cannot see (issue 9). A thin subclass of :class:`IntersectionScenario`: the
road, lanes, agents' spawn slots, destinations, arrival rule, actions, observation and reward are the v0 ones; only the
config below differs (plus the code the new keys switch on, every key's v0 value keeps v0 bit-identical).

The rules, explicitly (what a re-implementation must reproduce):

* **Road**: stock highway-env 4-way junction, one lane per direction, lane width 4 m, approach lanes 100 m long ending
  ``11 m`` from the centre (the stop line), lane priorities unused (there is no traffic to regulate).
* **No non-learning traffic** (``initial_vehicle_count = 0``, ``spawn_probability = 0``, ``challenger = False``): the
  issue's "sparse enough that a careful driver always has a gap" taken to its limit; every conflict is between agents,
  which is what messages can resolve. Set those keys to re-enable traffic; crashed vehicles are then still removed.
* **No wreck survives a step** (``remove_wrecks = True``): at the end of every step every crashed vehicle, agents
  included, is removed from ``road.vehicles`` (a crashed agent stays in ``controlled_vehicles`` flagged crashed, like
  an arrived one); the observation of the crash step still shows it.
* **Occluders** (``occluders``): four square buildings, one per junction corner, ``[7, 47] m`` in ``|x|`` and ``|y|``
  (inner corner ``(+-7, +-7)``, 1.3 m off the kerb of the right-turn arcs, so no lane touches one). They block the lidar
  rays (:mod:`sb3_trustcomm.envs.observations`, rules 3-4): two agents at equal distances before their stop lines on
  adjacent arms have a clear sight line between their centres only within 2 m of the lines, while their messages
  (pose, pose history) still arrive (``comm_range`` is not occluded).
* **Spawn jitter**: agent ``i`` on approach ``i % 4``, slot ``i // 4``, at ``60 - 25 * slot + U(-8, 8)`` metres along
  the approach (v0: +-3 m) with an initial speed ``U(4.5, 9)`` m/s, so the arrival order at the junction varies per
  episode and no fixed timing convention solves it.
* **Duration** 45 s (v0: 25 s): the full-information reference planner needs at most 37 s (p95 33 s) with 8 agents
  and 24 s with 4 (200 seeds, ``benchmarks/scenario_ceiling.py``); 45 s leaves the learners a margin.
* Frequencies as v0 (simulation 5 Hz, policy 1 Hz), 16-ray 80 m lidar, 60 m communication range. With traffic switched
  on, ``simulation_frequency`` must be a multiple of the road's 2 Hz right-of-way regulation (stock highway-env runs
  it every ``int(simulation_frequency / 2)`` frames: 2.5 Hz at 5 Hz, which v0 keeps for bit-identity).
"""

from __future__ import annotations

from typing import ClassVar

from highway_env.road.regulation import RegulatedRoad

from sb3_trustcomm.envs.config import ConfigError
from sb3_trustcomm.envs.scenarios.intersection import IntersectionScenario

__all__ = ["IntersectionV1Scenario", "corner_buildings"]


def corner_buildings(inner: float = 7.0, size: float = 40.0) -> list[list[tuple[float, float]]]:
    """Four square occluders, one per junction corner: ``[inner, inner + size]`` in ``|x|`` and ``|y|`` [m].

    :return: polygons, each 4 ``(x, y)`` world-frame vertices, counter-clockwise
    """
    a, b = float(inner), float(inner + size)
    polygons = []
    for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1)):
        square = [(sx * a, sy * a), (sx * b, sy * a), (sx * b, sy * b), (sx * a, sy * b)]
        polygons.append(square if sx * sy > 0 else square[::-1])
    return polygons


class IntersectionV1Scenario(IntersectionScenario):
    """Intersection v1: occluded corners, no traffic, no wrecks, wider spawn jitter, 45 s (see the module doc)."""

    SCENARIO_NAME: ClassVar[str] = "intersection_v1"

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        config.update(
            {
                "duration": 45.0,  # [s] full-information planner: <= 37 s with 8 agents (200 seeds)
                "initial_vehicle_count": 0,
                "spawn_probability": 0.0,
                "challenger": False,
                "remove_wrecks": True,
                "spawn_jitter": 8.0,  # [m] uniform +-
                "occluders": corner_buildings(7.0, 40.0),
            }
        )
        return config

    def _validate_config(self) -> None:
        super()._validate_config()
        c = self.config
        traffic = c["initial_vehicle_count"] > 0 or c["spawn_probability"] > 0 or c["challenger"]
        regulation = RegulatedRoad.REGULATION_FREQUENCY
        if traffic and c["simulation_frequency"] % regulation:
            raise ConfigError(
                f"config['simulation_frequency'] = {c['simulation_frequency']!r} is invalid with traffic on "
                f"(initial_vehicle_count={c['initial_vehicle_count']}, spawn_probability={c['spawn_probability']}, "
                f"challenger={c['challenger']}): the right-of-way regulation runs at "
                f"RegulatedRoad.REGULATION_FREQUENCY = {regulation} Hz, every int(simulation_frequency / {regulation}) "
                f"frames, so simulation_frequency must be a multiple of {regulation}"
            )
