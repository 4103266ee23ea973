"""Conversions between one batched world and a highway-env scenario (rendering and the equivalence tests).

* :func:`to_highway_env` writes world ``w`` into a scenario as highway-env vehicle objects (its road's vehicles, its
  controlled vehicles and agent flags), so highway-env's own viewer draws it with the usual look.
* :func:`from_highway_env` reads a running highway-env scenario into world ``w`` (agents to slots ``0..N-1``, traffic
  in ``road.vehicles`` order after them), so one decision step can be compared between the backends.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_trustcomm.batched.scenario import BatchedScenario

__all__ = ["from_highway_env", "to_highway_env", "traffic_order"]


def traffic_order(scenario: Any) -> list[Any]:
    """The traffic vehicles of a scenario's road, in list order (slots ``N, N+1, ...`` of :func:`from_highway_env`)."""
    controlled = {id(v) for v in scenario.controlled_vehicles}
    return [v for v in scenario.road.vehicles if id(v) not in controlled]


def from_highway_env(scenario: Any, sim: BatchedScenario, w: int) -> list[Any]:
    """Copy the state of ``scenario`` (the sim's reference scenario after reset/step) into world ``w`` (agent flags:
    the scenario module's ``load_agents``).

    :return: the highway-env vehicle of every slot (None for an empty slot)
    """
    st, geo, n = sim.state, sim.geo, sim.n_agents
    traffic = traffic_order(scenario)
    if len(traffic) > sim.n_slots - n:
        raise ValueError(f"{len(traffic)} traffic vehicles do not fit in {sim.n_slots - n} slots")
    on_road = {id(v): k for k, v in enumerate(scenario.road.vehicles)}
    slots: list[Any] = list(scenario.controlled_vehicles) + traffic + [None] * (sim.n_slots - n - len(traffic))
    st.present[w] = False
    for k, v in enumerate(slots):
        if v is None:
            continue
        st.pos[w, k] = v.position
        st.heading[w, k] = v.heading
        st.speed[w, k] = v.speed
        st.lane[w, k] = geo.lane_id(v.lane_index)
        st.target_lane[w, k] = geo.lane_id(v.target_lane_index)
        route = [geo.lane_id(r) for r in (v.route or [])]
        st.route[w, k, : len(route)] = route
        st.route_head[w, k] = 0
        st.route_len[w, k] = len(route)
        st.target_speed[w, k] = v.target_speed
        st.delta[w, k] = getattr(v, "DELTA", 4.0)
        st.timer[w, k] = getattr(v, "timer", 0.0)
        st.present[w, k] = id(v) in on_road
        st.order[w, k] = on_road.get(id(v), -1)
        st.yielding[w, k] = bool(getattr(v, "is_yielding", False))
        st.crashed[w, k] = bool(v.crashed)
        st.has_impact[w, k] = v.impact is not None
        st.impact[w, k] = v.impact if v.impact is not None else 0.0
    st.road_steps[w] = getattr(scenario.road, "steps", 0)  # RegulatedRoad only
    st.next_order[w] = len(scenario.road.vehicles)
    st.refresh(geo)
    sim.load_agents(scenario, w)
    return slots


def to_highway_env(sim: BatchedScenario, w: int, scenario: Any) -> None:
    """Replace the vehicles of ``scenario`` by highway-env objects for world ``w``: poses, speeds, set-points, crash and
    agent flags (the scenario module's ``write_agents``), no routes (enough for highway-env's viewer and for the
    scripted planners of :mod:`sb3_trustcomm.planners`, which read poses, speeds, set-points, corners and
    destinations). The road's static objects stay as the reference road has them."""
    st, n = sim.state, sim.n_agents
    road = scenario.road
    traffic_cls = scenario.traffic_class()
    agent_cls = scenario.action_type.vehicle_class
    agents, vehicles = [], []
    for k in range(sim.n_slots):
        if k >= n and not st.present[w, k]:
            continue
        cls = agent_cls if k < n else traffic_cls
        v = cls(road, np.array(st.pos[w, k]), heading=float(st.heading[w, k]), speed=float(st.speed[w, k]))
        v.crashed = bool(st.crashed[w, k])
        v.target_speed = float(st.target_speed[w, k])
        if k < n:
            agents.append(v)
        if st.present[w, k]:
            vehicles.append(v)
    road.vehicles = vehicles
    scenario.controlled_vehicles = agents
    sim.write_agents(w, scenario)
