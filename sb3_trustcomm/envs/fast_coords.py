"""Exact memoisation of lane-coordinate conversions (``lane.local_coordinates(position)``) within a simulation frame.

In one frame of an accelerated road (:mod:`sb3_trustcomm.envs.fast_road`) the same (lane, position) conversion is asked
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
"""

from __future__ import annotations

from typing import Any

import numpy as np
from highway_env import utils
from highway_env.road.lane import AbstractLane, CircularLane, SineLane, StraightLane

__all__ = [
    "BOUND_TOLERANCE",
    "MAX_ENTRIES",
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
_PURE = frozenset({StraightLane, SineLane, CircularLane})  # exact classes whose local_coordinates is pure


def coords_memo(network: Any) -> dict:
    """The memo dict of this network instance (created on first use)."""
    memo = network.__dict__.get("_tc_coords")
    if memo is None:
        memo = network.__dict__["_tc_coords"] = {}
    return memo


def local_coordinates(memo: dict, lane: Any, position: Any) -> Any:
    """``lane.local_coordinates(position)``: the stock result, computed once per exact (lane, position bits)."""
    if type(position) is np.ndarray and position.dtype is _F64 and position.shape == _SHAPE and type(lane) in _PURE:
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
