"""Exact fast paths for highway-env's hot simulation code (the ``fast_sim=True`` default of every scenario).

Every override returns bit for bit what the stock code returns: it only skips work that provably cannot change the
result, then runs the stock operations on what is left (whole episodes are compared against ``fast_sim=False`` in
``tests/test_fast_vehicle.py``). The overrides live in ordinary subclasses of the stock classes that the scenarios
build directly: :class:`FastRoadNetwork`, :class:`FastRoad`, :class:`FastRegulatedRoad`, :class:`FastMDPVehicle7`,
:class:`FastIDMVehicle` (and one fast class per private traffic class, next to it in its scenario module). Nothing is
patched globally and no object changes class.

Modules (data flows down the list; this ``__init__`` only re-exports):

* :mod:`~sb3_trustcomm.envs.fastsim.upstream`: the guard, refuses a highway-env whose copied methods changed;
* :mod:`~sb3_trustcomm.envs.fastsim.state`: the one ``_fastsim`` state slot kept on a road, a network or a lane;
* :mod:`~sb3_trustcomm.envs.fastsim.coords`: memoised / direct lane-coordinate conversions;
* :mod:`~sb3_trustcomm.envs.fastsim.collisions`: exact early-out of the separating-axis collision test;
* :mod:`~sb3_trustcomm.envs.fastsim.lanes`: grid-pruned closest-lane lookup (``LaneGrid``, ``FastRoadNetworkMixin``);
* :mod:`~sb3_trustcomm.envs.fastsim.traffic`: collision-pair pruning in ``Road.step``, neighbour search;
* :mod:`~sb3_trustcomm.envs.fastsim.rules`: regulated-road rules predicting each trajectory once;
* :mod:`~sb3_trustcomm.envs.fastsim.vehicle`: fast vehicle controllers and classes (IDM act / acceleration, steering,
  step);
* :mod:`~sb3_trustcomm.envs.fastsim.roads`: the fast road and network classes, :func:`fast_road_from` for roads that
  stock highway-env builds.
"""

from sb3_trustcomm.envs.fastsim.roads import FastRegulatedRoad, FastRoad, FastRoadNetwork, fast_road_from, is_accelerated
from sb3_trustcomm.envs.fastsim.upstream import UpstreamChangedError, check_upstream
from sb3_trustcomm.envs.fastsim.vehicle import (
    FastIDMVehicle,
    FastIDMVehicleMixin,
    FastMDPVehicle7,
    fast_variant,
    is_fast_vehicle,
)

__all__ = [
    "FastIDMVehicle",
    "FastIDMVehicleMixin",
    "FastMDPVehicle7",
    "FastRegulatedRoad",
    "FastRoad",
    "FastRoadNetwork",
    "UpstreamChangedError",
    "check_upstream",
    "fast_road_from",
    "fast_variant",
    "is_accelerated",
    "is_fast_vehicle",
]
