"""LaneMerge-v1 / Highway-v1 (issue 9, road half): rules, occlusion in their geometry, bad configs, reference planners."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from highway_env.vehicle.kinematics import Vehicle

import sb3_trustcomm.envs  # noqa: F401  (registers the ids)
from sb3_trustcomm.envs import ConfigError, HighwayScenario, HighwayV1Scenario, LaneMergeScenario
from sb3_trustcomm.envs.scenarios.merge_v1 import NOISE_BARRIER, LaneMergeV1Scenario
from sb3_trustcomm.planners import PLANNERS, IdlePlanner, RandomPlanner, evaluate_planner, make_planner
from sb3_trustcomm.planners.road import known_vehicles, visible_mask

ROAD_V1 = ["TrustComm/LaneMerge-v1", "TrustComm/Highway-v1"]


# ---------------------------------------------------------------- rules
def test_lane_merge_v1_rules_and_v0_untouched():
    v0 = LaneMergeScenario().config
    assert v0["occluders"] == [] and "merge_end" not in v0 and not v0["remove_wrecks"]
    env = gym.make("TrustComm/LaneMerge-v1")
    env.reset(seed=3)
    sc = env.unwrapped.scenario
    assert sc.config["occluders"] == [NOISE_BARRIER] and sc.config["remove_wrecks"]
    np.testing.assert_array_equal(sc.road.objects[0].position, [sc.config["merge_end"], 8.0])
    traffic = [v for v in sc.road.vehicles if v not in sc.controlled_vehicles]
    assert traffic and not any(v.enable_lane_change for v in traffic)
    right = sorted(v.position[0] for v in sc.road.vehicles if v.lane_index == ("a", "b", 1))
    assert len(right) == sc.n_main_agents + sc.config["vehicles_count"]
    lo, hi = sc.config["main_gap_range"]
    assert np.all((np.diff(right) >= lo - 1e-9) & (np.diff(right) <= hi + 1e-9))
    assert all(v.lane_index == ("j", "k", 0) for v in sc.controlled_vehicles[sc.n_main_agents :])


@pytest.mark.parametrize(("road", "limit"), [("LaneMerge", 20.0), ("Highway", 17.0)])
def test_v2_is_v1_with_twice_the_time_limit(road, limit):
    """Same world and draws; only the time limit differs. A cautious team (the full-information planner that never
    accelerates) runs out of time in v1 and succeeds in v2: what the learners of RESULTS 10 and 13 do."""
    envs = {v: gym.make(f"TrustComm/{road}-{v}") for v in ("v1", "v2")}
    assert envs["v1"].unwrapped.scenario.config["duration"] == limit
    assert envs["v2"].unwrapped.scenario.config["duration"] == 2 * limit
    o1, _ = envs["v1"].reset(seed=0)
    o2, _ = envs["v2"].reset(seed=0)
    for key in o1:
        np.testing.assert_array_equal(o1[key], o2[key])
    ends = {}
    for v, env in envs.items():
        planner = make_planner(f"TrustComm/{road}-{v}", "full")
        env.reset(seed=0)
        planner.reset(env)
        n, done = 0, False
        while not done:
            action = planner.act(env.unwrapped)
            action = np.where(action <= 1, 2, action)  # FASTER_* -> SLOWER_MINOR
            _, _, terminated, truncated, info = env.step(action)
            n, done = n + 1, terminated or truncated
        ends[v] = (n, bool(truncated), bool(info["is_success"]))
    assert ends["v1"] == (int(limit), True, False)
    assert ends["v2"][0] > limit and ends["v2"][2]
    with pytest.raises(ConfigError, match="duration"):
        gym.make(f"TrustComm/{road}-v2", config={"duration": -1})
    from sb3_trustcomm import make_batched_vec_env

    assert make_batched_vec_env(f"TrustComm/{road}-v2", n_envs=2, render=False).sim.config["duration"] == 2 * limit


def test_highway_v1_rules_and_v0_untouched():
    assert HighwayScenario().config["occluders"] == []
    env = gym.make("TrustComm/Highway-v1")
    env.reset(seed=0)
    sc = env.unwrapped.scenario
    net = sc.road.network
    assert sc.config["occluders"] == [NOISE_BARRIER]
    assert len(net.graph["b"]["c"]) == 3 and len(net.graph["a"]["b"]) == len(net.graph["c"]["d"]) == 2
    right = net.get_lane(("j", "k", 0))
    assert right.position(0, 0)[1] == right.position(right.length, 0)[1] == 8.0  # straight, beside the middle lane
    assert all(lane.speed_limit == 30.0 for lanes in net.graph["a"].values() for lane in lanes)
    np.testing.assert_array_equal(sc.road.objects[0].position, [sc.config["merge_end"], 8.0])
    assert sc.config["target_speeds"][-1] == 35.0
    assert isinstance(sc, HighwayV1Scenario)


@pytest.mark.parametrize(
    ("cfg", "key"),
    [
        ({"merge_end": 500.0}, "merge_end"),
        ({"main_gap_range": [30.0, 10.0]}, "main_gap_range"),
        ({"main_gap_range": [24.0, 60.0]}, "main_gap_range"),
        ({"left_vehicles_count": 9}, "left_gap"),
        ({"ramp_jitter": 20.0}, "ramp_jitter"),
        ({"traffic_lane_changes": "no"}, "traffic_lane_changes"),
        ({"occluders": [[[0, 0], [1, 1]]]}, "occluders"),
        ({"main_fronnt": 100.0}, "main_fronnt"),
    ],
)
@pytest.mark.parametrize("env_id", ROAD_V1)
def test_road_v1_bad_config_names_key(env_id, cfg, key):
    with pytest.raises(ConfigError, match=key) as exc:
        gym.make(env_id, config=cfg)
    assert repr(next(iter(cfg.values()))) in str(exc.value)


# ---------------------------------------------------------------- occlusion in the merge geometry
def _hand_placed(occluders, agent_xy, car_xy, cls=LaneMergeV1Scenario):
    """A v1 road scene with one agent and one car placed by hand; returns (scenario, agent, car)."""
    sc = cls(config={"occluders": occluders, "vehicles_count": 0, "left_vehicles_count": 0})
    sc.reset(seed=0)
    agent = sc.controlled_vehicles[-1]
    for v in list(sc.road.vehicles):
        if v is not agent:
            sc.road.vehicles.remove(v)
    agent.position = np.array(agent_xy, dtype=float)
    agent.heading = 0.0
    car = Vehicle(sc.road, np.array(car_xy, dtype=float), heading=0.0, speed=20.0)
    sc.road.vehicles.append(car)
    return sc, agent, car


def _scan(sc, agent):
    return sc.observation_type.lidar([agent])[0]


@pytest.mark.parametrize(("cls", "y"), [(LaneMergeV1Scenario, 14.5), (HighwayV1Scenario, 8.0)])
@pytest.mark.parametrize("x", [40.0, 120.0, 200.0])
def test_barrier_hides_the_main_road_from_the_ramp_or_right_lane(cls, y, x):
    sc, agent, car = _hand_placed([NOISE_BARRIER], (x, y), (x + 5.0, 4.0), cls)
    with_car = _scan(sc, agent)
    sc.road.vehicles.remove(car)
    np.testing.assert_array_equal(with_car, _scan(sc, agent))  # the car changes nothing: hidden
    assert not visible_mask(sc, [agent], [car]).any()
    sc_open, agent_open, car_open = _hand_placed([], (x, y), (x + 5.0, 4.0), cls)
    assert visible_mask(sc_open, [agent_open], [car_open]).all()  # without the barrier the same car is seen
    assert np.min(_scan(sc_open, agent_open)[:, 0]) * sc.config["lidar_range"] < 12.0


@pytest.mark.parametrize("cls", [LaneMergeV1Scenario, HighwayV1Scenario])
def test_barrier_ends_before_the_merge_lane(cls):
    sc, agent, car = _hand_placed([NOISE_BARRIER], (240.0, 8.0), (250.0, 4.0), cls)
    assert visible_mask(sc, [agent], [car]).all()
    rays = _scan(sc, agent)
    assert rays[:, 0].min() * sc.config["lidar_range"] < 12.0


@pytest.mark.parametrize("env_id", ROAD_V1)
def test_sensor_knowledge_is_a_subset_of_full_knowledge(env_id):
    env = gym.make(env_id)
    env.reset(seed=1)
    sc = env.unwrapped.scenario
    hidden = 0
    for _ in range(6):
        full, sensor = known_vehicles(sc, "full"), known_vehicles(sc, "sensor")
        for f, s in zip(full, sensor, strict=True):
            assert {id(v) for v in s.vehicles} <= {id(v) for v in f.vehicles}
            hidden += len(f.vehicles) - len(s.vehicles)
        env.step(np.full(sc.n_agents, 4))
    assert hidden > 0
    env.reset(seed=1)
    sensor = known_vehicles(sc, "sensor")[sc.n_agents - 1]
    assert all(v.position[1] > 6.0 for v in sensor.vehicles)  # at the start a ramp agent sees only the ramp


@pytest.mark.parametrize("env_id", ROAD_V1)
def test_barrier_is_rendered(env_id):
    from sb3_trustcomm.experiment.render import occluder_pixels

    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame is not None and frame.ndim == 3
    (polygon,) = occluder_pixels(env)
    assert polygon.shape == (4, 2)
    env.close()


# ---------------------------------------------------------------- planners
def test_planner_registry_and_baselines():
    for env_id in ROAD_V1:
        assert {"full", "sensor"} <= set(PLANNERS[env_id])
    with pytest.raises(ConfigError, match="oracle"):
        make_planner("TrustComm/LaneMerge-v1", "oracle")
    env = gym.make("TrustComm/LaneMerge-v1")
    env.reset(seed=0)
    for planner in (RandomPlanner(0), IdlePlanner(), make_planner("TrustComm/LaneMerge-v1", "sensor")):
        a = planner.act(env)
        assert a.shape == (4,) and env.action_space.contains(a)
    r = evaluate_planner("TrustComm/LaneMerge-v1", IdlePlanner(), [0, 1])
    assert r["episodes"] == 2 and r["success"] + r["crash"] + r["timeout"] == pytest.approx(1.0)
    # the return is the env's own team reward summed over each episode, averaged
    env = gym.make("TrustComm/LaneMerge-v1")
    totals = []
    for seed in (0, 1):
        env.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            _, reward, terminated, truncated, _ = env.step(IdlePlanner().act(env))
            total, done = total + float(reward), terminated or truncated
        totals.append(total)
    assert r["return"] == pytest.approx(sum(totals) / 2)


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ROAD_V1)
def test_full_information_planner_solves_and_sensor_only_does_not(env_id):
    """200-seed figures in RESULTS.md; here 40 seeds with a margin."""
    seeds = range(40)
    full = evaluate_planner(env_id, make_planner(env_id, "full"), seeds)
    sensor = evaluate_planner(env_id, make_planner(env_id, "sensor"), seeds)
    assert full["success"] >= 0.95
    assert sensor["success"] <= full["success"] - 0.10
