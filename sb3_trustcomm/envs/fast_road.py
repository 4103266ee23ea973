"""Fast, exact replacements for highway-env's hot simulation paths: the entry point, :func:`accelerate_road`.

Stock highway-env spends most of a multi-agent step in a few places (cProfile: ``benchmarks/env_throughput.py --profile``):

* ``RoadNetwork.get_closest_lane_index``: every vehicle scans *every* lane at every simulation frame (the fast version
  lives in :mod:`sb3_trustcomm.envs.fast_lanes`);
* ``RegulatedRoad.enforce_road_rules``: O(N^2) pairs, each re-predicting *both* trajectories (the fast version lives in
  :mod:`sb3_trustcomm.envs.fast_rules`);
* ``Road.step`` collision handling: O(N^2) ``handle_collisions`` calls, and ``Road.neighbour_vehicles`` (IDM): O(N) lane
  projections per vehicle per frame (the fast versions live in :mod:`sb3_trustcomm.envs.fast_traffic` and
  :mod:`sb3_trustcomm.envs.fast_collisions`).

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

This module holds the per-instance class swap and re-exports the names of the modules above that were defined here
before the split (public and private), so that ``from sb3_trustcomm.envs.fast_road import ...`` keeps working.
"""

from __future__ import annotations

from typing import Any

from highway_env.road.regulation import RegulatedRoad
from highway_env.road.road import Road, RoadNetwork

from sb3_trustcomm.envs.fast_collisions import _STOCK_GEOMETRY as _STOCK_GEOMETRY
from sb3_trustcomm.envs.fast_collisions import _STOCK_VELOCITY as _STOCK_VELOCITY
from sb3_trustcomm.envs.fast_collisions import COLLISION_MARGIN as COLLISION_MARGIN
from sb3_trustcomm.envs.fast_collisions import _stock_geometry as _stock_geometry
from sb3_trustcomm.envs.fast_collisions import surely_apart as surely_apart
from sb3_trustcomm.envs.fast_coords import BOUND_TOLERANCE as BOUND_TOLERANCE
from sb3_trustcomm.envs.fast_coords import coords_memo as coords_memo
from sb3_trustcomm.envs.fast_coords import distance_with_heading as distance_with_heading
from sb3_trustcomm.envs.fast_coords import has_stock_distance as has_stock_distance
from sb3_trustcomm.envs.fast_coords import is_pure_lane as is_pure_lane
from sb3_trustcomm.envs.fast_coords import local_coordinates as local_coordinates
from sb3_trustcomm.envs.fast_lanes import _GRIDS as _GRIDS
from sb3_trustcomm.envs.fast_lanes import _HALF_PI as _HALF_PI
from sb3_trustcomm.envs.fast_lanes import _MAX_CELLS as _MAX_CELLS
from sb3_trustcomm.envs.fast_lanes import _MAX_GRIDS as _MAX_GRIDS
from sb3_trustcomm.envs.fast_lanes import _TWO_PI as _TWO_PI
from sb3_trustcomm.envs.fast_lanes import CELL_SIZE as CELL_SIZE
from sb3_trustcomm.envs.fast_lanes import FastRoadNetworkMixin
from sb3_trustcomm.envs.fast_lanes import LaneGrid as LaneGrid
from sb3_trustcomm.envs.fast_lanes import _CellEntry as _CellEntry
from sb3_trustcomm.envs.fast_lanes import _circular_entry as _circular_entry
from sb3_trustcomm.envs.fast_lanes import _Geometry as _Geometry
from sb3_trustcomm.envs.fast_lanes import _grid_for as _grid_for
from sb3_trustcomm.envs.fast_lanes import _lane_geometry as _lane_geometry
from sb3_trustcomm.envs.fast_lanes import _lane_on_lane_box as _lane_on_lane_box
from sb3_trustcomm.envs.fast_lanes import _overshoot_min as _overshoot_min
from sb3_trustcomm.envs.fast_lanes import _straight_entry as _straight_entry
from sb3_trustcomm.envs.fast_lanes import _wrap_to_pi as _wrap_to_pi
from sb3_trustcomm.envs.fast_rules import FastRegulatedRoadMixin
from sb3_trustcomm.envs.fast_traffic import _F64 as _F64
from sb3_trustcomm.envs.fast_traffic import _SHAPE2 as _SHAPE2
from sb3_trustcomm.envs.fast_traffic import FastRoadMixin
from sb3_trustcomm.envs.fast_traffic import _connected_lane_offsets as _connected_lane_offsets
from sb3_trustcomm.envs.fast_traffic import _front_rear as _front_rear
from sb3_trustcomm.envs.fast_traffic import _in_any_box as _in_any_box
from sb3_trustcomm.envs.fast_traffic import _scan_one_lane as _scan_one_lane

__all__ = [
    "BOUND_TOLERANCE",
    "CELL_SIZE",
    "COLLISION_MARGIN",
    "LaneGrid",
    "accelerate_road",
    "is_accelerated",
    "surely_apart",
]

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
