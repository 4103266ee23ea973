"""Reference planners for the v1 scenarios (issue 9, item 5): interface, baselines and per-scenario planners.

``PLANNERS[env_id][name]`` is a factory (no arguments) of a :class:`Planner`; ``"random"`` and ``"idle"`` exist for every
id. Run them with :func:`evaluate_planner` or ``python benchmarks/scenario_ceiling.py``.
"""

from __future__ import annotations

from collections.abc import Callable

from sb3_trustcomm.envs.config import ConfigError
from sb3_trustcomm.planners.base import IdlePlanner, Planner, RandomPlanner, evaluate_planner, scenario_of
from sb3_trustcomm.planners.intersection import IntersectionPlanner
from sb3_trustcomm.planners.road import LaneMergePlanner

__all__ = [
    "PLANNERS",
    "IdlePlanner",
    "IntersectionPlanner",
    "LaneMergePlanner",
    "Planner",
    "RandomPlanner",
    "evaluate_planner",
    "make_planner",
    "scenario_of",
]

PLANNERS: dict[str, dict[str, Callable[[], Planner]]] = {
    **{
        env_id: {"full": lambda: IntersectionPlanner("full"), "sensor": lambda: IntersectionPlanner("sensor")}
        for env_id in (
            "TrustComm/Intersection-v1",
            "TrustComm/Intersection8-v1",
            "TrustComm/Intersection-v0",
            "TrustComm/Intersection8-v0",
        )
    },
    **{
        env_id: {
            "full": lambda: LaneMergePlanner("full", cruise=30.0, ramp_cruise=25.0),
            "sensor": lambda: LaneMergePlanner("sensor", cruise=30.0, ramp_cruise=25.0),
        }
        for env_id in ("TrustComm/Highway-v1", "TrustComm/Highway-v2")
    },
    **{
        env_id: {"full": lambda: LaneMergePlanner("full"), "sensor": lambda: LaneMergePlanner("sensor")}
        for env_id in ("TrustComm/LaneMerge-v1", "TrustComm/LaneMerge-v2")
    },
}
"""env id -> planner name -> factory (``"random"`` and ``"idle"`` are added by :func:`make_planner` for any id)."""

_GENERIC: dict[str, Callable[[], Planner]] = {"random": RandomPlanner, "idle": IdlePlanner}


def make_planner(env_id: str, name: str) -> Planner:
    """Planner ``name`` for ``env_id``; :class:`ConfigError` naming the valid names otherwise."""
    table = {**PLANNERS.get(env_id, {}), **_GENERIC}
    if name not in table:
        raise ConfigError(f"planner {name!r} is not available for {env_id!r}: valid planners are {sorted(table)}")
    return table[name]()
