"""The project's ego-frame lidar (:func:`sb3_trustcomm.envs.observations.lidar_scan`) for B worlds at once.

Same two rules as the gymnasium env's sensor (centre rule: the sector containing an obstacle centre gets
``centre_distance - WIDTH / 2``; ray rule: exact slab distance to the obstacle rectangle), the same per-ray minimum and
the same closing speed ``(v_ego - v_obstacle) . ray``. Static occluders, given as segments ``(S, 2, 2)``, block rays:
a ray stops at the first segment it crosses and reports that distance with the closing speed of a static object.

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

    co, so = np.cos(obs_heading)[:, None, :, None], np.sin(obs_heading)[:, None, :, None]  # (B, 1, M, 1)
    ox = (rel[..., 0] * co[..., 0] + rel[..., 1] * so[..., 0])[..., None]  # (B, N, M, 1)
    oy = (-rel[..., 0] * so[..., 0] + rel[..., 1] * co[..., 0])[..., None]
    dx = dcos[:, :, None, :] * co + dsin[:, :, None, :] * so  # (B, N, M, C)
    dy = -dcos[:, :, None, :] * so + dsin[:, :, None, :] * co
    tiny = 1e-12
    inv_x = 1.0 / np.where(np.abs(dx) < tiny, tiny, dx)
    inv_y = 1.0 / np.where(np.abs(dy) < tiny, tiny, dy)
    tx1, tx2 = (-half_length - ox) * inv_x, (half_length - ox) * inv_x
    ty1, ty2 = (-half_width - oy) * inv_y, (half_width - oy) * inv_y
    t_enter = np.maximum(np.minimum(tx1, tx2), np.minimum(ty1, ty2))
    t_exit = np.minimum(np.maximum(tx1, tx2), np.maximum(ty1, ty2))
    hit = (t_enter <= t_exit) & (t_exit >= 0) & (t_enter <= maximum_range) & valid[..., None]
    dist = np.where(hit, np.maximum(t_enter, 0.0), np.inf)

    angle = np.arctan2(-rel[..., 1], -rel[..., 0]) - headings[..., None] + sector / 2
    centre_idx = np.floor(angle / sector).astype(np.int64) % cells  # (B, N, M)
    centre_d = np.where(valid, centre_dist - half_width, np.inf)
    in_sector = centre_idx[..., None] == np.arange(cells)
    dist = np.where(in_sector, np.minimum(dist, centre_d[..., None]), dist)

    nearest = np.argmin(dist, axis=2)  # (B, N, C)
    best = np.take_along_axis(dist, nearest[:, :, None, :], axis=2)[:, :, 0, :]
    ov = np.take_along_axis(obs_vel[:, None, :, :], nearest[..., None], axis=2)  # (B, N, C, 2)
    rvx = velocities[..., 0:1] - ov[..., 0]
    rvy = velocities[..., 1:2] - ov[..., 1]
    closing = rvx * dcos + rvy * dsin
    if occluders is not None and len(occluders):
        t_occ = _segment_hits(origins, dcos, dsin, np.asarray(occluders, dtype=float), maximum_range)
        blocked = t_occ < best
        best = np.where(blocked, t_occ, best)
        closing = np.where(blocked, velocities[..., 0:1] * dcos + velocities[..., 1:2] * dsin, closing)
    seen = best <= maximum_range
    return np.where(seen, best, maximum_range), np.where(seen, closing, 0.0)


def _segment_hits(origins: np.ndarray, dcos: np.ndarray, dsin: np.ndarray, seg: np.ndarray, rmax: float) -> np.ndarray:
    """Distance along each ray ``(B, N, C)`` to the first of ``S`` segments it crosses (inf if none within range)."""
    a, e = seg[:, 0], seg[:, 1] - seg[:, 0]  # (S, 2)
    qx = a[:, 0] - origins[..., 0, None]  # (B, N, S)
    qy = a[:, 1] - origins[..., 1, None]
    dxx, dyy = dcos[..., None], dsin[..., None]  # (B, N, C, 1)
    denom = dxx * e[:, 1] - dyy * e[:, 0]  # (B, N, C, S)
    safe = np.where(np.abs(denom) < 1e-12, np.nan, denom)
    t = (qx[:, :, None, :] * e[:, 1] - qy[:, :, None, :] * e[:, 0]) / safe
    u = (qx[:, :, None, :] * dyy - qy[:, :, None, :] * dxx) / safe
    ok = (t >= 0) & (t <= rmax) & (u >= 0) & (u <= 1)
    return np.where(ok, t, np.inf).min(axis=-1)
