"""The entry point of the fast simulation paths, :func:`accelerate_road`: swaps in exact replacements of highway-env's hot
simulation code on one road instance.

Stock highway-env spends most of a multi-agent step in a few places (cProfile: ``benchmarks/env_throughput.py --profile``):

* ``RoadNetwork.get_closest_lane_index``: every vehicle scans *every* lane at every simulation frame (the fast version
  lives in :mod:`sb3_trustcomm.envs.fastsim.lanes`);
* ``RegulatedRoad.enforce_road_rules``: O(N^2) pairs, each re-predicting *both* trajectories (the fast version lives in
  :mod:`sb3_trustcomm.envs.fastsim.rules`);
* ``Road.step`` collision handling: O(N^2) ``handle_collisions`` calls, and ``Road.neighbour_vehicles`` (IDM): O(N) lane
  projections per vehicle per frame (the fast versions live in :mod:`sb3_trustcomm.envs.fastsim.traffic` and
  :mod:`sb3_trustcomm.envs.fastsim.collisions`).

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

This module holds the per-instance class swap. Before any swap, :func:`~.upstream.check_upstream` refuses a highway-env
whose copied (or reproduced) methods changed.
"""

from __future__ import annotations

from typing import Any

from highway_env.road.regulation import RegulatedRoad
from highway_env.road.road import Road, RoadNetwork

from sb3_trustcomm.envs.fastsim.lanes import FastRoadNetworkMixin
from sb3_trustcomm.envs.fastsim.rules import FastRegulatedRoadMixin
from sb3_trustcomm.envs.fastsim.state import road_state
from sb3_trustcomm.envs.fastsim.traffic import FastRoadMixin
from sb3_trustcomm.envs.fastsim.upstream import check_upstream

__all__ = ["accelerate_road", "is_accelerated"]

# --------------------------------------------------------------------------------------------------------------------
# Per-instance class swap
# --------------------------------------------------------------------------------------------------------------------

_ROAD_CLASSES: dict[tuple[type, str], type] = {}


def _fast_class(cls: type, kind: str) -> type:
    """A subclass of ``cls`` with our overrides for the hot methods ``cls`` has not overridden itself.

    A method that a (project or user) subclass overrides keeps its override: our version is only valid for the stock
    implementation it reproduces.
    """
    key = (cls, kind)
    if key in _ROAD_CLASSES:
        return _ROAD_CLASSES[key]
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
        if cls.step is Road.step:
            namespace["step"] = _fast_road_step
        elif regulated and cls.step is RegulatedRoad.step:
            namespace["step"] = _fast_regulated_step
        bases = (*mixins, cls)
    fast = type(f"Fast{cls.__name__}", bases, namespace)
    _ROAD_CLASSES[key] = fast
    return fast


def _fast_road_act(self: Any) -> None:
    """``Road.act`` (every vehicle acts, in order); with ``accelerate_road(..., vehicles=True)`` each vehicle first gets
    its exact fast class (:func:`sb3_trustcomm.envs.fastsim.vehicle.accelerate_vehicle`), so new arrivals are covered too.

    When every vehicle's ``act`` provably leaves positions, classes and the object lists alone
    (:func:`~sb3_trustcomm.envs.fastsim.vehicle.act_keeps_road_state`), the neighbour-table snapshot is validated once
    before the loop and trusted inside it, instead of being re-validated on every ``neighbour_vehicles`` query."""
    vehicles = self.vehicles
    state = road_state(self)
    if not state.vehicles:
        for vehicle in vehicles:
            vehicle.act()
        return
    from sb3_trustcomm.envs.fastsim.vehicle import accelerate_vehicles, act_keeps_road_state

    accelerate_vehicles(vehicles)
    if isinstance(self, FastRoadMixin) and act_keeps_road_state(vehicles):
        state.trusted = self._tc_lane_tables()
    try:
        for vehicle in vehicles:
            vehicle.act()
    finally:
        state.trusted = None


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
        included) its exact fast vehicle class (:mod:`sb3_trustcomm.envs.fastsim.vehicle`); per-instance swaps as well
    """
    check_upstream()
    network = road.network
    if network is not None and not getattr(type(network), "_tc_fast", False):
        network.__class__ = _fast_class(type(network), "network")
        if isinstance(network, FastRoadNetworkMixin):
            network.tc_rebuild_index()
    if not is_accelerated(road):
        road.__class__ = _fast_class(type(road), "road")
    if vehicles:
        from sb3_trustcomm.envs.fastsim.vehicle import accelerate_vehicles

        road_state(road).vehicles = True  # read by the fast ``act``
        accelerate_vehicles(road.vehicles)
