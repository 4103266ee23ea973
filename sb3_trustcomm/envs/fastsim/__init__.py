"""Exact fast paths for highway-env's hot simulation code (the ``fast_sim=True`` default of every scenario).

Every override returns bit for bit what the stock code returns: it only skips work that provably cannot change the
result, then runs the stock operations on what is left (whole episodes are compared against ``fast_sim=False`` in
``tests/test_fast_vehicle.py``). Nothing is patched globally: one road instance (and its vehicles) at a time.

Modules (data flows down the list; this ``__init__`` only re-exports):

* :mod:`~sb3_trustcomm.envs.fastsim.upstream`: the guard, refuses a highway-env whose copied methods changed;
* :mod:`~sb3_trustcomm.envs.fastsim.state`: the one ``_fastsim`` state slot kept on a road, a network or a lane;
* :mod:`~sb3_trustcomm.envs.fastsim.coords`: memoised / direct lane-coordinate conversions;
* :mod:`~sb3_trustcomm.envs.fastsim.collisions`: exact early-out of the separating-axis collision test;
* :mod:`~sb3_trustcomm.envs.fastsim.lanes`: grid-pruned closest-lane lookup (``LaneGrid``, ``FastRoadNetworkMixin``);
* :mod:`~sb3_trustcomm.envs.fastsim.traffic`: collision-pair pruning in ``Road.step``, neighbour search;
* :mod:`~sb3_trustcomm.envs.fastsim.rules`: regulated-road rules predicting each trajectory once;
* :mod:`~sb3_trustcomm.envs.fastsim.vehicle`: fast vehicle controllers (IDM act / acceleration, steering, step);
* :mod:`~sb3_trustcomm.envs.fastsim.install`: :func:`accelerate_road`, the per-instance swap (entry point).
"""

from sb3_trustcomm.envs.fastsim.install import accelerate_road, is_accelerated
from sb3_trustcomm.envs.fastsim.upstream import UpstreamChangedError, check_upstream
from sb3_trustcomm.envs.fastsim.vehicle import accelerate_vehicle, is_fast_vehicle

__all__ = [
    "UpstreamChangedError",
    "accelerate_road",
    "accelerate_vehicle",
    "check_upstream",
    "is_accelerated",
    "is_fast_vehicle",
]
