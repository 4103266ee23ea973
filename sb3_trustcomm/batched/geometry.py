"""Road geometry read once from a highway-env :class:`RoadNetwork` and turned into arrays.

Every lane of the network becomes one row of :class:`LaneArrays` (in the network's own iteration order, so
``argmin`` over lanes breaks ties like ``RoadNetwork.get_closest_lane_index``). Straight, circular and sine lanes are
supported (the intersection, highway and merge networks use only these; any other lane class raises
``NotImplementedError``). A sine lane is a straight lane whose lateral offset is ``amplitude sin(pulsation s + phase)``
(the merge's on-ramp); straight lanes carry amplitude 0, which adds exactly 0.

The lane functions below are the array versions of ``StraightLane`` / ``CircularLane`` / ``SineLane`` methods of
highway-env 1.12
(``local_coordinates``, ``position``, ``heading_at``, ``distance_with_heading``, ``on_lane``, ``after_end``) and take a
lane-id array ``lane`` of any shape ``S`` with matching positions ``(*S, 2)``. They are hand-written because they are
the inner loop of the simulator and must follow highway-env's formulas term by term (equivalence to 1e-6 m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from highway_env.road.lane import CircularLane, SineLane, StraightLane
from highway_env.road.road import RoadNetwork

__all__ = ["LaneArrays", "wrap_to_pi"]

VEHICLE_LENGTH = 5.0  # AbstractLane.VEHICLE_LENGTH


def wrap_to_pi(x: np.ndarray) -> np.ndarray:
    """``((x + pi) % 2 pi) - pi`` (highway_env.utils.wrap_to_pi), as ``y - 2 pi floor(y / 2 pi)`` (2x faster than
    numpy's float ``%``; equal up to the last bit)."""
    y = x + np.pi
    return y - (2 * np.pi) * np.floor(y / (2 * np.pi)) - np.pi


@dataclass
class LaneArrays:
    """All lanes of a road network as arrays, ``L`` lanes.

    :ivar index: highway-env lane indices ``(from, to, id)``, position = lane id
    :ivar circular: bool ``(L,)``
    :ivar start, direction, lateral: straight lanes ``(L, 2)`` (zeros for circular lanes)
    :ivar heading: straight-lane heading ``(L,)``
    :ivar center, radius, start_phase, cdir: circular lanes (``cdir`` = +1 clockwise, -1 counter-clockwise)
    :ivar length, width, priority, speed_limit: ``(L,)``
    :ivar amplitude, pulsation, phase: sine lanes ``(L,)`` (amplitude 0 for the others)
    :ivar from_node, to_node: node ids ``(L,)`` into ``nodes``; ``n_side``: lanes on the lane's road ``(L,)``
    :ivar lane_no: the lane's id on its road ``(L,)``; ``forbidden``: ``AbstractLane.forbidden`` ``(L,)``
    :ivar side: ``(L, 2)`` lane ids of ``(from, to, clip(id - 1))`` and ``(from, to, clip(id + 1))`` (``LANE_LEFT`` /
        ``LANE_RIGHT`` targets of ``ControlledVehicle.act``)
    """

    index: list[tuple[str, str, int]]
    nodes: list[str]
    circular: np.ndarray
    start: np.ndarray
    direction: np.ndarray
    lateral: np.ndarray
    heading: np.ndarray
    center: np.ndarray
    radius: np.ndarray
    start_phase: np.ndarray
    cdir: np.ndarray
    length: np.ndarray
    width: np.ndarray
    priority: np.ndarray
    speed_limit: np.ndarray
    from_node: np.ndarray
    to_node: np.ndarray
    n_side: np.ndarray
    amplitude: np.ndarray
    pulsation: np.ndarray
    phase: np.ndarray
    lane_no: np.ndarray
    forbidden: np.ndarray
    side: np.ndarray

    @classmethod
    def from_network(cls, network: RoadNetwork) -> LaneArrays:
        """Read every lane of ``network`` (same order as ``network.graph`` iteration)."""
        index, lanes = [], []
        for _from, to_dict in network.graph.items():
            for _to, group in to_dict.items():
                for _id, lane in enumerate(group):
                    index.append((_from, _to, _id))
                    lanes.append(lane)
        nodes = sorted({i[0] for i in index} | {i[1] for i in index})
        n = len(lanes)
        z2, z1 = np.zeros((n, 2)), np.zeros(n)
        arr = cls(
            index=index,
            nodes=nodes,
            circular=np.zeros(n, dtype=bool),
            start=z2.copy(),
            direction=z2.copy(),
            lateral=z2.copy(),
            heading=z1.copy(),
            center=z2.copy(),
            radius=np.ones(n),
            start_phase=z1.copy(),
            cdir=np.ones(n),
            length=z1.copy(),
            width=z1.copy(),
            priority=np.zeros(n, dtype=np.int64),
            speed_limit=z1.copy(),
            from_node=np.array([nodes.index(i[0]) for i in index], dtype=np.int64),
            to_node=np.array([nodes.index(i[1]) for i in index], dtype=np.int64),
            n_side=np.array([len(network.graph[i[0]][i[1]]) for i in index], dtype=np.int64),
            amplitude=z1.copy(),
            pulsation=z1.copy(),
            phase=z1.copy(),
            lane_no=np.array([i[2] for i in index], dtype=np.int64),
            forbidden=np.array([bool(lane.forbidden) for lane in lanes]),
            side=np.array(
                [[index.index((f, t, min(max(i + d, 0), len(network.graph[f][t]) - 1))) for d in (-1, 1)]
                 for f, t, i in index], dtype=np.int64,
            ).reshape(n, 2),
        )  # fmt: skip
        for k, lane in enumerate(lanes):
            if type(lane) in (StraightLane, SineLane):
                arr.start[k], arr.direction[k], arr.lateral[k] = lane.start, lane.direction, lane.direction_lateral
                arr.heading[k] = lane.heading
                if type(lane) is SineLane:
                    arr.amplitude[k], arr.pulsation[k], arr.phase[k] = lane.amplitude, lane.pulsation, lane.phase
            elif type(lane) is CircularLane:
                arr.circular[k] = True
                arr.center[k], arr.radius[k], arr.start_phase[k] = lane.center, lane.radius, lane.start_phase
                arr.cdir[k] = lane.direction
            else:
                raise NotImplementedError(f"lane {index[k]} is a {type(lane).__name__}: only straight/circular/sine lanes")
            arr.length[k] = lane.length
            arr.width[k] = lane.width
            arr.priority[k] = lane.priority
            arr.speed_limit[k] = lane.speed_limit if lane.speed_limit is not None else np.inf
        arr._cols = [
            np.ascontiguousarray(c)
            for c in (arr.circular, *arr.start.T, *arr.direction.T, *arr.lateral.T, arr.heading, *arr.center.T,
                      arr.radius, arr.start_phase, arr.cdir, arr.amplitude, arr.pulsation, arr.phase)
        ]  # fmt: skip
        arr._sine = bool((arr.amplitude != 0).any())
        arr._straight = np.nonzero(~arr.circular)[0]
        arr._circ = np.nonzero(arr.circular)[0]
        return arr

    @property
    def n_lanes(self) -> int:
        return len(self.index)

    def lane_id(self, lane_index: tuple) -> int:
        """Position of a highway-env lane index (``None`` lane id -> 0 on one-lane roads)."""
        _from, _to, _id = lane_index
        return self.index.index((_from, _to, 0 if _id is None else int(_id)))

    # ------------------------------------------------------------------ per-lane functions
    def local(self, lane: np.ndarray, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(longitudinal, lateral)`` of ``pos (*S, 2)`` on lanes ``lane (*S,)``."""
        t = self._cols
        dx = pos[..., 0] - t[1][lane]
        dy = pos[..., 1] - t[2][lane]
        s = dx * t[3][lane] + dy * t[4][lane]
        r = dx * t[5][lane] + dy * t[6][lane]
        if self._sine:
            r = r - t[13][lane] * np.sin(t[14][lane] * s + t[15][lane])
        circ = t[0][lane]
        if circ.any():
            cx = pos[..., 0] - t[8][lane]
            cy = pos[..., 1] - t[9][lane]
            sp, rad, cd = t[11][lane], t[10][lane], t[12][lane]
            phi = sp + wrap_to_pi(np.arctan2(cy, cx) - sp)
            s = np.where(circ, cd * (phi - sp) * rad, s)
            r = np.where(circ, cd * (rad - np.sqrt(cx * cx + cy * cy)), r)
        return s, r

    def local_all(self, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(longitudinal, lateral)`` of ``pos (*S, 2)`` on every lane: two ``(*S, L)`` arrays."""
        x, y = pos[..., 0:1], pos[..., 1:2]
        s = np.empty((*pos.shape[:-1], self.n_lanes))
        r = np.empty_like(s)
        k = self._straight
        dx, dy = x - self.start[k, 0], y - self.start[k, 1]
        s[..., k] = dx * self.direction[k, 0] + dy * self.direction[k, 1]
        r[..., k] = dx * self.lateral[k, 0] + dy * self.lateral[k, 1]
        if self._sine:
            r[..., k] -= self.amplitude[k] * np.sin(self.pulsation[k] * s[..., k] + self.phase[k])
        k = self._circ
        if k.size:
            cx, cy = x - self.center[k, 0], y - self.center[k, 1]
            sp, cd = self.start_phase[k], self.cdir[k]
            phi = sp + wrap_to_pi(np.arctan2(cy, cx) - sp)
            s[..., k] = cd * (phi - sp) * self.radius[k]
            r[..., k] = cd * (self.radius[k] - np.sqrt(cx * cx + cy * cy))
        return s, r

    def position(self, lane: np.ndarray, s: np.ndarray, r: np.ndarray | float = 0.0) -> np.ndarray:
        """World position ``(*S, 2)`` of local coordinates on ``lane``."""
        t = self._cols
        if self._sine:
            r = r + t[13][lane] * np.sin(t[14][lane] * s + t[15][lane])
        x = t[1][lane] + s * t[3][lane] + r * t[5][lane]
        y = t[2][lane] + s * t[4][lane] + r * t[6][lane]
        circ = t[0][lane]
        if circ.any():
            cd, rad = t[12][lane], t[10][lane]
            phi = cd * s / rad + t[11][lane]
            rr = rad - r * cd
            x = np.where(circ, t[8][lane] + rr * np.cos(phi), x)
            y = np.where(circ, t[9][lane] + rr * np.sin(phi), y)
        return np.stack([x, y], axis=-1)

    def heading_at(self, lane: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Lane heading ``(*S,)`` at longitudinal ``s``."""
        t = self._cols
        cd = t[12][lane]
        phi = cd * s / t[10][lane] + t[11][lane]
        straight = t[7][lane]
        if self._sine:
            straight = straight + np.arctan(t[13][lane] * t[14][lane] * np.cos(t[14][lane] * s + t[15][lane]))
        return np.where(t[0][lane], phi + np.pi / 2 * cd, straight)

    def closest_from(self, s: np.ndarray, r: np.ndarray, heading: np.ndarray) -> np.ndarray:
        """``get_closest_lane_index`` from coordinates on every lane ``(*S, L)`` (see :meth:`local_all`)."""
        straight = self.heading
        if self._sine:
            straight = straight + np.arctan(self.amplitude * self.pulsation * np.cos(self.pulsation * s + self.phase))
        h = np.where(self.circular, self.cdir * s / self.radius + self.start_phase + np.pi / 2 * self.cdir, straight)
        ang = np.abs(wrap_to_pi(heading[..., None] - h))
        dist = np.abs(r) + np.maximum(s - self.length, 0) + np.maximum(0 - s, 0) + ang
        return np.argmin(dist, axis=-1)

    def closest(self, pos: np.ndarray, heading: np.ndarray) -> np.ndarray:
        """``get_closest_lane_index(position, heading)``: lane ids ``(*S,)`` minimising ``distance_with_heading``."""
        s, r = self.local_all(pos)
        return self.closest_from(s, r, heading)
