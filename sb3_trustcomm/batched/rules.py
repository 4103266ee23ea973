"""Regulated-intersection priorities and vehicle collisions of highway-env 1.12, vectorised over worlds.

* :func:`enforce_road_rules` = ``RegulatedRoad.enforce_road_rules``: release last period's yielders (target speed back
  to the lane's limit), then for every pair whose constant-speed route predictions (``times = 0.25 .. 2.75 s``) come
  within ``LENGTH`` and whose 1.5 x 0.9 inflated rectangles intersect (``utils.rotated_rectangles_intersect``, corners
  + centre + mid-points, with highway-env's rotation convention kept as it is), the lower-priority vehicle (equal
  priority: the one behind) yields if it is IDM traffic (target speed 0). The result does not depend on pair order.
* :func:`handle_collisions` = ``Road.step``'s pair loop with ``RoadObject._is_colliding`` (circle prefilter, then the
  swept separating-axis test of ``utils.are_polygons_intersecting``): intersecting pairs crash, pairs that will
  intersect get half the translation each as a pending impact (the last pair in list order wins, as in highway-env).

Near-ties (a corner within rounding of a rectangle edge, equal priorities at equal front distances) are the only
places where the two backends can decide differently (tests/test_batched_equivalence.py flags them by jittering).
"""

from __future__ import annotations

import numpy as np

from sb3_trustcomm.batched.dynamics import LENGTH, WIDTH
from sb3_trustcomm.batched.geometry import LaneArrays
from sb3_trustcomm.batched.state import VehicleState

__all__ = ["enforce_road_rules", "handle_collisions", "predict_constant_speed", "rectangles_intersect"]

TIMES = np.arange(0.25, 3, 0.25)  # is_conflict_possible(horizon=3, step=0.25)
TIE = 1e-11  # [m] a separating-axis decision this close to 0 is a rounding tie (impacts leave cars exactly touching)
_CORNERS = np.array([[-1, -1], [-1, 1], [1, 1], [1, -1], [0, 0], [-1, 0], [1, 0], [0, -1], [0, 1]], dtype=float)
_DIAG = np.sqrt(LENGTH**2 + WIDTH**2)
_NEXT = np.array([1, 2, 3, 0])  # the next corner of a polygon (np.roll by -1)


def predict_constant_speed(st: VehicleState, geo: LaneArrays, w: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``ControlledVehicle.predict_trajectory_constant_speed(TIMES)`` of the slots ``(w, v)`` (K of them): positions
    ``(K, T, 2)`` and headings ``(K, T)`` along the remaining route (``[lane]`` when the route is used up)."""
    s0, _ = st.on(st.lane)
    lon = s0[w, v][:, None] + st.speed[w, v][:, None] * TIMES  # (K, T)
    route = st.route[w, v]  # (K, R)
    r = route.shape[1]
    head, length = st.route_head[w, v], st.route_len[w, v]
    lengths = geo.length[route]  # (K, R)
    rows = np.arange(w.size)[:, None]
    k = np.broadcast_to(head[:, None], lon.shape).copy()
    last = (length - 1)[:, None]
    for _ in range(r - 1):
        lk = lengths[rows, np.minimum(k, r - 1)]
        go = (k < last) & (lon > lk)
        lon = np.where(go, lon - lk, lon)
        k = k + go
    lane_k = route[rows, np.minimum(k, r - 1)]
    lane_k = np.where((head < length)[:, None], lane_k, st.lane[w, v][:, None])
    return geo.position(lane_k, lon, 0.0), geo.heading_at(lane_k, lon)


def _corner_inside(p1: np.ndarray, h1: np.ndarray, p2: np.ndarray, h2: np.ndarray, half: np.ndarray) -> np.ndarray:
    """``utils.has_corner_inside(rect1, rect2)`` for K pairs of equal rectangles of half-size ``half (2,)``."""
    c = _CORNERS * half  # (9, 2)
    c1, s1 = np.cos(h1)[:, None], np.sin(h1)[:, None]
    px = c[:, 0] * c1 - c[:, 1] * s1 + p1[:, 0:1]  # (K, 9)
    py = c[:, 0] * s1 + c[:, 1] * c1 + p1[:, 1:2]
    dx, dy = px - p2[:, 0:1], py - p2[:, 1:2]
    c2, s2 = np.cos(h2)[:, None], np.sin(h2)[:, None]
    ux = c2 * dx - s2 * dy  # highway-env rotates by +angle here (point_in_rotated_rectangle)
    uy = s2 * dx + c2 * dy
    inside = (-half[0] <= ux) & (ux <= half[0]) & (-half[1] <= uy) & (uy <= half[1])
    return inside.any(axis=1)


def rectangles_intersect(p1: np.ndarray, h1: np.ndarray, p2: np.ndarray, h2: np.ndarray, half: np.ndarray) -> np.ndarray:
    """``utils.rotated_rectangles_intersect`` for K pairs ``p (K, 2)``, ``h (K,)``."""
    return _corner_inside(p1, h1, p2, h2, half) | _corner_inside(p2, h2, p1, h1, half)


def enforce_road_rules(st: VehicleState, geo: LaneArrays, worlds: np.ndarray) -> None:
    """``RegulatedRoad.enforce_road_rules`` in the worlds flagged by ``worlds (B,)``, in place."""
    release = st.yielding & st.present & worlds[:, None]
    st.target_speed = np.where(release, geo.speed_limit[st.lane], st.target_speed)
    st.yielding = st.yielding & ~release
    n = st.n_slots
    live = st.present & worlds[:, None]
    live &= (live & st.idm).any(axis=1)[:, None]  # only an IDM loser yields: worlds without traffic have no conflict
    w, v = np.nonzero(live)
    if w.size < 2:
        return
    pos, head = predict_constant_speed(st, geo, w, v)  # (K, T, 2), (K, T)
    row = np.full(live.shape, -1)
    row[w, v] = np.arange(w.size)
    lo, hi = pos.min(axis=1), pos.max(axis=1)  # bounding boxes of the predicted paths, (K, 2)
    box_lo = np.full((*live.shape, 2), np.inf)
    box_hi = np.full((*live.shape, 2), -np.inf)
    box_lo[w, v], box_hi[w, v] = lo, hi
    gap = np.maximum(box_lo[:, None, :, :] - box_hi[:, :, None, :], box_lo[:, :, None, :] - box_hi[:, None, :, :])
    pair = live[:, :, None] & live[:, None, :] & np.triu(np.ones((n, n), dtype=bool), 1)[None]
    pair &= st.idm[:, :, None] | st.idm[:, None, :]  # only an IDM loser yields
    pair &= (gap <= LENGTH).all(axis=-1)  # paths that never come within LENGTH on an axis cannot conflict
    b, i, j = np.nonzero(pair)
    if b.size == 0:
        return
    ri, rj = row[b, i], row[b, j]
    d = pos[rj] - pos[ri]  # (P, T, 2)
    close = np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2) <= LENGTH
    k, t = np.nonzero(close)
    conflict = np.zeros(b.size, dtype=bool)
    if k.size:
        half = np.array([1.5 * LENGTH / 2, 0.9 * WIDTH / 2])
        hit = rectangles_intersect(pos[ri[k], t], head[ri[k], t], pos[rj[k], t], head[rj[k], t], half)
        conflict[k[hit]] = True
    b, i, j = b[conflict], i[conflict], j[conflict]
    if b.size == 0:
        return
    swap = st.order[b, i] > st.order[b, j]  # v1 = the earlier vehicle in the road's list
    i, j = np.where(swap, j, i), np.where(swap, i, j)
    pi, pj = geo.priority[st.lane[b, i]], geo.priority[st.lane[b, j]]
    dij = st.pos[b, j] - st.pos[b, i]
    fd_ij = np.cos(st.heading[b, i]) * dij[:, 0] + np.sin(st.heading[b, i]) * dij[:, 1]
    fd_ji = -(np.cos(st.heading[b, j]) * dij[:, 0] + np.sin(st.heading[b, j]) * dij[:, 1])
    i_yields = (pi < pj) | ((pi == pj) & (fd_ij > fd_ji))
    loser = np.where(i_yields, i, j)
    y = st.idm[b, loser]
    st.target_speed[b[y], loser[y]] = 0.0
    st.yielding[b[y], loser[y]] = True


def _polygon(pos: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """``RoadObject.polygon()`` without the closing point: ``(K, 4, 2)``."""
    pts = np.array([[-LENGTH / 2, -WIDTH / 2], [-LENGTH / 2, WIDTH / 2], [LENGTH / 2, WIDTH / 2], [LENGTH / 2, -WIDTH / 2]])
    c, s = np.cos(heading)[:, None], np.sin(heading)[:, None]
    x = c * pts[:, 0] - s * pts[:, 1] + pos[:, 0:1]
    y = s * pts[:, 0] + c * pts[:, 1] + pos[:, 1:2]
    return np.stack([x, y], axis=-1)


def _interval_distance(min_a, max_a, min_b, max_b):
    return np.where(min_a < min_b, min_b - max_a, min_a - max_b)


def polygons_intersecting(a: np.ndarray, b: np.ndarray, da: np.ndarray, db: np.ndarray):
    """``utils.are_polygons_intersecting`` for K rectangle pairs ``(K, 4, 2)`` with displacements ``(K, 2)``.

    :return: ``intersecting (K,)``, ``will_intersect (K,)``, ``translation (K, 2)``, ``tie (K,)``: either decision is
        within :data:`TIE` of flipping (the two backends round differently there)
    """
    edges = np.concatenate([a[:, _NEXT] - a, b[:, _NEXT] - b], axis=1)  # (K, 8, 2)
    normal = np.stack([-edges[..., 1], edges[..., 0]], axis=-1)
    normal = normal / np.sqrt(normal[..., 0] ** 2 + normal[..., 1] ** 2)[..., None]
    # projections (K, 8 normals, 4 corners) as explicit products: np.einsum's call overhead dominated at a few dozen
    # pairs; the same two products summed in the same order
    nx, ny = normal[:, :, None, 0], normal[:, :, None, 1]
    pa = a[:, None, :, 0] * nx + a[:, None, :, 1] * ny
    pb = b[:, None, :, 0] * nx + b[:, None, :, 1] * ny
    min_a, max_a, min_b, max_b = pa.min(-1), pa.max(-1), pb.min(-1), pb.max(-1)
    static = _interval_distance(min_a, max_a, min_b, max_b)
    dd = da - db
    vp = normal[..., 0] * dd[:, None, 0] + normal[..., 1] * dd[:, None, 1]
    min_a = np.where(vp < 0, min_a + vp, min_a)
    max_a = np.where(vp < 0, max_a, max_a + vp)
    swept = _interval_distance(min_a, max_a, min_b, max_b)
    intersecting = np.all(static <= 0, axis=1)
    will = np.all(swept <= 0, axis=1)
    best = np.argmin(np.abs(swept), axis=1)
    axis = normal[np.arange(a.shape[0]), best]
    centre = np.add.reduce(a, axis=1) / 4 - np.add.reduce(b, axis=1) / 4  # = mean
    sign = np.where(centre[:, 0] * axis[:, 0] + centre[:, 1] * axis[:, 1] > 0, 1.0, -1.0)
    translation = np.abs(swept[np.arange(a.shape[0]), best])[:, None] * sign[:, None] * axis
    tie = (np.abs(static.max(axis=1)) < TIE) | (np.abs(swept.max(axis=1)) < TIE)
    return intersecting, will, translation, tie


def handle_collisions(st: VehicleState, dt: float, objects: tuple[np.ndarray, np.ndarray] | None = None) -> None:
    """Every present pair of each world, in ``road.vehicles`` order (``order``): ``first.handle_collisions(second, dt)``
    (the prefilter uses the first vehicle's speed), in place.

    :param objects: static road objects ``(centres (K, 2), half sizes (K, 2))``, heading 0, at rest: then
        ``vehicle.handle_collisions(obstacle, dt)`` of every present vehicle with each of them, after its vehicle pairs
        (the object pairs come last in ``Road.step``), the vehicle taking the whole translation. All pairs of the frame
        go through one separating-axis call (their inputs do not depend on each other's outcome)."""
    first = st.order[:, :, None] < st.order[:, None, :]  # [b, i, j]: i comes before j in the road's list
    pair = st.present[:, :, None] & st.present[:, None, :] & first
    pair &= st.check[:, :, None] | st.check[:, None, :]  # skipped when neither checks collisions
    d = st.pos[:, None, :, :] - st.pos[:, :, None, :]
    dist = np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2)
    pair &= dist <= _DIAG + st.speed[:, :, None] * dt
    b, i, j = np.nonzero(pair)
    if b.size:
        sort = np.lexsort((st.order[b, j], st.order[b, i], b))
        b, i, j = b[sort], i[sort], j[sort]
    n_pairs = b.size
    rows_b, rows_v, others = [b, b], [i, j], []  # rows: the pairs' i side, j side, then each object's vehicles
    segments = []  # (start, stop) of each object's rows
    for p, half in zip(*(objects if objects is not None else ((), ())), strict=True):
        dp = p - st.pos
        reach = (_DIAG + np.sqrt(4 * half[0] ** 2 + 4 * half[1] ** 2)) / 2
        bo, io = np.nonzero(st.present & (np.sqrt(dp[..., 0] ** 2 + dp[..., 1] ** 2) <= reach + st.speed * dt))
        corners = np.array([[-half[0], -half[1]], [-half[0], half[1]], [half[0], half[1]], [half[0], -half[1]]])
        start = 2 * n_pairs + sum(stop - begin for begin, stop in segments)
        segments.append((start, start + bo.size))
        rows_b.append(bo)
        rows_v.append(io)
        others.append(np.broadcast_to(corners + p, (bo.size, 4, 2)))
    rb, rv = np.concatenate(rows_b), np.concatenate(rows_v)
    if rb.size == 0:
        return
    heading = st.heading[rb, rv]
    vel = st.speed[rb, rv][:, None] * np.stack([np.cos(heading), np.sin(heading)], axis=-1) * dt
    poly = _polygon(st.pos[rb, rv], heading)
    m = rb.size - n_pairs  # SAT rows: the vehicle pairs (i, j), then the object pairs (vehicle, object)
    a_rows = np.r_[np.arange(n_pairs), np.arange(2 * n_pairs, rb.size)]
    db = np.concatenate([vel[n_pairs : 2 * n_pairs], np.zeros((m - n_pairs, 2))])
    inter, will, trans, tie = polygons_intersecting(
        poly[a_rows], np.concatenate([poly[n_pairs : 2 * n_pairs], *others]), vel[a_rows], db
    )
    st.ties += np.bincount(rb[a_rows][tie], minlength=st.n_worlds)
    hit = inter[:n_pairs]
    st.crashed[b[hit], i[hit]] = True
    st.crashed[b[hit], j[hit]] = True
    for k in np.nonzero(will[:n_pairs])[0]:  # few per step; list order: the last pair touching a vehicle sets its impact
        st.impact[b[k], i[k]] = trans[k] / 2
        st.impact[b[k], j[k]] = -trans[k] / 2
        st.has_impact[b[k], i[k]] = True
        st.has_impact[b[k], j[k]] = True
    for (start, stop), bo, io in zip(segments, rows_b[2:], rows_v[2:], strict=True):  # objects in order
        k = slice(start - n_pairs, stop - n_pairs)
        inter_o, will_o, trans_o = inter[k], will[k], trans[k]
        st.crashed[bo[inter_o], io[inter_o]] = True
        st.impact[bo[will_o], io[will_o]] = trans_o[will_o]
        st.has_impact[bo[will_o], io[will_o]] = True
