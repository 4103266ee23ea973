"""Intersection reference planners (issue 9): interface, information classes, the speed model, the ceilings (slow)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import sb3_trustcomm.envs  # noqa: F401  (registers the ids)
from sb3_trustcomm.envs import ConfigError
from sb3_trustcomm.envs.actions import ACTION_INDEX
from sb3_trustcomm.planners import PLANNERS, IntersectionPlanner, evaluate_planner, make_planner
from sb3_trustcomm.planners.intersection import visible_agents
from sb3_trustcomm.planners.kinematics import speed_outcomes

INTERSECTION_IDS = ["TrustComm/Intersection-v1", "TrustComm/Intersection8-v1", "TrustComm/Intersection-v0"]


def _env(env_id: str = "TrustComm/Intersection-v1", **cfg):
    env = gym.make(env_id, config=cfg)
    env.reset(seed=0)
    return env


def test_every_intersection_id_has_both_planners_and_bad_names_fail():
    for env_id in [*INTERSECTION_IDS, "TrustComm/Intersection8-v0"]:
        assert {"full", "sensor"} <= set(PLANNERS[env_id])
    with pytest.raises(ConfigError, match=r"'oracle'.*Intersection-v1.*full"):
        make_planner("TrustComm/Intersection-v1", "oracle")
    with pytest.raises(ValueError, match="sensing"):
        IntersectionPlanner("telepathy")


@pytest.mark.parametrize("env_id", INTERSECTION_IDS)
@pytest.mark.parametrize("name", ["full", "sensor", "random", "idle"])
def test_planners_send_valid_joint_actions(env_id, name):
    env = gym.make(env_id)
    env.reset(seed=1)
    planner = make_planner(env_id, name)
    planner.reset(env)
    n = env.unwrapped.n_agents
    for _ in range(5):
        action = planner.act(env)
        assert action.shape == (n,) and action.dtype == np.int64 and ((action >= 0) & (action < 7)).all()
        _, _, term, trunc, _ = env.step(action)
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
    full, sensor = IntersectionPlanner("full"), IntersectionPlanner("sensor")
    full.reset(env), sensor.reset(env)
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


def _meeting(sensing: str, seeds: range) -> list[bool]:
    """Two agents on crossing arms, both 25 m before the stop line at 9 m/s, hidden from each other by a building."""
    env = gym.make("TrustComm/Intersection-v1", config={"n_agents": 2})
    planner = IntersectionPlanner(sensing)
    out = []
    for seed in seeds:
        env.reset(seed=seed)
        for v in env.unwrapped.scenario.controlled_vehicles:
            v.position = v.lane.position(75.0, 0.0)
            v.speed = 9.0
        planner.reset(env)
        done = False
        while not done:
            _, _, term, trunc, info = env.step(planner.act(env))
            done = term or trunc
        out.append(bool(info["is_success"]))
    return out


def test_occlusion_costs_the_sensor_only_planner_not_the_full_information_one():
    assert all(_meeting("full", range(8)))
    assert not all(_meeting("sensor", range(8)))  # measured: 4 of the first 8 seeds crash


@pytest.mark.slow
def test_planner_ceilings_on_a_fixed_seed_set():
    """Measured on 200 seeds (RESULTS.md section 7): full 100 / 100 %, sensor 62.5 / 40.5 % (Intersection-v1 / 8-v1).
    Asserted on 40 seeds with a margin."""
    for env_id, sensor_max in (("TrustComm/Intersection-v1", 0.85), ("TrustComm/Intersection8-v1", 0.65)):
        full = evaluate_planner(env_id, make_planner(env_id, "full"), range(40))
        sensor = evaluate_planner(env_id, make_planner(env_id, "sensor"), range(40))
        assert full["success"] >= 0.95, (env_id, full)
        assert sensor["success"] <= min(sensor_max, full["success"] - 0.15), (env_id, sensor)
        assert full["max_success_s"] <= 40.0, (env_id, full)  # the 45 s duration keeps a margin
