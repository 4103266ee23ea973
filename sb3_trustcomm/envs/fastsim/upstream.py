"""The guard of the fast paths: refuse a highway-env whose copied or reproduced methods changed.

The fast paths are exact only against the stock code they copy or skip work of (``IDMVehicle.act``,
``Road.neighbour_vehicles``, ``RegulatedRoad.enforce_road_rules``, ...). The ``setup.cfg`` pin keeps highway-env at
1.12.x, but upstream has changed such a method inside a minor line before (``Road.neighbour_vehicles`` got its
connected-lanes search), and an editable or forked highway-env escapes any pin. So, before any fast road, network or
vehicle is constructed, :func:`check_upstream` fingerprints every one of those methods (SHA-256 of its AST without
docstrings, so comments, formatting and docstrings do not matter) and compares with :data:`STOCK_FINGERPRINTS`, recorded
with :data:`RECORDED_WITH`. Any difference raises :class:`UpstreamChangedError` naming the installed version and the changed
methods; ``fast_sim=False`` runs the stock code, which is always correct.

After a deliberate highway-env upgrade: re-diff each listed method against its copy in this package, update the copies,
then run ``python -m sb3_trustcomm.envs.fastsim.upstream`` to print the new table, and re-run the bit-identity tests.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib
import inspect
import textwrap

__all__ = ["RECORDED_WITH", "STOCK_FINGERPRINTS", "UpstreamChangedError", "check_upstream", "fingerprint"]

RECORDED_WITH = "1.12.2"
"""The highway-env version :data:`STOCK_FINGERPRINTS` was recorded with."""

STOCK_FINGERPRINTS: dict[str, str] = {
    "highway_env.road.lane.AbstractLane.after_end": "8c2fb3f17ee9de0a",
    "highway_env.road.lane.AbstractLane.distance": "011070749b0aa185",
    "highway_env.road.lane.AbstractLane.distance_with_heading": "2a8708aac86f03a1",
    "highway_env.road.lane.AbstractLane.local_angle": "d2d2cb5e49fa10be",
    "highway_env.road.lane.AbstractLane.on_lane": "e02064ee18f7d733",
    "highway_env.road.lane.CircularLane.local_coordinates": "eea7c88e826d1a9e",
    "highway_env.road.lane.SineLane.local_coordinates": "076215cb61810ba2",
    "highway_env.road.lane.StraightLane.local_coordinates": "3c54874cda110688",
    "highway_env.road.regulation.RegulatedRoad.__init__": "4d881d47095736c0",
    "highway_env.road.regulation.RegulatedRoad.enforce_road_rules": "731d96ad665a0ac0",
    "highway_env.road.regulation.RegulatedRoad.is_conflict_possible": "99325f2e93f001ec",
    "highway_env.road.regulation.RegulatedRoad.respect_priorities": "8c0d878c00fa90f0",
    "highway_env.road.regulation.RegulatedRoad.step": "5d3471202146cf4e",
    "highway_env.road.road.Road.__init__": "51ba126f28e1fd5c",
    "highway_env.road.road.Road.act": "bd5cd74489422d67",
    "highway_env.road.road.Road.neighbour_vehicles": "51f153f06b4a2381",
    "highway_env.road.road.Road.step": "572d5497b01f636f",
    "highway_env.road.road.RoadNetwork.__init__": "c6557db6c8b7498b",
    "highway_env.road.road.RoadNetwork.get_closest_lane_index": "5f0fe29c3057dc9d",
    "highway_env.road.road.RoadNetwork.position_heading_along_route": "c92b472b84021c28",
    "highway_env.vehicle.behavior.IDMVehicle.acceleration": "814591ea35a8537c",
    "highway_env.vehicle.behavior.IDMVehicle.act": "236110f9062401ca",
    "highway_env.vehicle.behavior.IDMVehicle.change_lane_policy": "f474cdbf4b12ce3f",
    "highway_env.vehicle.behavior.IDMVehicle.desired_gap": "0e8c7a74576e8da2",
    "highway_env.vehicle.behavior.IDMVehicle.mobil": "0bb962b661ea57d3",
    "highway_env.vehicle.behavior.IDMVehicle.step": "240cba7d0e27ff82",
    "highway_env.vehicle.controller.ControlledVehicle.act": "2bc49d4307d5b977",
    "highway_env.vehicle.controller.ControlledVehicle.follow_road": "ae7f945af711f0c5",
    "highway_env.vehicle.controller.ControlledVehicle.predict_trajectory_constant_speed": "0b6efa281c877273",
    "highway_env.vehicle.controller.ControlledVehicle.speed_control": "f6de9d371d953fae",
    "highway_env.vehicle.controller.ControlledVehicle.steering_control": "3123e1ed63e0b554",
    "highway_env.vehicle.controller.MDPVehicle.act": "0cdadb05b813019a",
    "highway_env.vehicle.controller.MDPVehicle.index_to_speed": "0f0d2400eb24b033",
    "highway_env.vehicle.controller.MDPVehicle.speed_to_index": "987dbcb88ef1fc04",
    "highway_env.vehicle.kinematics.Vehicle.act": "e8a95c2e285c613f",
    "highway_env.vehicle.kinematics.Vehicle.on_state_update": "94c134e242a25c5f",
    "highway_env.vehicle.kinematics.Vehicle.step": "3f6ee7abab5cd487",
    "highway_env.vehicle.objects.RoadObject._is_colliding": "d61f5af2492b532c",
    "highway_env.vehicle.objects.RoadObject.direction": "828013c884b1b4b0",
    "highway_env.vehicle.objects.RoadObject.front_distance_to": "a9dc91e0463c845c",
    "highway_env.vehicle.objects.RoadObject.handle_collisions": "d3a93d955c403e0a",
    "highway_env.vehicle.objects.RoadObject.lane_distance_to": "25d343fe470fb776",
    "highway_env.vehicle.objects.RoadObject.polygon": "88a4d2e0c2a13b05",
}
"""Qualified name of each stock method the fast paths copy or reproduce -> :func:`fingerprint` (16 hex digits)."""


class UpstreamChangedError(RuntimeError):
    """The installed highway-env changed a method that the fast simulation paths copy or reproduce."""


def _resolve(qualname: str) -> object:
    module_name, cls_name, attr = qualname.rsplit(".", 2)
    obj = vars(getattr(importlib.import_module(module_name), cls_name))[attr]
    return obj.fget if isinstance(obj, property) else obj


def fingerprint(qualname: str) -> str:
    """SHA-256 (16 hex digits) of the method's AST with docstrings removed; ``"missing"`` if it no longer exists."""
    try:
        source = textwrap.dedent(inspect.getsource(_resolve(qualname)))  # type: ignore[arg-type]
    except (AttributeError, KeyError, ImportError, OSError, TypeError):
        return "missing"
    tree = ast.parse(source)
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
            if isinstance(body[0].value.value, str):
                node.body = body[1:] or [ast.Pass()]  # type: ignore[attr-defined]
    return hashlib.sha256(ast.dump(tree).encode()).hexdigest()[:16]


@functools.cache
def check_upstream() -> None:
    """Raise :class:`UpstreamChangedError` unless every method of :data:`STOCK_FINGERPRINTS` is unchanged (cached)."""
    changed = sorted(name for name, digest in STOCK_FINGERPRINTS.items() if fingerprint(name) != digest)
    if changed:
        import highway_env

        version = getattr(highway_env, "__version__", "unknown")
        raise UpstreamChangedError(
            f"highway-env {version}: {len(changed)} stock method(s) that sb3_trustcomm's fast simulation paths "
            f"(sb3_trustcomm.envs.fastsim) copy or reproduce differ from highway-env {RECORDED_WITH}: "
            f"{', '.join(changed)}. Their results would no longer be bit-identical to stock. Run with "
            "config={'fast_sim': False} (stock code), or install highway-env "
            f"{RECORDED_WITH} (see sb3_trustcomm/envs/fastsim/upstream.py to re-record after re-diffing the copies)"
        )


if __name__ == "__main__":  # print the table for the installed highway-env
    for name in STOCK_FINGERPRINTS:
        print(f'    "{name}": "{fingerprint(name)}",')
