"""CentralisedEnv: gymnasium compliance, observation contract, determinism, comm mask, attackers, errors, rendering."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import check_env

import sb3_trustcomm.envs  # noqa: F401  (registers the ids)
from sb3_trustcomm.envs import ENV_IDS, CentralisedEnv, ConfigError, IntersectionScenario
from sb3_trustcomm.envs.actions import ACTION_INDEX

IDLE = ACTION_INDEX["IDLE"]


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_check_env_on_registered_ids(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _info = env.reset(seed=0)
    n = env.unwrapped.n_agents
    assert n == (8 if "8" in env_id else 4)
    assert env.action_space == gym.spaces.MultiDiscrete([7] * n)
    assert obs["obs"].shape == (n, env.unwrapped.obs_dim)
    assert obs["pose_history"].shape == (n, 8, 4)
    assert env.observation_space.contains(obs)
    env.close()


def test_gym_make_passes_config_and_keeps_id_defaults():
    env = gym.make("TrustComm/Intersection8-v0", config={"comm_range": 30.0, "lidar_cells": 8})
    assert env.unwrapped.n_agents == 8 and env.unwrapped.comm_range == 30.0
    assert env.unwrapped.obs_dim == 16 + env.unwrapped.scenario.n_ego_features
    assert gym.spec("TrustComm/Highway-v0").entry_point == "sb3_trustcomm.envs.centralised:CentralisedEnv"


def rollout(env, seed, steps=12, action_seed=0):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(action_seed)
    seq = [obs]
    rewards = []
    for _ in range(steps):
        obs, r, term, trunc, _ = env.step(rng.integers(0, 7, env.n_agents))
        seq.append(obs)
        rewards.append(r)
        if term or trunc:
            obs, _ = env.reset()
            seq.append(obs)
    return seq, rewards


@pytest.mark.parametrize("scenario", ["intersection", "intersection_v1", "highway", "merge", "merge_v1", "highway_v1"])
def test_same_seed_same_observations_and_rewards(scenario):
    env_a = CentralisedEnv(scenario, config={"attackers": 1})
    env_b = CentralisedEnv(scenario, config={"attackers": 1})
    seq_a, rew_a = rollout(env_a, seed=7)
    seq_b, rew_b = rollout(env_b, seed=7)
    seq_c, _ = rollout(env_a, seed=7)  # the same env again
    assert rew_a == rew_b
    for a, b, c in zip(seq_a, seq_b, seq_c, strict=True):
        for k in a:
            np.testing.assert_array_equal(a[k], b[k])
            np.testing.assert_array_equal(a[k], c[k])
    seq_d, _ = rollout(env_a, seed=8)
    assert not np.array_equal(seq_a[0]["pose"], seq_d[0]["pose"])


def test_observation_contract_and_pose_history():
    env = CentralisedEnv("intersection", config={"history_length": 3})
    obs, _info = env.reset(seed=0)
    for key, value in obs.items():
        assert value.dtype == np.float32, key
    np.testing.assert_array_equal(obs["pose_history"], np.repeat(obs["pose"][:, None], 3, axis=1))
    assert obs["alive"].tolist() == [1, 1, 1, 1] and obs["attacker"].sum() == 0
    assert np.abs(obs["pose"]).max() <= 1.0
    poses = [obs["pose"]]
    for _ in range(3):
        obs, *_ = env.step(np.full(4, ACTION_INDEX["FASTER_MINOR"]))
        poses.append(obs["pose"])
        np.testing.assert_array_equal(obs["pose_history"][:, -1], obs["pose"])
    np.testing.assert_array_equal(obs["pose_history"], np.stack(poses[-3:], axis=1))


def test_comm_mask_at_59_and_61_metres():
    env = CentralisedEnv("highway", config={"n_agents": 3, "vehicles_count": 0})
    env.reset(seed=0)
    vs = env.scenario.controlled_vehicles
    vs[1].position = vs[0].position + np.array([59.0, 0.0])
    vs[2].position = vs[0].position + np.array([-61.0, 0.0])
    mask = env.comm_mask()
    assert mask[0, 1] == mask[1, 0] == 1.0
    assert mask[0, 2] == mask[2, 0] == 0.0
    assert np.all(np.diag(mask) == 0)
    env.scenario.agent_alive[1] = False  # a dead agent neither sends nor receives
    assert env.comm_mask()[0, 1] == env.comm_mask()[1, 0] == 0.0


def test_one_attacker_draw_for_env_and_evaluation_wrapper():
    """``draw_attackers`` is the only routine that draws attackers: CentralisedEnv and DrawAttackersWrapper use it."""
    from sb3_trustcomm.envs.config import draw_attackers
    from sb3_trustcomm.envs.toy import CommRelayEnv
    from sb3_trustcomm.evaluation import DrawAttackersWrapper

    assert draw_attackers(None, 4, np.random.default_rng(0)) == []
    assert draw_attackers([1, 3], 4, np.random.default_rng(0)) == [1, 3]
    for seed in range(20):
        idx = draw_attackers(2, 5, np.random.default_rng(seed))
        assert idx == sorted(set(idx)) and len(idx) == 2 and all(0 <= i < 5 for i in idx)
        assert idx == draw_attackers(2, 5, np.random.default_rng(seed))
    env = DrawAttackersWrapper(CommRelayEnv({"n_agents": 5}), n_attackers=2)
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        assert np.flatnonzero(obs["attacker"]).tolist() == draw_attackers(2, 5, np.random.default_rng([seed, 0xA77ACC]))


def test_attackers_fixed_counted_and_resampled():
    env = CentralisedEnv("intersection", config={"attackers": [0, 2]})
    obs, info = env.reset(seed=0)
    assert obs["attacker"].tolist() == [1, 0, 1, 0] and info["attackers"] == [0, 2]
    env = CentralisedEnv("intersection", config={"attackers": 2})
    draws = {tuple(env.reset(seed=s)[1]["attackers"]) for s in range(12)}
    assert all(len(d) == 2 for d in draws) and len(draws) > 1
    assert env.reset(seed=3)[1]["attackers"] == env.reset(seed=3)[1]["attackers"]
    env = CentralisedEnv("intersection", config={"attackers": 2, "attackers_resample": False})
    first = env.reset(seed=0)[1]["attackers"]
    assert all(env.reset(seed=s)[1]["attackers"] == first for s in range(1, 6))


def test_info_contract_and_is_success_on_last_step():
    env = CentralisedEnv("highway", config={"n_agents": 2, "vehicles_count": 0, "arrival_distance": 50.0})
    env.reset(seed=0)
    done = False
    while not done:
        obs, _reward, term, trunc, info = env.step(np.full(2, ACTION_INDEX["FASTER_MAJOR"]))
        assert info["agents_rewards"].shape == (2,)
        assert info["arrived"].dtype == bool and info["crashed"].dtype == bool
        done = term or trunc
        assert ("is_success" in info) == done
    assert info["is_success"] is True and obs["alive"].tolist() == [0, 0]
    np.testing.assert_array_equal(obs["obs"], 0.0)  # dead agents observe zeros


def test_dead_agents_actions_are_ignored():
    def run(dead_action):
        env = CentralisedEnv("intersection", config={"n_agents": 2})
        env.reset(seed=4)
        scen = env.scenario
        scen.agent_arrived[1] = True  # as if agent 1 had arrived
        scen.agent_alive[1] = False
        scen.road.vehicles.remove(scen.controlled_vehicles[1])
        out = []
        for _ in range(3):
            obs, r, *_ = env.step(np.array([IDLE, dead_action]))
            out.append((obs["obs"].copy(), obs["pose"].copy(), r))
        return out

    a, b = run(ACTION_INDEX["FASTER_MAJOR"]), run(ACTION_INDEX["SLOWER_MAJOR"])
    for (o1, p1, r1), (o2, p2, r2) in zip(a, b, strict=True):
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(p1, p2)
        assert r1 == r2


def test_step_after_episode_end_raises():
    env = CentralisedEnv("highway", config={"n_agents": 1, "vehicles_count": 0, "duration": 1.0})
    with pytest.raises(ResetNeeded):
        env.step(np.array([IDLE]))
    env.reset(seed=0)
    _, _, term, trunc, _ = env.step(np.array([IDLE]))
    assert trunc and not term
    with pytest.raises(ResetNeeded, match="reset"):
        env.step(np.array([IDLE]))
    env.reset()
    env.step(np.array([IDLE]))  # fine again after reset
    with pytest.raises(ValueError, match="shape"):
        env.reset()
        env.step(np.array([IDLE, IDLE]))


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"scenario": "roundabout"}, "roundabout"),
        ({"config": {"comm_rnage": 60}}, "comm_rnage"),
        ({"config": {"n_agents": 0}}, "n_agents"),
        ({"config": {"comm_range": -1.0}}, "comm_range"),
        ({"config": {"attackers": [4]}}, "attackers"),
        ({"config": {"attackers": 5}}, "attackers"),
        ({"config": {"attackers": [1, 1]}}, "attackers"),
        ({"config": {"history_length": 0}}, "history_length"),
    ],
)
@pytest.mark.parametrize("scenario", ["intersection", "intersection_v1"])
def test_bad_config_raises_naming_key_and_value(kwargs, key, scenario):
    with pytest.raises(ConfigError, match=key):
        CentralisedEnv(**{"scenario": scenario, **kwargs})


def test_scenario_instance_is_accepted():
    scen = IntersectionScenario(config={"n_agents": 2})
    env = CentralisedEnv(scen, config={"comm_range": 10.0})
    assert env.scenario is scen and env.n_agents == 2 and env.comm_range == 10.0


@pytest.mark.parametrize("dummy_driver", [False, True])
def test_rgb_array_render_is_not_black(monkeypatch, dummy_driver):
    if dummy_driver:  # stock highway-env renders all-black frames under SDL_VIDEODRIVER=dummy
        monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    else:
        monkeypatch.delenv("SDL_VIDEODRIVER", raising=False)
    env = CentralisedEnv("intersection", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.full(4, IDLE))
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.max() > 0 and len(np.unique(frame.reshape(-1, 3), axis=0)) > 3
    env.close()


@pytest.mark.slow
def test_subproc_vec_env_workers_resolve_ids():
    """Forkserver workers start without our imports: the 'module:id' form makes gym.make import the registering module."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    venv = make_vec_env("sb3_trustcomm.envs:TrustComm/LaneMerge-v0", n_envs=2, vec_env_cls=SubprocVecEnv, seed=0)
    obs = venv.reset()
    assert obs["obs"].shape[:2] == (2, 4)
    venv.step(np.full((2, 4), IDLE))
    venv.close()
