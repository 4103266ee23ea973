"""Vehicle models of highway-env 1.12, vectorised over worlds and vehicles.

* :func:`act`: ``ControlledVehicle.follow_road`` (next lane along the route), MOBIL lane changes of the traffic that
  has them (:mod:`~sb3_trustcomm.batched.mobil`), ``steering_control`` (pursuit point +
  lateral and heading P loops + slip angle), the agents' ``speed_control`` and the traffic's ``IDMVehicle.act``
  (IDM on the current lane and, while the target lane differs, on the target lane; ``neighbour_vehicles`` front search
  with ``on_lane(margin=1)``);
* :func:`step`: ``Vehicle.step`` (``clip_actions``, kinematic bicycle with slip angle, pending impacts, closest lane).

Every formula follows the highway-env source term by term; only the evaluation order of floating-point sums differs,
so results agree to ~1e-12, not bit for bit. Hand-written (not a library) because this is the simulator's inner loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sb3_trustcomm.batched.geometry import VEHICLE_LENGTH, LaneArrays, wrap_to_pi
from sb3_trustcomm.batched.mobil import change_lane_policy
from sb3_trustcomm.batched.state import VehicleState

__all__ = ["IDMParams", "act", "follow_road", "front_vehicles", "not_zero", "step"]

LENGTH, WIDTH = 5.0, 2.0  # Vehicle.LENGTH / WIDTH
TAU_PURSUIT = 0.5 * 0.2  # ControlledVehicle.TAU_PURSUIT
KP_A = 1 / 0.6
KP_HEADING = 1 / 0.2
KP_LATERAL = 1 / 0.6
MAX_STEERING_ANGLE = np.pi / 3
MAX_SPEED, MIN_SPEED = 40.0, -40.0


@dataclass(frozen=True)
class IDMParams:
    """IDM and MOBIL constants of the traffic class (``IntersectionIDMVehicle``: 7 m jam distance, +6 / -3 m/s2)."""

    distance_wanted: float = 5.0 + LENGTH
    comfort_acc_max: float = 3.0
    comfort_acc_min: float = -5.0
    time_wanted: float = 1.5
    acc_max: float = 6.0
    politeness: float = 0.0
    lane_change_min_acc_gain: float = 0.2
    lane_change_max_braking_imposed: float = 2.0
    lane_change_delay: float = 1.0

    @classmethod
    def from_class(cls, vehicle_class: type) -> IDMParams:
        return cls(
            float(vehicle_class.DISTANCE_WANTED),
            float(vehicle_class.COMFORT_ACC_MAX),
            float(vehicle_class.COMFORT_ACC_MIN),
            float(vehicle_class.TIME_WANTED),
            float(vehicle_class.ACC_MAX),
            float(vehicle_class.POLITENESS),
            float(vehicle_class.LANE_CHANGE_MIN_ACC_GAIN),
            float(vehicle_class.LANE_CHANGE_MAX_BRAKING_IMPOSED),
            float(vehicle_class.LANE_CHANGE_DELAY),
        )


def not_zero(x: np.ndarray, eps: float = 1e-2) -> np.ndarray:
    """highway_env.utils.not_zero, elementwise."""
    return np.where(np.abs(x) > eps, x, np.where(x >= 0, eps, -eps))


def _next_lane(st: VehicleState, geo: LaneArrays, w: np.ndarray, v: np.ndarray) -> None:
    """``RoadNetwork.next_lane`` for the (world, slot) pairs ``(w, v)``: pop the finished route entry, follow the route
    when it continues from the lane's end node, else take the next road whose chosen lane is closest to the projected
    position (stay if there is none); on the next road (``next_lane_given_next_road``) keep the lane id when both roads
    have as many lanes, else take its lane closest to the projected position. Route entries are stored as lane ids
    (their road is what counts; highway-env's planned routes carry no lane id). Vectorised per current lane."""
    cur = st.target_lane[w, v]
    head, length = st.route_head[w, v], st.route_len[w, v]
    has = head < length
    first = st.route[w, v, np.minimum(head, st.route.shape[2] - 1)]
    pop = has & (geo.from_node[first] == geo.from_node[cur]) & (geo.to_node[first] == geo.to_node[cur])
    head = head + pop
    has = head < length
    nxt = st.route[w, v, np.minimum(head, st.route.shape[2] - 1)]
    follow = has & (geo.from_node[nxt] == geo.to_node[cur])
    new = cur.copy()
    # exact shortcuts of the search below: a followed route whose next road has one lane gives that lane; without a
    # route to follow, a lane whose end node starts no road keeps the vehicle where it is
    one = follow & (geo.n_side[nxt] == 1)
    new[one] = nxt[one]
    dead_end = ~follow & (np.bincount(geo.from_node, minlength=len(geo.nodes))[geo.to_node[cur]] == 0)
    slow = np.nonzero(~one & ~dead_end)[0]
    if slow.size:
        s, _ = geo.local(cur[slow], st.pos[w[slow], v[slow]])
        proj_slow = geo.position(cur[slow], s, 0.0)
    for lane in np.unique(cur[slow]):  # a few distinct lanes end onto multi-lane roads per frame
        sub = cur[slow] == lane
        rows, proj = slow[sub], proj_slow[sub]
        cands = np.nonzero(geo.from_node == geo.to_node[lane])[0]  # lanes of every next road, network order
        if cands.size == 0:
            continue
        p = np.broadcast_to(proj[:, None, :], (rows.size, cands.size, 2))
        cs, cr = geo.local(np.broadcast_to(cands, (rows.size, cands.size)), p)
        dist = np.abs(cr) + np.maximum(cs - geo.length[cands], 0) + np.maximum(0 - cs, 0)  # AbstractLane.distance
        best, best_d = np.full(rows.size, lane), np.full(rows.size, np.inf)
        r = np.arange(rows.size)
        for road in dict.fromkeys(geo.to_node[cands].tolist()):  # next roads in graph order
            on = np.nonzero(geo.to_node[cands] == road)[0]
            if geo.n_side[cands[on[0]]] == geo.n_side[lane]:
                pick = np.full(rows.size, on[geo.lane_no[cands[on]] == geo.lane_no[lane]][0])
            else:
                pick = on[np.argmin(dist[:, on], axis=1)]
            d = dist[r, pick]
            allowed = ~follow[rows] | (geo.to_node[nxt[rows]] == road)
            take = allowed & (d < best_d)
            best, best_d = np.where(take, cands[pick], best), np.where(take, d, best_d)
        new[rows] = best
    st.route_head[w, v] = head
    st.target_lane[w, v] = new


def follow_road(st: VehicleState, geo: LaneArrays, active: np.ndarray) -> None:
    """``ControlledVehicle.follow_road`` of the slots flagged by ``active (B, V)``: past the end of the target lane
    (``after_end``), switch to the next one (:func:`_next_lane`)."""
    s_t, _ = st.on(st.target_lane)
    switch = active & (s_t > geo.length[st.target_lane] - VEHICLE_LENGTH / 2)
    if switch.any():
        w, v = np.nonzero(switch)
        _next_lane(st, geo, w, v)


def front_vehicles(st: VehicleState, geo: LaneArrays, w: np.ndarray, i: np.ndarray, lane: np.ndarray) -> np.ndarray:
    """``Road.neighbour_vehicles(ego, lane)[0]`` for the K egos ``(w, i)`` on lanes ``lane (K,)``: the slot of the
    present vehicle ahead (-1: none). Ties on the longitudinal coordinate go to the later vehicle in the road's list
    (``s_v <= s_front``)."""
    n = st.n_slots
    cols = np.arange(n)[None, :]
    s_o = st.s_all[w[:, None], cols, lane[:, None]]  # (K, V): every vehicle on the ego's search lane
    r_o = st.r_all[w[:, None], cols, lane[:, None]]
    s_e = s_o[np.arange(w.size), i]
    on = (np.abs(r_o) <= (geo.width[lane] / 2 + 1)[:, None]) & (-VEHICLE_LENGTH <= s_o)
    on &= s_o < (geo.length[lane] + VEHICLE_LENGTH)[:, None]
    cand = on & st.present[w] & (cols != i[:, None]) & (s_o >= s_e[:, None])
    key = np.where(cand, s_o, np.inf)
    best = key.min(axis=1)
    tie = key == best[:, None]
    front = np.argmax(np.where(tie, st.order[w], -1), axis=1)
    return np.where(np.isfinite(best), front, -1)


def _idm(st: VehicleState, geo: LaneArrays, p: IDMParams, w: np.ndarray, i: np.ndarray, front: np.ndarray) -> np.ndarray:
    """``IDMVehicle.acceleration(ego, front)`` of the K egos ``(w, i)``; the gap is ``lane_distance_to(front)``, i.e.
    measured on the ego's current lane."""
    speed, heading = st.speed[w, i], st.heading[w, i]
    ts = np.clip(st.target_speed[w, i], 0, geo.speed_limit[st.lane[w, i]])
    acc = p.comfort_acc_max * (1 - np.power(np.maximum(speed, 0) / np.abs(not_zero(ts)), st.delta[w, i]))
    has = front >= 0
    f = np.maximum(front, 0)
    lane = st.lane[w, i]
    d = st.s_all[w, f, lane] - st.s_all[w, i, lane]
    cos_e, sin_e = np.cos(heading), np.sin(heading)
    fs, fh = st.speed[w, f], st.heading[w, f]
    dvx = speed * cos_e - fs * np.cos(fh)
    dvy = speed * sin_e - fs * np.sin(fh)
    dv = dvx * cos_e + dvy * sin_e
    ab = -p.comfort_acc_max * p.comfort_acc_min
    d_star = p.distance_wanted + speed * p.time_wanted + speed * dv / (2 * np.sqrt(ab))
    return np.where(has, acc - p.comfort_acc_max * np.power(d_star / not_zero(d), 2), acc)


def act(st: VehicleState, geo: LaneArrays, idm: IDMParams) -> tuple[np.ndarray, np.ndarray]:
    """``road.act()``: steering and acceleration commands ``(B, V)`` of every present vehicle (updates target lanes)."""
    active = st.present & ~(st.idm & st.crashed)  # a crashed IDMVehicle returns before deciding anything
    before = st.target_lane.copy() if st.mobil.any() else st.target_lane
    follow_road(st, geo, active)
    if st.mobil.any():
        change_lane_policy(st, geo, idm, active, before)
    tl = st.target_lane
    s_t, r_t = st.on(tl)
    fut = geo.heading_at(tl, s_t + st.speed * TAU_PURSUIT)
    nz = not_zero(st.speed)
    heading_cmd = np.arcsin(np.clip(-KP_LATERAL * r_t / nz, -1, 1))
    heading_ref = fut + np.clip(heading_cmd, -np.pi / 4, np.pi / 4)
    rate = KP_HEADING * wrap_to_pi(heading_ref - st.heading)
    slip = np.arcsin(np.clip(LENGTH / 2 / nz * rate, -1, 1))
    steer = np.clip(np.arctan(2 * np.tan(slip)), -MAX_STEERING_ANGLE, MAX_STEERING_ANGLE)

    acc = KP_A * (st.target_speed - st.speed)
    w, i = np.nonzero(active & st.idm)
    if w.size:
        a_idm = _idm(st, geo, idm, w, i, front_vehicles(st, geo, w, i, st.lane[w, i]))
        other = st.lane[w, i] != st.target_lane[w, i]
        if other.any():
            wo, io = w[other], i[other]
            a_t = _idm(st, geo, idm, wo, io, front_vehicles(st, geo, wo, io, st.target_lane[wo, io]))
            a_idm[other] = np.minimum(a_idm[other], a_t)
        acc[w, i] = np.clip(a_idm, -idm.acc_max, idm.acc_max)
    return steer, acc


def step(st: VehicleState, geo: LaneArrays, steer: np.ndarray, acc: np.ndarray, dt: float) -> None:
    """``Vehicle.step(dt)`` of every present vehicle, in place (then ``on_state_update``: closest lane)."""
    m = st.present
    steer = np.where(st.crashed, 0.0, steer)
    acc = np.where(st.crashed, -1.0 * st.speed, acc)
    acc = np.where(st.speed > MAX_SPEED, np.minimum(acc, MAX_SPEED - st.speed), acc)
    acc = np.where(st.speed < MIN_SPEED, np.maximum(acc, MIN_SPEED - st.speed), acc)
    beta = np.arctan(0.5 * np.tan(steer))
    ang = st.heading + beta
    new_pos = st.pos + (st.speed[..., None] * np.stack([np.cos(ang), np.sin(ang)], axis=-1)) * dt
    hit = m & st.has_impact
    new_pos = np.where(hit[..., None], new_pos + st.impact, new_pos)
    st.pos = np.where(m[..., None], new_pos, st.pos)
    st.crashed = st.crashed | hit
    st.has_impact = st.has_impact & ~m
    st.impact = np.where(m[..., None], 0.0, st.impact)
    st.heading = np.where(m, st.heading + st.speed * np.sin(beta) / (LENGTH / 2) * dt, st.heading)
    st.speed = np.where(m, st.speed + acc * dt, st.speed)
    st.timer = np.where(m & st.idm, st.timer + dt, st.timer)
    st.refresh(geo)
    st.lane = np.where(m, geo.closest_from(st.s_all, st.r_all, st.heading), st.lane)
