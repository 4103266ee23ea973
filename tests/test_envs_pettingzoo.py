"""ParallelView: PettingZoo API and seed tests, agents leaving, rewards, state."""

from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from sb3_trustcomm.envs import ParallelView
from sb3_trustcomm.envs.actions import ACTION_INDEX


@pytest.mark.parametrize(
    ("scenario", "flat"),
    [
        ("intersection", False),
        ("intersection_v1", False),
        ("merge", True),
        ("merge_v1", False),
        ("highway", False),
        ("highway_v1", True),
    ],
)
def test_parallel_api(scenario, flat):
    env = ParallelView(scenario, flat=flat)
    parallel_api_test(env, num_cycles=30)


@pytest.mark.parametrize("flat", [False, True])
def test_parallel_seed(flat):
    parallel_seed_test(lambda: ParallelView("intersection", config={"attackers": 1}, flat=flat), num_cycles=20)


def test_spaces_and_state():
    env = ParallelView("intersection", config={"n_agents": 3})
    obs, _infos = env.reset(seed=0)
    assert env.agents == env.possible_agents == ["agent_0", "agent_1", "agent_2"]
    d = env.env.obs_dim
    for agent, o in obs.items():
        assert env.observation_space(agent).contains(o)
        assert o["obs"].shape == (d,) and o["pose"].shape == (4,) and o["neighbours"].shape == (3,)
        assert o["neighbours"][env.possible_agents.index(agent)] == 0
    state = env.state()
    assert state.shape == env.state_space.shape == (3 * (d + 5),)
    assert env.state_space.contains(state)
    flat = ParallelView("intersection", config={"n_agents": 3}, flat=True)
    fobs, _ = flat.reset(seed=0)
    np.testing.assert_array_equal(fobs["agent_1"], np.concatenate([obs["agent_1"][k] for k in ("obs", "pose", "neighbours")]))
    assert env.render_mode is None


def test_agents_leave_on_arrival_and_rewards():
    env = ParallelView(
        "highway",
        config={"n_agents": 2, "vehicles_count": 0, "arrival_distance": 80.0, "initial_speed_range": [20.0, 20.001]},
        shared_reward=False,
    )
    env.reset(seed=0)
    # agent_0 speeds up and arrives first; agent_1 brakes
    actions = {"agent_0": ACTION_INDEX["FASTER_MAJOR"], "agent_1": ACTION_INDEX["SLOWER_MAJOR"]}
    left = None
    while env.agents:
        obs, rewards, terms, _truncs, infos = env.step({a: actions[a] for a in env.agents})
        assert set(obs) == set(rewards) == set(terms)
        if terms.get("agent_0") and left is None:
            left = env.agents[:]
            assert infos["agent_0"]["arrived"] and rewards["agent_0"] > 0.9
            assert rewards.get("agent_1", 0.0) < 0.5  # individual reward: agent_1 does not get agent_0's bonus
    assert left == ["agent_1"]


def test_example_script_runs(capsys):
    import runpy
    import sys

    argv = sys.argv
    sys.argv = ["pettingzoo_view.py", "--episodes", "1", "--scenario", "merge"]
    try:
        runpy.run_path("examples/pettingzoo_view.py", run_name="__main__")
    finally:
        sys.argv = argv
    out = capsys.readouterr().out
    assert "episode 0" in out and "success" in out
