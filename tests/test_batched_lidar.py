"""The batched lidar's occluder tests against the dense reference (every ray x every edge) and the gymnasium sensor.

:func:`sb3_trustcomm.batched.lidar._ray_occluder_distance` and ``_sight_blocked`` test only the (ray, edge) and
(sight line, edge) pairs inside each edge's angular span; they must give exactly the dense test's values, including
the awkward cases: observers on an edge's line, at or next to a vertex, rays through a vertex, non-convex polygons.
"""

from __future__ import annotations

import numpy as np
import pytest

from sb3_trustcomm.batched.lidar import _crossings, _edge_spans, _ray_occluder_distance, _sight_blocked, batched_lidar
from sb3_trustcomm.envs.observations import lidar_scan, occluder_segments
from sb3_trustcomm.envs.scenarios.intersection_v1 import corner_buildings

POLYGONS = {
    "v1 buildings": corner_buildings(7.0, 40.0),
    "triangle + non-convex": [[(0, 0), (30, 5), (10, 25)], [(-40, -40), (-10, -40), (-10, -10), (-25, -25), (-40, -10)]],
}


def _awkward_origins(seg: np.ndarray, rng: np.random.Generator, k: int) -> np.ndarray:
    """Uniform points plus points on edge lines (inside and beyond the edge), at vertices and 1e-4 m from them."""
    a, b = seg[:, 0], seg[:, 1]
    e = rng.integers(0, len(seg), size=k)
    s = rng.choice([-0.7, 0.0, 0.3, 1.0, 1.5], size=k)
    pts = [
        rng.uniform(-90, 90, size=(k, 2)),
        a[e] + s[:, None] * (b[e] - a[e]),
        a[e] + rng.normal(size=(k, 2)) * 1e-4,
        a[e],
    ]
    return np.concatenate(pts)


def _dense_distance(origins, headings, cells, seg):
    ray = headings[..., None] + 2 * np.pi / cells * np.arange(cells)
    t, u = _crossings(origins, np.cos(ray), np.sin(ray), seg)
    return np.where((t >= 0.0) & (u >= 0.0) & (u <= 1.0), t, np.inf).min(axis=-1)


@pytest.mark.parametrize("name", list(POLYGONS))
@pytest.mark.parametrize("cells", [16, 7, 1, 90])
def test_ray_distances_equal_the_dense_test(name, cells):
    seg = occluder_segments(POLYGONS[name])
    rng = np.random.default_rng(cells)
    origins = _awkward_origins(seg, rng, 40).reshape(8, -1, 2)  # (B, N, 2)
    headings = rng.uniform(-np.pi, np.pi, size=origins.shape[:2])
    # a ray of each of the first observers passes exactly through a vertex
    vertex = seg[rng.integers(0, len(seg), size=origins.shape[1]), 0]
    headings[0] = np.arctan2(vertex[:, 1] - origins[0, :, 1], vertex[:, 0] - origins[0, :, 0])
    sector = 2 * np.pi / cells
    ray = headings[..., None] + sector * np.arange(cells)
    got = _ray_occluder_distance(headings, np.cos(ray), np.sin(ray), _edge_spans(origins, seg), seg, sector)
    expected = _dense_distance(origins, headings, cells, seg)
    assert np.isfinite(expected).mean() > 0.2  # the rays do meet the buildings
    assert np.array_equal(got, expected)


@pytest.mark.parametrize("name", list(POLYGONS))
def test_sight_lines_equal_the_dense_test(name):
    seg = occluder_segments(POLYGONS[name])
    rng = np.random.default_rng(7)
    origins = _awkward_origins(seg, rng, 30).reshape(6, -1, 2)  # (B, N, 2)
    targets = np.concatenate([rng.uniform(-90, 90, size=(6, 12, 2)), seg[None, :6, 0].repeat(6, 0)], axis=1)
    off = targets[:, None, :, :] - origins[:, :, None, :]  # (B, N, M, 2)
    t, u = _crossings(origins, off[..., 0], off[..., 1], seg)
    expected = ((t >= 0.0) & (t <= 1.0) & (u >= 0.0) & (u <= 1.0)).any(axis=-1)
    b, n, m = np.nonzero(np.ones(expected.shape, dtype=bool))
    phi = np.arctan2(off[b, n, m, 1], off[b, n, m, 0])
    got = _sight_blocked(b, n, origins[b, n], off[b, n, m], phi, _edge_spans(origins, seg), seg)
    assert 0.05 < expected.mean() < 0.95
    assert np.array_equal(got, expected[b, n, m])


def test_batched_lidar_matches_the_gymnasium_sensor_with_buildings():
    """Per world, :func:`batched_lidar` equals ``envs.observations.lidar_scan`` (the highway-env backend's sensor)."""
    seg = occluder_segments(POLYGONS["v1 buildings"])
    rng = np.random.default_rng(3)
    b, n, m = 16, 4, 10
    lanes = rng.choice([-4.0, 4.0], size=(b, m)), rng.uniform(-80, 80, size=(b, m))  # on the cross-shaped roads
    along_x = rng.uniform(size=(b, m)) < 0.5
    pos = np.stack([np.where(along_x, lanes[1], lanes[0]), np.where(along_x, lanes[0], lanes[1])], axis=-1)
    head = rng.uniform(-np.pi, np.pi, size=(b, m))
    vel = rng.uniform(0, 10, size=(b, m, 1)) * np.stack([np.cos(head), np.sin(head)], axis=-1)
    valid = rng.uniform(size=(b, n, m)) < 0.9
    valid[:, np.arange(n), np.arange(n)] = False
    dist, speed = batched_lidar(pos[:, :n], head[:, :n], vel[:, :n], pos, head, vel, 2.5, 1.0, valid, 16, 80.0, seg)
    walls = 0
    for w in range(b):
        ref_d, ref_s = lidar_scan(
            pos[w, :n], head[w, :n], vel[w, :n], pos[w], head[w], vel[w], np.full(m, 2.5), np.full(m, 1.0),
            16, 80.0, exclude=~valid[w], occluders=seg,
        )  # fmt: skip
        np.testing.assert_allclose(dist[w], ref_d, rtol=0, atol=1e-9)
        np.testing.assert_allclose(speed[w], ref_s, rtol=0, atol=1e-9)
        walls += int((ref_d < 80.0).sum())
    assert walls > 0
