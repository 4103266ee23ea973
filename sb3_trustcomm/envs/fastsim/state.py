"""The one state slot the fast paths keep on a highway-env object: ``obj.__dict__["_fastsim"]``.

A road gets a :class:`RoadState`, its network a :class:`NetworkState`, a lane the tuple of :func:`~.coords.axis_frame`;
nothing else is written onto highway-env objects. Every entry is a cache of a pure function of the object (rebuilt
when its inputs change, see each field) or a marker of the act loop (:attr:`RoadState.trusted`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

__all__ = ["SLOT", "NetworkState", "RoadState", "network_state", "road_state"]

SLOT = "_fastsim"
"""The attribute name of the slot."""


@dataclass(eq=False)
class NetworkState:
    """Per ``RoadNetwork``: the lane index of the grid lookup and the coordinate / route memos."""

    lanes: list[Any] = field(default_factory=list)  # every lane, in the stock iteration order of ``graph``
    indexes: list[Any] = field(default_factory=list)  # their lane indexes, same order
    stock_distance: list[bool] = field(default_factory=list)  # lane i has the stock distance_with_heading
    grid: Any = None  # the LaneGrid over ``lanes`` (rebuilt by tc_rebuild_index)
    coords: dict[Any, Any] = field(default_factory=dict)  # (lane, position bits) -> stock local coordinates
    route_bounds: dict[Any, Any] = field(default_factory=dict)  # route lanes' ids -> (lipschitz, gaps, lanes)


@dataclass(eq=False)
class RoadState:
    """Per ``Road``: the neighbour-search caches."""

    trusted: Any = None  # inside a state-preserving act loop: the lane tables valid for the whole loop
    tables: Any = None  # (position bits, ids, classes, objects, per-lane tables) of the last road state
    boxes: dict[int, Any] = field(default_factory=dict)  # id(lane) -> on-lane box (or None), the lanes are the network's


def network_state(network: Any) -> NetworkState:
    """The network's slot (created on first use)."""
    state = network.__dict__.get(SLOT)
    if state is None:
        state = network.__dict__[SLOT] = NetworkState()
    return state


def road_state(road: Any) -> RoadState:
    """The road's slot (created on first use)."""
    state = road.__dict__.get(SLOT)
    if state is None:
        state = road.__dict__[SLOT] = RoadState()
    return state
