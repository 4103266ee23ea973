"""Scenario-level behaviour: lidar, meta-actions, spawn, arrival, rewards, termination, stock pitfalls."""

from __future__ import annotations

import numpy as np
import pytest
from highway_env import utils
from highway_env.envs.common.observation import LidarObservation
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.kinematics import Vehicle

from sb3_trustcomm.envs import (
    ACTIONS,
    ConfigError,
    HighwayScenario,
    IntersectionScenario,
    LaneMergeScenario,
    lidar_scan,
)
from sb3_trustcomm.envs.actions import ACTION_INDEX
from sb3_trustcomm.envs.scenarios.intersection import IntersectionIDMVehicle

IDLE = ACTION_INDEX["IDLE"]


def empty_highway(n_agents: int = 1, **cfg) -> HighwayScenario:
    env = HighwayScenario(config={"n_agents": n_agents, "vehicles_count": 0, **cfg})
    env.reset(seed=0)
    return env


# ---------------------------------------------------------------- lidar
def reference_lidar(origin, heading, velocity, obstacles, cells, rng_max):
    """Straightforward per-obstacle, per-ray loop with highway-env's distance_to_rect, in the ego frame."""
    sector = 2 * np.pi / cells
    dist = np.full(cells, rng_max)
    speed = np.zeros(cells)
    for pos, head, vel, length, width in obstacles:
        centre = np.linalg.norm(pos - origin)
        if centre > rng_max:
            continue
        corners = utils.rect_corners(pos, length, width, head)
        angle = np.arctan2(pos[1] - origin[1], pos[0] - origin[0]) - heading + sector / 2
        c_idx = int(np.floor(angle / sector)) % cells
        candidates = [(c_idx, centre - width / 2)]
        for c in range(cells):
            d = np.array([np.cos(heading + c * sector), np.sin(heading + c * sector)])
            hit = utils.distance_to_rect([origin, origin + rng_max * d], corners)
            if np.isfinite(hit):
                candidates.append((c, max(hit, 0.0)))
        for c, dd in candidates:
            if dd <= dist[c]:
                d = np.array([np.cos(heading + c * sector), np.sin(heading + c * sector)])
                dist[c] = dd
                speed[c] = (velocity - vel) @ d
    return dist, speed


def random_scene(rng, n_obs, n_obstacles, spread=90.0):
    origins = rng.uniform(-spread, spread, (n_obs, 2))
    headings = rng.uniform(-np.pi, np.pi, n_obs)
    velocities = rng.normal(0, 8, (n_obs, 2))
    pos = rng.uniform(-spread, spread, (n_obstacles, 2))
    head = rng.uniform(-np.pi, np.pi, n_obstacles)
    vel = rng.normal(0, 8, (n_obstacles, 2))
    size = np.stack([rng.uniform(2, 6, n_obstacles), rng.uniform(1, 2.5, n_obstacles)], axis=1)
    return origins, headings, velocities, pos, head, vel, size


@pytest.mark.parametrize("cells", [8, 16, 33])
def test_vectorised_lidar_matches_reference_on_random_scenes(cells):
    rng = np.random.default_rng(cells)
    for _ in range(10):
        origins, headings, velocities, pos, head, vel, size = random_scene(rng, 3, 12)
        dist, closing = lidar_scan(origins, headings, velocities, pos, head, vel, size[:, 0] / 2, size[:, 1] / 2, cells, 80.0)
        for i in range(3):
            obstacles = list(zip(pos, head, vel, size[:, 0], size[:, 1], strict=True))
            ref_d, ref_v = reference_lidar(origins[i], headings[i], velocities[i], obstacles, cells, 80.0)
            np.testing.assert_allclose(dist[i], ref_d, atol=1e-6)
            np.testing.assert_allclose(closing[i], ref_v, atol=1e-6)
    assert (dist < 80).any(), "scenes must contain detections for the comparison to mean something"


def test_lidar_equals_stock_distances_at_zero_heading():
    """With the ego heading 0, ego frame == world frame: distances must equal stock LidarObservation's."""
    env = HighwayScenario(config={"n_agents": 1, "vehicles_count": 12, "lidar_cells": 16, "lidar_range": 80.0})
    env.reset(seed=3)
    ego = env.controlled_vehicles[0]
    ego.heading = 0.0
    stock = LidarObservation(env, cells=16, maximum_range=80.0, normalize=False)
    stock.observer_vehicle = ego
    ref = stock.trace(ego.position, ego.velocity)
    ours = env.observation_type.lidar([ego])[0]
    np.testing.assert_allclose(ours[:, 0] * 80.0, ref[:, 0], atol=1e-4)
    seen = ref[:, 0] < 80
    assert seen.any()
    # stock column = (v_obstacle - v_ego) . ray (not clipped, / range); ours = closing speed / 20, clipped
    np.testing.assert_allclose(ours[seen, 1], np.clip(-ref[seen, 1] / 20.0, -1, 1), atol=1e-5)


@pytest.mark.parametrize("heading", [0.0, np.pi / 2, -2.0])
def test_lidar_is_ego_frame_and_sees_70m_not_90m(heading):
    env = empty_highway()
    ego = env.controlled_vehicles[0]
    ego.heading = heading
    ahead = np.array([np.cos(heading), np.sin(heading)])
    other = Vehicle(env.road, ego.position + 70.0 * ahead, heading=heading, speed=0.0)
    env.road.vehicles.append(other)
    scan = env.observation_type.lidar([ego])[0]
    assert scan[0, 0] == pytest.approx(67.5 / 80.0, abs=1e-3)  # ray 0 = straight ahead, hits the rear face
    assert scan[0, 1] > 0  # ego drives towards a stopped car: positive closing speed
    assert (scan[1:, 0] == 1.0).sum() >= 14
    other.position = ego.position + 90.0 * ahead
    scan = env.observation_type.lidar([ego])[0]
    np.testing.assert_array_equal(scan[:, 0], 1.0)
    np.testing.assert_array_equal(scan[:, 1], 0.0)


def test_observation_rows_zero_for_dead_agents_and_ego_features():
    env = HighwayScenario(config={"n_agents": 3, "vehicles_count": 4})
    obs, _ = env.reset(seed=1)
    assert obs.shape == (3, env.obs_dim) and obs.dtype == np.float32
    assert env.obs_dim == 2 * 16 + env.n_ego_features
    assert np.abs(obs).max() <= 1.0
    env.agent_alive[1] = False
    obs = env.observation_type.observe()
    np.testing.assert_array_equal(obs[1], 0.0)
    assert np.abs(obs[0]).sum() > 0
    v = env.controlled_vehicles[0]
    assert obs[0, 32] == pytest.approx(v.speed / 35.0, abs=1e-5)


# ---------------------------------------------------------------- actions
def _speed_after(action: int, steps: int = 1) -> tuple[float, float]:
    env = empty_highway(initial_speed_range=[25.0, 25.0001])
    ego = env.controlled_vehicles[0]
    for _ in range(steps):
        env.step(np.array([action]))
    return ego.speed, ego.target_speed


def test_major_and_minor_acceleration_differ_measurably():
    v_minor, t_minor = _speed_after(ACTION_INDEX["FASTER_MINOR"])
    v_major, t_major = _speed_after(ACTION_INDEX["FASTER_MAJOR"])
    v_idle, t_idle = _speed_after(IDLE)
    assert t_idle == pytest.approx(25.0) and t_minor == pytest.approx(27.5) and t_major == pytest.approx(30.0)
    assert v_major - v_minor > 1.5 and v_minor - v_idle > 1.5
    s_minor, ts_minor = _speed_after(ACTION_INDEX["SLOWER_MINOR"])
    s_major, ts_major = _speed_after(ACTION_INDEX["SLOWER_MAJOR"])
    assert ts_minor == pytest.approx(22.5) and ts_major == pytest.approx(20.0)
    assert s_minor - s_major > 1.5 and v_idle - s_minor > 1.5


def test_action_labels_and_lane_changes():
    assert ACTIONS == {
        0: "FASTER_MINOR",
        1: "FASTER_MAJOR",
        2: "SLOWER_MINOR",
        3: "SLOWER_MAJOR",
        4: "IDLE",
        5: "LANE_LEFT",
        6: "LANE_RIGHT",
    }
    env = empty_highway(lanes_count=3)
    ego = env.controlled_vehicles[0]
    lane = ego.lane_index[2]
    env.step(np.array([ACTION_INDEX["LANE_LEFT"] if lane > 0 else ACTION_INDEX["LANE_RIGHT"]]))
    assert ego.target_lane_index[2] != lane
    # intersection: one lane per road, lateral actions are no-ops
    inter = IntersectionScenario(config={"n_agents": 1})
    inter.reset(seed=0)
    v = inter.controlled_vehicles[0]
    before = v.target_lane_index
    inter.step(np.array([ACTION_INDEX["LANE_LEFT"]]))
    assert v.target_lane_index == before
    with pytest.raises(ValueError, match="expected one per agent"):
        inter.step(np.array([1, 2]))


# ---------------------------------------------------------------- intersection pitfalls
def test_eight_agent_spawn_has_no_first_step_crash():
    env = IntersectionScenario(config={"n_agents": 8})
    for seed in range(15):
        env.reset(seed=seed)
        pos = env.agent_positions()
        d = np.linalg.norm(pos[:, None] - pos[None], axis=-1) + np.eye(8) * 1e3
        assert d.min() > 15.0, f"seed {seed}: agents spawned {d.min():.1f} m apart"
        env.step(np.full(8, IDLE))
        assert not env.agent_crashed.any(), f"seed {seed}: crash on the first step"


def test_intersection_does_not_mutate_idm_class_attributes():
    before = (IDMVehicle.DISTANCE_WANTED, IDMVehicle.COMFORT_ACC_MAX, IDMVehicle.COMFORT_ACC_MIN)
    env = IntersectionScenario()
    env.reset(seed=0)
    env.step(np.full(4, IDLE))
    assert (IDMVehicle.DISTANCE_WANTED, IDMVehicle.COMFORT_ACC_MAX, IDMVehicle.COMFORT_ACC_MIN) == before
    traffic = [v for v in env.road.vehicles if v not in env.controlled_vehicles]
    assert traffic and all(isinstance(v, IntersectionIDMVehicle) for v in traffic)
    assert IntersectionIDMVehicle.DISTANCE_WANTED == 7.0


def test_destinations_uniform_over_reachable_exits():
    env = IntersectionScenario()
    counts = np.zeros((4, 4), dtype=int)
    for seed in range(60):
        env.reset(seed=seed)
        for corner, dest in zip(env.agent_corners, env.agent_destinations, strict=True):
            counts[corner, dest] += 1
    assert np.all(np.diag(counts) == 0), "an agent must never be sent back to its own approach"
    off = counts[~np.eye(4, dtype=bool)]
    assert off.min() >= 8, counts  # 60 draws over 3 exits per approach: each exit appears


def _place_on(env, vehicle, lane_index, s):
    lane = env.road.network.get_lane(lane_index)
    vehicle.position = lane.position(s, 0.0)
    vehicle.heading = lane.heading_at(s)
    vehicle.on_state_update()


def test_arrival_requires_own_destination_and_despawns():
    env = IntersectionScenario(config={"n_agents": 2})
    env.reset(seed=0)
    v = env.controlled_vehicles[0]
    dest = env.agent_destinations[0]
    wrong = next(k for k in range(4) if k not in (dest, env.agent_corners[0]))
    _place_on(env, v, (f"il{wrong}", f"o{wrong}", 0), 30.0)
    assert not env._agent_has_arrived(0, v)
    _place_on(env, v, (f"il{dest}", f"o{dest}", 0), 10.0)
    assert not env._agent_has_arrived(0, v)  # not yet 25 m in
    _place_on(env, v, (f"il{dest}", f"o{dest}", 0), 30.0)
    assert env._agent_has_arrived(0, v)
    new_arr, new_crash = env._update_agent_status()
    assert new_arr[0] and not new_crash.any()
    assert v not in env.road.vehicles and env.controlled_vehicles[0] is v
    assert env.agent_alive.tolist() == [False, True]


# ---------------------------------------------------------------- reward, success, termination
def test_reward_components_move_in_the_right_direction():
    env = HighwayScenario(config={"n_agents": 3, "vehicles_count": 0})
    env.reset(seed=0)
    none = np.zeros(3, dtype=bool)
    alive = np.ones(3, dtype=bool)
    base = env._compute_rewards(alive, none, none)
    comps = env._reward_components
    assert comps["time"] == pytest.approx(3 * -0.02)
    assert comps["arrival"] == 0 and comps["collision"] == 0
    arrive = np.array([True, False, False])
    assert env._compute_rewards(alive, arrive, none) == pytest.approx(base + 1.0)
    crash = np.array([False, True, False])
    assert env._compute_rewards(alive, none, crash) < base - 0.9
    fewer_alive = np.array([True, False, False])
    assert env._compute_rewards(fewer_alive, none, none) > base - 1e-9  # less time cost ...
    assert env._reward_components["time"] > comps["time"]  # ... because fewer agents pay the time penalty
    for v in env.controlled_vehicles:
        v.speed = 20.0
    slow = env._compute_rewards(alive, none, none)
    for v in env.controlled_vehicles:
        v.speed = 29.0
    fast = env._compute_rewards(alive, none, none)
    assert fast > slow
    env.configure({"arrival_reward": 0.0})
    assert env._compute_rewards(alive, arrive, none) == pytest.approx(fast)


def test_arrival_bonus_once_on_real_rollout():
    env = HighwayScenario(config={"n_agents": 1, "vehicles_count": 0, "arrival_distance": 60.0})
    env.reset(seed=0)
    arrivals = []
    for _ in range(20):
        _, reward, terminated, truncated, info = env.step(np.array([ACTION_INDEX["FASTER_MAJOR"]]))
        arrivals.append(info["reward_components"]["arrival"])
        if terminated or truncated:
            break
    assert terminated and info["is_success"] and info["arrived"].tolist() == [True]
    assert arrivals.count(1.0) == 1 and sum(arrivals) == 1.0
    assert reward > 0.9


def test_merge_bonus_only_without_crash():
    env = LaneMergeScenario(config={"n_agents": 2})
    env.reset(seed=0)
    assert env.n_ramp_agents == 1 and not env.agent_merged[1]
    ramp_agent = env.controlled_vehicles[1]
    _place_on(env, ramp_agent, ("b", "c", 1), 20.0)
    alive = np.ones(2, dtype=bool)
    none = np.zeros(2, dtype=bool)
    assert env._extra_rewards(alive, none, none)["merge"].tolist() == [0.0, 0.5]
    assert env._extra_rewards(alive, none, none)["merge"].tolist() == [0.0, 0.0]  # once
    env.reset(seed=0)
    env._any_crash_ever = True
    _place_on(env, env.controlled_vehicles[1], ("b", "c", 1), 20.0)
    assert env._extra_rewards(alive, none, none)["merge"].tolist() == [0.0, 0.0]
    assert env.agent_merged[1]


def test_ramp_agent_cannot_arrive_without_merging():
    env = LaneMergeScenario(config={"n_agents": 2})
    env.reset(seed=0)
    v = env.controlled_vehicles[1]
    _place_on(env, v, ("b", "c", 2), 79.0)
    assert not env._agent_has_arrived(1, v)
    _place_on(env, v, ("c", "d", 1), 80.0)
    assert v.position[0] >= 370 and env._agent_has_arrived(1, v)


def test_success_definition():
    env = HighwayScenario(config={"n_agents": 3, "vehicles_count": 0})
    env.reset(seed=0)
    env.agent_arrived[:] = True
    assert env.is_success()
    env.agent_arrived[2] = False
    assert not env.is_success()  # one agent still driving
    env.agent_crashed[2] = True
    assert not env.is_success()  # everyone done, but a crash


@pytest.mark.parametrize("any_crash", [True, False])
def test_any_agent_crash_terminates_not_just_agent_zero(any_crash):
    env = HighwayScenario(config={"n_agents": 2, "vehicles_count": 0, "terminate_on_any_crash": any_crash})
    env.reset(seed=0)
    env.controlled_vehicles[1].crashed = True
    _, reward, terminated, truncated, info = env.step(np.full(2, IDLE))
    assert info["crashed"].tolist() == [False, True]
    assert reward < -0.9
    assert info["reward_components"]["collision"] == -1.0
    assert terminated is any_crash and not truncated
    if any_crash:
        assert info["is_success"] is False
    else:
        env.controlled_vehicles[0].crashed = True
        _, _, terminated, _, info = env.step(np.full(2, IDLE))
        assert terminated and not info["is_success"]


def test_truncation_at_duration():
    env = HighwayScenario(config={"n_agents": 1, "vehicles_count": 0, "duration": 3.0, "arrival_distance": 1e4})
    env.reset(seed=0)
    flags = [env.step(np.array([IDLE]))[2:4] for _ in range(3)]
    assert flags == [(False, False), (False, False), (False, True)]


# ---------------------------------------------------------------- config errors
@pytest.mark.parametrize(
    ("cls", "cfg", "key"),
    [
        (IntersectionScenario, {"n_agnets": 4}, "n_agnets"),
        (IntersectionScenario, {"n_agents": 0}, "n_agents"),
        (HighwayScenario, {"lidar_cells": 0}, "lidar_cells"),
        (HighwayScenario, {"target_speeds": [10, 20, 25]}, "target_speeds"),
        (HighwayScenario, {"observation": {"type": "Kinematics"}}, "observation"),
        (LaneMergeScenario, {"n_ramp_agents": 5}, "n_ramp_agents"),
        (IntersectionScenario, {"destination": "o7"}, "destination"),
        (IntersectionScenario, {"simulation_frequency": 1}, "simulation_frequency"),
    ],
)
def test_bad_scenario_config_names_key(cls, cfg, key):
    with pytest.raises(ConfigError, match=key) as exc:
        cls(config=cfg)
    assert isinstance(exc.value, ValueError)
    assert repr(next(iter(cfg.values()))) in str(exc.value)
