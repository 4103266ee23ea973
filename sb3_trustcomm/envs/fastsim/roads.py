"""The fast road classes: exact replacements of highway-env's hot *road* code as ordinary subclasses.

Stock highway-env spends most of a multi-agent step in a few places (cProfile: ``benchmarks/env_throughput.py --profile``):

* ``RoadNetwork.get_closest_lane_index``: every vehicle scans *every* lane at every simulation frame (the fast version
  lives in :mod:`sb3_trustcomm.envs.fastsim.lanes`);
* ``RegulatedRoad.enforce_road_rules``: O(N^2) pairs, each re-predicting *both* trajectories (the fast version lives in
  :mod:`sb3_trustcomm.envs.fastsim.rules`);
* ``Road.step`` collision handling: O(N^2) ``handle_collisions`` calls, and ``Road.neighbour_vehicles`` (IDM): O(N) lane
  projections per vehicle per frame (the fast versions live in :mod:`sb3_trustcomm.envs.fastsim.traffic` and
  :mod:`sb3_trustcomm.envs.fastsim.collisions`).

:class:`FastRoadNetwork`, :class:`FastRoad` and :class:`FastRegulatedRoad` combine those mixins with the stock classes;
the scenarios build them instead of ``RoadNetwork`` / ``Road`` / ``RegulatedRoad`` when ``fast_sim`` is on. Their
overrides return **exactly** what the stock code returns, bit for bit: every override only *skips* work that provably
cannot change the result (lanes that cannot be the closest, pairs of vehicles that cannot collide or conflict,
vehicles that cannot be on a lane) and then calls the stock code on what is left, in the stock order. Nothing in
highway-env is patched globally and no object changes class: other envs in the same process stay stock.

The pruning bounds are lower bounds of the stock quantities derived from the lane geometry (see
:class:`~.lanes.LaneGrid`); they are shifted by a small tolerance (:data:`~.coords.BOUND_TOLERANCE`, far above float
rounding) so that rounding can only make the pruning more conservative, never change a result. Where a cheap float
re-computation decides a stock test (:func:`~.collisions.surely_apart` for the collision separating-axis test), it only
answers when it clears the decision boundary by a margin many orders of magnitude above the rounding difference, and
defers to the stock call otherwise.

Stock highway-env builds the merge and intersection roads inside ``MergeEnv._make_road`` / ``IntersectionEnv._make_road``
with hard-coded ``RoadNetwork()`` / ``Road`` / ``RegulatedRoad``. Rather than copying that lane geometry (another ~150
lines of upstream code to guard), :func:`fast_road_from` builds the fast road right after them with the ordinary
constructors, from the stock road's lanes, vehicles, objects and random generator. Constructing any fast road or
network first runs :func:`~.upstream.check_upstream`, which refuses a highway-env whose copied methods changed.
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
from sb3_trustcomm.envs.fastsim.vehicle import act_keeps_road_state

__all__ = ["FastRegulatedRoad", "FastRoad", "FastRoadNetwork", "fast_road_from", "is_accelerated"]


class FastRoadNetwork(FastRoadNetworkMixin, RoadNetwork):
    """``RoadNetwork`` with the grid-pruned, exact ``get_closest_lane_index`` (:class:`~.lanes.FastRoadNetworkMixin`).

    Lanes added through ``add_lane`` keep the lane index valid; direct edits of ``graph`` need ``tc_rebuild_index()``.
    """

    def __init__(self) -> None:
        check_upstream()
        super().__init__()
        self.tc_rebuild_index()

    @classmethod
    def from_network(cls, network: RoadNetwork) -> FastRoadNetwork:
        """A fast network over the same lane objects as stock ``network``, in the same graph order."""
        fast = cls()
        fast.graph = {_from: {_to: list(lanes) for _to, lanes in to.items()} for _from, to in network.graph.items()}
        fast.reversed_lane_indices = set(network.reversed_lane_indices)
        fast.tc_rebuild_index()
        return fast


def _act(road: FastRoadMixin) -> None:
    """``Road.act``: every vehicle acts, in order.

    When every vehicle's ``act`` provably leaves positions, classes and the object lists alone
    (:func:`~sb3_trustcomm.envs.fastsim.vehicle.act_keeps_road_state`), the neighbour-table snapshot is validated once
    before the loop and trusted inside it, instead of being re-validated on every ``neighbour_vehicles`` query."""
    vehicles = road.vehicles
    if not act_keeps_road_state(vehicles):
        for vehicle in vehicles:
            vehicle.act()
        return
    state = road_state(road)
    state.trusted = road._tc_lane_tables()
    try:
        for vehicle in vehicles:
            vehicle.act()
    finally:
        state.trusted = None


class FastRoad(FastRoadMixin, Road):
    """``Road`` with the exact fast neighbour search, collision-pair pruning and act loop (:class:`~.traffic.FastRoadMixin`).

    Same constructor as ``Road``; give it a :class:`FastRoadNetwork` for the fast lane lookup as well.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        check_upstream()
        super().__init__(*args, **kwargs)

    def act(self) -> None:
        _act(self)

    def step(self, dt: float) -> None:
        """``Road.step`` with pruned collision pairs (see ``FastRoadMixin._tc_step_vehicles``)."""
        self._tc_step_vehicles(dt)


class FastRegulatedRoad(FastRoadMixin, FastRegulatedRoadMixin, RegulatedRoad):
    """``RegulatedRoad`` (intersection priorities) with the :class:`FastRoad` overrides and the exact fast road rules
    (:class:`~.rules.FastRegulatedRoadMixin`). Same constructor as ``RegulatedRoad``."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        check_upstream()
        super().__init__(*args, **kwargs)

    def act(self) -> None:
        _act(self)

    def step(self, dt: float) -> None:
        """``RegulatedRoad.step`` (regulation every ``int(1 / dt / REGULATION_FREQUENCY)`` frames) + fast ``Road.step``."""
        self.steps += 1
        if self.steps % int(1 / dt / self.REGULATION_FREQUENCY) == 0:
            self.enforce_road_rules()
        self._tc_step_vehicles(dt)


def is_accelerated(road: Road) -> bool:
    """Whether ``road`` is a fast road (:class:`FastRoad` or :class:`FastRegulatedRoad`)."""
    return isinstance(road, FastRoadMixin)


def fast_road_from(road: Road) -> Road:
    """The fast counterpart of a stock-built ``road`` (idempotent: a fast road is returned as is).

    A :class:`FastRoad` (:class:`FastRegulatedRoad` for a ``RegulatedRoad``) built with the ordinary constructor, over
    :meth:`FastRoadNetwork.from_network`, with the same vehicle and object lists, random generator and flags (and the
    regulation frame counter); every vehicle and object on it is re-pointed at the new road. Only the exact stock
    classes are accepted: a subclass may override a method the fast classes replace.

    :raises TypeError: ``road`` or its network is a subclass of the stock classes (named in the message)
    """
    if is_accelerated(road):
        return road
    kind = type(road)
    if kind not in (Road, RegulatedRoad) or type(road.network) is not RoadNetwork:
        raise TypeError(
            f"fast_road_from: {kind.__qualname__} over {type(road.network).__qualname__} is not a stock Road / "
            "RegulatedRoad over a stock RoadNetwork; build FastRoad / FastRegulatedRoad / FastRoadNetwork directly"
        )
    cls = FastRegulatedRoad if kind is RegulatedRoad else FastRoad
    fast = cls(
        FastRoadNetwork.from_network(road.network),
        road.vehicles,
        road.objects,
        road.np_random,
        road.record_history,
        road.neighbour_vehicles_connected_lanes,
    )
    if kind is RegulatedRoad:
        fast.steps = road.steps
    for obj in (*road.vehicles, *road.objects):
        obj.road = fast
    return fast
