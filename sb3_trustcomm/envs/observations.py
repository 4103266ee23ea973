"""Ego-frame 360 degree LiDAR, vectorised with numpy over all observers and all obstacles at once.

Semantics follow highway-env's ``LidarObservation`` (same sectors, same two detection rules) but in the *observer's
frame*: ray ``c`` points at angle ``heading + c * 2 pi / cells`` (ray 0 = straight ahead, counter-clockwise), whereas the
stock lidar is world-frame.

For every obstacle (solid vehicle or object other than the observer) whose centre is within ``maximum_range``:

1. *centre rule*: the sector containing the obstacle centre gets ``centre_distance - WIDTH / 2`` (so a car between two
   rays is still seen);
2. *ray rule*: every ray that hits the obstacle's rectangle within range gets the exact ray-rectangle distance
   (slab test, clipped at 0 when the observer overlaps the obstacle).

Each ray keeps the minimum distance over obstacles (a crude occlusion) and the closing speed of that nearest obstacle,
``(v_ego - v_obstacle) . ray_direction`` (positive when the gap shrinks). Output per observer: ``(cells, 2)`` =
``[distance / maximum_range, clip(closing_speed / closing_speed_scale, -1, 1)]``; 1.0 distance and 0 speed = free.

*Static occluders* (buildings, the scenario config key ``occluders``: a list of polygons, each a list of ``(x, y)``
world-frame vertices in metres, in order, either orientation, at least 3, closed implicitly) block the rays:

3. every ray that crosses an occluder edge within range gets the distance to the nearest crossing if nothing is
   nearer, with the closing speed of a static obstacle, ``v_ego . ray_direction``; anything behind it along that ray
   is not seen (the per-ray minimum);
4. the centre rule only applies when the straight sight line from the observer to the obstacle centre crosses no
   occluder edge (a car whose centre is hidden can still be seen by the rays that reach its visible part).

Occluders are packed once into edge segments ``(E, 2, 2)`` by :func:`occluder_segments`; with no occluder the scan is
exactly the occluder-free one (same floats), so scenarios without occluders are unchanged.

Cost: one call for 8 observers x 25 obstacles x 16 rays is ~0.1 ms (stock: 2-4 ms per observer).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from gymnasium import spaces
from highway_env.envs.common.observation import ObservationType

if TYPE_CHECKING:
    from highway_env.envs.common.abstract import AbstractEnv
    from highway_env.vehicle.kinematics import Vehicle

__all__ = [
    "EgoLidarObservation",
    "MultiAgentLidarObservation",
    "lidar_nearest",
    "lidar_scan",
    "obstacle_arrays",
    "occluder_ray_distances",
    "occluder_segments",
    "sight_blocked",
]

_PARALLEL = 1e-12  # |cross(ray, edge)| below this: the ray runs along the edge line and does not cross it


def occluder_segments(polygons: Any) -> np.ndarray:
    """Edge segments of occluder polygons, shape ``(E, 2, 2)`` = ``[[x0, y0], [x1, y1]]`` per edge (E = total vertices).

    :param polygons: sequence of polygons, each a sequence of ``(x, y)`` world-frame vertices [m] (closed implicitly);
        ``None`` or empty gives ``(0, 2, 2)``
    """
    edges = []
    for polygon in polygons or ():
        vertices = np.asarray(polygon, dtype=float).reshape(-1, 2)
        edges.append(np.stack([vertices, np.roll(vertices, -1, axis=0)], axis=1))
    return np.concatenate(edges, axis=0) if edges else np.zeros((0, 2, 2))


def _crossings(origins: np.ndarray, directions: np.ndarray, segments: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ray parameters ``t (N, K, E)`` and edge parameters ``u (N, K, E)`` of ``origin + t * direction`` against every
    edge ``a + u (b - a)``; ``t`` is inf where the ray is parallel to the edge. ``directions``: ``(N, K, 2)``."""
    a = segments[:, 0]  # (E, 2)
    e = segments[:, 1] - a  # (E, 2)
    d = directions[:, :, None, :]  # (N, K, 1, 2)
    w = a[None, None] - origins[:, None, None, :]  # (N, 1, E, 2): from the origin to the edge start
    denom = d[..., 0] * e[..., 1] - d[..., 1] * e[..., 0]  # cross(d, e), (N, K, E)
    parallel = np.abs(denom) < _PARALLEL
    safe = np.where(parallel, 1.0, denom)
    t = (w[..., 0] * e[..., 1] - w[..., 1] * e[..., 0]) / safe  # cross(w, e) / cross(d, e)
    u = (w[..., 0] * d[..., 1] - w[..., 1] * d[..., 0]) / safe  # cross(w, d) / cross(d, e)
    return np.where(parallel, np.inf, t), u


def occluder_ray_distances(origins: np.ndarray, directions: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Distance along each ray to the nearest occluder edge, shape ``(N, K)`` (inf where no edge is crossed).

    :param origins: ``(N, 2)`` ray origins [m]
    :param directions: ``(N, K, 2)`` unit ray directions
    :param segments: ``(E, 2, 2)`` occluder edges (:func:`occluder_segments`)
    """
    n, k = directions.shape[:2]
    if segments.shape[0] == 0:
        return np.full((n, k), np.inf)
    t, u = _crossings(origins, directions, segments)
    hit = (t >= 0.0) & (u >= 0.0) & (u <= 1.0)
    return np.where(hit, t, np.inf).min(axis=-1)


def sight_blocked(origins: np.ndarray, targets: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Whether the straight sight line from each origin to each target crosses an occluder edge, bool ``(N, M)``.

    :param origins: ``(N, 2)`` [m]; :param targets: ``(M, 2)`` [m]; :param segments: ``(E, 2, 2)``
    """
    n, m = origins.shape[0], targets.shape[0]
    if segments.shape[0] == 0 or n == 0 or m == 0:
        return np.zeros((n, m), dtype=bool)
    offsets = targets[None, :, :] - origins[:, None, :]  # (N, M, 2): t = 1 at the target
    t, u = _crossings(origins, offsets, segments)
    return ((t >= 0.0) & (t <= 1.0) & (u >= 0.0) & (u <= 1.0)).any(axis=-1)


def obstacle_arrays(obstacles: list[Any]) -> tuple[np.ndarray, ...]:
    """Pack road obstacles into arrays.

    :return: ``positions (M, 2)``, ``headings (M,)``, ``velocities (M, 2)``, ``half_lengths (M,)``, ``half_widths (M,)``
    """
    m = len(obstacles)
    pos = np.empty((m, 2))
    head = np.empty(m)
    vel = np.empty((m, 2))
    size = np.empty((m, 2))
    for k, o in enumerate(obstacles):
        pos[k] = o.position
        head[k] = o.heading
        vel[k] = o.velocity
        size[k, 0] = o.LENGTH
        size[k, 1] = o.WIDTH
    return pos, head, vel, 0.5 * size[:, 0], 0.5 * size[:, 1]


def lidar_scan(
    origins: np.ndarray,
    headings: np.ndarray,
    velocities: np.ndarray,
    obs_pos: np.ndarray,
    obs_heading: np.ndarray,
    obs_vel: np.ndarray,
    obs_half_length: np.ndarray,
    obs_half_width: np.ndarray,
    cells: int,
    maximum_range: float,
    exclude: np.ndarray | None = None,
    occluders: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Raw (unnormalised) ego-frame lidar for N observers against M obstacles (:func:`lidar_nearest` without the
    ``nearest`` output).

    :param origins: observer positions ``(N, 2)``
    :param headings: observer headings ``(N,)`` [rad]
    :param velocities: observer velocities ``(N, 2)``
    :param obs_pos: obstacle centres ``(M, 2)``; the other ``obs_*`` arrays are ``(M,)`` / ``(M, 2)``
    :param cells: number of rays
    :param maximum_range: range [m]
    :param exclude: bool ``(N, M)``, True where obstacle m must be ignored by observer n (itself)
    :param occluders: static occluder edges ``(E, 2, 2)`` (:func:`occluder_segments`); None or empty: none
    :return: ``distance (N, cells)`` in [0, maximum_range] and ``closing_speed (N, cells)`` [m/s]
    """
    dist, speed, _ = lidar_nearest(
        origins, headings, velocities, obs_pos, obs_heading, obs_vel, obs_half_length, obs_half_width,
        cells, maximum_range, exclude, occluders,
    )  # fmt: skip
    return dist, speed


def lidar_nearest(
    origins: np.ndarray,
    headings: np.ndarray,
    velocities: np.ndarray,
    obs_pos: np.ndarray,
    obs_heading: np.ndarray,
    obs_vel: np.ndarray,
    obs_half_length: np.ndarray,
    obs_half_width: np.ndarray,
    cells: int,
    maximum_range: float,
    exclude: np.ndarray | None = None,
    occluders: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Raw (unnormalised) ego-frame lidar for N observers against M obstacles, with the obstacle each ray shows.

    :param origins: observer positions ``(N, 2)``
    :param headings: observer headings ``(N,)`` [rad]
    :param velocities: observer velocities ``(N, 2)``
    :param obs_pos: obstacle centres ``(M, 2)``; the other ``obs_*`` arrays are ``(M,)`` / ``(M, 2)``
    :param cells: number of rays
    :param maximum_range: range [m]
    :param exclude: bool ``(N, M)``, True where obstacle m must be ignored by observer n (itself)
    :param occluders: static occluder edges ``(E, 2, 2)`` (:func:`occluder_segments`); None or empty: none
    :return: ``distance (N, cells)`` in [0, maximum_range], ``closing_speed (N, cells)`` [m/s] and ``nearest
        (N, cells)`` int: the obstacle each ray shows (-1: nothing or an occluder)
    """
    n, m = origins.shape[0], obs_pos.shape[0]
    if occluders is not None and occluders.shape[0] > 0 and n > 0:
        return _occluded_scan(
            origins, headings, velocities, obs_pos, obs_heading, obs_vel, obs_half_length, obs_half_width,
            cells, maximum_range, exclude, occluders,
        )  # fmt: skip
    if n == 0 or m == 0:
        return np.full((n, cells), float(maximum_range)), np.zeros((n, cells)), np.full((n, cells), -1, dtype=np.int64)
    dirs = _ray_directions(headings, cells)
    return _obstacle_scan(
        origins, headings, velocities, obs_pos, obs_heading, obs_vel, obs_half_length, obs_half_width,
        cells, maximum_range, exclude, dirs, None,
    )  # fmt: skip


def _ray_directions(headings: np.ndarray, cells: int) -> np.ndarray:
    """Unit ray directions ``(N, cells, 2)``: ray ``c`` at ``heading + c * 2 pi / cells``."""
    ray_angles = headings[:, None] + (2 * np.pi / cells) * np.arange(cells)[None, :]  # (N, C)
    return np.stack([np.cos(ray_angles), np.sin(ray_angles)], axis=-1)


def _occluded_scan(
    origins: np.ndarray,
    headings: np.ndarray,
    velocities: np.ndarray,
    obs_pos: np.ndarray,
    obs_heading: np.ndarray,
    obs_vel: np.ndarray,
    obs_half_length: np.ndarray,
    obs_half_width: np.ndarray,
    cells: int,
    maximum_range: float,
    exclude: np.ndarray | None,
    occluders: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`lidar_nearest` with occluders (rules 3 and 4 of the module doc)."""
    dirs = _ray_directions(headings, cells)
    occ = occluder_ray_distances(origins, dirs, occluders)  # (N, C), inf = no occluder on the ray
    if obs_pos.shape[0] > 0:
        hidden = sight_blocked(origins, obs_pos, occluders)  # (N, M): centre rule off
        dist, speed, nearest = _obstacle_scan(
            origins, headings, velocities, obs_pos, obs_heading, obs_vel, obs_half_length, obs_half_width,
            cells, maximum_range, exclude, dirs, hidden,
        )  # fmt: skip
    else:
        dist = np.full(occ.shape, float(maximum_range))
        speed = np.zeros(occ.shape)
        nearest = np.full(occ.shape, -1, dtype=np.int64)
    wall = (occ < dist) & (occ <= maximum_range)
    static_closing = np.einsum("nk,nck->nc", velocities, dirs)  # a static obstacle: v_ego . ray
    return np.where(wall, occ, dist), np.where(wall, static_closing, speed), np.where(wall, -1, nearest)


def _obstacle_scan(
    origins: np.ndarray,
    headings: np.ndarray,
    velocities: np.ndarray,
    obs_pos: np.ndarray,
    obs_heading: np.ndarray,
    obs_vel: np.ndarray,
    obs_half_length: np.ndarray,
    obs_half_width: np.ndarray,
    cells: int,
    maximum_range: float,
    exclude: np.ndarray | None,
    dirs: np.ndarray,
    centre_hidden: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rules 1 and 2 against vehicles/objects; ``centre_hidden (N, M)`` switches the centre rule off per pair."""
    sector = 2 * np.pi / cells

    rel = origins[:, None, :] - obs_pos[None, :, :]  # (N, M, 2): observer relative to obstacle centre
    centre_dist = np.sqrt(np.einsum("nmk,nmk->nm", rel, rel))  # (N, M)
    valid = centre_dist <= maximum_range
    if exclude is not None:
        valid &= ~exclude

    # Ray rule: slab test in each obstacle's frame.
    cos_o, sin_o = np.cos(obs_heading), np.sin(obs_heading)
    ox = rel[..., 0] * cos_o + rel[..., 1] * sin_o  # (N, M)
    oy = -rel[..., 0] * sin_o + rel[..., 1] * cos_o
    dx = dirs[:, None, :, 0] * cos_o[None, :, None] + dirs[:, None, :, 1] * sin_o[None, :, None]  # (N, M, C)
    dy = -dirs[:, None, :, 0] * sin_o[None, :, None] + dirs[:, None, :, 1] * cos_o[None, :, None]
    tiny = 1e-12
    dx = np.where(np.abs(dx) < tiny, tiny, dx)
    dy = np.where(np.abs(dy) < tiny, tiny, dy)
    a = obs_half_length[None, :, None]
    b = obs_half_width[None, :, None]
    tx1 = (-a - ox[..., None]) / dx
    tx2 = (a - ox[..., None]) / dx
    ty1 = (-b - oy[..., None]) / dy
    ty2 = (b - oy[..., None]) / dy
    t_enter = np.maximum(np.minimum(tx1, tx2), np.minimum(ty1, ty2))
    t_exit = np.minimum(np.maximum(tx1, tx2), np.maximum(ty1, ty2))
    hit = (t_enter <= t_exit) & (t_exit >= 0) & (t_enter <= maximum_range) & valid[..., None]
    dist = np.where(hit, np.maximum(t_enter, 0.0), np.inf)  # (N, M, C)

    # Centre rule: the sector containing the centre gets centre_distance - WIDTH / 2.
    to_obs = -rel
    centre_angle = np.arctan2(to_obs[..., 1], to_obs[..., 0]) - headings[:, None] + sector / 2
    centre_idx = np.floor(centre_angle / sector).astype(np.int64) % cells  # (N, M)
    centre_ok = valid if centre_hidden is None else valid & ~centre_hidden
    centre_d = np.where(centre_ok, centre_dist - obs_half_width[None, :], np.inf)
    ni, mi = np.nonzero(centre_ok)
    ci = centre_idx[ni, mi]
    dist[ni, mi, ci] = np.minimum(dist[ni, mi, ci], centre_d[ni, mi])

    nearest = np.argmin(dist, axis=1)  # (N, C)
    best = np.take_along_axis(dist, nearest[:, None, :], axis=1)[:, 0, :]  # (N, C)
    seen = best <= maximum_range
    rel_v = velocities[:, None, :] - obs_vel[nearest]  # (N, C, 2): v_ego - v_obstacle
    closing = np.einsum("nck,nck->nc", rel_v, dirs)
    dist_out = np.where(seen, best, maximum_range)
    speed_out = np.where(seen, closing, 0.0)
    return dist_out, speed_out, np.where(seen, nearest, -1)


class MultiAgentLidarObservation(ObservationType):
    """Per-agent observation of every controlled vehicle, shape ``(N, cells * 2 + F)``, float32 in [-1, 1].

    Row ``i`` = flattened ``(cells, 2)`` ego-frame lidar (normalised distance, closing speed) followed by the ``F`` ego
    features from ``env.ego_features(i, vehicle)`` (``F = env.n_ego_features``). Rows of dead agents
    (``env.agent_alive[i]`` False) are zeros.

    :param cells: number of rays (16 default)
    :param maximum_range: lidar range [m] (80 default, the paper's setting)
    :param closing_speed_scale: closing speeds are divided by this [m/s] and clipped to [-1, 1]
    :param occluders: static occluder polygons (lists of ``(x, y)`` world vertices [m]) that block the rays
    """

    def __init__(
        self,
        env: AbstractEnv,
        cells: int = 16,
        maximum_range: float = 80.0,
        closing_speed_scale: float = 20.0,
        occluders: Any = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(env, **kwargs)
        self.cells = int(cells)
        self.maximum_range = float(maximum_range)
        self.closing_speed_scale = float(closing_speed_scale)
        self.occluder_edges = occluder_segments(occluders)

    @property
    def obs_dim(self) -> int:
        return 2 * self.cells + int(getattr(self.env, "n_ego_features", 0))

    def space(self) -> spaces.Box:
        n = max(len(self.env.controlled_vehicles), 1)
        return spaces.Box(low=-1.0, high=1.0, shape=(n, self.obs_dim), dtype=np.float32)

    def _raw(self, observers: list[Vehicle]) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[Any]]:
        """Unnormalised ``distance, closing_speed, nearest`` ``(k, cells)`` and the obstacle list ``nearest`` indexes."""
        road = self.env.road
        obstacles = [o for o in road.vehicles if o.solid] + [o for o in road.objects if o.solid]
        k = len(observers)
        origins = np.array([v.position for v in observers], dtype=float).reshape(k, 2)
        headings = np.array([v.heading for v in observers], dtype=float)
        velocities = np.array([v.velocity for v in observers], dtype=float).reshape(k, 2)
        pos, head, vel, hl, hw = obstacle_arrays(obstacles)
        ids = np.array([id(o) for o in obstacles], dtype=np.int64)
        exclude = np.array([id(v) for v in observers], dtype=np.int64)[:, None] == ids[None, :]
        dist, closing, nearest = lidar_nearest(
            origins, headings, velocities, pos, head, vel, hl, hw, self.cells, self.maximum_range, exclude,
            self.occluder_edges,
        )  # fmt: skip
        return dist, closing, nearest, obstacles

    def visible(self, observers: list[Vehicle]) -> list[list[Any]]:
        """For each observer, the obstacles (vehicles / objects) its lidar shows: nearest on at least one ray."""
        if not observers:
            return []
        _, _, nearest, obstacles = self._raw(observers)
        return [[obstacles[m] for m in np.unique(row[row >= 0])] for row in nearest]

    def lidar(self, observers: list[Vehicle]) -> np.ndarray:
        """Normalised lidar for the given observers, shape ``(len(observers), cells, 2)`` float32."""
        k = len(observers)
        if k == 0:
            return np.zeros((0, self.cells, 2), dtype=np.float32)
        dist, closing, _, _ = self._raw(observers)
        out = np.empty((k, self.cells, 2), dtype=np.float32)
        out[..., 0] = dist / self.maximum_range
        out[..., 1] = np.clip(closing / self.closing_speed_scale, -1.0, 1.0)
        return out

    def observe(self) -> np.ndarray:
        vehicles = self.env.controlled_vehicles
        n = len(vehicles)
        alive = getattr(self.env, "agent_alive", None)
        idx = [i for i in range(n) if alive is None or alive[i]]
        out = np.zeros((max(n, 1), self.obs_dim), dtype=np.float32)
        if idx:
            scans = self.lidar([vehicles[i] for i in idx])
            out[idx, : 2 * self.cells] = scans.reshape(len(idx), -1)
            if self.obs_dim > 2 * self.cells:
                for i in idx:
                    out[i, 2 * self.cells :] = self.env.ego_features(i, vehicles[i])
                np.clip(out, -1.0, 1.0, out=out)
        return out


class EgoLidarObservation(MultiAgentLidarObservation):
    """Single-observer ego-frame lidar, shape ``(cells, 2)`` (the observer defaults to ``env.vehicle``)."""

    def space(self) -> spaces.Box:
        return spaces.Box(low=-1.0, high=1.0, shape=(self.cells, 2), dtype=np.float32)

    def observe(self) -> np.ndarray:
        if self.observer_vehicle is None:
            return np.ones((self.cells, 2), dtype=np.float32) * np.array([1.0, 0.0], dtype=np.float32)
        return self.lidar([self.observer_vehicle])[0]
