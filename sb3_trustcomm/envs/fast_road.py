"""Fast, exact replacements for highway-env's hot simulation paths.

Stock highway-env spends most of a multi-agent step in a few places (cProfile: ``benchmarks/env_throughput.py --profile``):

* ``RoadNetwork.get_closest_lane_index``: every vehicle scans *every* lane at every simulation frame;
* ``RegulatedRoad.enforce_road_rules``: O(N^2) pairs, each re-predicting *both* trajectories (the fast version lives in
  :mod:`sb3_trustcomm.envs.fast_rules`);
* ``Road.step`` collision handling: O(N^2) ``handle_collisions`` calls, and ``Road.neighbour_vehicles`` (IDM): O(N) lane
  projections per vehicle per frame.

:func:`accelerate_road` swaps the class of one ``Road`` instance (and of its ``RoadNetwork``) for a dynamically created
subclass whose overrides return **exactly** what the stock code returns, bit for bit: every override only *skips* work
that provably cannot change the result (lanes that cannot be the closest, pairs of vehicles that cannot collide or
conflict, vehicles that cannot be on a lane) and then calls the stock code on what is left, in the stock order. Nothing
in highway-env is patched globally: other envs in the same process stay stock.

The pruning bounds are lower bounds of the stock quantities derived from the lane geometry (see :class:`LaneGrid`); they
are shifted by a small tolerance (:data:`BOUND_TOLERANCE`, far above float rounding) so that rounding can only make the
pruning more conservative, never change a result. Where a cheap float re-computation decides a stock test
(:func:`surely_apart` for the collision separating-axis test), it only answers when it clears the decision boundary by a
margin many orders of magnitude above the rounding difference, and defers to the stock call otherwise.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from highway_env.road.lane import AbstractLane, CircularLane, SineLane, StraightLane
from highway_env.road.regulation import RegulatedRoad
from highway_env.road.road import LaneIndex, Road, RoadNetwork
from highway_env.vehicle.kinematics import Vehicle
from highway_env.vehicle.objects import Landmark, RoadObject

from sb3_trustcomm.envs.fast_coords import (
    BOUND_TOLERANCE,
    coords_memo,
    distance_with_heading,
    has_stock_distance,
    is_pure_lane,
    local_coordinates,
)
from sb3_trustcomm.envs.fast_rules import FastRegulatedRoadMixin

__all__ = [
    "BOUND_TOLERANCE",
    "CELL_SIZE",
    "COLLISION_MARGIN",
    "LaneGrid",
    "accelerate_road",
    "is_accelerated",
    "surely_apart",
]

CELL_SIZE: float = 2.0
"""Side [m] of the square grid cells over which lane lower bounds are precomputed."""


_TWO_PI = 2.0 * math.pi
_F64 = np.dtype(np.float64)
_SHAPE2 = (2,)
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
    _tc_lanes: list[AbstractLane]
    _tc_indexes: list[LaneIndex]
    _tc_grid: LaneGrid
    _tc_stock_distance: list[bool]

    def tc_rebuild_index(self) -> None:
        """(Re)build the lane index from ``self.graph`` (in the stock iteration order)."""
        lanes, indexes = [], []
        for _from, to_dict in self.graph.items():
            for _to, lanes_ in to_dict.items():
                for _id, lane in enumerate(lanes_):
                    lanes.append(lane)
                    indexes.append((_from, _to, _id))
        self._tc_lanes, self._tc_indexes = lanes, indexes
        self._tc_stock_distance = [has_stock_distance(lane) for lane in lanes]
        self._tc_grid = _grid_for(lanes)

    def add_lane(self, _from: str, _to: str, lane: AbstractLane) -> None:
        """Stock ``add_lane``, then rebuild the index so that it never goes stale."""
        super().add_lane(_from, _to, lane)  # type: ignore[misc]
        self.tc_rebuild_index()

    def get_closest_lane_index(self, position: np.ndarray, heading: float | None = None) -> LaneIndex:
        """Exactly ``RoadNetwork.get_closest_lane_index``, evaluating only lanes that can be the argmin."""
        x, y = float(position[0]), float(position[1])
        if not (math.isfinite(x) and math.isfinite(y)) or (heading is not None and not math.isfinite(heading)):
            return super().get_closest_lane_index(position, heading)  # type: ignore[misc]  # NaN semantics of np.argmin
        grid = self._tc_grid
        lanes = self._tc_lanes
        stock_distance = self._tc_stock_distance
        memo = coords_memo(self)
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
        return self._tc_indexes[best_order]


# --------------------------------------------------------------------------------------------------------------------
# Road: collisions, neighbours (regulation: sb3_trustcomm.envs.fast_rules)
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


class FastRoadMixin:
    """``Road`` overrides: pruned collision pairs and neighbour search, stock results in the stock order."""

    vehicles: list[Any]
    objects: list[Any]
    network: RoadNetwork
    neighbour_vehicles_connected_lanes: bool
    _tc_boxes: dict[int, tuple[float, float, float, float] | None]

    def _tc_lane_box(self, lane: AbstractLane) -> tuple[float, float, float, float] | None:
        boxes = self.__dict__.setdefault("_tc_boxes", {})
        key = id(lane)
        if key not in boxes:
            box = _lane_on_lane_box(lane, margin=1.0)
            boxes[key] = (
                None if box is None else tuple(b + s * BOUND_TOLERANCE for b, s in zip(box, (-1, -1, 1, 1), strict=False))
            )
        return boxes[key]

    def _tc_step_vehicles(self, dt: float) -> None:
        """Stock ``Road.step``: step every vehicle, then ``handle_collisions`` on every pair that can collide.

        ``RoadObject._is_colliding`` returns "no collision" without side effects when
        ``|p_o - p_s| > (diag_s + diag_o) / 2 + speed_s * dt``; ``handle_collisions`` then changes nothing. Pairs failing
        that test (vectorised, with a tolerance) are skipped; the others get the stock call, in the stock order, unless
        :func:`surely_apart` proves that the stock separating-axis test finds neither an intersection nor a future one
        (then too ``handle_collisions`` changes nothing).
        """
        vehicles = self.vehicles
        coords_memo(self.network).clear()  # memory only: memo keys hold the exact position bits (fast_coords)
        for vehicle in vehicles:
            vehicle.step(dt)
        objects = self.objects
        everything = vehicles + objects
        n, total = len(vehicles), len(everything)
        if n == 0:
            return
        if total <= 2:
            for i, vehicle in enumerate(vehicles):
                for other in everything[i + 1 :]:
                    vehicle.handle_collisions(other, dt)
            return
        pos = np.array([o.position for o in everything], dtype=float)
        diag = np.array([o.diagonal for o in everything], dtype=float)
        speed = np.array([v.speed for v in vehicles], dtype=float)
        gap = np.sqrt(((pos[:n, None, :] - pos[None, :, :]) ** 2).sum(-1))  # (n, total)
        threshold = (diag[:n, None] + diag[None, :]) / 2 + (speed * dt)[:, None] + BOUND_TOLERANCE
        close = gap <= threshold
        rows, cols = np.nonzero(close)
        # Stock order: for each vehicle i, vehicles j > i, then all objects. np.nonzero is row-major, columns sorted,
        # and objects come after vehicles in `everything`, so filtering j > i keeps exactly the stock order.
        for i, j in zip(rows.tolist(), cols.tolist(), strict=False):
            if j > i:
                vehicle, other = vehicles[i], everything[j]
                if not surely_apart(vehicle, other, dt):
                    vehicle.handle_collisions(other, dt)

    def _tc_lane_tables(self) -> tuple[list[Any], dict[AbstractLane, list[tuple[Any, Any]]] | None]:
        """``(vehicles + objects, per-lane on-lane tables)``; the tables are reused while the road state is unchanged.

        A table only depends on which objects the road holds (identity, order, class: the ``Landmark`` test) and on their
        position values, so the snapshot stores exactly that -- ids (the snapshot keeps the objects alive, so an id
        cannot be reused), classes and the position bits of float64 2-vectors -- and is rebuilt whenever any of it
        differs (in practice once per simulation frame). None (no tables) for positions of any other kind.
        """
        trusted = self.__dict__.get("_tc_trusted")
        if trusted is not None:  # inside a state-preserving act loop (_fast_road_act)
            return trusted
        everything = self.vehicles + self.objects
        bits = []
        for v in everything:
            p = v.position
            if type(p) is not np.ndarray or p.dtype is not _F64 or p.shape != _SHAPE2:
                return everything, None
            bits.append(p.tobytes())
        ids = list(map(id, everything))
        types = list(map(type, everything))
        snapshot = self.__dict__.get("_tc_tables")
        if snapshot is not None and snapshot[0] == bits and snapshot[1] == ids and snapshot[2] == types:
            return everything, snapshot[4]
        tables: dict[AbstractLane, list[tuple[Any, Any]]] = {}
        self.__dict__["_tc_tables"] = (bits, ids, types, everything, tables)
        return everything, tables

    def _tc_lane_table(self, lane: AbstractLane, everything: list[Any], memo: dict) -> list[tuple[Any, Any]]:
        """``(object, s)`` for each non-``Landmark`` object ``on_lane(margin=1)`` of ``lane``, in the stock scan order,
        with ``s`` its stock longitudinal coordinate (the same pure calls as the stock loop, made once)."""
        box = self._tc_lane_box(lane)
        table = []
        for v in everything:
            if isinstance(v, Landmark):
                continue
            if box is not None and not _in_any_box(v.position.tolist(), [box]):
                continue
            s_v, lat_v = local_coordinates(memo, lane, v.position)
            if lane.on_lane(v.position, s_v, lat_v, margin=1):
                table.append((v, s_v))
        return table

    def neighbour_vehicles(self, vehicle: Any, lane_index: LaneIndex = None) -> tuple[Any, Any]:
        """Stock ``Road.neighbour_vehicles``, skipping objects that cannot be ``on_lane(margin=1)`` of a searched lane.

        The stock loop ignores any object that is not on one of the searched lanes, so dropping objects outside every
        searched lane's :func:`_lane_on_lane_box` beforehand leaves the result (including tie order) unchanged.

        Single-lane search (no ``neighbour_vehicles_connected_lanes``) on a stock lane class: the objects on the lane and
        their coordinates come from a table built once per road state (:meth:`_tc_lane_tables`); the query then runs
        the stock front/rear comparisons over that table, in the stock order, skipping ``vehicle`` itself. Used when the
        network has no more lanes than the road has objects (otherwise most tables would serve a single query).
        """
        lane_index = lane_index or vehicle.lane_index
        if not lane_index:
            return None, None
        lane = self.network.get_lane(lane_index)
        memo = coords_memo(self.network)
        s = local_coordinates(memo, lane, vehicle.position)[0]
        if (
            not self.neighbour_vehicles_connected_lanes
            and is_pure_lane(lane)
            and len(getattr(self.network, "_tc_lanes", ())) <= len(self.vehicles) + len(self.objects)
        ):  # both paths are exact; tables only pay off with several queries per lane (highway, merge; not intersection)
            everything, tables = self._tc_lane_tables()
            if tables is not None:
                table = tables.get(lane)
                if table is None:
                    table = tables[lane] = self._tc_lane_table(lane, everything, memo)
                return _front_rear(table, vehicle, s)
        s_front = s_rear = None
        v_front = v_rear = None
        lanes_offsets: list[tuple[AbstractLane, float]] = [(lane, 0)]
        if self.neighbour_vehicles_connected_lanes:
            lanes_offsets += _connected_lane_offsets(self.network, lane_index, lane)
        boxes = [self._tc_lane_box(search_lane) for search_lane, _ in lanes_offsets]
        if len(boxes) == 1 and boxes[0] is not None:
            return _scan_one_lane(self.vehicles + self.objects, vehicle, lane, boxes[0], memo, s)
        prune = None not in boxes
        for v in self.vehicles + self.objects:
            if v is vehicle or isinstance(v, Landmark):
                continue
            if prune and not _in_any_box(v.position.tolist(), boxes):  # type: ignore[arg-type]
                continue
            for search_lane, offset in lanes_offsets:
                s_v, lat_v = local_coordinates(memo, search_lane, v.position)
                if not search_lane.on_lane(v.position, s_v, lat_v, margin=1):
                    continue
                s_v += offset
                if s <= s_v and (s_front is None or s_v <= s_front):
                    s_front = s_v
                    v_front = v
                if s_v < s and (s_rear is None or s_v > s_rear):
                    s_rear = s_v
                    v_rear = v
                break
        return v_front, v_rear


COLLISION_MARGIN: float = 1e-9
"""Relative margin of :func:`surely_apart` (see there); float rounding differences are ~1e-15 relative."""

_STOCK_VELOCITY = (Vehicle.velocity, RoadObject.velocity)
_STOCK_GEOMETRY: dict[type, bool] = {}


def _stock_geometry(cls: type) -> bool:
    """Whether ``cls`` uses the stock collision code and geometry that :func:`surely_apart` recomputes."""
    ok = _STOCK_GEOMETRY.get(cls)
    if ok is None:
        ok = _STOCK_GEOMETRY[cls] = (
            cls.handle_collisions is RoadObject.handle_collisions
            and cls._is_colliding is RoadObject._is_colliding
            and cls.polygon is RoadObject.polygon
            and cls.direction is RoadObject.direction
            and cls.velocity in _STOCK_VELOCITY
        )
    return ok


def surely_apart(a: Any, b: Any, dt: float) -> bool:
    """True only if stock ``a.handle_collisions(b, dt)`` has no effect because its separating-axis test
    (``utils.are_polygons_intersecting(a.polygon(), b.polygon(), a.velocity * dt, b.velocity * dt)``) returns
    "not intersecting" and "will not intersect". False means "don't know": the caller runs the stock call.

    The stock test projects both polygons (and ``a``'s displacement relative to ``b``) on the unit normals of their
    edges, i.e. on ``±(cos h, sin h)`` and ``±(-sin h, cos h)`` of either heading. A positive interval gap on one axis
    sets ``intersecting = False`` (static polygons) and ``will_intersect = False`` (a's interval swept by the relative
    displacement, which contains the static one), and then ``handle_collisions`` does nothing. We recompute those gaps in
    Python floats from the same positions, headings, sizes and speeds; they differ from the stock numpy ones by
    rounding only: a few ulps of the coordinates (``scale``) plus the stock normal's direction error (a few ulps of
    ``scale`` over the shortest edge) times the pair's extent (``local``). A gap above
    ``COLLISION_MARGIN * scale * (1 + local / shortest edge)`` -- many orders of magnitude above that -- is therefore
    positive for stock too. Non-stock classes, non-finite values and edges shorter than 1 cm are never decided here.
    """
    if not (_stock_geometry(type(a)) and _stock_geometry(type(b))):
        return False
    try:
        ax, ay = float(a.position[0]), float(a.position[1])
        bx, by = float(b.position[0]), float(b.position[1])
        ha, hb = float(a.heading), float(b.heading)
        la, wa, lb, wb = float(a.LENGTH) / 2, float(a.WIDTH) / 2, float(b.LENGTH) / 2, float(b.WIDTH) / 2
        da, db = float(a.speed) * float(dt), float(b.speed) * float(dt)
    except (TypeError, ValueError, IndexError):
        return False
    shortest = min(la, wa, lb, wb)
    local = abs(ax - bx) + abs(ay - by) + la + wa + lb + wb + abs(da) + abs(db)
    scale = 1.0 + abs(ax) + abs(ay) + abs(bx) + abs(by) + local + abs(ha) + abs(hb)
    if not (math.isfinite(scale) and shortest >= 0.005):
        return False
    eps = COLLISION_MARGIN * scale * (1.0 + local / shortest)
    ca, sa, cb, sb = math.cos(ha), math.sin(ha), math.cos(hb), math.sin(hb)
    rx, ry = da * ca - db * cb, da * sa - db * sb  # a's displacement relative to b
    for nx, ny in ((ca, sa), (-sa, ca), (cb, sb), (-sb, cb)):
        ra = la * abs(ca * nx + sa * ny) + wa * abs(-sa * nx + ca * ny)  # half extent of a on the axis
        rb = lb * abs(cb * nx + sb * ny) + wb * abs(-sb * nx + cb * ny)
        pa, pb = ax * nx + ay * ny, bx * nx + by * ny
        min_a, max_a, min_b, max_b = pa - ra, pa + ra, pb - rb, pb + rb
        if max(min_b - max_a, min_a - max_b) <= eps:
            continue
        vp = rx * nx + ry * ny
        if vp < 0:
            min_a += vp
        else:
            max_a += vp
        if max(min_b - max_a, min_a - max_b) > eps:
            return True
    return False


def _scan_one_lane(
    everything: list[Any], vehicle: Any, lane: AbstractLane, box: tuple[float, float, float, float], memo: dict, s: Any
) -> tuple[Any, Any]:
    """The stock ``neighbour_vehicles`` loop for a single searched lane (offset 0, see :func:`_front_rear`), skipping
    objects outside the lane's on-lane box before the (equally pure) ``Landmark`` test; same order, same comparisons."""
    x0, y0, x1, y1 = box
    on_lane = lane.on_lane
    s_front = s_rear = None
    v_front = v_rear = None
    for v in everything:
        if v is vehicle:
            continue
        position = v.position
        xy = position.tolist()
        if not (x0 <= xy[0] <= x1 and y0 <= xy[1] <= y1) or isinstance(v, Landmark):
            continue
        s_v, lat_v = local_coordinates(memo, lane, position)
        if not on_lane(position, s_v, lat_v, margin=1):
            continue
        if s <= s_v and (s_front is None or s_v <= s_front):
            s_front = s_v
            v_front = v
        if s_v < s and (s_rear is None or s_v > s_rear):
            s_rear = s_v
            v_rear = v
    return v_front, v_rear


def _front_rear(table: list[tuple[Any, Any]], vehicle: Any, s: Any) -> tuple[Any, Any]:
    """The stock front / rear selection of ``neighbour_vehicles`` over an on-lane table (offset 0: adding it only
    turns a -0.0 into 0.0, which no comparison distinguishes)."""
    s_front = s_rear = None
    v_front = v_rear = None
    for v, s_v in table:
        if v is vehicle:
            continue
        if s <= s_v and (s_front is None or s_v <= s_front):
            s_front = s_v
            v_front = v
        if s_v < s and (s_rear is None or s_v > s_rear):
            s_rear = s_v
            v_rear = v
    return v_front, v_rear


def _in_any_box(xy: list[float], boxes: list[tuple[float, float, float, float]]) -> bool:
    x, y = xy[0], xy[1]
    for x0, y0, x1, y1 in boxes:
        if x0 <= x <= x1 and y0 <= y <= y1:
            return True
    return False


def _connected_lane_offsets(
    network: RoadNetwork, lane_index: LaneIndex, lane: AbstractLane
) -> list[tuple[AbstractLane, float]]:
    """The extra (lane, offset) pairs of stock ``neighbour_vehicles`` with ``neighbour_vehicles_connected_lanes``."""
    _from, _to, _id = lane_index
    out: list[tuple[AbstractLane, float]] = []
    for next_lanes in network.graph.get(_to, {}).values():
        if _id < len(next_lanes):
            out.append((next_lanes[_id], lane.length))
        elif next_lanes:
            out.append((next_lanes[0], lane.length))
    for to_dict in network.graph.values():
        if _from in to_dict:
            prev_lanes = to_dict[_from]
            if _id < len(prev_lanes):
                prev_lane = prev_lanes[_id]
            elif prev_lanes:
                prev_lane = prev_lanes[0]
            else:
                continue
            out.append((prev_lane, -prev_lane.length))
    return out


# --------------------------------------------------------------------------------------------------------------------
# Per-instance class swap
# --------------------------------------------------------------------------------------------------------------------

_FAST_CLASSES: dict[tuple[type, str], type] = {}


def _fast_class(cls: type, kind: str) -> type:
    """A subclass of ``cls`` with our overrides for the hot methods ``cls`` has not overridden itself.

    A method that a (project or user) subclass overrides keeps its override: our version is only valid for the stock
    implementation it reproduces.
    """
    key = (cls, kind)
    if key in _FAST_CLASSES:
        return _FAST_CLASSES[key]
    namespace: dict[str, Any] = {"__module__": __name__, "_tc_fast": True}
    bases: tuple[type, ...]
    if kind == "network":
        if cls.get_closest_lane_index is RoadNetwork.get_closest_lane_index:
            bases = (FastRoadNetworkMixin, cls)
        else:
            bases = (cls,)
    else:
        mixins: list[type] = []
        regulated = issubclass(cls, RegulatedRoad)
        if cls.neighbour_vehicles is Road.neighbour_vehicles:
            mixins.append(FastRoadMixin)
        else:
            namespace["_tc_step_vehicles"] = FastRoadMixin._tc_step_vehicles
        if regulated and all(
            getattr(cls, name) is getattr(RegulatedRoad, name)
            for name in ("enforce_road_rules", "is_conflict_possible", "respect_priorities")
        ):
            mixins.append(FastRegulatedRoadMixin)
        if cls.act is Road.act:
            namespace["act"] = _fast_road_act
            namespace["_tc_vehicles"] = False
        if cls.step is Road.step:
            namespace["step"] = _fast_road_step
        elif regulated and cls.step is RegulatedRoad.step:
            namespace["step"] = _fast_regulated_step
        bases = (*mixins, cls)
    fast = type(f"Fast{cls.__name__}", bases, namespace)
    _FAST_CLASSES[key] = fast
    return fast


def _fast_road_act(self: Any) -> None:
    """``Road.act`` (every vehicle acts, in order); with ``accelerate_road(..., vehicles=True)`` each vehicle first gets
    its exact fast class (:func:`sb3_trustcomm.envs.fast_vehicle.accelerate_vehicle`), so new arrivals are covered too.

    When every vehicle's ``act`` provably leaves positions, classes and the object lists alone
    (:func:`~sb3_trustcomm.envs.fast_vehicle.act_keeps_road_state`), the neighbour-table snapshot is validated once
    before the loop and trusted inside it, instead of being re-validated on every ``neighbour_vehicles`` query."""
    vehicles = self.vehicles
    if not self._tc_vehicles:
        for vehicle in vehicles:
            vehicle.act()
        return
    from sb3_trustcomm.envs.fast_vehicle import accelerate_vehicles, act_keeps_road_state

    accelerate_vehicles(vehicles)
    state = self.__dict__
    if isinstance(self, FastRoadMixin) and act_keeps_road_state(vehicles):
        state["_tc_trusted"] = self._tc_lane_tables()
    try:
        for vehicle in vehicles:
            vehicle.act()
    finally:
        state["_tc_trusted"] = None


def _fast_road_step(self: Any, dt: float) -> None:
    """``Road.step`` with pruned collision pairs (see ``FastRoadMixin._tc_step_vehicles``)."""
    self._tc_step_vehicles(dt)


def _fast_regulated_step(self: Any, dt: float) -> None:
    """``RegulatedRoad.step`` (regulation every ``int(1 / dt / REGULATION_FREQUENCY)`` frames) + fast ``Road.step``."""
    self.steps += 1
    if self.steps % int(1 / dt / self.REGULATION_FREQUENCY) == 0:
        self.enforce_road_rules()
    self._tc_step_vehicles(dt)


def is_accelerated(road: Road) -> bool:
    """Whether :func:`accelerate_road` has been applied to this road instance."""
    return bool(getattr(type(road), "_tc_fast", False))


def accelerate_road(road: Road, vehicles: bool = False) -> None:
    """Swap in the fast lane lookup and fast regulated-road rules on this road instance (same dynamics as stock).

    Only this ``road`` and its ``road.network`` change class (to a subclass of their current class); every other road,
    env and highway-env class is untouched. Call it once the network is built (lanes added later through
    ``network.add_lane`` keep the index valid; direct edits of ``network.graph`` need ``network.tc_rebuild_index()``).
    Idempotent. Vehicles already on the road keep their lane indexes (the fast lookup returns the same lanes anyway).

    :param vehicles: also give every vehicle on this road (now and whenever ``road.act()`` runs, so spawned traffic is
        included) its exact fast vehicle class (:mod:`sb3_trustcomm.envs.fast_vehicle`); per-instance swaps as well
    """
    network = road.network
    if network is not None and not getattr(type(network), "_tc_fast", False):
        network.__class__ = _fast_class(type(network), "network")
        if isinstance(network, FastRoadNetworkMixin):
            network.tc_rebuild_index()
    if not is_accelerated(road):
        road.__class__ = _fast_class(type(road), "road")
    if vehicles:
        from sb3_trustcomm.envs.fast_vehicle import accelerate_vehicles

        road._tc_vehicles = True  # read by the fast ``act``
        accelerate_vehicles(road.vehicles)
