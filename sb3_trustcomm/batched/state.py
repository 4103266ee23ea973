"""The state of ``B`` worlds x ``V`` vehicle slots as plain numpy arrays.

Slots ``0 .. N-1`` hold the agents (fixed order, like ``controlled_vehicles``), slots ``N .. V-1`` hold IDM traffic.
A slot is on the road while ``present`` is True (an arrived agent leaves the road but keeps its last state, like
highway-env's removal from ``road.vehicles``). Shapes: ``(B, V)`` unless noted.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from sb3_trustcomm.batched.geometry import LaneArrays

__all__ = ["VehicleState"]


@dataclass
class VehicleState:
    """Vehicle arrays of ``B`` worlds.

    :ivar pos: ``(B, V, 2)`` [m]; ``heading`` [rad]; ``speed`` [m/s]
    :ivar lane: closest lane id (``Vehicle.lane_index``); ``target_lane``: ``ControlledVehicle.target_lane_index``
    :ivar route: ``(B, V, R)`` lane ids; the planned route is ``route[head:length]`` (``ControlledVehicle.route``)
    :ivar target_speed: cruise set-point [m/s]; ``delta``: IDM exponent (``randomize_behavior``); ``timer``: IDM timer
    :ivar idm: slot is IDM traffic (False: an agent, ``MDPVehicle``); ``present``: on the road
    :ivar mobil: ``IDMVehicle.enable_lane_change`` (MOBIL lane changes); ``check``: ``RoadObject.check_collisions``
    :ivar yielding: ``is_yielding`` of the regulated road; ``crashed``; ``impact`` ``(B, V, 2)`` + ``has_impact``
    :ivar order: position in highway-env's ``road.vehicles`` list (insertion counter; ``next_order (B,)``): it decides
        who is ``self`` in a collision check, who is ``v1`` in a priority tie and which vehicle wins a front-search tie
    :ivar road_steps: ``(B,)`` ``RegulatedRoad.steps`` (frames since the road was built)
    :ivar ties: ``(B,)`` collision decisions so far that came within rounding (:data:`~.rules.TIE`) of flipping
        (the equivalence checks flag the steps where it grows)
    :ivar s_all, r_all: ``(B, V, L)`` cache: every slot's coordinates on every lane (valid for present slots; refreshed
        by :meth:`refresh` whenever positions change)
    """

    pos: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    lane: np.ndarray
    target_lane: np.ndarray
    route: np.ndarray
    route_head: np.ndarray
    route_len: np.ndarray
    target_speed: np.ndarray
    delta: np.ndarray
    timer: np.ndarray
    idm: np.ndarray
    mobil: np.ndarray
    check: np.ndarray
    present: np.ndarray
    yielding: np.ndarray
    crashed: np.ndarray
    impact: np.ndarray
    has_impact: np.ndarray
    order: np.ndarray
    next_order: np.ndarray
    road_steps: np.ndarray
    ties: np.ndarray
    s_all: np.ndarray
    r_all: np.ndarray

    @classmethod
    def empty(cls, n_worlds: int, n_slots: int, n_agents: int, n_lanes: int, route_max: int = 4) -> VehicleState:
        b, v = n_worlds, n_slots
        idm = np.zeros((b, v), dtype=bool)
        idm[:, n_agents:] = True
        return cls(
            pos=np.zeros((b, v, 2)),
            heading=np.zeros((b, v)),
            speed=np.zeros((b, v)),
            lane=np.zeros((b, v), dtype=np.int64),
            target_lane=np.zeros((b, v), dtype=np.int64),
            route=np.zeros((b, v, route_max), dtype=np.int64),
            route_head=np.zeros((b, v), dtype=np.int64),
            route_len=np.zeros((b, v), dtype=np.int64),
            target_speed=np.zeros((b, v)),
            delta=np.full((b, v), 4.0),
            timer=np.zeros((b, v)),
            idm=idm,
            mobil=np.zeros((b, v), dtype=bool),
            check=np.ones((b, v), dtype=bool),
            present=np.zeros((b, v), dtype=bool),
            yielding=np.zeros((b, v), dtype=bool),
            crashed=np.zeros((b, v), dtype=bool),
            impact=np.zeros((b, v, 2)),
            has_impact=np.zeros((b, v), dtype=bool),
            order=np.zeros((b, v), dtype=np.int64),
            next_order=np.zeros(b, dtype=np.int64),
            road_steps=np.zeros(b, dtype=np.int64),
            ties=np.zeros(b, dtype=np.int64),
            s_all=np.zeros((b, v, n_lanes)),
            r_all=np.zeros((b, v, n_lanes)),
        )

    @property
    def n_worlds(self) -> int:
        return self.pos.shape[0]

    @property
    def n_slots(self) -> int:
        return self.pos.shape[1]

    def refresh(self, geo: LaneArrays) -> None:
        """Recompute the lane-coordinate cache of every slot."""
        self.s_all, self.r_all = geo.local_all(self.pos)

    def on(self, lane: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each slot's ``(longitudinal, lateral)`` on its own lane ``lane (B, V)`` (from the cache)."""
        n_lanes = self.s_all.shape[-1]
        flat = (np.arange(lane.size) * n_lanes + lane.ravel()).reshape(lane.shape)
        return self.s_all.ravel()[flat], self.r_all.ravel()[flat]

    def slots(self, stop: int) -> VehicleState:
        """A copy of slots ``0 .. stop-1`` of every world (write it back with :meth:`put_slots`)."""
        return VehicleState(**{f.name: _head(getattr(self, f.name), stop) for f in fields(self)})

    def put_slots(self, other: VehicleState) -> None:
        stop = other.pos.shape[1]
        for f in fields(self):
            if f.name in ("road_steps", "next_order", "ties"):
                setattr(self, f.name, getattr(other, f.name))
            else:
                getattr(self, f.name)[:, :stop] = getattr(other, f.name)

    def take(self, worlds: np.ndarray) -> VehicleState:
        """A copy holding the given worlds only."""
        return VehicleState(**{f.name: getattr(self, f.name)[worlds].copy() for f in fields(self)})

    def put(self, worlds: np.ndarray, other: VehicleState) -> None:
        """Write ``other`` (``len(worlds)`` worlds) into the given worlds, in place."""
        for f in fields(self):
            getattr(self, f.name)[worlds] = getattr(other, f.name)


def _head(a: np.ndarray, stop: int) -> np.ndarray:
    return a.copy() if a.ndim == 1 else a[:, :stop].copy()
