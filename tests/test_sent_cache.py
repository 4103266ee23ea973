"""TrustCommPPO(reuse_attack_messages=True): the rollout's sent messages replace the attack's re-run in train()."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th

from sb3_trustcomm.attacks import make_attack
from sb3_trustcomm.callbacks import AttackCallback
from sb3_trustcomm.common.sent_cache import ReplaySentMessages, SentMessageRolloutBuffer
from sb3_trustcomm.envs.toy import CommRelayEnv
from sb3_trustcomm.ppo_trustcomm import MagicPolicy, TrustCommPolicy, TrustCommPPO

KW = {"n_steps": 32, "batch_size": 16, "n_epochs": 2, "seed": 0, "device": "cpu"}
# rollout batch (n_envs) = minibatch: the same matmul kernels in both passes. With rollout batch 1 vs minibatch 16 the
# networks agree only to a few float32 ulps on attacked messages (batch-size dependent BLAS), attack or cache aside.
VEC_KW = {"n_steps": 4, "batch_size": 8, "n_epochs": 2, "seed": 0, "device": "cpu"}


def make_env():
    return CommRelayEnv({"n_agents": 3, "horizon": 8, "attackers": (0,)})


def make_vec_env():
    from stable_baselines3.common.vec_env import DummyVecEnv

    return DummyVecEnv([make_env] * 8)


def params(model):
    return [p.detach().clone() for p in model.policy.parameters()]


@pytest.mark.parametrize("policy", [TrustCommPolicy, MagicPolicy])
@pytest.mark.parametrize(
    "attack", ["pgd:epsilon=0.3,steps=3", "gaussian:sigma=0.5", "pgd:epsilon=0.3,steps=3,random_start=true"]
)
def test_first_minibatch_ratio_exactly_one_for_every_attack(policy, attack):
    from sb3_trustcomm.config import parse_attack_spec

    spec = parse_attack_spec(attack)
    model = TrustCommPPO(policy, make_vec_env(), reuse_attack_messages=True, **VEC_KW)
    built = spec.build()
    model.learn(64, callback=AttackCallback(built, start_timestep=0))  # two rollouts of 32, two train() calls
    assert isinstance(model.rollout_buffer, SentMessageRolloutBuffer) and model.rollout_buffer.has_sent
    assert model.first_ratio_max_dev == 0.0
    assert model.policy.attack is built  # the attack is back after train()


@pytest.mark.parametrize("attack", [("gaussian", {"sigma": 0.5}), ("pgd", {"epsilon": 0.3, "steps": 3, "random_start": True})])
def test_random_attacks_break_the_ratio_when_re_run(attack):
    """The class of bug the cache removes: a stochastic attack re-run in train() draws other messages."""
    model = TrustCommPPO(TrustCommPolicy, make_vec_env(), **VEC_KW)
    model.learn(32, callback=AttackCallback(make_attack(attack[0], **attack[1]), start_timestep=0))
    assert model.first_ratio_max_dev > 1e-5


def test_clean_training_unchanged_by_the_option():
    a = TrustCommPPO(TrustCommPolicy, make_env(), **KW).learn(64)
    b = TrustCommPPO(TrustCommPolicy, make_env(), reuse_attack_messages=True, **KW).learn(64)
    assert all(th.equal(x, y) for x, y in zip(params(a), params(b), strict=True))
    assert not b.rollout_buffer.has_sent


def test_reuse_trains_without_running_the_attack_in_train(monkeypatch):
    attack = make_attack("pgd", epsilon=0.3, steps=3)
    calls = {"n": 0}
    original = attack.perturb

    def counting(*args, **kwargs):
        calls["n"] += 1
        return original(*args, **kwargs)

    monkeypatch.setattr(attack, "perturb", counting)
    model = TrustCommPPO(TrustCommPolicy, make_env(), reuse_attack_messages=True, **KW)
    model.learn(32, callback=AttackCallback(attack, start_timestep=0))
    # 32 rollout forwards + SB3's bootstrap value at the end (+ truncation bootstraps): none from train()'s 4 batches
    rollout_calls = calls["n"]
    assert 32 <= rollout_calls <= 40
    rerun = TrustCommPPO(TrustCommPolicy, make_env(), **KW)
    calls["n"] = 0
    rerun.learn(32, callback=AttackCallback(attack, start_timestep=0))
    assert calls["n"] == rollout_calls + 2 * 32 // 16  # the re-run version attacks every minibatch again


def test_replay_passes_gradient_straight_through_and_keeps_values():
    replay = ReplaySentMessages()
    clean = th.randn(4, 3, 5, requires_grad=True)
    sent = th.randn(4, 3, 5)
    sent[1, 0, 0] = float("nan")
    valid = th.tensor([True, True, False, True])
    replay.load(sent, valid)
    out = replay.perturb(clean, th.ones(4, 3, dtype=th.bool), None, th.ones(4, 3, 3))
    assert th.equal(out[valid & ~th.isnan(out).any(-1).any(-1)], sent[valid & ~th.isnan(sent).any(-1).any(-1)])
    assert th.isnan(out[1, 0, 0]) and th.equal(out[2], clean[2])
    out.nan_to_num(0.0).sum().backward()
    grad = clean.grad.numpy()
    assert np.all(grad[[0, 2, 3]] == 1.0) and grad[1, 0, 0] == 0.0 and grad[1, 1, 0] == 1.0
    with pytest.raises(RuntimeError, match="stored messages"):
        ReplaySentMessages().perturb(clean, None, None, None)


def test_reuse_needs_the_default_buffer():
    from stable_baselines3.common.buffers import DictRolloutBuffer

    class Custom(DictRolloutBuffer):
        pass

    with pytest.raises(ValueError, match="reuse_attack_messages"):
        TrustCommPPO(TrustCommPolicy, make_env(), reuse_attack_messages=True, rollout_buffer_class=Custom)


def test_saved_model_keeps_the_option(tmp_path):
    model = TrustCommPPO(TrustCommPolicy, make_env(), reuse_attack_messages=True, **KW)
    model.save(tmp_path / "m.zip")
    loaded = TrustCommPPO.load(tmp_path / "m.zip", env=make_env())
    assert loaded.reuse_attack_messages and isinstance(loaded.rollout_buffer, SentMessageRolloutBuffer)
