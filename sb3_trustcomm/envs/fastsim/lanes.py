"""Lane geometry for the fast lane lookup of a fast road (:mod:`sb3_trustcomm.envs.fastsim.roads`).

Stock ``RoadNetwork.get_closest_lane_index`` has every vehicle scan *every* lane at every simulation frame.
:class:`FastRoadNetworkMixin` returns **exactly** the stock result, bit for bit, evaluating only the lanes that can be
the argmin: the candidates of a grid cell come from :class:`LaneGrid`, sorted by lower bounds of the stock
``distance_with_heading`` derived from the lane geometry. The bounds are shifted by a small tolerance
(:data:`~sb3_trustcomm.envs.fastsim.coords.BOUND_TOLERANCE`, far above float rounding) so that rounding can only make the
pruning more conservative, never change a result.

Also here: :func:`_lane_on_lane_box`, the axis-aligned box outside which ``lane.on_lane`` cannot be True (used by the
neighbour search, :mod:`sb3_trustcomm.envs.fastsim.traffic`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from highway_env.road.lane import AbstractLane, CircularLane, SineLane, StraightLane
from highway_env.road.road import LaneIndex

from sb3_trustcomm.envs.fastsim.coords import BOUND_TOLERANCE, distance_with_heading, has_stock_distance
from sb3_trustcomm.envs.fastsim.state import network_state

__all__ = ["CELL_SIZE", "FastRoadNetworkMixin", "LaneGrid"]

CELL_SIZE: float = 2.0
"""Side [m] of the square grid cells over which lane lower bounds are precomputed."""


_TWO_PI = 2.0 * math.pi
_HALF_PI = 0.5 * math.pi
_MAX_CELLS = 200_000  # bound on the per-geometry cell cache (highway lanes are 10 km long)

# --------------------------------------------------------------------------------------------------------------------
# Lane lookup
# --------------------------------------------------------------------------------------------------------------------

# A lane's geometry, reduced to what the lower bounds need: (kind, parameters).
_Geometry = tuple[str, tuple[float, ...]]
# One precomputed cell entry: (spatial lower bound, lane order in graph iteration, heading reference, heading slack).
_CellEntry = tuple[float, int, float, float]


def _lane_geometry(lane: AbstractLane) -> _Geometry:
    """Reduce a lane to the parameters of its distance lower bound.

    Exact class checks (not ``isinstance``): a subclass may override ``local_coordinates`` / ``heading_at``, and then
    none of the derivations below holds, so it gets the trivial bound (always evaluated).
    """
    cls = type(lane)
    if cls is StraightLane or cls is SineLane:
        # Sine lane: |lateral_sine| >= |lateral_straight| - |A|, and heading_at(s) = heading + atan(A w cos(.)) is within
        # atan(|A w|) of the straight heading.
        amplitude = abs(float(lane.amplitude)) if cls is SineLane else 0.0
        slack = math.atan(abs(float(lane.amplitude) * float(lane.pulsation))) if cls is SineLane else 0.0
        frame = (*map(float, lane.start), *map(float, lane.direction), *map(float, lane.direction_lateral))
        return ("straight", (*frame, float(lane.length), float(lane.heading), amplitude, slack))
    if cls is CircularLane and lane.length >= 0:
        return (
            "circular",
            (*map(float, lane.center), float(lane.radius), float(lane.start_phase), float(lane.direction), float(lane.length)),
        )
    return ("other", (float(id(lane)),))  # id: never shared between networks


def _wrap_to_pi(x: float) -> float:
    """Same formula as ``highway_env.utils.wrap_to_pi``, in ``math`` (only used inside lower bounds)."""
    return ((x + math.pi) % _TWO_PI) - math.pi


def _overshoot_min(s_min: float, s_max: float, length: float) -> float:
    """Min over s in [s_min, s_max] of the stock longitudinal term ``max(s - L, 0) + max(-s, 0)``."""
    return max(s_min - length, 0.0) + max(-s_max, 0.0)


def _straight_entry(params: tuple[float, ...], corners: Sequence[tuple[float, float]]) -> tuple[float, float, float]:
    """Lower bound of ``distance_with_heading`` over a cell, for a straight (or sine) lane.

    Stock: ``|r| + max(s - L, 0) + max(-s, 0) + |wrap(heading - heading_at(s))|`` with (s, r) the lane frame coordinates.
    s and r are affine in the position, so over the (convex) cell their extremes are at the corners; the minimum of a sum
    is at least the sum of the minima. For a sine lane ``|r_sine| >= |r_straight| - |A|`` and
    ``heading_at(s) = heading + atan(A w cos(.))`` is within ``atan(|A w|)`` of the straight heading.
    """
    sx, sy, dx, dy, lx, ly, length, heading, amplitude, slack = params
    ss = [(cx - sx) * dx + (cy - sy) * dy for cx, cy in corners]
    rs = [(cx - sx) * lx + (cy - sy) * ly for cx, cy in corners]
    r_min = 0.0 if min(rs) <= 0.0 <= max(rs) else min(abs(r) for r in rs)
    bound = max(r_min - amplitude, 0.0) + _overshoot_min(min(ss), max(ss), length)
    return bound, heading, slack


def _circular_entry(params: tuple[float, ...], cell: tuple[float, float, float, float]) -> tuple[float, float, float]:
    """Lower bound of ``distance_with_heading`` over a cell, for a circular lane.

    Stock: with ``rho = |p - c|`` and ``phi`` the polar angle of p, ``r = dir (R - rho)``,
    ``s = dir * wrap(phi - start) * R`` and ``heading_at(s) = phi + dir pi/2`` (mod 2 pi). Over the cell rho ranges within
    [distance of the cell to c, farthest corner]; if the cell's disc (radius = half diagonal h, centre at distance d > h)
    does not contain c, phi is within ``asin(h / d)`` of the cell centre's polar angle, which bounds both s and the
    heading term. Otherwise only the radial term is used.
    """
    cx, cy, radius, start_phase, direction, length = params
    x0, y0, x1, y1 = cell
    near_x = min(max(cx, x0), x1) - cx
    near_y = min(max(cy, y0), y1) - cy
    rho_min = math.hypot(near_x, near_y)
    rho_max = max(math.hypot(px - cx, py - cy) for px in (x0, x1) for py in (y0, y1))
    bound = max(rho_min - radius, radius - rho_max, 0.0)
    mx, my = 0.5 * (x0 + x1) - cx, 0.5 * (y0 + y1) - cy
    half_diag = 0.5 * math.hypot(x1 - x0, y1 - y0)
    dist = math.hypot(mx, my)
    if dist <= 2.0 * half_diag:  # too close to the centre for a useful angular bound
        return bound, 0.0, math.pi
    spread = math.asin(half_diag / dist)
    phi = math.atan2(my, mx)
    u = _wrap_to_pi(phi - start_phase)
    if -math.pi + 1e-3 < u - spread and u + spread < math.pi - 1e-3:  # the wrap is continuous over the cell
        s_a, s_b = direction * (u - spread) * radius, direction * (u + spread) * radius
        bound += _overshoot_min(min(s_a, s_b), max(s_a, s_b), length)
    return bound, phi + direction * _HALF_PI, spread


class LaneGrid:
    """Lazily built grid of per-cell candidate lanes, sorted by a lower bound of their stock distance.

    For a cell, each lane gets (a) a spatial lower bound of ``|r| + longitudinal overshoot`` valid for every point of the
    cell and (b) a heading reference ``psi`` and slack such that ``|wrap(h - heading_at(s))| >= |wrap(h - psi)| - slack``
    for every point of the cell. A query evaluates the stock ``distance_with_heading`` on lanes in increasing spatial
    bound, skips lanes whose spatial + heading bound exceeds the best distance found, and stops at the first lane whose
    spatial bound exceeds it. Ties go to the lane that comes first in graph order, like ``np.argmin`` in the stock scan.

    A grid depends only on the lane geometry, so it is shared between networks with identical geometry (highway-env
    rebuilds the network on every reset): cells computed in one episode are reused in the next.
    """

    def __init__(self, geometries: Sequence[_Geometry], cell_size: float = CELL_SIZE) -> None:
        self.geometries = list(geometries)
        self.cell_size = float(cell_size)
        self.inv_cell = 1.0 / self.cell_size
        self.cells: dict[tuple[int, int], tuple[_CellEntry, ...]] = {}

    def cell(self, key: tuple[int, int]) -> tuple[_CellEntry, ...]:
        """Candidate entries of a grid cell (computed on first use)."""
        entries = self.cells.get(key)
        if entries is None:
            if len(self.cells) >= _MAX_CELLS:
                self.cells.clear()
            entries = self.cells[key] = self._build(key)
        return entries

    def _build(self, key: tuple[int, int]) -> tuple[_CellEntry, ...]:
        g = self.cell_size
        x0, y0 = key[0] * g, key[1] * g
        rect = (x0, y0, x0 + g, y0 + g)
        corners = ((rect[0], rect[1]), (rect[0], rect[3]), (rect[2], rect[1]), (rect[2], rect[3]))
        entries = []
        for order, (kind, params) in enumerate(self.geometries):
            if kind == "straight":
                bound, psi, slack = _straight_entry(params, corners)
            elif kind == "circular":
                bound, psi, slack = _circular_entry(params, rect)
            else:
                bound, psi, slack = 0.0, 0.0, math.pi
            entries.append((max(bound - BOUND_TOLERANCE, 0.0), order, psi, slack + BOUND_TOLERANCE))
        entries.sort()
        return tuple(entries)


_GRIDS: dict[tuple[Any, ...], LaneGrid] = {}
_MAX_GRIDS = 32


def _grid_for(lanes: Sequence[AbstractLane]) -> LaneGrid:
    """The shared :class:`LaneGrid` for this exact lane geometry (created on first use)."""
    signature = tuple(_lane_geometry(lane) for lane in lanes)
    grid = _GRIDS.get(signature)
    if grid is None:
        if len(_GRIDS) >= _MAX_GRIDS:
            _GRIDS.clear()
        grid = _GRIDS[signature] = LaneGrid(signature)
    return grid


class FastRoadNetworkMixin:
    """``RoadNetwork`` override: grid-pruned ``get_closest_lane_index`` with the stock result (see :class:`LaneGrid`)."""

    graph: dict[str, dict[str, list[AbstractLane]]]

    def tc_rebuild_index(self) -> None:
        """(Re)build the lane index from ``self.graph`` (in the stock iteration order)."""
        lanes, indexes = [], []
        for _from, to_dict in self.graph.items():
            for _to, lanes_ in to_dict.items():
                for _id, lane in enumerate(lanes_):
                    lanes.append(lane)
                    indexes.append((_from, _to, _id))
        state = network_state(self)
        state.lanes, state.indexes = lanes, indexes
        state.stock_distance = [has_stock_distance(lane) for lane in lanes]
        state.grid = _grid_for(lanes)

    def add_lane(self, _from: str, _to: str, lane: AbstractLane) -> None:
        """Stock ``add_lane``, then rebuild the index so that it never goes stale."""
        super().add_lane(_from, _to, lane)  # type: ignore[misc]
        self.tc_rebuild_index()

    def get_closest_lane_index(self, position: np.ndarray, heading: float | None = None) -> LaneIndex:
        """Exactly ``RoadNetwork.get_closest_lane_index``, evaluating only lanes that can be the argmin."""
        x, y = float(position[0]), float(position[1])
        if not (math.isfinite(x) and math.isfinite(y)) or (heading is not None and not math.isfinite(heading)):
            return super().get_closest_lane_index(position, heading)  # type: ignore[misc]  # NaN semantics of np.argmin
        state = network_state(self)
        grid, lanes, stock_distance, memo = state.grid, state.lanes, state.stock_distance, state.coords
        best, best_order = math.inf, -1
        for bound, order, psi, slack in grid.cell((math.floor(x * grid.inv_cell), math.floor(y * grid.inv_cell))):
            if bound > best:
                break  # entries are sorted by bound: no later lane can reach the best distance
            if heading is not None and bound + abs(((heading - psi + math.pi) % _TWO_PI) - math.pi) - slack > best:
                continue
            if stock_distance[order]:  # same stock operations, memoised local_coordinates (fast_coords)
                distance = distance_with_heading(memo, lanes[order], position, heading)
            else:
                distance = lanes[order].distance_with_heading(position, heading)
            if distance < best or (distance == best and order < best_order):
                best, best_order = distance, order
        if best_order < 0:  # only possible with a NaN distance: defer to the stock semantics
            return super().get_closest_lane_index(position, heading)  # type: ignore[misc]
        return state.indexes[best_order]


# --------------------------------------------------------------------------------------------------------------------
# On-lane boxes (neighbour search: sb3_trustcomm.envs.fastsim.traffic)
# --------------------------------------------------------------------------------------------------------------------


def _lane_on_lane_box(lane: AbstractLane, margin: float) -> tuple[float, float, float, float] | None:
    """Axis-aligned box containing every position for which ``lane.on_lane(p, margin=margin)`` can be True.

    ``on_lane`` needs ``|r| <= width/2 + margin`` and ``-VEHICLE_LENGTH <= s < length + VEHICLE_LENGTH``. For a straight
    lane that is a rectangle around the extended segment; for a sine lane the same rectangle widened by ``|A|``
    (``|r_straight| <= |r_sine| + |A|``); for a circular lane the annulus sector of the arc extended by VEHICLE_LENGTH of
    arc length at both ends. None (= no pruning) for any other lane class.
    """
    cls = type(lane)
    ext = lane.VEHICLE_LENGTH
    if cls in (StraightLane, SineLane):
        half = lane.width / 2 + margin + (abs(float(lane.amplitude)) if cls is SineLane else 0.0)
        pts = [
            lane.start + s * lane.direction + r * lane.direction_lateral
            for s in (-ext, lane.length + ext)
            for r in (-half, half)
        ]
    elif cls is CircularLane:
        half = lane.width / 2 + margin
        lo = lane.start_phase - lane.direction * ext / lane.radius
        hi = lane.end_phase + lane.direction * ext / lane.radius
        lo, hi = min(lo, hi), max(lo, hi)
        if hi - lo >= _TWO_PI:
            angles = [0.0, _HALF_PI, math.pi, 3 * _HALF_PI]
        else:
            k = math.ceil(lo / _HALF_PI)
            angles = [lo, hi] + [j * _HALF_PI for j in range(k, math.floor(hi / _HALF_PI) + 1)]
        pts = [lane.center + lane.radius * np.array([math.cos(a), math.sin(a)]) for a in angles]
        xs, ys = [float(p[0]) for p in pts], [float(p[1]) for p in pts]
        return (min(xs) - half, min(ys) - half, max(xs) + half, max(ys) + half)
    else:
        return None
    xs, ys = [float(p[0]) for p in pts], [float(p[1]) for p in pts]
    return (min(xs), min(ys), max(xs), max(ys))
