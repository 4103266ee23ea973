"""Scenarios v1 (issue 9): occluders block the lidar, no wreck survives a step, frequency errors, v1 config contract."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from highway_env.vehicle.kinematics import Vehicle

import sb3_trustcomm.envs  # noqa: F401  (registers the ids)
from sb3_trustcomm.envs import ConfigError, IntersectionScenario, IntersectionV1Scenario, lidar_scan
from sb3_trustcomm.envs.actions import ACTION_INDEX
from sb3_trustcomm.envs.observations import occluder_segments, sight_blocked
from sb3_trustcomm.envs.scenarios.intersection_v1 import corner_buildings

IDLE = ACTION_INDEX["IDLE"]


# ---------------------------------------------------------------- occluded lidar, unit level
def _reference_occluded(origin, heading, velocity, obstacles, polygons, cells, rng_max):
    """Per-ray loop: nearest of (vehicle rays, visible vehicle centres, occluder edges), edges intersected by hand."""
    sector = 2 * np.pi / cells
    dist = np.full(cells, rng_max)
    speed = np.zeros(cells)
    edges = [(np.asarray(p[k], float), np.asarray(p[(k + 1) % len(p)], float)) for p in polygons for k in range(len(p))]

    def edge_hit(o, d):  # smallest t >= 0 with o + t d on an edge
        best = np.inf
        for a, b in edges:
            m = np.array([d, a - b]).T
            if abs(np.linalg.det(m)) < 1e-12:
                continue
            t, u = np.linalg.solve(m, a - o)
            if t >= 0 and 0 <= u <= 1:
                best = min(best, t)
        return best

    for c in range(cells):
        d = np.array([np.cos(heading + c * sector), np.sin(heading + c * sector)])
        wall = edge_hit(origin, d)
        if wall <= rng_max and wall < dist[c]:
            dist[c], speed[c] = wall, velocity @ d
    from highway_env import utils

    for pos, head, vel, length, width in obstacles:
        centre = np.linalg.norm(pos - origin)
        if centre > rng_max:
            continue
        candidates = []
        to = pos - origin
        hidden = edge_hit(origin, to) <= 1.0  # t in units of the sight line: the centre is at t = 1
        if not hidden:
            angle = np.arctan2(to[1], to[0]) - heading + sector / 2
            candidates.append((int(np.floor(angle / sector)) % cells, centre - width / 2))
        corners = utils.rect_corners(pos, length, width, head)
        for c in range(cells):
            d = np.array([np.cos(heading + c * sector), np.sin(heading + c * sector)])
            hit = utils.distance_to_rect([origin, origin + rng_max * d], corners)
            if np.isfinite(hit):
                candidates.append((c, max(hit, 0.0)))
        for c, dd in candidates:
            if dd < dist[c]:
                d = np.array([np.cos(heading + c * sector), np.sin(heading + c * sector)])
                dist[c] = dd
                speed[c] = (velocity - vel) @ d
    return dist, speed


@pytest.mark.parametrize("cells", [8, 16, 33])
def test_occluded_lidar_matches_reference_on_random_scenes(cells):
    rng = np.random.default_rng(100 + cells)
    polygons = [*corner_buildings(7.0, 20.0), [(-60.0, 50.0), (-40.0, 55.0), (-50.0, 70.0)]]  # squares + a triangle
    segments = occluder_segments(polygons)
    hits = 0
    for _ in range(8):
        origins = rng.uniform(-6, 6, (3, 2))  # on the cross of roads, outside the buildings
        headings = rng.uniform(-np.pi, np.pi, 3)
        velocities = rng.normal(0, 8, (3, 2))
        pos = rng.uniform(-70, 70, (14, 2))
        head = rng.uniform(-np.pi, np.pi, 14)
        vel = rng.normal(0, 8, (14, 2))
        size = np.stack([rng.uniform(2, 6, 14), rng.uniform(1, 2.5, 14)], axis=1)
        args = (origins, headings, velocities, pos, head, vel, size[:, 0] / 2, size[:, 1] / 2, cells, 80.0)
        dist, closing = lidar_scan(*args, None, segments)
        free, _ = lidar_scan(*args)
        hits += int((dist < free).sum())
        for i in range(3):
            obstacles = list(zip(pos, head, vel, size[:, 0], size[:, 1], strict=True))
            ref_d, ref_v = _reference_occluded(origins[i], headings[i], velocities[i], obstacles, polygons, cells, 80.0)
            np.testing.assert_allclose(dist[i], ref_d, atol=1e-6)
            np.testing.assert_allclose(closing[i], ref_v, atol=1e-6)
    assert hits > 0, "occluders must shorten some rays for the comparison to mean something"


def test_empty_occluders_give_the_occluder_free_scan_bit_for_bit():
    rng = np.random.default_rng(0)
    origins, pos = rng.uniform(-50, 50, (4, 2)), rng.uniform(-50, 50, (9, 2))
    args = (origins, rng.uniform(-3, 3, 4), rng.normal(0, 5, (4, 2)), pos, rng.uniform(-3, 3, 9), rng.normal(0, 5, (9, 2)))
    args += (np.full(9, 2.5), np.full(9, 1.0), 16, 80.0)
    a = lidar_scan(*args)
    b = lidar_scan(*args, None, occluder_segments([]))
    for x, y in zip(a, b, strict=True):
        assert x.tobytes() == y.tobytes()


def test_sight_blocked_by_a_wall_not_by_its_extension():
    wall = occluder_segments([[(5.0, -1.0), (6.0, -1.0), (6.0, 1.0), (5.0, 1.0)]])
    blocked = sight_blocked(np.zeros((1, 2)), np.array([[10.0, 0.0], [10.0, 5.0], [4.0, 0.0]]), wall)
    np.testing.assert_array_equal(blocked, [[True, False, False]])


# ---------------------------------------------------------------- occluded lidar, in the scenario
def _v1(**cfg) -> IntersectionV1Scenario:
    env = IntersectionV1Scenario(config={"n_agents": 1, **cfg})
    env.reset(seed=0)
    return env


def _place(env, position, heading):
    other = Vehicle(env.road, np.asarray(position, float), heading=heading, speed=8.0)
    env.road.vehicles.append(other)
    return other


def test_vehicle_behind_a_corner_building_is_not_seen_but_seen_without_buildings():
    env = _v1()
    ego = env.controlled_vehicles[0]  # south approach (x = 2), driving towards the centre (-y)
    ego.position = np.array([2.0, 30.0])
    ego.heading = -np.pi / 2
    empty = env.observation_type.lidar([ego])[0].copy()
    hidden = _place(env, (30.0, -2.0), np.pi)  # east arm, behind the (7..47, 7..47) building seen from (2, 30)
    assert sight_blocked(ego.position[None], hidden.position[None], env.observation_type.occluder_edges)[0, 0]
    np.testing.assert_array_equal(env.observation_type.lidar([ego])[0], empty)
    # the same scene with no buildings: the car is seen
    bare = _v1(occluders=[])
    bego = bare.controlled_vehicles[0]
    bego.position, bego.heading = ego.position.copy(), ego.heading
    before = bare.observation_type.lidar([bego])[0].copy()
    _place(bare, (30.0, -2.0), np.pi)
    assert (bare.observation_type.lidar([bego])[0][:, 0] < before[:, 0]).any()
    # once the crossing car is in the open junction it is seen through the gap between the buildings
    hidden.position = np.array([5.0, -2.0])
    assert (env.observation_type.lidar([ego])[0][:, 0] < empty[:, 0]).any()


def test_building_returns_its_distance_with_static_closing_speed():
    env = _v1()
    ego = env.controlled_vehicles[0]
    ego.position = np.array([2.0, 30.0])
    ego.heading = 0.0  # ray 0 points at +x: the building face x = 7 is 5 m away
    scan = env.observation_type.lidar([ego])[0]
    assert scan[0, 0] * 80.0 == pytest.approx(5.0, abs=1e-5)
    vx = ego.velocity[0]
    assert scan[0, 1] == pytest.approx(np.clip(vx / 20.0, -1, 1), abs=1e-6)  # v_ego . ray, like a parked car


def test_corner_buildings_leave_every_lane_free():
    env = _v1()
    polygons = [np.asarray(p) for p in env.config["occluders"]]
    for lanes in env.road.network.graph.values():
        for lane_list in lanes.values():
            for lane in lane_list:
                for s in np.linspace(0, lane.length, 60):
                    for lat in (-lane.width / 2, 0.0, lane.width / 2):
                        x, y = lane.position(s, lat)
                        for p in polygons:
                            inside = p[:, 0].min() < x < p[:, 0].max() and p[:, 1].min() < y < p[:, 1].max()
                            assert not inside, f"lane point ({x:.1f}, {y:.1f}) is inside a building"


# ---------------------------------------------------------------- wrecks, frequencies, config
def test_no_wreck_survives_a_step_with_traffic_switched_on():
    cfg = {"initial_vehicle_count": 10, "spawn_probability": 0.9, "challenger": True, "simulation_frequency": 10}
    env = IntersectionV1Scenario(config={"n_agents": 4, "terminate_on_any_crash": False, "duration": 60.0, **cfg})
    rng = np.random.default_rng(0)
    crashed_seen = 0
    for seed in range(4):
        env.reset(seed=seed)
        done = False
        while not done:
            _, _, term, trunc, _ = env.step(rng.integers(0, 7, 4))
            done = term or trunc
            wrecks = [v for v in env.road.vehicles if v.crashed]
            assert not wrecks, f"seed {seed}: {len(wrecks)} crashed vehicles survived the step"
            crashed_seen += int(env.agent_crashed.sum())
    assert crashed_seen > 0, "the rollouts must contain crashes for the test to mean something"
    # v0 keeps its wrecks (bit-identity): the key is off there
    assert IntersectionScenario.default_config()["remove_wrecks"] is False


@pytest.mark.parametrize("cls", [IntersectionScenario, IntersectionV1Scenario])
def test_policy_frequency_must_divide_simulation_frequency(cls):
    with pytest.raises(ConfigError, match=r"policy_frequency.*simulation_frequency") as exc:
        cls(config={"policy_frequency": 2, "simulation_frequency": 5})
    assert "'policy_frequency'] = 2" in str(exc.value) and "'simulation_frequency'] = 5" in str(exc.value)
    cls(config={"policy_frequency": 2, "simulation_frequency": 10})  # a dividing pair is fine


def test_v1_traffic_needs_a_simulation_frequency_the_regulation_divides():
    with pytest.raises(ConfigError, match=r"simulation_frequency'\] = 5.*REGULATION_FREQUENCY"):
        IntersectionV1Scenario(config={"spawn_probability": 0.2})
    IntersectionV1Scenario(config={"spawn_probability": 0.2, "simulation_frequency": 10})
    IntersectionScenario(config={"simulation_frequency": 5})  # v0 keeps the stock 2.5 Hz regulation


@pytest.mark.parametrize(
    ("cfg", "key"),
    [
        ({"occluders": [[(0, 0), (1, 0)]]}, "occluders"),  # two vertices
        ({"occluders": [[(0, 0), (1, 0), (2, 0)]]}, "occluders"),  # zero area
        ({"occluders": [[(0, 0), (1, "a"), (2, 3)]]}, "occluders"),
        ({"occluders": "buildings"}, "occluders"),
        ({"remove_wrecks": "yes"}, "remove_wrecks"),
        ({"challenger": 1}, "challenger"),
    ],
)
def test_bad_v1_config_names_key(cfg, key):
    with pytest.raises(ConfigError, match=key):
        IntersectionV1Scenario(config=cfg)


def test_v1_ids_are_v0_plus_documented_differences():
    v0 = gym.make("TrustComm/Intersection-v0").unwrapped.scenario.config
    v1 = gym.make("TrustComm/Intersection-v1").unwrapped.scenario.config
    v8 = gym.make("TrustComm/Intersection8-v1").unwrapped.scenario.config
    changed = {k for k in v0 if v0[k] != v1[k]}
    assert changed == {"duration", "initial_vehicle_count", "spawn_probability", "challenger", "remove_wrecks"} | {
        "spawn_jitter",
        "occluders",
    }
    assert v0["occluders"] == [] and len(v1["occluders"]) == 4
    assert v8["n_agents"] == 8 and {k for k in v1 if v1[k] != v8[k]} == {"n_agents", "controlled_vehicles"}
    env = gym.make("TrustComm/Intersection-v1")
    env.reset(seed=0)
    assert not [v for v in env.unwrapped.scenario.road.vehicles if v not in env.unwrapped.scenario.controlled_vehicles]


def test_render_draws_the_buildings_over_the_road(monkeypatch):
    from matplotlib.path import Path

    from sb3_trustcomm.experiment.render import _draw_frame, occluder_pixels, world_to_pixels

    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    env = gym.make("TrustComm/Intersection-v1", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    polygons = occluder_pixels(env)
    assert len(polygons) == 4
    pix = world_to_pixels(env, env.unwrapped.scenario.agent_positions())
    img = _draw_frame(frame, pix, {}, [], 0, None, polygons)
    assert img.shape == frame.shape
    h, w = frame.shape[:2]
    checked = 0
    for polygon in polygons:
        lo, hi = np.maximum(polygon.min(0), 0), np.minimum(polygon.max(0), [w - 1, h - 1])
        x, y = ((lo + hi) / 2).astype(int)
        if (hi > lo + 4).all() and Path(polygon).contains_point((x, y)):
            r, _, b = img[y, x].astype(int)
            r0, _, b0 = frame[y, x].astype(int)
            assert r - b > 40 and abs(r0 - b0) < 20, (img[y, x], frame[y, x])  # brown building over the grey ground
            checked += 1
    assert checked >= 1
