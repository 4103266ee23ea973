"""Road overrides of a fast road (:mod:`sb3_trustcomm.envs.fastsim.roads`): collisions and neighbours.

Stock ``Road.step`` collision handling makes O(N^2) ``handle_collisions`` calls, and ``Road.neighbour_vehicles`` (IDM)
makes O(N) lane projections per vehicle per frame. :class:`FastRoadMixin` returns **exactly** the stock results, in the
stock order: it only skips pairs of vehicles that cannot collide (distance test, then
:func:`~sb3_trustcomm.envs.fastsim.collisions.surely_apart`) and objects that cannot be on a searched lane (on-lane boxes
from :mod:`sb3_trustcomm.envs.fastsim.lanes`, per-frame lane tables), and runs the stock code on what is left. The scan
helpers below are the stock ``neighbour_vehicles`` loops over those reduced inputs. Regulation (``RegulatedRoad``) lives
in :mod:`sb3_trustcomm.envs.fastsim.rules`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from highway_env.road.lane import AbstractLane
from highway_env.road.road import LaneIndex, RoadNetwork
from highway_env.vehicle.objects import Landmark

from sb3_trustcomm.envs.fastsim.collisions import surely_apart
from sb3_trustcomm.envs.fastsim.coords import BOUND_TOLERANCE, coords_memo, is_pure_lane, local_coordinates
from sb3_trustcomm.envs.fastsim.lanes import _lane_on_lane_box
from sb3_trustcomm.envs.fastsim.state import SLOT, road_state

__all__ = ["FastRoadMixin"]


_F64 = np.dtype(np.float64)
_SHAPE2 = (2,)


def _indexed_lanes(network: Any) -> list[Any]:
    """The lanes of a fast network's index (none for a stock network)."""
    state = network.__dict__.get(SLOT)
    return state.lanes if state is not None else []


class FastRoadMixin:
    """``Road`` overrides: pruned collision pairs and neighbour search, stock results in the stock order."""

    vehicles: list[Any]
    objects: list[Any]
    network: RoadNetwork
    neighbour_vehicles_connected_lanes: bool

    def _tc_lane_box(self, lane: AbstractLane) -> tuple[float, float, float, float] | None:
        boxes = road_state(self).boxes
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
        state = road_state(self)
        trusted = state.trusted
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
        snapshot = state.tables
        if snapshot is not None and snapshot[0] == bits and snapshot[1] == ids and snapshot[2] == types:
            return everything, snapshot[4]
        tables: dict[AbstractLane, list[tuple[Any, Any]]] = {}
        state.tables = (bits, ids, types, everything, tables)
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
            and len(_indexed_lanes(self.network)) <= len(self.vehicles) + len(self.objects)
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
