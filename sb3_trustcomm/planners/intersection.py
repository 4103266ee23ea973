"""Reference planners for the intersection (v0 and v1): a conflict-zone reservation rule, with full information or
with the agent's own lidar only.

Geometry (computed once per road layout): each of the 12 routes (approach ``k`` -> exit ``d``) is sampled every
0.5 m along its lane centres, with an arc coordinate ``u`` that is 0 at the stop line (start of the junction lane),
negative on the approach. For every pair of routes from different approaches, the *conflict regions* are the
``u``-intervals over which the two cars' footprints (5 x 2 m, inflated to 7 x 3 m) overlap for some pair of sample
points; on a shared exit lane the region ends ``MERGE_TAIL`` metres into the exit (beyond it the cars follow).

Rule, per agent ``i`` and step (every agent applies it to the agents it *knows*):

1. priority: agents past their stop line (or unable to stop before it) first, furthest along first; then by estimated
   time to the stop line ``distance / max(speed, 1 m/s)``; ties by index;
2. ``i`` may cross iff every known higher-priority agent whose possible route conflicts with ``i``'s has cleared its
   conflict region;
3. speed: the fastest meta-action that keeps ``i`` able to stop (two grid steps down per step) before the stop line
   when it may not cross, and behind the car ahead on its lane (assuming that car brakes the same way); an agent past
   the stop line crosses.

Information (``IntersectionPlanner(sensing)``): ``"full"`` knows every alive agent and its route (what perfect
communication of pose and plan gives); ``"sensor"`` knows only the agents its own lidar shows this step (nearest
obstacle on at least one ray, occluders included: :func:`visible_agents`) and infers their possible routes from their
position and heading (every route from their approach until they turn). Both know the map and their own route.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_trustcomm.envs.actions import ACTION_INDEX
from sb3_trustcomm.planners.base import Planner, scenario_of
from sb3_trustcomm.planners.kinematics import speed_outcomes, stop_distance

__all__ = ["IntersectionPlanner", "route_geometry", "visible_agents"]

SAMPLE = 0.5  # [m] spacing of the route samples
HALF_LENGTH, HALF_WIDTH = 3.5, 1.5  # [m] inflated footprint (car: 2.5 x 1)
MERGE_TAIL = 6.0  # [m] into a shared exit lane, where a merge region ends
STOP_MARGIN = 1.0  # [m] the centre stops this far before the stop line
MIN_GAP = 7.0  # [m] centre-to-centre distance kept to the car ahead at standstill
MATCH_DISTANCE, MATCH_HEADING = 1.5, 0.6  # [m], [rad]: a car is on a route within these


def _route_samples(network: Any, k: int, d: int, exit_length: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """``u (S,)``, points ``(S, 2)``, headings ``(S,)`` of route ``k -> d`` and the junction-lane length."""
    approach = network.get_lane((f"o{k}", f"ir{k}", 0))
    junction = network.get_lane((f"ir{k}", f"il{d}", 0))
    exit_lane = network.get_lane((f"il{d}", f"o{d}", 0))
    us, pts, heads = [], [], []
    for lane, s0, s1, offset in (
        (approach, 0.0, approach.length, -approach.length),
        (junction, 0.0, junction.length, 0.0),
        (exit_lane, 0.0, exit_length, junction.length),
    ):
        for s in np.arange(s0, s1, SAMPLE):
            us.append(s + offset)
            pts.append(lane.position(s, 0.0))
            heads.append(lane.heading_at(s))
    return np.array(us), np.array(pts), np.array(heads), float(junction.length)


def _footprints_overlap(p1: np.ndarray, h1: np.ndarray, p2: np.ndarray, h2: np.ndarray) -> np.ndarray:
    """Separating-axis test of inflated footprints for every sample pair: bool ``(S1, S2)``."""
    c = p2[None, :, :] - p1[:, None, :]
    reach = 2 * np.hypot(HALF_LENGTH, HALF_WIDTH)
    if not (np.abs(c) <= reach).all(axis=-1).any():
        return np.zeros(c.shape[:2], dtype=bool)
    u1 = np.stack([np.cos(h1), np.sin(h1)], -1)[:, None, :]
    w1 = np.stack([-np.sin(h1), np.cos(h1)], -1)[:, None, :]
    u2 = np.stack([np.cos(h2), np.sin(h2)], -1)[None, :, :]
    w2 = np.stack([-np.sin(h2), np.cos(h2)], -1)[None, :, :]
    overlap = np.ones(c.shape[:2], dtype=bool)
    for axis in (u1, w1, u2, w2):
        axis = np.broadcast_to(axis, c.shape)
        reach = (
            HALF_LENGTH * np.abs(np.sum(u1 * axis, -1))
            + HALF_WIDTH * np.abs(np.sum(w1 * axis, -1))
            + HALF_LENGTH * np.abs(np.sum(u2 * axis, -1))
            + HALF_WIDTH * np.abs(np.sum(w2 * axis, -1))
        )
        overlap &= np.abs(np.sum(c * axis, -1)) <= reach
    return overlap


_GEOMETRY: dict[tuple, dict] = {}


def route_geometry(network: Any, exit_length: float) -> dict:
    """Routes and pairwise conflict regions of the 4-way junction (cached per exit length).

    :return: ``{"routes": {(k, d): (u, points, headings, junction_length)}, "regions": {((k, d), (k2, d2)):
        (start, end)}}``: the region on the first route of the pair, absent when the routes never conflict
    """
    key = (exit_length,)
    if key in _GEOMETRY:
        return _GEOMETRY[key]
    routes = {(k, d): _route_samples(network, k, d, exit_length) for k in range(4) for d in range(4) if d != k}
    regions: dict[tuple, tuple[float, float]] = {}
    for a, (ua, pa, ha, la) in routes.items():
        for b, (ub, pb, hb, _) in routes.items():
            if a[0] == b[0]:
                continue  # same approach: the follower rule applies
            near_a, near_b = ua >= -STOP_MARGIN - HALF_LENGTH, ub >= -STOP_MARGIN - HALF_LENGTH
            hit = np.zeros(ua.shape, dtype=bool)
            hit[near_a] = _footprints_overlap(pa[near_a], ha[near_a], pb[near_b], hb[near_b]).any(axis=1)
            if not hit.any():
                continue
            end = float(ua[hit].max())
            if a[1] == b[1]:
                end = min(end, la + MERGE_TAIL)
            regions[(a, b)] = (float(ua[hit].min()), end)
    _GEOMETRY[key] = {"routes": routes, "regions": regions}
    return _GEOMETRY[key]


def _project(route: tuple, position: np.ndarray, heading: float) -> tuple[float, bool]:
    """Arc coordinate of ``position`` on ``route`` and whether the car is on it (distance and heading match)."""
    u, pts, heads, _ = route
    d2 = np.sum((pts - position) ** 2, axis=1)
    i = int(np.argmin(d2))
    dh = abs((heading - heads[i] + np.pi) % (2 * np.pi) - np.pi)
    along = (position[0] - pts[i, 0]) * np.cos(heads[i]) + (position[1] - pts[i, 1]) * np.sin(heads[i])
    return float(u[i] + np.clip(along, -SAMPLE, SAMPLE)), bool(d2[i] <= MATCH_DISTANCE**2 and dh <= MATCH_HEADING)


def visible_agents(scenario: Any, index: int) -> list[int]:
    """Indices of the other alive agents that agent ``index``'s own lidar shows now (nearest obstacle on >= 1 ray,
    the observation's rays, range and occluders)."""
    vehicles = scenario.controlled_vehicles
    shown = {id(v) for v in scenario.observation_type.visible([vehicles[index]])[0]}
    return [j for j, v in enumerate(vehicles) if j != index and scenario.agent_alive[j] and id(v) in shown]


class IntersectionPlanner(Planner):
    """Conflict-zone reservation (see the module doc). :param sensing: ``"full"`` or ``"sensor"``"""

    def __init__(self, sensing: str = "full") -> None:
        if sensing not in ("full", "sensor"):
            raise ValueError(f"sensing={sensing!r} is invalid: must be 'full' or 'sensor'")
        self.sensing = sensing
        self.name = sensing
        self.scenario: Any = None

    def reset(self, env: Any) -> None:
        sc = self.scenario = scenario_of(env)
        self.geometry = route_geometry(sc.road.network, float(sc.config["exit_distance"]) + 10.0)
        self.frames = int(sc.config["simulation_frequency"] // sc.config["policy_frequency"])
        self.dt = 1.0 / float(sc.config["simulation_frequency"])
        vehicle = sc.controlled_vehicles[0]
        self.grid = np.asarray(vehicle.target_speeds, dtype=float)
        self.kp = float(vehicle.KP_A)

    @property
    def n_agents(self) -> int:
        return len(self.scenario.controlled_vehicles)

    # -------------------------------------------------------------- knowledge
    def known(self, i: int) -> list[int]:
        """Agents ``i`` knows about this step."""
        sc = self.scenario
        if self.sensing == "sensor":
            return visible_agents(sc, i)
        return [j for j in range(self.n_agents) if j != i and sc.agent_alive[j]]

    def candidate_routes(self, j: int, observer: int) -> list[tuple[tuple, float]]:
        """``(route, u)`` pairs agent ``observer`` considers for agent ``j``."""
        sc = self.scenario
        v = sc.controlled_vehicles[j]
        if self.sensing == "sensor":
            out = []
            for route, samples in self.geometry["routes"].items():
                u, on = _project(samples, v.position, v.heading)
                if on:
                    out.append((route, u))
            return out
        route = (sc.agent_corners[j], sc.agent_destinations[j])
        return [(route, _project(self.geometry["routes"][route], v.position, v.heading)[0])]

    # -------------------------------------------------------------- rule
    def _state(self, i: int) -> tuple[tuple, float, float]:
        sc = self.scenario
        route = (sc.agent_corners[i], sc.agent_destinations[i])
        v = sc.controlled_vehicles[i]
        return route, _project(self.geometry["routes"][route], v.position, v.heading)[0], float(v.speed)

    def _priority(self, u: float, speed: float) -> tuple[int, float]:
        """``(0, -u)`` past the stop line (``u > 0``) or unable to stop before it, else ``(1, time to the line)``."""
        if u > 0 or stop_distance(speed, self.grid, self.frames, self.dt, self.kp) > -u:
            return 0, -u
        return 1, -u / max(speed, 1.0)

    def act(self, env: Any) -> np.ndarray:
        if self.scenario is not scenario_of(env):
            self.reset(env)
        sc = self.scenario
        actions = np.full(self.n_agents, ACTION_INDEX["IDLE"], dtype=np.int64)
        regions, routes = self.geometry["regions"], self.geometry["routes"]
        for i in range(self.n_agents):
            if not sc.agent_alive[i]:
                continue
            route_i, u_i, v_i = self._state(i)
            key_i = (*self._priority(u_i, v_i), i)
            may_cross, leader_gap = True, np.inf
            for j in self.known(i):
                cands = self.candidate_routes(j, i)
                v_j = float(sc.controlled_vehicles[j].speed)
                brake_j = stop_distance(v_j, self.grid, self.frames, self.dt, self.kp)
                if cands and all(r[0] == route_i[0] for r, _ in cands):  # same approach: follow it if ahead
                    u_j = cands[0][1]
                    if u_i < u_j and (u_j < 10.0 or any(r == route_i for r, _ in cands)):
                        leader_gap = min(leader_gap, u_j - u_i + brake_j - MIN_GAP)
                    continue
                key_j = None
                for route_j, u_j in cands:
                    length_j = routes[route_j][3]
                    if route_j[1] == route_i[1] and u_j > length_j:  # already in my exit lane: follow it
                        ahead = (u_j - length_j) + (routes[route_i][3] - u_i)
                        leader_gap = min(leader_gap, ahead + brake_j - MIN_GAP)
                    region = regions.get((route_j, route_i))
                    if region is None or u_j > region[1]:
                        continue  # no conflict, or cleared
                    key_j = key_j or (*self._priority(u_j, v_j), j)
                    if key_j < key_i:
                        may_cross = False
            limit = leader_gap
            if not may_cross and u_i <= 0:
                limit = min(limit, -STOP_MARGIN - u_i)
            actions[i] = self._fastest_safe(sc.controlled_vehicles[i], limit)
        return actions

    def _fastest_safe(self, vehicle: Any, limit: float) -> int:
        """Fastest speed action after which the car can still stop within ``limit`` metres (SLOWER_MAJOR if none)."""
        best = None
        for label, _, dist, speed in speed_outcomes(vehicle, self.frames, self.dt):
            if dist + stop_distance(speed, self.grid, self.frames, self.dt, self.kp) <= limit:
                if best is None or speed > best[1]:
                    best = (label, speed)
        return ACTION_INDEX[best[0] if best is not None else "SLOWER_MAJOR"]
