"""MOBIL lane changes of highway-env 1.12's ``IDMVehicle`` (``change_lane_policy`` + ``mobil``), vectorised over worlds.

Per frame, for every present, uncrashed IDM vehicle with ``enable_lane_change`` (slot flag ``mobil``), after its
``follow_road``:

* **a lane change under way** (``lane != target_lane``) on the right road: aborted (target back to the current lane)
  if another ``ControlledVehicle`` not yet in that target lane heads for it at ``0 < d < desired_gap`` ahead
  (``d`` on the ego's lane). ``road.act`` runs vehicle by vehicle, so a vehicle earlier in ``road.vehicles`` shows its
  target of this frame and a later one its target of the previous frame: :func:`change_lane_policy` keeps both and
  runs the (rare) aborts in list order;
* **else, every ``LANE_CHANGE_DELAY``** (``do_every``: ``delay < timer``, then ``timer = 0``): each side lane of the
  current road (left first, then right, so right wins when both pass) that is ``is_reachable_from`` the position, at
  ``|speed| >= 1``, is taken if MOBIL accepts it: the new follower must not brake harder than
  ``LANE_CHANGE_MAX_BRAKING_IMPOSED`` behind the ego, and the ego's gain plus ``POLITENESS`` x the followers' gains
  must reach ``LANE_CHANGE_MIN_ACC_GAIN``. MOBIL decisions read positions, speeds and set-points only, so they do not
  depend on the order. Traffic carries no route (the route branch of ``mobil`` is not modelled).

:func:`acceleration` is ``IDMVehicle.acceleration(ego, front)`` evaluated with the *deciding* vehicle's constants and
``DELTA`` (as highway-env does when one vehicle evaluates another), the ego's set-point clipped to the speed limit of
the ego's lane, the gap measured on the ego's lane. :func:`neighbours` is ``Road.neighbour_vehicles`` (front: nearest
at ``s >= s_ego``, a tie goes to the later vehicle in the list; rear: nearest at ``s < s_ego``, a tie to the earlier).
Road objects are not searched: on the roads modelled here no object lies within a lane that traffic can reach.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_trustcomm.batched.geometry import VEHICLE_LENGTH, LaneArrays
from sb3_trustcomm.batched.state import VehicleState

IDMParams = Any  # dynamics.IDMParams (not imported: dynamics imports this module)

__all__ = ["acceleration", "change_lane_policy", "neighbours"]

_NONE = np.iinfo(np.int64).max  # rank of "no vehicle" in the order searches


def neighbours(
    st: VehicleState, geo: LaneArrays, w: np.ndarray, i: np.ndarray, lane: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``Road.neighbour_vehicles(ego, lane)`` for the K egos ``(w, i)``: slots of the front and rear vehicles (-1: none)."""
    n = st.n_slots
    cols = np.arange(n)[None, :]
    s_o = st.s_all[w[:, None], cols, lane[:, None]]  # (K, V)
    r_o = st.r_all[w[:, None], cols, lane[:, None]]
    s_e = s_o[np.arange(w.size), i]
    on = (np.abs(r_o) <= (geo.width[lane] / 2 + 1)[:, None]) & (-VEHICLE_LENGTH <= s_o)
    on &= (s_o < (geo.length[lane] + VEHICLE_LENGTH)[:, None]) & st.present[w] & (cols != i[:, None])
    order = st.order[w]
    key = np.where(on & (s_o >= s_e[:, None]), s_o, np.inf)
    best = key.min(axis=1)
    front = np.argmax(np.where(key == best[:, None], order, -1), axis=1)
    key = np.where(on & (s_o < s_e[:, None]), s_o, -np.inf)
    best_r = key.max(axis=1)
    rear = np.argmin(np.where(key == best_r[:, None], order, _NONE), axis=1)
    return np.where(np.isfinite(best), front, -1), np.where(np.isfinite(best_r), rear, -1)


def acceleration(
    st: VehicleState, geo: LaneArrays, p: IDMParams, w: np.ndarray, ego: np.ndarray, front: np.ndarray, delta: np.ndarray
) -> np.ndarray:
    """``IDMVehicle.acceleration(ego, front)`` with constants ``p`` and exponent ``delta (K,)`` of the deciding
    vehicle; ``ego`` / ``front`` slots ``(K,)``, -1 = none (no ego: 0; no front: free-road term only)."""
    has_ego, has_front = ego >= 0, front >= 0
    e, f = np.maximum(ego, 0), np.maximum(front, 0)
    speed, heading, lane = st.speed[w, e], st.heading[w, e], st.lane[w, e]
    ts = np.clip(st.target_speed[w, e], 0, geo.speed_limit[lane])
    nz = np.where(np.abs(ts) > 1e-2, ts, np.where(ts >= 0, 1e-2, -1e-2))
    acc = p.comfort_acc_max * (1 - np.power(np.maximum(speed, 0) / np.abs(nz), delta))
    d = st.s_all[w, f, lane] - st.s_all[w, e, lane]
    cos_e, sin_e = np.cos(heading), np.sin(heading)
    fs, fh = st.speed[w, f], st.heading[w, f]
    dv = (speed * cos_e - fs * np.cos(fh)) * cos_e + (speed * sin_e - fs * np.sin(fh)) * sin_e
    ab = -p.comfort_acc_max * p.comfort_acc_min
    d_star = p.distance_wanted + speed * p.time_wanted + speed * dv / (2 * np.sqrt(ab))
    nd = np.where(np.abs(d) > 1e-2, d, np.where(d >= 0, 1e-2, -1e-2))
    acc = np.where(has_front, acc - p.comfort_acc_max * np.power(d_star / nd, 2), acc)
    return np.where(has_ego, acc, 0.0)


def _mobil(
    st: VehicleState, geo: LaneArrays, p: IDMParams, w: np.ndarray, i: np.ndarray, cand: np.ndarray, ego: np.ndarray
) -> np.ndarray:
    """``IDMVehicle.mobil(cand)`` (no route) of R (ego, candidate lane) rows: egos ``(w, i)`` (``(K,)`` each), row r
    asks for ego ``ego[r]`` and lane ``cand[r]``. The terms that do not depend on the candidate (the current lane's
    neighbours and accelerations) are computed once per ego, and every neighbour search and IDM evaluation of all rows
    runs in one array call each (the calls, not the arithmetic, were the cost at a few dozen egos per frame); every
    row gets exactly the operations of the per-candidate version."""
    k, r = w.size, cand.size
    fronts, rears = neighbours(st, geo, np.r_[w[ego], w], np.r_[i[ego], i], np.r_[cand, st.lane[w, i]])
    new_front, new_rear, old_front, old_rear = fronts[:r], rears[:r], fronts[r:], rears[r:]
    i_r = i[ego]
    # one acceleration call: (new_rear, new_front), (new_rear, i), (i, new_front) per row, then (i, old_front),
    # (old_rear, i), (old_rear, old_front) per ego
    acc = acceleration(
        st, geo, p, np.r_[np.tile(w[ego], 3), np.tile(w, 3)], np.r_[new_rear, new_rear, i_r, i, old_rear, old_rear],
        np.r_[new_front, i_r, new_front, old_front, i, old_front], np.r_[np.tile(st.delta[w, i][ego], 3),
        np.tile(st.delta[w, i], 3)],
    )  # fmt: skip
    new_rear_a, new_rear_pred_a, self_pred_a = acc[:r], acc[r : 2 * r], acc[2 * r : 3 * r]
    self_a, old_rear_a, old_rear_pred_a = (acc[3 * r + j * k : 3 * r + (j + 1) * k][ego] for j in range(3))
    safe = ~(new_rear_pred_a < -p.lane_change_max_braking_imposed)
    jerk = self_pred_a - self_a + p.politeness * (new_rear_pred_a - new_rear_a + old_rear_pred_a - old_rear_a)
    return safe & ~(jerk < p.lane_change_min_acc_gain)


def change_lane_policy(st: VehicleState, geo: LaneArrays, p: IDMParams, active: np.ndarray, target_before: np.ndarray) -> None:
    """``change_lane_policy`` of every active MOBIL vehicle, in place (``target_before``: every slot's target lane
    before this frame's ``road.act``; ``st.target_lane`` already holds this frame's ``follow_road``)."""
    deciding = active & st.mobil & st.idm
    if not deciding.any():
        return
    same_road = geo.from_node[st.lane] == geo.from_node[st.target_lane]
    same_road &= geo.to_node[st.lane] == geo.to_node[st.target_lane]
    ongoing = deciding & (st.lane != st.target_lane)
    due = deciding & ~ongoing & (p.lane_change_delay < st.timer)
    st.timer = np.where(due, 0.0, st.timer)
    w, i = np.nonzero(due & (np.abs(st.speed) >= 1))
    if w.size:
        lane = st.lane[w, i]
        # both side lanes (left = column 0, then right) of every ego as one list of candidate rows
        cand = geo.side[lane].T.ravel()  # (2 K,): left lanes of all egos, then right lanes
        ego = np.r_[np.arange(w.size), np.arange(w.size)]
        s, r = geo.local(cand, st.pos[w[ego], i[ego]])
        ok = np.r_[geo.lane_no[lane] > 0, geo.lane_no[lane] < geo.n_side[lane] - 1] & ~geo.forbidden[cand]
        ok &= (np.abs(r) <= 2 * geo.width[cand]) & (0 <= s) & (s < geo.length[cand] + VEHICLE_LENGTH)
        if ok.any():
            rows = np.nonzero(ok)[0]
            asking = np.zeros(w.size, dtype=bool)
            asking[ego[rows]] = True
            remap = np.cumsum(asking) - 1  # ego index -> index among the asking egos
            wa, ia = w[asking], i[asking]
            take = rows[_mobil(st, geo, p, wa, ia, cand[rows], remap[ego[rows]])]
            new = st.target_lane[w, i].copy()
            new[ego[take]] = cand[take]  # rows in (left, right) order: right wins when both pass
            st.target_lane[w, i] = new
    _aborts(st, geo, p, ongoing & same_road, target_before)


def _aborts(st: VehicleState, geo: LaneArrays, p: IDMParams, ongoing: np.ndarray, target_before: np.ndarray) -> None:
    """The abort rule of lane changes under way, vehicle by vehicle in ``road.vehicles`` order (see the module)."""
    if not ongoing.any():
        return
    rank = np.where(ongoing, st.order, _NONE)
    for _ in range(int(ongoing.sum(axis=1).max())):
        i = np.argmin(rank, axis=1)
        w = np.nonzero(rank[np.arange(st.n_worlds), i] < _NONE)[0]
        i = i[w]
        rank[w, i] = _NONE
        target = st.target_lane[w, i]
        earlier = st.order[w] < st.order[w, i][:, None]  # (K, V): already acted this frame
        others = np.where(earlier, st.target_lane[w], target_before[w])
        lane_self = st.lane[w, i]
        cand = st.present[w] & (st.lane[w] != target[:, None]) & (others == target[:, None])  # all ControlledVehicles
        cand[np.arange(w.size), i] = False
        d = st.s_all[w[:, None], np.arange(st.n_slots)[None, :], lane_self[:, None]] - st.s_all[w, i, lane_self][:, None]
        speed, heading = st.speed[w, i], st.heading[w, i]
        cos_e, sin_e = np.cos(heading)[:, None], np.sin(heading)[:, None]
        fs, fh = st.speed[w], st.heading[w]
        dv = (speed[:, None] * cos_e - fs * np.cos(fh)) * cos_e + (speed[:, None] * sin_e - fs * np.sin(fh)) * sin_e
        d_star = p.distance_wanted + speed[:, None] * p.time_wanted
        d_star = d_star + speed[:, None] * dv / (2 * np.sqrt(-p.comfort_acc_max * p.comfort_acc_min))
        abort = (cand & (0 < d) & (d < d_star)).any(axis=1)
        st.target_lane[w[abort], i[abort]] = lane_self[abort]
