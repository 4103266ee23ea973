"""Auxiliary losses (comm/losses.py), random message corruption (comm/corruption.py) and the toy env."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st
from stable_baselines3.common.env_checker import check_env

from sb3_trustcomm.comm.corruption import CORRUPTION_KINDS, MessageCorruption
from sb3_trustcomm.comm.losses import message_to_prob, recon_mse, tom_kl, trust_bce
from sb3_trustcomm.envs.toy import ENV_ID, N_SYMBOLS, CommRelayEnv, register_toy


def _messages(b: int = 5, n: int = 4, d: int = 6, seed: int = 0) -> torch.Tensor:
    return torch.tanh(2.0 * torch.randn(b, n, d, generator=torch.Generator().manual_seed(seed)))


# ---------------------------------------------------------------------------------------------------- tom_kl
def test_tom_kl_zero_for_identical_and_positive_otherwise():
    m = _messages()
    w = torch.ones(5, 4)
    assert tom_kl(m, m.clone(), w).item() == pytest.approx(0.0, abs=1e-7)
    other = _messages(seed=1)
    assert tom_kl(m, other, w).item() > 0.01


@given(st.integers(0, 10_000))
def test_tom_kl_nonnegative_and_zero_iff_equal(seed):
    m, q = _messages(seed=seed), _messages(seed=seed + 1)
    w = torch.ones(5, 4)
    assert tom_kl(m, q, w).item() >= 0.0
    assert tom_kl(q, q, w).item() == pytest.approx(0.0, abs=1e-7)


def test_tom_kl_matches_bernoulli_kl_and_is_summed_over_dims():
    m = torch.tensor([[[0.5, -0.2]]])
    q = torch.tensor([[[0.0, 0.3]]])
    p_, q_ = (1 + m) / 2, (1 + q) / 2
    expected = torch.distributions.kl_divergence(torch.distributions.Bernoulli(p_), torch.distributions.Bernoulli(q_))
    assert tom_kl(m, q, torch.ones(1, 1)).item() == pytest.approx(expected.sum().item(), rel=1e-5)


def test_tom_kl_weighting_and_target_detached():
    m = _messages().requires_grad_(True)
    q = _messages(seed=1).requires_grad_(True)
    w = torch.zeros(5, 4)
    w[:, 0] = 1.0
    loss = tom_kl(m, q, w)
    # only sender 0 counts: equal to the loss restricted to sender 0
    assert loss.item() == pytest.approx(tom_kl(m[:, :1], q[:, :1], torch.ones(5, 1)).item(), rel=1e-6)
    loss.backward()
    assert m.grad is None  # target is detached: ToM imitates the message head, not the other way round
    assert q.grad[:, 1:].abs().sum() == 0 and q.grad[:, 0].abs().sum() > 0


def test_losses_are_zero_without_weight_and_finite_at_extremes():
    m = torch.tensor([[[1.0, -1.0]]])
    q = torch.tensor([[[-1.0, 1.0]]], requires_grad=True)
    loss = tom_kl(m, q, torch.ones(1, 1))
    assert torch.isfinite(loss)
    loss.backward()
    assert torch.isfinite(q.grad).all()
    zero = tom_kl(m, q, torch.zeros(1, 1))
    assert zero.item() == 0.0
    trust = torch.tensor([[0.0, 1.0]], requires_grad=True)
    bce = trust_bce(trust, torch.tensor([[False, True]]), torch.ones(1, 2))
    assert torch.isfinite(bce) and bce.item() > 10  # maximally wrong, but finite
    bce.backward()
    assert torch.isfinite(trust.grad).all()
    assert trust_bce(trust, torch.tensor([[False, True]]), torch.zeros(1, 2)).item() == 0.0
    assert recon_mse(torch.zeros(1, 2, 2, 3), torch.ones(1, 2, 3), torch.zeros(1, 2, 2)).item() == 0.0


def test_message_to_prob_is_clamped_bijection():
    m = torch.linspace(-1, 1, 11)
    p = message_to_prob(m)
    assert (p > 0).all() and (p < 1).all()
    assert torch.all(p[1:] > p[:-1])


# ---------------------------------------------------------------------------------------------------- trust_bce
def test_trust_bce_targets_and_mask():
    corrupted = torch.tensor([[True, False, False]])
    good = torch.tensor([[0.01, 0.99, 0.99]])
    bad = torch.tensor([[0.99, 0.01, 0.01]])
    w = torch.ones(1, 3)
    assert trust_bce(good, corrupted, w) < 0.02 < trust_bce(bad, corrupted, w)
    # masked-out senders do not count: a wrong trust on sender 0 is ignored
    w0 = torch.tensor([[0.0, 1.0, 1.0]])
    mixed = torch.tensor([[0.99, 0.99, 0.99]])
    assert trust_bce(mixed, corrupted, w0).item() == pytest.approx(-np.log(0.99), rel=1e-4)


def test_loss_shape_errors_name_the_shapes():
    with pytest.raises(ValueError, match=r"\(B, N\)"):
        trust_bce(torch.rand(2, 3), torch.zeros(2, 4, dtype=torch.bool), torch.ones(2, 3))
    with pytest.raises(ValueError, match="pair_mask"):
        recon_mse(torch.zeros(1, 2, 2, 3), torch.zeros(1, 2, 3), torch.ones(1, 2, 3))
    with pytest.raises(ValueError, match="predicted"):
        tom_kl(torch.zeros(1, 2, 3), torch.zeros(1, 2, 4), torch.ones(1, 2))


# ---------------------------------------------------------------------------------------------------- recon_mse
def test_recon_mse_pairs_and_mask():
    target = _messages(b=2, n=3, d=4)
    recon = target.unsqueeze(1).expand(2, 3, 3, 4).clone()
    mask = torch.ones(2, 3, 3)
    assert recon_mse(recon, target, mask).item() == 0.0
    recon[:, 0, 2] += 1.0  # receiver 0's reconstruction of sender 2 is off by 1 in every dim
    only_pair = torch.zeros(2, 3, 3)
    only_pair[:, 0, 2] = 1.0
    assert recon_mse(recon, target, only_pair).item() == pytest.approx(1.0)
    assert recon_mse(recon, target, mask).item() == pytest.approx(1.0 / 9.0)
    only_pair[:, 0, 2] = 0.0
    only_pair[:, 1, 2] = 1.0  # the same sender seen by another receiver: exact
    assert recon_mse(recon, target, only_pair).item() == 0.0


# ---------------------------------------------------------------------------------------------------- corruption
@pytest.mark.parametrize("kind", CORRUPTION_KINDS)
def test_corruption_flags_exactly_the_changed_messages(kind):
    m = _messages(b=64, n=4, d=8)
    corrupt = MessageCorruption(p_corrupt=0.5, kinds=(kind,), max_magnitude=1.0)
    out, flag = corrupt(m, generator=torch.Generator().manual_seed(1))
    assert out.shape == m.shape and flag.shape == (64, 4) and flag.dtype == torch.bool
    change = (out - m).abs().amax(dim=-1)
    assert torch.equal(change > 0, flag)
    assert (change[flag] >= corrupt.min_magnitude - 1e-6).all()
    assert out.abs().max() <= 1.0
    assert 0.3 < flag.float().mean() < 0.7


def test_corruption_edge_cases_still_change_flagged_messages():
    # zeros: sign_flip and scale are no-ops, swap of identical messages is a no-op -> fallback shift
    m = torch.zeros(32, 3, 4)
    for kind in ("sign_flip", "scale", "swap"):
        out, flag = MessageCorruption(p_corrupt=1.0, kinds=(kind,))(m, torch.Generator().manual_seed(0))
        assert flag.all()
        assert ((out - m).abs().amax(-1) > 0).all()
    # saturated messages stay in range
    out, _ = MessageCorruption(p_corrupt=1.0, max_magnitude=2.0)(torch.ones(16, 3, 4))
    assert out.abs().max() <= 1.0


def test_corruption_is_reproducible_and_p_zero_is_identity():
    m = _messages()
    a = MessageCorruption()(m, torch.Generator().manual_seed(7))
    b = MessageCorruption()(m, torch.Generator().manual_seed(7))
    assert torch.equal(a[0], b[0]) and torch.equal(a[1], b[1])
    out, flag = MessageCorruption(p_corrupt=0.0)(m)
    assert torch.equal(out, m) and not flag.any()


def test_corruption_validates_arguments():
    with pytest.raises(ValueError, match="p_corrupt"):
        MessageCorruption(p_corrupt=1.5)
    with pytest.raises(ValueError, match="'laser'"):
        MessageCorruption(kinds=("gaussian", "laser"))
    with pytest.raises(ValueError, match="max_magnitude"):
        MessageCorruption(max_magnitude=0.0)
    with pytest.raises(ValueError, match=r"\(B, N, D\)"):
        MessageCorruption()(torch.zeros(3, 4))


def test_corruption_does_not_know_the_attacker():
    import sb3_trustcomm.comm.corruption as module

    with open(module.__file__) as f:
        imports = [line for line in f if line.lstrip().startswith(("import ", "from "))]
    assert imports and not any("attack" in line for line in imports)


# ---------------------------------------------------------------------------------------------------- toy env
def test_toy_env_passes_check_env_and_contract():
    env = CommRelayEnv({"n_agents": 3, "history": 5})
    with pytest.warns(UserWarning):  # SB3 warns about non-1D Dict entries; the layout is the contract
        check_env(env)
    obs, _ = env.reset(seed=0)
    assert obs["obs"].shape == (3, env.obs_dim)
    assert obs["pose_history"].shape == (3, 5, 4)
    np.testing.assert_array_equal(obs["pose_history"][:, -1], obs["pose"])
    assert np.all(np.diag(obs["comm_mask"]) == 0)
    assert env.action_space.nvec.tolist() == [N_SYMBOLS] * 3


def test_toy_env_communication_matters_and_is_seeded():
    env = CommRelayEnv()
    obs, _ = env.reset(seed=1)
    scouts = obs["obs"][:, 0]
    assert scouts.sum() == 1  # exactly one agent sees the symbol
    symbol = int(np.argmax(obs["obs"][scouts == 1][0, 1 : 1 + N_SYMBOLS]))
    _, reward, *_rest, info = env.step(np.full(4, symbol))
    assert reward == 1.0 and info["agents_rewards"].tolist() == [1.0] * 4
    # seeding: same seed, same trajectory
    a, b = CommRelayEnv(), CommRelayEnv()
    oa, _ = a.reset(seed=5)
    ob, _ = b.reset(seed=5)
    for _ in range(20):
        act = np.zeros(4, dtype=np.int64)
        oa, ra, *_ = a.step(act)
        ob, rb, *_ = b.step(act)
        assert ra == rb
        for key in oa:
            np.testing.assert_array_equal(oa[key], ob[key])
    assert not np.allclose(oa["pose"], CommRelayEnv().reset(seed=6)[0]["pose"])  # poses move and differ


def test_toy_env_success_and_random_policy_fails():
    env = CommRelayEnv({"horizon": 8})
    obs, _ = env.reset(seed=0)
    done, info = False, {}
    while not done:  # oracle: everyone plays the scout's symbol
        symbol = int(np.argmax(obs["obs"][obs["obs"][:, 0] == 1][0, 1 : 1 + N_SYMBOLS]))
        obs, _, done, _, info = env.step(np.full(4, symbol))
    assert info["is_success"] and info["team_accuracy"] == 1.0
    env.action_space.seed(0)
    successes = []
    for episode in range(20):
        env.reset(seed=episode)
        done = False
        while not done:
            _, _, done, _, info = env.step(env.action_space.sample())
        successes.append(info["is_success"])
    assert not any(successes)


def test_toy_env_config_errors_and_dead_agents():
    with pytest.raises(ValueError, match="'n_agent'"):
        CommRelayEnv({"n_agent": 3})
    with pytest.raises(ValueError, match="attackers"):
        CommRelayEnv({"attackers": (7,)})
    env = CommRelayEnv({"dead_prob": 0.5, "attackers": (1,)})
    for seed in range(10):
        obs, _ = env.reset(seed=seed)
        dead = obs["alive"] == 0
        assert obs["alive"].sum() >= 1
        assert np.all(obs["obs"][dead] == 0) and np.all(obs["comm_mask"][dead] == 0)
        assert obs["attacker"].tolist() == [0, 1, 0, 0]


def test_toy_env_registered():
    register_toy()
    register_toy()  # idempotent
    env = gym.make(ENV_ID, config={"n_agents": 2})
    assert env.unwrapped.n_agents == 2
