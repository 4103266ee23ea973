"""Multi-agent driving scenarios (highway-env subclasses) and a name -> class registry."""

from __future__ import annotations

from typing import Any

from sb3_trustcomm.envs.config import ConfigError
from sb3_trustcomm.envs.scenarios.base import MultiAgentScenarioMixin
from sb3_trustcomm.envs.scenarios.highway import HighwayScenario
from sb3_trustcomm.envs.scenarios.highway_v1 import HighwayV1Scenario
from sb3_trustcomm.envs.scenarios.intersection import IntersectionScenario
from sb3_trustcomm.envs.scenarios.intersection_v1 import IntersectionV1Scenario
from sb3_trustcomm.envs.scenarios.merge import LaneMergeScenario
from sb3_trustcomm.envs.scenarios.merge_v1 import LaneMergeV1Scenario

__all__ = [
    "SCENARIOS",
    "HighwayScenario",
    "HighwayV1Scenario",
    "IntersectionScenario",
    "IntersectionV1Scenario",
    "LaneMergeScenario",
    "LaneMergeV1Scenario",
    "MultiAgentScenarioMixin",
    "get_scenario_class",
    "make_scenario",
]

SCENARIOS: dict[str, type] = {
    "intersection": IntersectionScenario,
    "intersection_v1": IntersectionV1Scenario,
    "highway": HighwayScenario,
    "merge": LaneMergeScenario,
    "lane_merge": LaneMergeScenario,
    "merge_v1": LaneMergeV1Scenario,
    "highway_v1": HighwayV1Scenario,
}
"""Scenario name -> class ("lane_merge" is an alias of "merge")."""


def get_scenario_class(name: str) -> type:
    """Scenario class for ``name``; :class:`ConfigError` naming the valid names otherwise."""
    try:
        return SCENARIOS[str(name).lower()]
    except KeyError:
        raise ConfigError(f"Unknown scenario {name!r}: valid scenarios are {sorted(SCENARIOS)}") from None


def make_scenario(name: str, config: dict[str, Any] | None = None, render_mode: str | None = None) -> Any:
    """Instantiate scenario ``name`` with config overrides ``config``."""
    return get_scenario_class(name)(config=config, render_mode=render_mode)
