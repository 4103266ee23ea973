"""TrustComm multi-agent driving environments on highway-env; importing this module registers the gymnasium ids.

================================  ==========================================================
id                                env
================================  ==========================================================
``TrustComm/Highway-v0``          :class:`CentralisedEnv` over :class:`HighwayScenario`
``TrustComm/Highway-v1``          same over :class:`HighwayV1Scenario` (right lane behind a barrier, then dropped)
``TrustComm/Highway-v2``          Highway-v1 with a 34 s limit instead of 17 s (everything else identical)
``TrustComm/Intersection-v0``     :class:`CentralisedEnv` over :class:`IntersectionScenario` (4 agents)
``TrustComm/Intersection8-v0``    same, 8 agents (scaling study)
``TrustComm/Intersection-v1``     :class:`CentralisedEnv` over :class:`IntersectionV1Scenario` (occluded corners, 4)
``TrustComm/Intersection8-v1``    same, 8 agents
``TrustComm/LaneMerge-v0``        :class:`CentralisedEnv` over :class:`LaneMergeScenario`
``TrustComm/LaneMerge-v1``        same over :class:`LaneMergeV1Scenario` (noise barrier, 60 m merge window)
``TrustComm/LaneMerge-v2``        LaneMerge-v1 with a 40 s limit instead of 20 s (everything else identical)
================================  ==========================================================

``gym.make(id, config={...})`` passes wrapper and scenario overrides. The entry points are strings, so SubprocVecEnv
workers that import :mod:`sb3_trustcomm.envs` resolve them.
"""

from __future__ import annotations

import gymnasium as gym

from sb3_trustcomm.envs.actions import ACTIONS, N_ACTIONS, DiscreteMetaAction7, MDPVehicle7, MultiAgentAction7
from sb3_trustcomm.envs.centralised import WRAPPER_DEFAULTS, CentralisedEnv
from sb3_trustcomm.envs.config import ConfigError
from sb3_trustcomm.envs.observations import EgoLidarObservation, MultiAgentLidarObservation, lidar_scan
from sb3_trustcomm.envs.pettingzoo_env import ParallelView
from sb3_trustcomm.envs.scenarios import (
    SCENARIOS,
    HighwayScenario,
    HighwayV1Scenario,
    IntersectionScenario,
    IntersectionV1Scenario,
    LaneMergeScenario,
    LaneMergeV1Scenario,
    MultiAgentScenarioMixin,
    get_scenario_class,
    make_scenario,
)

__all__ = [
    "ACTIONS",
    "ENV_IDS",
    "N_ACTIONS",
    "SCENARIOS",
    "WRAPPER_DEFAULTS",
    "CentralisedEnv",
    "ConfigError",
    "DiscreteMetaAction7",
    "EgoLidarObservation",
    "HighwayScenario",
    "HighwayV1Scenario",
    "IntersectionScenario",
    "IntersectionV1Scenario",
    "LaneMergeScenario",
    "LaneMergeV1Scenario",
    "MDPVehicle7",
    "MultiAgentAction7",
    "MultiAgentLidarObservation",
    "MultiAgentScenarioMixin",
    "ParallelView",
    "get_scenario_class",
    "lidar_scan",
    "make_scenario",
    "register_envs",
]

ENV_IDS: dict[str, dict] = {
    "TrustComm/Highway-v0": {"scenario": "highway"},
    "TrustComm/Highway-v1": {"scenario": "highway_v1"},
    "TrustComm/Intersection-v0": {"scenario": "intersection"},
    "TrustComm/Intersection8-v0": {"scenario": "intersection", "base_config": {"n_agents": 8}},
    "TrustComm/LaneMerge-v0": {"scenario": "merge"},
    "TrustComm/Intersection-v1": {"scenario": "intersection_v1"},
    "TrustComm/Intersection8-v1": {"scenario": "intersection_v1", "base_config": {"n_agents": 8}},
    "TrustComm/LaneMerge-v1": {"scenario": "merge_v1"},
    # v2: the learners of RESULTS 10 merge safely but too late for v1's 20 s (0-12 % at 20 s, 82.5-87.5 % at 40 s);
    # the full-information planner's longest success is the whole 20 s. v1 stays as released.
    "TrustComm/LaneMerge-v2": {"scenario": "merge_v1", "base_config": {"duration": 40.0}},
    # v2 for the same reason (RESULTS 13.6): a MAGIC trained 3e5 steps on Highway-v1 scores 0 % at 17 s (every
    # episode it does not crash times out) and 57.5 % at 34 s. Twice the limit, as for LaneMerge-v2.
    "TrustComm/Highway-v2": {"scenario": "highway_v1", "base_config": {"duration": 34.0}},
}
"""Registered id -> CentralisedEnv kwargs."""


def register_envs() -> None:
    """Register the TrustComm ids with gymnasium (idempotent)."""
    for env_id, kwargs in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point="sb3_trustcomm.envs.centralised:CentralisedEnv", kwargs=dict(kwargs))


register_envs()
