"""Reference planners (issue 9): interface, information classes, the speed model, and the ceilings (slow)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import sb3_trustcomm.envs  # noqa: F401  (registers the ids)
from sb3_trustcomm.envs import ConfigError
from sb3_trustcomm.envs.actions import ACTION_INDEX
from sb3_trustcomm.planners import evaluate_planner, make_planner, planner_names, speed_outcomes, visible_agents


def _env(env_id: str = "TrustComm/Intersection-v1", **cfg):
    env = gym.make(env_id, config=cfg)
    env.reset(seed=0)
    return env


def test_make_planner_names_the_valid_planners():
    env = _env()
    assert {"full_info", "sensor_only", "random", "idle"} <= set(planner_names(env))
    with pytest.raises(ConfigError, match=r"'oracle'.*intersection_v1.*full_info"):
        make_planner("oracle", env)


@pytest.mark.parametrize("env_id", ["TrustComm/Intersection-v1", "TrustComm/Intersection8-v1", "TrustComm/Intersection-v0"])
@pytest.mark.parametrize("name", ["full_info", "sensor_only", "random", "idle"])
def test_planners_send_valid_joint_actions(env_id, name):
    env = gym.make(env_id)
    obs, _ = env.reset(seed=1)
    planner = make_planner(name, env, seed=0)
    planner.reset(seed=1)
    n = env.unwrapped.n_agents
    for _ in range(5):
        action = planner.act(obs)
        assert action.shape == (n,) and action.dtype == np.int64 and ((action >= 0) & (action < 7)).all()
        obs, _, term, trunc, _ = env.step(action)
        if term or trunc:
            break
    if name == "idle":
        assert (action == ACTION_INDEX["IDLE"]).all()


def test_sensor_only_planner_knows_only_what_the_lidar_shows():
    env = _env(n_agents=2)
    sc = env.unwrapped.scenario
    ego, other = sc.controlled_vehicles
    ego.position, ego.heading = np.array([2.0, 30.0]), -np.pi / 2  # south approach
    other.position, other.heading = np.array([30.0, -2.0]), np.pi  # east approach, behind the corner building
    full, sensor = make_planner("full_info", env), make_planner("sensor_only", env)
    full.reset(), sensor.reset()
    assert full.known(0) == [1]
    assert sensor.known(0) == [] == visible_agents(sc, 0)
    other.position = np.array([2.0, 15.0])  # in plain view ahead on the same lane
    other.heading = -np.pi / 2
    assert sensor.known(0) == [1]
    routes = {r for r, _ in sensor.candidate_routes(1, 0)}
    assert routes == {(0, 1), (0, 2), (0, 3)}  # destination unknown: every route from its approach
    assert [r for r, _ in full.candidate_routes(1, 0)] == [(sc.agent_corners[1], sc.agent_destinations[1])]


def test_speed_outcomes_predict_the_simulated_step_on_a_straight_lane():
    env = _env(n_agents=1, spawn_jitter=0.0)
    sc = env.unwrapped.scenario
    ego = sc.controlled_vehicles[0]
    for label in ("SLOWER_MAJOR", "FASTER_MINOR", "IDLE", "FASTER_MAJOR"):
        outcome = {o[0]: o for o in speed_outcomes(ego, 5, 0.2)}[label]
        before = ego.position.copy()
        env.step(np.array([ACTION_INDEX[label]]))
        assert ego.target_speed == pytest.approx(outcome[1])
        assert np.linalg.norm(ego.position - before) == pytest.approx(outcome[2], abs=1e-9)
        assert ego.speed == pytest.approx(outcome[3], abs=1e-9)


def _meeting(name: str, seeds: range) -> list[bool]:
    """Two agents on crossing arms, both 25 m before the stop line at 9 m/s, hidden from each other by a building."""
    env = gym.make("TrustComm/Intersection-v1", config={"n_agents": 2})
    planner = make_planner(name, env)
    out = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        for v in env.unwrapped.scenario.controlled_vehicles:
            v.position = v.lane.position(75.0, 0.0)
            v.speed = 9.0
        planner.reset(seed=seed)
        done = False
        while not done:
            obs, _, term, trunc, info = env.step(planner.act(obs))
            done = term or trunc
        out.append(bool(info["is_success"]))
    return out


def test_occlusion_costs_the_sensor_only_planner_not_the_full_information_one():
    assert all(_meeting("full_info", range(8)))
    assert not all(_meeting("sensor_only", range(8)))  # measured: 4 of the first 8 seeds crash


@pytest.mark.slow
def test_planner_ceilings_on_a_fixed_seed_set():
    """Measured on 200 seeds (RESULTS.md): full_info 100 / 100 %, sensor_only ~80 / ~50 % (Intersection-v1 / 8-v1).
    Asserted on 40 seeds with a margin."""
    for env_id, sensor_max in (("TrustComm/Intersection-v1", 90.0), ("TrustComm/Intersection8-v1", 75.0)):
        full = evaluate_planner(env_id, "full_info", 40)
        sensor = evaluate_planner(env_id, "sensor_only", 40)
        assert full["success"] >= 95.0, (env_id, full)
        assert sensor["success"] <= min(sensor_max, full["success"] - 10.0), (env_id, sensor)
        assert full["max_success_s"] <= 40.0, (env_id, full)  # the 45 s duration keeps a margin
