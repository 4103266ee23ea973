"""Fast, exact ``RegulatedRoad.enforce_road_rules`` (the intersection's yielding rules), used by
:class:`~sb3_trustcomm.envs.fastsim.roads.FastRegulatedRoad`.

Stock ``enforce_road_rules`` tests every vehicle pair with ``is_conflict_possible``, which re-predicts *both*
trajectories (``predict_trajectory_constant_speed``, 11 times each) and, at every time the two predicted centres are
within ``v1.LENGTH``, runs ``utils.rotated_rectangles_intersect`` (18 point-in-rectangle tests through numpy). The
overrides here return **exactly** the stock effects:

* only pairs whose ``respect_priorities`` loser can yield are tested (:func:`_yieldable_pairs`);
* pairs whose predicted trajectories can never come within ``v1.LENGTH`` are dropped by disc bounds
  (:func:`_motion_bound`, :func:`_prune_far_pairs`);
* each trajectory is predicted once per call, with the stock floats (:func:`_predict_constant_speed`);
* the rectangle test is answered by a float re-computation when every tested point is inside / outside by far more than
  any rounding difference, and by the stock function otherwise (:func:`rectangles_intersect`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from highway_env import utils
from highway_env.road.lane import AbstractLane, CircularLane, SineLane, StraightLane
from highway_env.road.regulation import RegulatedRoad
from highway_env.road.road import RoadNetwork
from highway_env.vehicle.controller import ControlledVehicle, MDPVehicle
from highway_env.vehicle.objects import RoadObject

from sb3_trustcomm.envs.fastsim.coords import BOUND_TOLERANCE, coords_memo, local_coordinates
from sb3_trustcomm.envs.fastsim.state import network_state

__all__ = ["FastRegulatedRoadMixin", "rectangles_intersect"]


def _can_yield(vehicle: Any) -> bool:
    """Stock ``enforce_road_rules`` only ever acts on a yielding vehicle that is a non-MDP ``ControlledVehicle``."""
    return isinstance(vehicle, ControlledVehicle) and not isinstance(vehicle, MDPVehicle)


_Prediction = tuple[list[np.ndarray], list[float], np.ndarray]


def _route_heads(vehicle: Any, network: RoadNetwork) -> list[AbstractLane]:
    """The lanes ``position_heading_along_route`` walks for this vehicle (same resolution of ``None`` lane ids)."""
    current = vehicle.lane_index
    route = vehicle.route or [current]
    heads = []  # _get_route_head_with_id(route[k:]) only depends on route[k] and the current lane index
    for lane_index in route:
        if lane_index[2] is None:
            id_ = current[2] if current[2] < len(network.graph[current[0]][current[1]]) else 0
            lane_index = (lane_index[0], lane_index[1], id_)
        heads.append(network.get_lane(lane_index))
    return heads


def _lipschitz(lane: AbstractLane) -> float:
    """Bound of ``|d lane.position(s, 0) / ds|`` (inf for lane classes we cannot bound)."""
    cls = type(lane)
    if cls is StraightLane or cls is CircularLane:
        return 1.0  # unit direction / arc-length parametrisation
    if cls is SineLane:
        return math.hypot(1.0, float(lane.amplitude) * float(lane.pulsation))
    return math.inf


def _motion_bound(vehicle: Any, horizon: float, heads: list[AbstractLane] | None = None) -> tuple[float, float, float]:
    """``(x, y, radius)``: every position of the stock ``predict_trajectory_constant_speed`` up to ``horizon`` [s] is
    within ``radius`` of ``(x, y)`` (radius inf when this cannot be bounded).

    The stock prediction places the vehicle at route arc coordinate ``u = s0 + speed * t`` (lateral 0), walking to the
    next route lane while ``u`` exceeds a lane length. As a function of ``u`` (over the whole real line: the first lane
    extrapolates backwards, the last one forwards) the position moves at most ``lipschitz * |du|`` along one lane, and
    each lane switch adds at most the gap between the end of a lane and the start of the next, so every predicted point
    is within ``lipschitz * |speed| * horizon + sum(gaps)`` of the walk's point at ``u = s0`` (t = 0), the centre. A
    relative tolerance covers float rounding. ``heads``: the vehicle's :func:`_route_heads`, when already known.
    """
    network = vehicle.road.network if vehicle.road is not None else None
    if (
        type(vehicle).predict_trajectory_constant_speed is not ControlledVehicle.predict_trajectory_constant_speed
        or network is None
        or type(network).position_heading_along_route is not RoadNetwork.position_heading_along_route
    ):
        return 0.0, 0.0, math.inf
    if heads is None:
        heads = _route_heads(vehicle, network)
    # (lipschitz, gaps) per route; an entry holds its lanes, so their ids cannot be reused while it exists
    cache = network_state(network).route_bounds
    route_key = tuple(map(id, heads))
    lip_gaps = cache.get(route_key)
    if lip_gaps is None:
        if len(cache) >= 10_000:
            cache.clear()
        lip, gaps = 0.0, 0.0
        for k, lane in enumerate(heads):
            lip = max(lip, _lipschitz(lane))
            if k + 1 < len(heads):
                end = lane.position(lane.length, 0)
                start = heads[k + 1].position(0, 0)
                gaps += float(math.hypot(float(start[0] - end[0]), float(start[1] - end[1])))
        lip_gaps = cache[route_key] = (lip, gaps, tuple(heads))
    lip, gaps, _ = lip_gaps
    if not math.isfinite(lip):
        return 0.0, 0.0, math.inf
    s0 = local_coordinates(coords_memo(network), vehicle.lane, vehicle.position)[0]
    longitudinal, k, last = s0, 0, len(heads) - 1
    while k < last and longitudinal > heads[k].length:  # the stock walk at u0 = s0 (t = 0)
        longitudinal -= heads[k].length
        k += 1
    lane = heads[k]
    if type(lane) is StraightLane:  # the same element-wise operations as StraightLane.position(longitudinal, 0)
        sx, sy, dx, dy, zx, zy, _ = _straight_frame(lane)
        x, y = float(sx + longitudinal * dx + zx), float(sy + longitudinal * dy + zy)
    else:
        centre = lane.position(longitudinal, 0)
        x, y = float(centre[0]), float(centre[1])
    radius = lip * abs(float(vehicle.speed)) * horizon + gaps
    scale = 1.0 + radius + abs(x) + abs(y) + abs(float(s0))
    return x, y, radius + 1e-9 * scale + BOUND_TOLERANCE


def _prune_far_pairs(
    vehicles: list[Any], pairs: list[tuple[int, int, Any]], horizon: float, heads: dict[int, Any] | None = None
) -> list[tuple[int, int, Any]]:
    """Drop the pairs whose predicted trajectories can never come within ``v1.LENGTH`` of each other.

    Stock ``is_conflict_possible`` skips every time at which ``norm(p2 - p1) > v1.LENGTH``; with both trajectories inside
    their :func:`_motion_bound` discs, ``norm(p2 - p1) >= |c2 - c1| - r1 - r2``, so a pair with
    ``|c2 - c1| > r1 + r2 + v1.LENGTH`` has no candidate time and is not a conflict. The kept pairs keep their order.
    ``heads``: vehicle index -> its :func:`_route_heads` (or None), filled on demand, shared with the predictions.
    """
    if heads is None:
        heads = {}
    bounds: dict[int, tuple[float, float, float]] = {}
    kept = []
    for pair in pairs:
        i, j, _ = pair
        for k in (i, j):
            if k not in bounds:
                bounds[k] = _motion_bound(vehicles[k], horizon, _heads_of(vehicles[k], k, heads))
        xi, yi, ri = bounds[i]
        xj, yj, rj = bounds[j]
        if math.hypot(xj - xi, yj - yi) > ri + rj + float(vehicles[i].LENGTH) + BOUND_TOLERANCE:
            continue
        kept.append(pair)
    return kept


def _heads_of(vehicle: Any, k: int, heads: dict[int, Any]) -> list[AbstractLane] | None:
    """``heads[k]``, computing the vehicle's :func:`_route_heads` on first use (None when the stock prediction is not
    the one :func:`_motion_bound` / :func:`_predict_constant_speed` replay: they then never read it)."""
    if k in heads:
        return heads[k]
    network = vehicle.road.network if vehicle.road is not None else None
    out = None
    if (
        type(vehicle).predict_trajectory_constant_speed is ControlledVehicle.predict_trajectory_constant_speed
        and network is not None
        and type(network).position_heading_along_route is RoadNetwork.position_heading_along_route
    ):
        out = _route_heads(vehicle, network)
    heads[k] = out
    return out


def _predict_constant_speed(vehicle: Any, times: np.ndarray, heads: list[AbstractLane] | None = None) -> _Prediction:
    """``vehicle.predict_trajectory_constant_speed(times)`` as (positions, headings, (T, 2) array), same floats as stock.

    For a vehicle using the stock ``ControlledVehicle`` prediction on a stock network this replays
    ``RoadNetwork.position_heading_along_route`` for all times at once: the route-walk (``longitudinal -= length`` while
    beyond the lane end) is the same sequence of float operations per time, and on a ``StraightLane`` the position
    ``start + longitudinal * direction + 0 * direction_lateral`` is evaluated in Python floats with the same element-wise
    IEEE double operations in the same order (no transcendental functions involved; ``longitudinal = s0 + speed * t``
    likewise, with ``t`` the same double as the stock ``np.float64`` time). Other lane classes get the stock
    per-time ``position`` / ``heading_at`` calls. Any other vehicle class gets its own stock prediction.
    ``heads``: the vehicle's :func:`_route_heads`, when already known (the same pure lookups, made once per call).
    """
    network = vehicle.road.network if vehicle.road is not None else None
    if (
        type(vehicle).predict_trajectory_constant_speed is not ControlledVehicle.predict_trajectory_constant_speed
        or network is None
        or type(network).position_heading_along_route is not RoadNetwork.position_heading_along_route
    ):
        positions, headings = vehicle.predict_trajectory_constant_speed(times)
        return list(positions), list(headings), np.asarray(positions, dtype=float).reshape(-1, 2)
    if heads is None:
        heads = _route_heads(vehicle, network)
    s0 = local_coordinates(coords_memo(network), vehicle.lane, vehicle.position)[0]
    speed = vehicle.speed
    last = len(heads) - 1
    rows: list[Any] = []
    headings: list[Any] = []
    frames: dict[int, tuple[Any, ...]] = {}
    for t in times.tolist():
        longitudinal = s0 + speed * t  # stock: coordinates[0] + self.speed * t (IEEE double ops either way)
        k = 0
        while k < last and longitudinal > heads[k].length:
            longitudinal -= heads[k].length
            k += 1
        lane = heads[k]
        if type(lane) is StraightLane:
            # stock position: start + longitudinal * direction + 0 * direction_lateral, element-wise
            frame = frames.get(k)
            if frame is None:
                frame = frames[k] = _straight_frame(lane)
            sx, sy, dx, dy, zx, zy, heading = frame
            rows.append((sx + longitudinal * dx + zx, sy + longitudinal * dy + zy))
            headings.append(heading)
        else:
            rows.append(lane.position(longitudinal, 0))
            headings.append(lane.heading_at(longitudinal))
    array = np.array(rows, dtype=float).reshape(-1, 2)
    return list(array), headings, array


def _straight_frame(lane: StraightLane) -> tuple[Any, ...]:
    """``(start_x, start_y, direction_x, direction_y, (0 * direction_lateral)_x, _y, heading)`` of a ``StraightLane``:
    the stock arrays' exact values as Python floats (``0 * d`` keeps the sign of a zero), read once per prediction."""
    zero = (0 * lane.direction_lateral).tolist()
    return (*lane.start.tolist(), *lane.direction.tolist(), zero[0], zero[1], lane.heading)


class FastRegulatedRoadMixin:
    """``RegulatedRoad.enforce_road_rules`` with the stock effects, minus the provably useless work.

    * A pair's outcome only matters if ``respect_priorities`` picks a vehicle that can yield (:func:`_can_yield`).
      ``respect_priorities`` is pure (lane priorities, positions, headings), so it is evaluated first and the expensive
      conflict test is skipped for the other pairs (e.g. every MDPVehicle-MDPVehicle pair).
    * ``is_conflict_possible`` re-predicts both trajectories for every pair. The predictions depend only on position,
      speed, lane, route and steering, none of which the loop changes (it only sets ``target_speed``, ``color``,
      ``is_yielding``, ``yield_timer``), so each trajectory is predicted once per call (:func:`_predict_constant_speed`).
    * The stock per-time test is ``norm(p2 - p1) > v1.LENGTH -> continue``, else the rectangle test. All pairs' distances
      are computed in one vectorised operation; times farther than ``v1.LENGTH`` (+ tolerance) are skipped, the others
      get the stock scalar tests. Conflict results do not depend on the yielding assignments, so they are all computed
      before the assignments, which then run in the stock pair order.
    """

    vehicles: list[Any]
    YIELDING_COLOR: Any
    YIELD_DURATION: float
    REGULATION_FREQUENCY: int
    steps: int

    def enforce_road_rules(self) -> None:
        """Find conflicts and resolve them by assigning yielding vehicles and stopping them (stock semantics)."""
        vehicles = self.vehicles
        for v in vehicles:  # unfreeze previous yielding vehicles (stock code)
            if getattr(v, "is_yielding", False):
                if v.yield_timer >= self.YIELD_DURATION * self.REGULATION_FREQUENCY:
                    v.target_speed = v.lane.speed_limit
                    delattr(v, "color")
                    v.is_yielding = False
                else:
                    v.yield_timer += 1
        pairs = _yieldable_pairs(vehicles)
        if not pairs:
            return
        for _, _, yielding in _conflicting(vehicles, pairs):
            yielding.color = self.YIELDING_COLOR
            yielding.target_speed = 0
            yielding.is_yielding = True
            yielding.yield_timer = 0


def _yieldable_pairs(vehicles: list[Any]) -> list[tuple[int, int, Any]]:
    """Pairs (i < j, stock order) whose ``respect_priorities`` loser can yield, with that loser.

    With the stock ``direction`` / ``front_distance_to`` this is ``RegulatedRoad.respect_priorities`` evaluated on
    values read once per call (pure reads: lane priorities, positions, and each ``direction`` computed once by the
    stock property); the tie-break runs the stock ``direction.dot(other.position - position)`` both ways.
    """
    can_yield = [_can_yield(v) for v in vehicles]
    if not any(can_yield):
        return []
    if not all(
        type(v).front_distance_to is RoadObject.front_distance_to and type(v).direction is RoadObject.direction
        for v in vehicles
    ):  # custom geometry: use the stock function itself
        return _yieldable_pairs_with(vehicles, can_yield, RegulatedRoad.respect_priorities)
    n = len(vehicles)
    priority = [v.lane.priority for v in vehicles]
    position = [v.position for v in vehicles]
    directions: list[Any] = [None] * n
    pairs = []
    for i in range(n - 1):
        ci, pi = can_yield[i], priority[i]
        for j in range(i + 1, n):
            cj = can_yield[j]
            if not (ci or cj):
                continue
            pj = priority[j]
            if pi > pj:
                first_yields = False
            elif pi < pj:
                first_yields = True
            else:  # the vehicle behind yields
                di = directions[i]
                if di is None:
                    di = directions[i] = vehicles[i].direction
                dj = directions[j]
                if dj is None:
                    dj = directions[j] = vehicles[j].direction
                first_yields = bool(di.dot(position[j] - position[i]) > dj.dot(position[i] - position[j]))
            if ci if first_yields else cj:
                pairs.append((i, j, vehicles[i] if first_yields else vehicles[j]))
    return pairs


def _yieldable_pairs_with(vehicles: list[Any], can_yield: list[bool], respect: Any) -> list[tuple[int, int, Any]]:
    """:func:`_yieldable_pairs` with a given ``respect_priorities`` implementation."""
    pairs = []
    for i in range(len(vehicles) - 1):
        for j in range(i + 1, len(vehicles)):
            if not (can_yield[i] or can_yield[j]):
                continue
            v1, v2 = vehicles[i], vehicles[j]
            yielding = respect(v1, v2)
            if (can_yield[i] and yielding is v1) or (can_yield[j] and yielding is v2):
                pairs.append((i, j, yielding))
    return pairs


def _conflicting(vehicles: list[Any], pairs: list[tuple[int, int, Any]]) -> list[tuple[int, int, Any]]:
    """The pairs for which stock ``RegulatedRoad.is_conflict_possible(vehicles[i], vehicles[j])`` is truthy."""
    times = np.arange(0.25, 3, 0.25)  # stock defaults of is_conflict_possible (horizon=3, step=0.25)
    heads: dict[int, Any] = {}  # route heads: pure lookups of the (unchanged) route and lane index, made once
    pairs = _prune_far_pairs(vehicles, pairs, float(times[-1]), heads)
    if not pairs:
        return []
    needed = sorted({k for i, j, _ in pairs for k in (i, j)})
    predictions = {k: _predict_constant_speed(vehicles[k], times, _heads_of(vehicles[k], k, heads)) for k in needed}
    lengths = {len(predictions[k][2]) for k in needed}
    if len(lengths) == 1 and lengths.pop() > 0:
        row = {k: r for r, k in enumerate(needed)}
        stacked = np.stack([predictions[k][2] for k in needed])
        first = stacked[[row[i] for i, _, _ in pairs]]
        second = stacked[[row[j] for _, j, _ in pairs]]
        lengths_ = np.array([vehicles[i].LENGTH for i, _, _ in pairs], dtype=float)
        distance = np.sqrt(((second - first) ** 2).sum(-1))
        close = distance <= (lengths_ + BOUND_TOLERANCE)[:, None]
        # within v1.LENGTH by far more than the rounding difference to np.linalg.norm (same differences, ~1e-15 m):
        # the stock spherical pre-check passes, no need to re-run it
        sure = (distance <= (lengths_ - BOUND_TOLERANCE)[:, None]).tolist()
        close_times = [np.flatnonzero(c).tolist() if c.any() else [] for c in close]
    else:  # ragged predictions (custom vehicle classes): stock zip(strict=False) length, no vectorised pre-filter
        close_times = [list(range(min(len(predictions[i][2]), len(predictions[j][2])))) for i, j, _ in pairs]
        sure = [[False] * len(c) for c in close_times]
    out = []
    for p, ((i, j, yielding), candidate_times) in enumerate(zip(pairs, close_times, strict=True)):
        v1, v2 = vehicles[i], vehicles[j]
        pos1, head1, _ = predictions[i]
        pos2, head2, _ = predictions[j]
        sure_p = sure[p]
        for t in candidate_times:
            if not sure_p[t] and np.linalg.norm(pos2[t] - pos1[t]) > v1.LENGTH:
                continue
            if rectangles_intersect(
                (pos1[t], 1.5 * v1.LENGTH, 0.9 * v1.WIDTH, head1[t]),
                (pos2[t], 1.5 * v2.LENGTH, 0.9 * v2.WIDTH, head2[t]),
            ):
                out.append((i, j, yielding))
                break
    return out


# --------------------------------------------------------------------------------------------------------------------
# Rectangle test with a certified float shortcut
# --------------------------------------------------------------------------------------------------------------------

RECT_MARGIN: float = 1e-9
"""Relative margin of :func:`rectangles_intersect`: a point counts as surely inside / outside only when it clears every
boundary by ``RECT_MARGIN * scale`` [m], ``scale`` >= 1 + the sum of the absolute coordinates and sizes involved. The
float difference between our re-computation and the stock numpy one is a few ulps of ``scale`` (~1e-15 relative)."""

_RECT_POINTS = ((-1, -1), (-1, 1), (1, 1), (1, -1), (0, 0), (-1, 0), (1, 0), (0, -1), (0, 1))  # stock rect_corners order


def _rect_votes(
    cx: float,
    cy: float,
    hl: float,
    hw: float,
    angle: float,
    ox: float,
    oy: float,
    ohl: float,
    ohw: float,
    oangle: float,
    eps: float,
) -> int:
    """For stock ``has_corner_inside(rect, other)``: 1 if a point is surely inside ``other``, 0 if all points are
    surely outside, -1 if undecided (some point within ``eps`` of a boundary)."""
    c, s = math.cos(angle), math.sin(angle)
    oc, os_ = math.cos(oangle), math.sin(oangle)  # stock point_in_rotated_rectangle rotates by +angle (sic)
    lim_u_in, lim_u_out = ohl - eps, ohl + eps
    lim_v_in, lim_v_out = ohw - eps, ohw + eps
    decided = True
    for a, b in _RECT_POINTS:
        x, y = a * hl, b * hw
        dx = c * x - s * y + cx - ox
        dy = s * x + c * y + cy - oy
        u = abs(oc * dx - os_ * dy)
        v = abs(os_ * dx + oc * dy)
        if u <= lim_u_in and v <= lim_v_in:
            return 1
        if not (u > lim_u_out or v > lim_v_out):
            decided = False
    return 0 if decided else -1


def rectangles_intersect(rect1: tuple[Any, float, float, float], rect2: tuple[Any, float, float, float]) -> bool:
    """Exactly ``bool(utils.rotated_rectangles_intersect(rect1, rect2))`` (the stock function, which has no side effects).

    Stock: any of rect1's 9 stock points (corners, centre, edge midpoints) inside rect2 (``point_in_rotated_rectangle``,
    boundaries included), or any of rect2's inside rect1. We recompute the same point coordinates in Python floats; they
    differ from the stock numpy floats by at most a few ulps of the magnitudes involved (including ``math.cos`` vs
    ``np.cos``), so a point inside every boundary by ``eps`` is inside for stock too, and a point beyond one boundary by
    ``eps`` is outside for stock too. A surely-inside point answers True; all 18 points surely outside answer False; any
    other case (a point near a boundary, a non-finite input) is answered by the stock function itself.
    """
    (c1, l1, w1, a1), (c2, l2, w2, a2) = rect1, rect2
    try:
        x1, y1, x2, y2 = float(c1[0]), float(c1[1]), float(c2[0]), float(c2[1])
        l1, w1, a1, l2, w2, a2 = float(l1), float(w1), float(a1), float(l2), float(w2), float(a2)
    except (TypeError, ValueError, IndexError):
        return bool(utils.rotated_rectangles_intersect(rect1, rect2))
    scale = 1.0 + abs(x1) + abs(y1) + abs(x2) + abs(y2) + abs(l1) + abs(w1) + abs(l2) + abs(w2)
    if not (math.isfinite(scale) and math.isfinite(a1) and math.isfinite(a2)) or len(c1) != 2 or len(c2) != 2:
        return bool(utils.rotated_rectangles_intersect(rect1, rect2))
    eps = RECT_MARGIN * scale
    hl1, hw1, hl2, hw2 = l1 / 2, w1 / 2, l2 / 2, w2 / 2
    first = _rect_votes(x1, y1, hl1, hw1, a1, x2, y2, hl2, hw2, a2, eps)
    if first == 1:
        return True
    second = _rect_votes(x2, y2, hl2, hw2, a2, x1, y1, hl1, hw1, a1, eps)
    if second == 1:
        return True
    if first == 0 and second == 0:
        return False
    return bool(utils.rotated_rectangles_intersect(rect1, rect2))
