"""Exact memoisation of lane-coordinate conversions (``lane.local_coordinates(position)``) within a simulation frame.

In one frame of a fast road (:mod:`sb3_trustcomm.envs.fastsim.roads`) the same (lane, position) conversion is asked
for many times: the lane lookup of ``Vehicle.on_state_update`` evaluates a vehicle's new lane at its new position, and
the next ``act`` asks for it again in the neighbour search (every other vehicle scans it), in the IDM gap
(``lane_distance_to``), in ``follow_road`` / ``steering_control`` and in the regulation predictions.

``local_coordinates`` of the stock lane classes is a pure function of the lane's geometry (set in ``__init__`` and never
changed by highway-env) and of the position's *values*. :func:`local_coordinates` therefore stores the stock call's
result under the key ``(lane, position.tobytes())`` -- the exact bits of a float64 2-vector, so ``0.0`` and ``-0.0``
(or two NaN payloads) never share an entry -- and returns that same result object on a repeated query: the caller gets
the very floats the stock call would have produced. Positions are keyed by value, not identity, because highway-env
updates ``vehicle.position`` in place. Anything else (other array types, dtypes or shapes, other lane classes) gets the
plain stock call. The memo lives on the ``RoadNetwork`` instance and is emptied at every road step (memory only: a stale
entry can never be returned, its key holds the position bits).

Axis-aligned straight lanes (exact ``StraightLane`` whose ``direction`` is exactly ``(±1, 0)`` or ``(0, ±1)``, as on
every highway / merge main road and the intersection approaches) skip the memo altogether: stock computes
``delta = position - start`` (two IEEE subtractions, redone here on the two floats) and then ``np.dot(delta, d)`` with
one component of ``d`` exactly ``±1`` and the other a (signed) zero, so each dot product is the sum of an exact product
``±delta_i`` and a signed zero -- whatever the summation order, accumulator or FMA use of the dot kernel, that sum *is*
``±delta_i`` whenever ``±delta_i`` is finite and not ``-0.0`` (the only case in which the zero's sign could matter).
Those cases (and non-finite deltas) take the stock call. See :func:`axis_frame`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from highway_env import utils
from highway_env.road.lane import AbstractLane, CircularLane, SineLane, StraightLane

from sb3_trustcomm.envs.fastsim.state import SLOT, network_state

__all__ = [
    "BOUND_TOLERANCE",
    "MAX_ENTRIES",
    "axis_frame",
    "coords_memo",
    "distance_with_heading",
    "has_stock_distance",
    "is_pure_lane",
    "local_coordinates",
]

BOUND_TOLERANCE: float = 1e-7
"""Every lower bound is lowered by this much [m or rad]: float rounding (~1e-12 here) can then never prune a lane/pair
that the exact stock computation would have kept."""

MAX_ENTRIES: int = 50_000
"""A memo is emptied when it reaches this size (only matters when nothing steps the road)."""

_F64 = np.dtype(np.float64)
_SHAPE = (2,)
_INF = math.inf
_NOT_AXIS = ()  # axis_frame's "no fast path" marker (falsy)
_PURE = frozenset({StraightLane, SineLane, CircularLane})  # exact classes whose local_coordinates is pure


def coords_memo(network: Any) -> dict:
    """The memo dict of this network instance (in its state slot, created on first use)."""
    state = network.__dict__.get(SLOT)
    return (state if state is not None else network_state(network)).coords


def axis_frame(lane: Any) -> tuple:
    """``(start_x, start_y, swapped, sign_long, sign_lat)`` when ``lane`` is an exact ``StraightLane`` with float64
    2-vector ``start`` / ``direction`` / ``direction_lateral``, ``direction`` exactly ``(±1, 0)`` (``swapped`` False) or
    ``(0, ±1)`` (True) and ``direction_lateral`` along the other axis: its stock local coordinates are then
    ``(sign_long * dx, sign_lat * dy)`` (or ``(sign_long * dy, sign_lat * dx)``) with ``(dx, dy) = position - start``,
    up to the cases :func:`local_coordinates` hands to the stock call; else ``()``. Cached in the lane's state slot
    (highway-env never changes a lane's geometry after ``__init__``)."""
    try:
        state = lane.__dict__
    except AttributeError:
        return _NOT_AXIS
    frame = state.get(SLOT)
    if frame is None:
        frame = state[SLOT] = _axis_frame(lane)
    return frame


def _axis_frame(lane: Any) -> tuple:
    if type(lane) is not StraightLane:
        return _NOT_AXIS
    arrays = (lane.start, lane.direction, lane.direction_lateral)
    if not all(type(a) is np.ndarray and a.dtype is _F64 and a.shape == _SHAPE for a in arrays):
        return _NOT_AXIS
    (sx, sy), direction, lateral = (a.tolist() for a in arrays)
    axes, signs = [], []
    for d in (direction, lateral):
        if d[0] in (1.0, -1.0) and d[1] == 0.0:
            axes.append(0)
            signs.append(d[0])
        elif d[1] in (1.0, -1.0) and d[0] == 0.0:
            axes.append(1)
            signs.append(d[1])
        else:
            return _NOT_AXIS
    if axes[0] == axes[1]:
        return _NOT_AXIS
    return (sx, sy, axes[0] == 1, signs[0], signs[1])


def local_coordinates(memo: dict, lane: Any, position: Any) -> Any:
    """``lane.local_coordinates(position)``: the stock result, computed directly on axis-aligned straight lanes (module
    docstring) and otherwise once per exact (lane, position bits)."""
    if type(position) is np.ndarray and position.dtype is _F64 and position.shape == _SHAPE:
        try:
            frame = lane.__dict__.get(SLOT)
        except AttributeError:
            frame = _NOT_AXIS
        if frame is None:
            frame = axis_frame(lane)
        if frame:
            x, y = position.tolist()
            sx, sy, swapped, k_long, k_lat = frame
            if swapped:
                s, r = k_long * (y - sy), k_lat * (x - sx)
            else:
                s, r = k_long * (x - sx), k_lat * (y - sy)
            if (s - s) + (r - r) == 0.0 and (  # both finite
                (s and r) or ((s or math.copysign(1.0, s) > 0) and (r or math.copysign(1.0, r) > 0))  # no -0.0
            ):
                return s, r
        if type(lane) in _PURE:
            key = (lane, position.tobytes())
            hit = memo.get(key)
            if hit is None:
                if len(memo) >= MAX_ENTRIES:
                    memo.clear()
                hit = memo[key] = lane.local_coordinates(position)
            return hit
    return lane.local_coordinates(position)


def is_pure_lane(lane: Any) -> bool:
    """Whether ``lane`` is of an exact stock class whose ``local_coordinates`` / ``on_lane`` are pure."""
    return type(lane) in _PURE


def has_stock_distance(lane: AbstractLane) -> bool:
    """Whether ``lane.distance_with_heading`` is the stock chain that :func:`distance_with_heading` copies."""
    cls = type(lane)
    return (
        cls in _PURE
        and cls.distance_with_heading is AbstractLane.distance_with_heading
        and cls.distance is AbstractLane.distance
        and cls.local_angle is AbstractLane.local_angle
    )


def distance_with_heading(memo: dict, lane: Any, position: Any, heading: float | None) -> Any:
    """``AbstractLane.distance_with_heading(lane, position, heading)`` (stock operations; only for lanes passing
    :func:`has_stock_distance`), with the memoised ``local_coordinates``."""
    s, r = local_coordinates(memo, lane, position)
    if heading is None:  # AbstractLane.distance
        return abs(r) + max(s - lane.length, 0) + max(0 - s, 0)
    angle = np.abs(utils.wrap_to_pi(heading - lane.heading_at(s)))  # local_angle
    return abs(r) + max(s - lane.length, 0) + max(0 - s, 0) + 1.0 * angle
