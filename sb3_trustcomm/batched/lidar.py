"""The project's ego-frame lidar (:func:`sb3_trustcomm.envs.observations.lidar_scan`) for B worlds at once.

Same two rules as the gymnasium env's sensor (centre rule: the sector containing an obstacle centre gets
``centre_distance - WIDTH / 2``; ray rule: exact slab distance to the obstacle rectangle), the same per-ray minimum and
the same closing speed ``(v_ego - v_obstacle) . ray``, and the same occluder rules (scenario key ``occluders``, edges
``(E, 2, 2)`` from ``envs.observations.occluder_segments``): a ray that crosses an edge within range reports the
nearest crossing if nothing is nearer, with the closing speed of a static object, and the centre rule is off for an
obstacle whose sight line crosses an edge.

Occluder tests (hand-written for speed, exact): seen from an observer, each edge spans an angle below pi, and only the
rays (or sight lines) whose direction lies in that span can cross it. :func:`_edge_spans` computes the spans once per
step; the candidate (ray, edge) and (sight line, edge) pairs then get exactly the float operations of the dense
``B x N x C x E`` test (:func:`_crossings`, ``envs.observations._crossings``), so every distance and every blocked
flag is bit-identical to it (``tests/test_batched_lidar.py``), at about a tenth of the pairs for the four v1 buildings.

Shapes: ``B`` worlds, ``N`` observers, ``M`` obstacles, ``C`` rays.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from sb3_trustcomm.envs.observations import _PARALLEL

__all__ = ["batched_lidar"]


def batched_lidar(
    origins: np.ndarray,
    headings: np.ndarray,
    velocities: np.ndarray,
    obs_pos: np.ndarray,
    obs_heading: np.ndarray,
    obs_vel: np.ndarray,
    half_length: float,
    half_width: float,
    valid: np.ndarray,
    cells: int,
    maximum_range: float,
    occluders: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Raw lidar of ``N`` observers per world.

    :param origins: ``(B, N, 2)``; ``headings (B, N)``; ``velocities (B, N, 2)``
    :param obs_pos: obstacle centres ``(B, M, 2)``; ``obs_heading (B, M)``; ``obs_vel (B, M, 2)``
    :param valid: bool ``(B, N, M)``: obstacle m exists and is not observer n itself
    :param occluders: optional static segments ``(S, 2, 2)`` shared by all worlds
    :return: ``distance (B, N, C)`` in [0, maximum_range] and ``closing_speed (B, N, C)`` [m/s]

    Pairs and (pair, ray) candidates are addressed by flat indices into the ``(B, N, M)`` / ``(B, N, M, C)`` arrays:
    gathers and scatters with several index arrays, and ``np.nonzero`` of a 3-d mask, cost 10-30x a flat ``take``.
    Each cosine and sine is taken once per ray and once per obstacle (they were ~70 ns per element here).
    """
    nb, n, m = valid.shape
    sector = 2 * np.pi / cells
    ray = headings[..., None] + sector * np.arange(cells)  # (B, N, C)
    dcos, dsin = np.cos(ray), np.sin(ray)
    rel = origins[:, :, None, :] - obs_pos[:, None, :, :]  # (B, N, M, 2)
    rel_x, rel_y = rel[..., 0].ravel(), rel[..., 1].ravel()  # flat (b, n, m)
    centre_dist = np.sqrt(rel_x**2 + rel_y**2)
    valid = valid.ravel() & (centre_dist <= maximum_range)

    direction = np.arctan2(-rel_y, -rel_x)  # world-frame direction to each centre
    angle = direction - np.repeat(headings.ravel(), m) + sector / 2
    centre_idx = _mod(np.floor(angle / sector).astype(np.int64), cells)  # the ray nearest to the centre

    # Ray rule (slab test in the obstacle's frame), evaluated only on rays that can hit: seen from beyond
    # ``near = R / sin(sector)`` (R = the rectangle's circumradius), an obstacle spans less than one sector on each
    # side, so only the 3 rays around its centre can meet it; closer obstacles get every ray.
    pairs = np.flatnonzero(valid)  # flat (b, n, m) of the valid pairs
    radius = np.hypot(half_length, half_width)
    near = radius / np.sin(min(sector, np.pi / 2)) + 0.5 if cells > 4 else np.inf
    close = centre_dist[pairs] < near
    far_p, close_p = pairs[~close], pairs[close]
    cf = _mod(centre_idx[far_p][:, None] + np.array([-1, 0, 1]), cells)  # (P_far, 3)
    pair = np.concatenate([np.repeat(far_p, 3), np.repeat(close_p, cells)])  # flat (b, n, m) per candidate
    ray_c = np.concatenate([cf.ravel(), np.tile(np.arange(cells), close_p.size)])
    bn = pair // m  # flat (b, n)
    bm = (bn // n) * m + (pair - bn * m)  # flat (b, m)
    co, so = np.cos(obs_heading).ravel()[bm], np.sin(obs_heading).ravel()[bm]
    rx, ry = rel_x[pair], rel_y[pair]
    ox = rx * co + ry * so
    oy = -rx * so + ry * co
    flat_ray = bn * cells + ray_c  # flat (b, n, c)
    ux, uy = dcos.ravel()[flat_ray], dsin.ravel()[flat_ray]
    dx = ux * co + uy * so
    dy = -ux * so + uy * co
    tiny = 1e-12
    inv_x = 1.0 / np.where(np.abs(dx) < tiny, tiny, dx)
    inv_y = 1.0 / np.where(np.abs(dy) < tiny, tiny, dy)
    tx1, tx2 = (-half_length - ox) * inv_x, (half_length - ox) * inv_x
    ty1, ty2 = (-half_width - oy) * inv_y, (half_width - oy) * inv_y
    t_enter = np.maximum(np.minimum(tx1, tx2), np.minimum(ty1, ty2))
    t_exit = np.minimum(np.maximum(tx1, tx2), np.maximum(ty1, ty2))
    hit = (t_enter <= t_exit) & (t_exit >= 0) & (t_enter <= maximum_range)
    dist = np.full(nb * n * m * cells, np.inf)  # flat (B, N, M, C)
    dist[pair[hit] * cells + ray_c[hit]] = np.maximum(t_enter[hit], 0.0)

    # Centre rule: the sector containing the centre gets centre_distance - WIDTH / 2, unless the sight line to the
    # centre is blocked; only the pairs where that value would lower the ray's distance need the sight test (elsewhere
    # the minimum keeps the ray rule's value either way).
    at = pairs * cells + centre_idx[pairs]
    value = centre_dist[pairs] - half_width
    occ = occluders is not None and len(occluders) > 0
    if occ:
        occluders = np.asarray(occluders, dtype=float)
        spans = _edge_spans(origins, occluders)
        lower = value < dist[at]
        ok = pairs[lower]
        pb, pm = ok // (n * m), ok % m
        pn = (ok // m) % n
        sight = obs_pos.reshape(-1, 2)[pb * m + pm] - origins.reshape(-1, 2)[pb * n + pn]
        seen = ~_sight_blocked(pb, pn, origins.reshape(-1, 2)[pb * n + pn], sight, direction[ok], spans, occluders)
        at, value = at[lower][seen], value[lower][seen]
    dist[at] = np.minimum(dist[at], value)

    dist = dist.reshape(nb, n, m, cells)
    nearest = np.argmin(dist, axis=2)  # (B, N, C)
    best = np.take_along_axis(dist, nearest[:, :, None, :], axis=2)[:, :, 0, :]
    ov = np.take_along_axis(obs_vel[:, None, :, :], nearest[..., None], axis=2)  # (B, N, C, 2)
    rvx = velocities[..., 0:1] - ov[..., 0]
    rvy = velocities[..., 1:2] - ov[..., 1]
    closing = rvx * dcos + rvy * dsin
    seen = best <= maximum_range
    dist_out, speed_out = np.where(seen, best, maximum_range), np.where(seen, closing, 0.0)
    if occ:
        t_occ = _ray_occluder_distance(headings, dcos, dsin, spans, occluders, sector)
        wall = (t_occ < dist_out) & (t_occ <= maximum_range)
        static = velocities[..., 0:1] * dcos + velocities[..., 1:2] * dsin
        dist_out, speed_out = np.where(wall, t_occ, dist_out), np.where(wall, static, speed_out)
    return dist_out, speed_out


def _mod(x: np.ndarray, cells: int) -> np.ndarray:
    """``x % cells`` of int64 ``x`` (a bit mask when ``cells`` is a power of two: the same value, 100x cheaper)."""
    return x & (cells - 1) if cells & (cells - 1) == 0 else x % cells


def _crossings(origins: np.ndarray, dx: np.ndarray, dy: np.ndarray, seg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``envs.observations._crossings`` for rays ``origins (B, N, 2) + t (dx, dy) (B, N, K)`` against ``E`` edges:
    ``t, u (B, N, K, E)`` (``t`` inf for a ray parallel to an edge). The dense reference of the tests below."""
    a, e = seg[:, 0], seg[:, 1] - seg[:, 0]  # (E, 2)
    wx = (a[:, 0] - origins[..., 0, None])[:, :, None, :]  # (B, N, 1, E)
    wy = (a[:, 1] - origins[..., 1, None])[:, :, None, :]
    ddx, ddy = dx[..., None], dy[..., None]  # (B, N, K, 1)
    denom = ddx * e[:, 1] - ddy * e[:, 0]
    parallel = np.abs(denom) < _PARALLEL
    safe = np.where(parallel, 1.0, denom)
    t = (wx * e[:, 1] - wy * e[:, 0]) / safe
    u = (wx * ddy - wy * ddx) / safe
    return np.where(parallel, np.inf, t), u


_ANGLE_MARGIN = 1e-6  # [rad] widening of each edge's angular span: far above the rounding of the exact test
_NEAR_VERTEX = 1e-3  # [m] an edge end this close to an observer: every direction is tested against that edge


class _Spans(NamedTuple):
    """Per ``(B, N, E)`` (observer, edge): ``wx, wy`` observer -> edge start (as :func:`_crossings` computes them),
    ``start`` the world-frame angle in ``[-pi, pi)`` where the edge's span begins, ``width`` its angle ``[0, pi]``,
    ``every`` where the span is not trusted (edge seen almost end-on, or an end at the observer), ``reach`` the
    widened width (``4 pi`` where ``every``)."""

    wx: np.ndarray
    wy: np.ndarray
    start: np.ndarray
    width: np.ndarray
    every: np.ndarray
    reach: np.ndarray


def _edge_spans(origins: np.ndarray, seg: np.ndarray) -> _Spans:
    """Angular spans of the ``E`` edges ``seg (E, 2, 2)`` seen from ``origins (B, N, 2)``."""
    a, e = seg[:, 0], seg[:, 1] - seg[:, 0]
    wx = a[:, 0] - origins[..., 0, None]  # (B, N, E)
    wy = a[:, 1] - origins[..., 1, None]
    vx, vy = wx + e[:, 0], wy + e[:, 1]  # observer -> edge end
    ang_a = np.arctan2(wy, wx)
    arc = np.arctan2(vy, vx) - ang_a  # signed span, wrapped into [-pi, pi]
    arc += np.where(arc > np.pi, -2 * np.pi, 0.0) + np.where(arc < -np.pi, 2 * np.pi, 0.0)
    width = np.abs(arc)
    start = np.where(arc >= 0.0, ang_a, ang_a + arc)
    start += np.where(start < -np.pi, 2 * np.pi, 0.0)
    every = (width > np.pi - _ANGLE_MARGIN) | (np.minimum(wx**2 + wy**2, vx**2 + vy**2) < _NEAR_VERTEX**2)
    return _Spans(wx, wy, start, width, every, np.where(every, 4 * np.pi, width + _ANGLE_MARGIN))


def _ray_occluder_distance(
    headings: np.ndarray, dcos: np.ndarray, dsin: np.ndarray, spans: _Spans, seg: np.ndarray, sector: float
) -> np.ndarray:
    """Distance along each ray ``(B, N, C)`` to the nearest occluder edge (inf where none is crossed): the values of
    ``where(hit(t, u), t, inf).min(-1)`` over :func:`_crossings` for every (ray, edge), computed for the rays inside
    each edge's span (ray ``c`` points at ``heading + c * sector``)."""
    b, n, cells = dcos.shape
    e = seg[:, 1] - seg[:, 0]
    n_edges = e.shape[0]
    start = spans.start - headings[..., None]  # ray frame
    lo = np.ceil((start - _ANGLE_MARGIN) / sector).astype(np.int64)
    hi = np.floor((start + spans.width + _ANGLE_MARGIN) / sector).astype(np.int64)
    count = np.where(spans.every, cells, np.clip(hi - lo + 1, 0, cells)).ravel()
    lo = np.where(spans.every, 0, lo).ravel()
    # candidates, grouped by (b, n, e) = row: rays lo + j (mod C), j < count
    row = np.repeat(np.arange(b * n * n_edges), count)
    ray = _mod(np.arange(row.size) + np.repeat(lo - (np.cumsum(count) - count), count), cells)
    k = row % n_edges
    flat = (row // n_edges) * cells + ray  # flat (b, n, ray)
    ddx, ddy = dcos.reshape(-1)[flat], dsin.reshape(-1)[flat]
    wx, wy = spans.wx.reshape(-1)[row], spans.wy.reshape(-1)[row]
    e0, e1 = e[:, 0][k], e[:, 1][k]
    denom = ddx * e1 - ddy * e0  # the operations of _crossings, in its order
    parallel = np.abs(denom) < _PARALLEL
    safe = np.where(parallel, 1.0, denom)
    t = (wx * e1 - wy * e0) / safe
    u = (wx * ddy - wy * ddx) / safe
    hit = ~parallel & (t >= 0.0) & (u >= 0.0) & (u <= 1.0)
    # nearest crossing per ray (a dense (E, B N C) table to reduce was 3-5x slower at B = 64: its 1 MB fill)
    out = np.full(b * n * cells, np.inf)
    np.minimum.at(out, flat[hit], t[hit])
    return out.reshape(b, n, cells)


def _sight_blocked(
    b: np.ndarray, n: np.ndarray, origins: np.ndarray, off: np.ndarray, phi: np.ndarray, spans: _Spans, seg: np.ndarray
) -> np.ndarray:
    """``envs.observations.sight_blocked`` for ``P`` sight lines ``origins + t off`` (``(P, 2)``, ``t`` in [0, 1]) of
    observers ``(b, n)`` in direction ``phi (P,)`` [rad, world frame]: ``(P,)`` bool, testing only the edges whose span
    contains ``phi``."""
    n_edges = seg.shape[0]
    obs = b * spans.start.shape[1] + n  # flat observer
    rel = phi[:, None] - spans.start.reshape(-1, n_edges)[obs]  # (P, E) in (-2 pi, 2 pi]
    rel += (2 * np.pi) * (rel < -_ANGLE_MARGIN)  # [-margin, 2 pi]: + 2 pi or + 0.0, as np.where(.., 2 pi, 0.0) adds
    cand = (rel <= spans.reach.reshape(-1, n_edges)[obs]) | (rel >= 2 * np.pi - _ANGLE_MARGIN)
    pk = np.flatnonzero(cand)
    p, k = pk // n_edges, pk % n_edges
    a, e = seg[:, 0], seg[:, 1] - seg[:, 0]
    wx, wy = a[k, 0] - origins[p, 0], a[k, 1] - origins[p, 1]  # the operations of _crossings, in its order
    ddx, ddy = off[p, 0], off[p, 1]
    e0, e1 = e[k, 0], e[k, 1]
    denom = ddx * e1 - ddy * e0
    parallel = np.abs(denom) < _PARALLEL
    safe = np.where(parallel, 1.0, denom)
    t = (wx * e1 - wy * e0) / safe
    u = (wx * ddy - wy * ddx) / safe
    blocked = np.zeros(origins.shape[0], dtype=bool)
    blocked[p[~parallel & (t >= 0.0) & (t <= 1.0) & (u >= 0.0) & (u <= 1.0)]] = True
    return blocked
