"""The SB3 + PettingZoo + SuperSuit recipe on ParallelView (issue 10): pettingzoo_env_to_vec_env_v1 +
concat_vec_envs_v1 + black_death_v3 with ``flat=True, pad_dead=True``."""

from __future__ import annotations

import numpy as np
import pytest
import supersuit as ss
from pettingzoo.test import parallel_api_test

from sb3_trustcomm.envs import ParallelView

CONFIG = {"n_agents": 3}


def _recipe(num_vec_envs: int = 2, pad_dead: bool = True):
    env = ss.black_death_v3(ParallelView("intersection", config=CONFIG, flat=True, pad_dead=pad_dead))
    venv = ss.pettingzoo_env_to_vec_env_v1(env)
    return ss.concat_vec_envs_v1(venv, num_vec_envs, num_cpus=0, base_class="stable_baselines3")


def test_pad_dead_passes_the_parallel_api_test() -> None:
    parallel_api_test(ParallelView("intersection", config=CONFIG, flat=True, pad_dead=True), num_cycles=200)


def test_pad_dead_zeroes_the_dead_and_ends_everyone_together() -> None:
    env = ParallelView("intersection", config=CONFIG, flat=True, pad_dead=True)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    seen_dead = False
    for _ in range(500):
        obs, rewards, terms, truncs, infos = env.step({a: int(rng.integers(7)) for a in env.agents})
        assert set(obs) == set(env.possible_agents)  # nobody leaves early
        for agent, info in infos.items():
            if not info["alive"]:
                seen_dead = True
                assert not obs[agent].any() and rewards[agent] == 0.0
        if any(terms.values()) or any(truncs.values()):
            assert all(terms.values()) and all(truncs.values()) and not env.agents
            assert {i["episode_end"] for i in infos.values()} <= {"terminated", "truncated"}
            env.reset(seed=1)
    assert seen_dead, "no agent arrived or crashed in 500 steps: the padding was not exercised"


def test_recipe_steps_across_episode_ends_and_trains() -> None:
    from stable_baselines3 import PPO

    venv = _recipe()
    venv.venv.reset(seed=0)  # SuperSuit 3.11's SB3 wrapper has no working seed(): seed the inner ConcatVecEnv
    dones = 0
    for _ in range(300):
        _, _, done, _ = venv.step(np.array([venv.action_space.sample() for _ in range(venv.num_envs)]))
        dones += int(done.sum())
    assert dones > 0, "no episode ended in 300 steps"
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1)  # PPO(seed=...) calls the broken seed()
    model.learn(192)
    assert model.num_timesteps >= 192
    venv.close()


def test_default_mode_with_black_death_is_the_documented_supersuit_limit() -> None:
    """Agents leaving + black_death_v3: SuperSuit 3.11 never sees the episode end (it wants terminations AND
    truncations). If this stops failing, SuperSuit changed: update the ParallelView docstring."""
    venv = _recipe(num_vec_envs=1, pad_dead=False)
    venv.venv.reset(seed=0)
    with pytest.raises(RuntimeError, match="no live agents"):
        for _ in range(500):
            venv.step(np.array([venv.action_space.sample() for _ in range(venv.num_envs)]))
