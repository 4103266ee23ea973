"""AME-style certified baseline (issue 13, item 2): vote, certificate soundness, training, evaluation."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import sb3_trustcomm  # noqa: F401
from sb3_trustcomm import AMEPolicy, TrustCommPPO, evaluate
from sb3_trustcomm.config import METHODS
from sb3_trustcomm.policies import certified_radius

ENV = "TrustComm/CommRelay-v0"


def _env(n_agents: int = 4):
    return gym.make(ENV, config={"n_agents": n_agents, "attackers": [0]})


def test_certified_radius_by_hand():
    # one receiver, 3 subsets, each hears a different single sender (k = 1)
    heard = torch.zeros(1, 1, 3, 4)
    for d, j in enumerate((1, 2, 3)):
        heard[0, 0, d, j] = 1
    unanimous = torch.tensor([[[2, 2, 2]]])
    actions, radius = certified_radius(unanimous, heard, 4)
    assert actions.item() == 2 and radius.item() == 1  # gap 3 > 2 * 1; with 2 attackers 2 * 2 = 4 >= 3
    split = torch.tensor([[[2, 2, 1]]])
    actions, radius = certified_radius(split, heard, 4)
    assert actions.item() == 2 and radius.item() == 0  # gap 1: one attacker can flip a vote
    tie = torch.tensor([[[0, 1, 3]]])
    assert certified_radius(tie, heard, 4)[0].item() == 0  # ties -> lowest index


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), attacker=st.integers(0, 4), scale=st.sampled_from([1.0, 1e6]))
def test_certificate_is_sound_the_vote_never_changes_within_the_radius(seed, attacker, scale):
    torch.manual_seed(seed)
    env = _env(5)
    policy = AMEPolicy(env.observation_space, env.action_space, lambda _: 1e-3, ablate_k=1)
    obs, _ = env.reset(seed=seed)
    obs_t, _ = policy.obs_to_tensor(obs)
    net = policy.mlp_extractor
    cobs = policy.comm_obs(obs_t)
    enc = net.encode(cobs)
    with torch.no_grad():
        actions, radius, _ = net.vote(cobs, enc, enc.messages, policy.action_net.per_agent)
        g = torch.Generator().manual_seed(seed)
        for _ in range(5):  # arbitrary messages from one attacker, in range or huge
            sent = enc.messages.clone()
            sent[:, attacker] = (torch.rand(sent[:, attacker].shape, generator=g) * 2 - 1) * scale
            new_actions, _, _ = net.vote(cobs, enc, sent, policy.action_net.per_agent)
            certified = radius >= 1
            certified[:, attacker] = False  # the attacker's own action is not a victim's
            assert torch.equal(new_actions[certified], actions[certified])


def test_ame_trains_saves_loads_and_logs_its_certificate(tmp_path):
    assert METHODS["ame"] == "AMEPolicy"
    env = _env()
    model = TrustCommPPO("AMEPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=0, policy_kwargs={"ablate_k": 1})
    model.learn(128)
    assert model.policy.mlp_extractor.n_subsets == 3
    model.save(tmp_path / "ame.zip")
    loaded = TrustCommPPO.load(tmp_path / "ame.zip", env=env)
    obs, _ = env.reset(seed=1)
    a1, _ = model.predict(obs, deterministic=True)
    a2, _ = loaded.predict(obs, deterministic=True)
    assert np.array_equal(a1, a2)
    stats = loaded.policy.last_stats
    assert 0.0 <= stats["ame_certified_radius"] <= 3 and 0.0 <= stats["ame_certified_frac"] <= 1.0
    res = evaluate(loaded, ENV, attack="pgd", n_episodes=1, seeds=[0], env_kwargs={"config": {"n_agents": 4}})
    assert "ame_certified_radius" in res.comm_stats and np.isfinite(res.comm_stats["ame_certified_radius"])


def test_ame_rejects_a_subset_size_it_cannot_read():
    env = _env()
    with pytest.raises(ValueError, match="ablate_k=4"):
        AMEPolicy(env.observation_space, env.action_space, lambda _: 1e-3, ablate_k=4)
