"""The project's ego-frame lidar (:func:`sb3_trustcomm.envs.observations.lidar_scan`) for B worlds at once.

Same two rules as the gymnasium env's sensor (centre rule: the sector containing an obstacle centre gets
``centre_distance - WIDTH / 2``; ray rule: exact slab distance to the obstacle rectangle), the same per-ray minimum and
the same closing speed ``(v_ego - v_obstacle) . ray``, and the same occluder rules (scenario key ``occluders``, edges
``(E, 2, 2)`` from ``envs.observations.occluder_segments``): a ray that crosses an edge within range reports the
nearest crossing if nothing is nearer, with the closing speed of a static object, and the centre rule is off for an
obstacle whose sight line crosses an edge.

Shapes: ``B`` worlds, ``N`` observers, ``M`` obstacles, ``C`` rays.
"""

from __future__ import annotations

import numpy as np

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
    """
    sector = 2 * np.pi / cells
    ray = headings[..., None] + sector * np.arange(cells)  # (B, N, C)
    dcos, dsin = np.cos(ray), np.sin(ray)
    rel = origins[:, :, None, :] - obs_pos[:, None, :, :]  # (B, N, M, 2)
    centre_dist = np.sqrt(rel[..., 0] ** 2 + rel[..., 1] ** 2)
    valid = valid & (centre_dist <= maximum_range)

    angle = np.arctan2(-rel[..., 1], -rel[..., 0]) - headings[..., None] + sector / 2
    centre_idx = np.floor(angle / sector).astype(np.int64) % cells  # (B, N, M): the ray nearest to the centre

    # Ray rule (slab test in the obstacle's frame), evaluated only on rays that can hit: seen from beyond
    # ``near = R / sin(sector)`` (R = the rectangle's circumradius), an obstacle spans less than one sector on each
    # side, so only the 3 rays around its centre can meet it; closer obstacles get every ray.
    b, n, m = np.nonzero(valid)
    radius = np.hypot(half_length, half_width)
    near = radius / np.sin(min(sector, np.pi / 2)) + 0.5 if cells > 4 else np.inf
    close = centre_dist[b, n, m] < near
    offsets = np.array([-1, 0, 1])
    cf = (centre_idx[b[~close], n[~close], m[~close]][:, None] + offsets) % cells  # (P_far, 3)
    pair = np.concatenate([np.repeat(np.nonzero(~close)[0], 3), np.repeat(np.nonzero(close)[0], cells)])
    ray_c = np.concatenate([cf.ravel(), np.tile(np.arange(cells), int(close.sum()))])
    pb, pn, pm = b[pair], n[pair], m[pair]
    co, so = np.cos(obs_heading[pb, pm]), np.sin(obs_heading[pb, pm])
    rx, ry = rel[pb, pn, pm, 0], rel[pb, pn, pm, 1]
    ox = rx * co + ry * so
    oy = -rx * so + ry * co
    ux, uy = dcos[pb, pn, ray_c], dsin[pb, pn, ray_c]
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
    dist = np.full((*valid.shape, cells), np.inf)  # (B, N, M, C)
    dist[pb[hit], pn[hit], pm[hit], ray_c[hit]] = np.maximum(t_enter[hit], 0.0)

    # Centre rule: the sector containing the centre gets centre_distance - WIDTH / 2.
    occ = occluders is not None and len(occluders) > 0
    if occ:
        occluders = np.asarray(occluders, dtype=float)
        centre_ok = valid & ~_sight_blocked(origins, obs_pos, occluders)
    else:
        centre_ok = valid
    b, n, m = np.nonzero(centre_ok)
    ci = centre_idx[b, n, m]
    dist[b, n, m, ci] = np.minimum(dist[b, n, m, ci], centre_dist[b, n, m] - half_width)

    nearest = np.argmin(dist, axis=2)  # (B, N, C)
    best = np.take_along_axis(dist, nearest[:, :, None, :], axis=2)[:, :, 0, :]
    ov = np.take_along_axis(obs_vel[:, None, :, :], nearest[..., None], axis=2)  # (B, N, C, 2)
    rvx = velocities[..., 0:1] - ov[..., 0]
    rvy = velocities[..., 1:2] - ov[..., 1]
    closing = rvx * dcos + rvy * dsin
    seen = best <= maximum_range
    dist_out, speed_out = np.where(seen, best, maximum_range), np.where(seen, closing, 0.0)
    if occ:
        t, u = _crossings(origins, dcos, dsin, occluders)
        t_occ = np.where((t >= 0.0) & (u >= 0.0) & (u <= 1.0), t, np.inf).min(axis=-1)
        wall = (t_occ < dist_out) & (t_occ <= maximum_range)
        static = velocities[..., 0:1] * dcos + velocities[..., 1:2] * dsin
        dist_out, speed_out = np.where(wall, t_occ, dist_out), np.where(wall, static, speed_out)
    return dist_out, speed_out


def _crossings(origins: np.ndarray, dx: np.ndarray, dy: np.ndarray, seg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``envs.observations._crossings`` for rays ``origins (B, N, 2) + t (dx, dy) (B, N, K)`` against ``E`` edges:
    ``t, u (B, N, K, E)`` (``t`` inf for a ray parallel to an edge)."""
    a, e = seg[:, 0], seg[:, 1] - seg[:, 0]  # (E, 2)
    wx = (a[:, 0] - origins[..., 0, None])[:, :, None, :]  # (B, N, 1, E)
    wy = (a[:, 1] - origins[..., 1, None])[:, :, None, :]
    ddx, ddy = dx[..., None], dy[..., None]  # (B, N, K, 1)
    denom = ddx * e[:, 1] - ddy * e[:, 0]
    parallel = np.abs(denom) < 1e-12
    safe = np.where(parallel, 1.0, denom)
    t = (wx * e[:, 1] - wy * e[:, 0]) / safe
    u = (wx * ddy - wy * ddx) / safe
    return np.where(parallel, np.inf, t), u


def _sight_blocked(origins: np.ndarray, targets: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """``envs.observations.sight_blocked`` per world: ``origins (B, N, 2)``, ``targets (B, M, 2)`` -> ``(B, N, M)``."""
    off = targets[:, None, :, :] - origins[:, :, None, :]  # (B, N, M, 2)
    t, u = _crossings(origins, off[..., 0], off[..., 1], seg)
    return ((t >= 0.0) & (t <= 1.0) & (u >= 0.0) & (u <= 1.0)).any(axis=-1)
