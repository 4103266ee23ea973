"""The batched backend's VecEnv contract: spaces, observations, infos, auto-reset, SB3 training, bad input, render."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import sb3_trustcomm
from sb3_trustcomm.batched import HIGHWAY_ENV_ONLY_KEYS, BatchedVecEnv, make_batched_vec_env
from sb3_trustcomm.envs import ConfigError

ID4, ID8 = "TrustComm/Intersection-v0", "TrustComm/Intersection8-v0"
V1, V1_8 = "TrustComm/Intersection-v1", "TrustComm/Intersection8-v1"
IDLE = 4


def _run(env: BatchedVecEnv, steps: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(steps):
        out.append(env.step(rng.integers(0, 7, size=(env.num_envs, env.n_agents))))
    return out


@pytest.mark.parametrize("env_id", [ID4, ID8, V1, V1_8])
def test_spaces_match_the_gym_env(env_id):
    venv = make_batched_vec_env(env_id, n_envs=3, seed=0, render=False)
    ref = gym.make(env_id)
    assert venv.observation_space == ref.observation_space
    assert venv.action_space == ref.action_space
    obs = venv.reset()
    for key, space in ref.observation_space.spaces.items():
        assert obs[key].shape == (3, *space.shape) and obs[key].dtype == np.float32
        assert all(space.contains(obs[key][w]) for w in range(3)), key
    assert (obs["alive"] == 1).all() and (obs["pose_history"] == obs["pose"][:, :, None]).all()


def test_step_contract_infos_and_auto_reset():
    venv = make_batched_vec_env(ID4, n_envs=8, seed=1, config={"attackers": [0]}, render=False)
    venv.reset()
    finished = 0
    for obs, rew, dones, infos in _run(venv, 40):
        assert rew.shape == (8,) and dones.shape == (8,) and len(infos) == 8
        assert (obs["attacker"][:, 0] == 1).all() and (obs["attacker"][:, 1:] == 0).all()
        for w, info in enumerate(infos):
            assert set(info) >= {"agents_rewards", "arrived", "crashed", "alive", "reward_components"}
            assert np.isclose(sum(info["reward_components"].values()), rew[w], atol=1e-5)
            if dones[w]:
                finished += 1
                term = info["terminal_observation"]
                assert isinstance(info["is_success"], bool) and set(term) == set(obs)
                assert info["is_success"] == bool(info["arrived"].all())
                assert info["episode"]["l"] >= 1
                assert (obs["alive"][w] == 1).all(), "auto-reset: a fresh episode starts with every agent alive"
                assert (term["alive"] == info["alive"]).all()
            else:
                assert "terminal_observation" not in info
            mask = obs["comm_mask"][w]
            assert (np.diag(mask) == 0).all() and (mask == mask.T).all()
            dead = obs["alive"][w] == 0
            assert (obs["obs"][w][dead] == 0).all() and (mask[dead] == 0).all()
    assert finished > 0


@pytest.mark.parametrize("env_id", [V1, V1_8])
def test_v1_episodes_no_traffic_wrecks_leave_and_45_s_limit(env_id):
    """v1 on the batched backend: no traffic ever; with ``terminate_on_any_crash=False`` a crashed agent leaves the road
    after its step and the episode runs on; an episode with an agent still driving ends by truncation at 45 s."""
    venv = make_batched_vec_env(env_id, n_envs=16, seed=2, config={"terminate_on_any_crash": False}, render=False)
    venv.reset()
    n, lengths, wrecks = venv.n_agents, [], 0
    for _obs, _rew, dones, infos in _run(venv, 60, seed=1):
        st, ag = venv.sim.state, venv.sim.agents
        assert not st.present[:, n:].any()
        assert not (st.present[:, :n] & ag.crashed).any()
        wrecks += int(ag.crashed.sum())
        lengths += [infos[w]["episode"]["l"] for w in np.nonzero(dones)[0]]
        for w in np.nonzero(dones)[0]:
            driving = bool(infos[w]["alive"].any())
            assert infos[w]["TimeLimit.truncated"] == driving and (infos[w]["episode"]["l"] == 45 or not driving)
    assert wrecks > 0 and lengths and max(lengths) <= 45


def test_same_seed_same_episodes_and_seed_changes_them():
    def trace(seed):
        venv = make_batched_vec_env(ID4, n_envs=4, seed=seed, render=False)
        first = venv.reset()["pose"].copy()
        return first, [r[1].copy() for r in _run(venv, 15)]

    a, b, c = trace(3), trace(3), trace(4)
    assert np.array_equal(a[0], b[0]) and all(np.array_equal(x, y) for x, y in zip(a[1], b[1], strict=True))
    assert not np.array_equal(a[0], c[0])


def test_sb3_learns_and_logs_rollout_stats(tmp_path):
    from stable_baselines3.common.logger import configure

    venv = make_batched_vec_env(ID4, n_envs=8, seed=0, render=False)
    model = sb3_trustcomm.TrustCommPPO(
        "TrustCommPolicy", venv, n_steps=16, batch_size=64, n_epochs=1, seed=0, device="cpu", policy_kwargs={"msg_dim": 8}
    )
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(256)
    log = (tmp_path / "progress.csv").read_text()
    assert "rollout/ep_rew_mean" in log and "rollout/success_rate" in log
    act, _ = model.predict(venv.reset(), deterministic=True)
    assert act.shape == (8, 4)


@pytest.mark.parametrize("bad", [np.nan, 7, -1, 2.5])
def test_bad_actions_name_agent_and_world(bad):
    venv = make_batched_vec_env(ID4, n_envs=3, seed=0, render=False)
    venv.reset()
    actions = np.full((3, 4), IDLE, dtype=float)
    actions[2, 1] = bad
    with pytest.raises(ValueError, match=r"agent 1 in world 2"):
        venv.step(actions)
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((3, 5), dtype=int))


@pytest.mark.parametrize(
    "config",
    [
        {"n_agnets": 4},
        {"n_agents": 0},
        {"comm_range": -1.0},
        {"attackers": [4]},
        {"lidar_cells": 0},
        {"destination": "o7"},
        {"simulation_frequency": 1},
        {"observation": {"type": "Kinematics"}},
        {"spawn_probability": 1.5},
    ],
)
def test_config_errors_are_the_gym_envs(config):
    with pytest.raises(ConfigError) as gym_exc:
        gym.make(ID4, config=config)
    with pytest.raises(ConfigError) as batched_exc:
        make_batched_vec_env(ID4, n_envs=2, config=config, render=False)
    assert str(batched_exc.value) == str(gym_exc.value)


@pytest.mark.parametrize(
    "config",
    [
        {"occluders": [[(0, 0), (1, 1)]]},  # a polygon needs 3 vertices
        {"remove_wrecks": "yes"},
        {"spawn_jitter": -1.0},
        {"spawn_probability": 0.2},  # traffic on at 5 Hz: the v1 regulation-frequency rule
        {"challenger": 1},
    ],
)
def test_v1_config_errors_are_the_gym_envs(config):
    with pytest.raises(ConfigError) as gym_exc:
        gym.make(V1, config=config)
    with pytest.raises(ConfigError) as batched_exc:
        make_batched_vec_env(V1, n_envs=2, config=config, render=False)
    assert str(batched_exc.value) == str(gym_exc.value)


def test_backend_only_keys_name_the_backend():
    for key in HIGHWAY_ENV_ONLY_KEYS:
        with pytest.raises(ConfigError, match=rf"'{key}'.*highway-env backend"):
            make_batched_vec_env(ID4, n_envs=2, config={key: True}, render=False)
    with pytest.raises(ConfigError, match=r"'traffic_slots'.*batched backend"):
        gym.make(ID4, config={"traffic_slots": 8})
    with pytest.raises(ConfigError, match="traffic_slots"):
        make_batched_vec_env(ID4, n_envs=2, config={"traffic_slots": 0}, render=False)
    with pytest.raises(ConfigError, match="not supported by the batched backend"):
        make_batched_vec_env("TrustComm/Highway-v0", n_envs=2, render=False)
    with pytest.raises(ConfigError, match="n_envs"):
        make_batched_vec_env(ID4, n_envs=0)


def test_traffic_capacity_overflow_is_counted_not_silent():
    venv = make_batched_vec_env(ID4, n_envs=4, seed=0, config={"traffic_slots": 2, "spawn_probability": 1.0}, render=False)
    venv.reset()
    _run(venv, 5)
    assert venv.sim.overflow > 0
    assert venv.sim.state.present[:, 4:].sum(axis=1).max() <= 2


def test_render_draws_a_world_with_highway_envs_viewer():
    venv = make_batched_vec_env(ID4, n_envs=2, seed=0)
    venv.reset()
    _run(venv, 2)
    frame = venv.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8 and frame.std() > 0
    images = venv.get_images()
    assert len(images) == 2 and images[1].shape == frame.shape


BATCHED_YML = """
TrustComm/Intersection-v0:
  policy: TrustCommPolicy
  backend: batched
  n_timesteps: !!float 256
  n_envs: 8
  n_steps: 16
  batch_size: 64
  n_epochs: 1
  policy_kwargs: {msg_dim: 4, hidden_dim: 16, latent_dim: 16, critic_dim: 16}
  env_kwargs:
    config: {attackers: [0], traffic_slots: 16}
"""


def test_zoo_backend_key_and_cli_flag(tmp_path):
    from stable_baselines3.common.vec_env import VecMonitor

    from sb3_trustcomm.cli import main
    from sb3_trustcomm.config import ConfigError as ZooConfigError
    from sb3_trustcomm.config import load_config, validate_entry

    path = tmp_path / "trustcomm_ppo.yml"
    path.write_text(BATCHED_YML)
    cfg = load_config(path, ID4)
    assert cfg.backend == "batched" and "backend" not in cfg.algo_kwargs
    env = cfg.make_env(seed=0, monitor_dir=str(tmp_path / "mon"))
    assert isinstance(env, VecMonitor) and isinstance(env.venv, BatchedVecEnv) and env.num_envs == 8
    for bad, match in [({"backend": "gpu"}, "backend"), ({"env_kwargs": {"config": {"traffic_slots": 8}}}, "batched")]:
        with pytest.raises(ZooConfigError, match=match):
            validate_entry({**{k: v for k, v in cfg.raw.items() if k != "backend"}, **bad}, ID4, "t.yml", "ppo")
    with pytest.raises(ZooConfigError, match="batched backend simulates"):
        validate_entry({**cfg.raw}, "TrustComm/Highway-v0", "t.yml", "ppo")
    run = tmp_path / "run"
    hw = tmp_path / "hw.yml"
    hw.write_text(BATCHED_YML.replace("  backend: batched\n", "").replace(", traffic_slots: 16", ""))
    assert main(["train", "--env", ID4, "-c", str(hw), "--backend", "batched", "--out", str(run), "--no-progress-bar"]) == 0
    assert (run / "model.zip").is_file() and "backend: batched" in (run / "config.yml").read_text()
    assert list((run / "monitor").glob("*.csv"))


def test_single_world_view_and_its_drawing_match_the_batched_world():
    """SingleWorldEnv: the gymnasium view of one batched world (render --backend batched) draws that world's agents and
    the v1 buildings with the highway-env viewer; an episode ends with its final observation, not the reset one."""
    from sb3_trustcomm.batched import SingleWorldEnv
    from sb3_trustcomm.experiment.render import occluder_pixels, world_to_pixels

    env = SingleWorldEnv(make_batched_vec_env(V1, n_envs=1, seed=0))
    obs, _ = env.reset(seed=5)
    assert obs["obs"].shape == (4, 40) and (obs["alive"] == 1).all()
    frame = env.render()
    assert frame.ndim == 3 and frame.dtype == np.uint8
    scenario = env.unwrapped.scenario
    assert np.array_equal(scenario.agent_positions(), env.venv.sim.state.pos[0, :4])
    assert world_to_pixels(env, scenario.agent_positions()).shape == (4, 2) and len(occluder_pixels(env)) == 4
    rng, done, steps = np.random.default_rng(0), False, 0
    while not done:
        obs, reward, term, trunc, info = env.step(rng.integers(0, 7, size=4))
        done, steps = term or trunc, steps + 1
        assert isinstance(reward, float) and obs["obs"].shape == (4, 40)
    assert steps == info["episode"]["l"] and trunc == info["TimeLimit.truncated"]
    assert (obs["alive"] == info["alive"]).all()
    with pytest.raises(ValueError, match="n_envs=1, render=True"):
        SingleWorldEnv(make_batched_vec_env(V1, n_envs=2, seed=0, render=False))


def test_cli_render_backend_batched(tmp_path, capsys):
    import json

    from sb3_trustcomm.cli import main

    venv = make_batched_vec_env(V1, n_envs=2, seed=0, render=False)
    model = sb3_trustcomm.TrustCommPPO(
        "TrustCommPolicy", venv, n_steps=8, batch_size=16, n_epochs=1, seed=0, device="cpu", policy_kwargs={"msg_dim": 4}
    )
    model.save(tmp_path / "model")
    out = tmp_path / "render"
    args = ["render", str(tmp_path / "model.zip"), "--env", V1, "--max-steps", "3", "--png-only", "--out", str(out)]
    assert main([*args, "--backend", "batched"]) == 0
    assert len(list(out.glob("frame_*.png"))) == 3
    episode = json.loads((out / "episode.json").read_text())
    assert episode["backend"] == "batched" and len(episode["positions"]) == 3
    with pytest.raises(SystemExit):
        main([*args[:3], "TrustComm/LaneMerge-v0", *args[4:], "--backend", "batched", "--out", str(tmp_path / "r2")])
    assert "not supported by the batched backend" in capsys.readouterr().err
