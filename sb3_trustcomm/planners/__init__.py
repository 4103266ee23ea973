"""Reference planners: scripted team policies acting through the 7 meta-actions (issue 9's scenario ceilings).

``make_planner(name, env)`` returns the planner ``name`` for the env's scenario; ``planner_names(env)`` lists them.
Every scenario has ``random`` and ``idle``; scenario modules add ``full_info`` (perfect communication: every agent's
state and plan) and ``sensor_only`` (the same logic, own state + own lidar only). ``benchmarks/scenario_ceiling.py``
runs them. Library layer: imports :mod:`sb3_trustcomm.envs` only.
"""

from __future__ import annotations

from sb3_trustcomm.planners import intersection as _intersection  # noqa: F401  (registers its planners)
from sb3_trustcomm.planners.base import (
    PLANNERS,
    IdlePlanner,
    Planner,
    RandomPlanner,
    make_planner,
    planner_names,
    register_planner,
    scenario_of,
    speed_action,
    speed_outcomes,
    stop_distance,
    visible_agents,
)
from sb3_trustcomm.planners.intersection import IntersectionPlanner, SensorOnlyIntersectionPlanner
from sb3_trustcomm.planners.rollout import evaluate_planner

__all__ = [
    "PLANNERS",
    "IdlePlanner",
    "IntersectionPlanner",
    "Planner",
    "RandomPlanner",
    "SensorOnlyIntersectionPlanner",
    "evaluate_planner",
    "make_planner",
    "planner_names",
    "register_planner",
    "scenario_of",
    "speed_action",
    "speed_outcomes",
    "stop_distance",
    "visible_agents",
]
