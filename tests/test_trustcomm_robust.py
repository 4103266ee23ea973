"""TrustCommRobust (issue 25, item 2): the ToM consistency bound, message dropout, bad input, registration, save /
load, training, and the white-box attacks and the worst-case ensemble against it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

import sb3_trustcomm  # noqa: F401  (registers the env ids)
from sb3_trustcomm import TrustCommPPO, TrustCommRobustPolicy, evaluate, make_attack
from sb3_trustcomm.attacks.adaptive import _Context
from sb3_trustcomm.comm.sanitize import sanitize_messages
from sb3_trustcomm.config import METHODS
from sb3_trustcomm.envs.toy import CommRelayEnv
from sb3_trustcomm.policies import TrustCommRobustConfig, TrustCommRobustNetwork
from sb3_trustcomm.policies.robust import consistency_bound, dropout_mask

TOY = {"n_agents": 4, "horizon": 6, "attackers": [0]}
ROOT = Path(__file__).resolve().parents[1]


def _policy(**kwargs) -> TrustCommRobustPolicy:
    env = CommRelayEnv(TOY)
    torch.manual_seed(0)
    return TrustCommRobustPolicy(env.observation_space, env.action_space, lambda _: 1e-3, **kwargs)


def _batch(policy, seed: int = 0):
    env = CommRelayEnv(TOY)
    obs, _ = env.reset(seed=seed)
    obs_t, _ = policy.obs_to_tensor(obs)
    cobs = policy.comm_obs(obs_t)
    return obs, obs_t, cobs, policy.mlp_extractor.encode(cobs)


# --------------------------------------------------------------------------------------------------- config
@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"tom_radius": 0.0}, "tom_radius"),
        ({"tom_radius": 2.5}, "tom_radius"),
        ({"tom_radius": "wide"}, "tom_radius"),
        ({"message_dropout": 1.0}, "message_dropout"),
        ({"message_dropout": -0.1}, "message_dropout"),
        ({"message_dropout": True}, "message_dropout"),
        ({"tom_radiuss": 0.3}, "tom_radiuss"),
    ],
)
def test_bad_options_are_refused_naming_them(kwargs, name):
    with pytest.raises(ValueError, match=name):
        TrustCommRobustConfig.from_kwargs(kwargs)
    with pytest.raises(ValueError, match=name):
        _policy(**kwargs)


def test_config_defaults_and_trustcomm_fields():
    cfg = TrustCommRobustConfig.from_kwargs({"tom_radius": 1, "eta_trust": 0.4})
    assert cfg.tom_radius == 1.0 and isinstance(cfg.tom_radius, float) and cfg.eta_trust == 0.4
    assert cfg.message_dropout == 0.0


# ------------------------------------------------------------------------------------------- the consistency check
def test_consistency_bound_by_hand():
    received = torch.tensor([[[0.9, -0.9, 0.1, 0.25]]])
    predicted = torch.tensor([[[0.0, 0.0, 0.0, 0.5]]])
    out = consistency_bound(received, predicted, 0.3)
    torch.testing.assert_close(out, torch.tensor([[[0.3, -0.3, 0.1, 0.25]]]))
    m = received.clone().requires_grad_(True)
    consistency_bound(m, predicted.requires_grad_(True), 0.3).sum().backward()
    assert m.grad.tolist() == [[[0.0, 0.0, 1.0, 1.0]]]  # identity inside the band, 0 outside


def test_a_message_that_contradicts_the_pose_history_is_read_as_the_nearest_consistent_one():
    policy = _policy(tom_radius=0.2)
    net = policy.mlp_extractor
    _, _, cobs, enc = _batch(policy)
    lie = enc.messages.clone()
    lie[:, 0] = -enc.predicted[:, 0].sign()  # the opposite corner of the box from what agent 0's motion predicts
    with torch.no_grad():
        out = net.communicate(cobs, enc, lie)
        nearest = net.communicate(cobs, enc, consistency_bound(lie, enc.predicted, 0.2))
    torch.testing.assert_close(out.latent_pi, nearest.latent_pi)
    assert not torch.equal(out.sent, nearest.sent)


def test_inside_the_band_it_is_trustcomm():
    from sb3_trustcomm.policies import TrustCommNetwork

    policy = _policy(tom_radius=2.0)  # the box's diameter: bounds nothing
    net = policy.mlp_extractor
    robust_only = ("tom_radius", "message_dropout", "sender_ablation")
    plain = TrustCommNetwork(net.n_agents, policy.obs_dim, policy.pose_dim, **{
        k: v for k, v in net.config.to_dict().items() if k not in robust_only})  # fmt: skip
    plain.load_state_dict(net.state_dict())
    _, _, cobs, enc = _batch(policy, seed=3)
    sent = enc.messages.clone()
    sent[:, 0] = 0.7
    with torch.no_grad():
        a, b = net.communicate(cobs, enc, sent), plain.communicate(cobs, enc, sent)
    torch.testing.assert_close(a.latent_pi, b.latent_pi)
    torch.testing.assert_close(a.trust, b.trust)


def test_trustnet_scores_the_bounded_message():
    policy = _policy(tom_radius=0.1)
    net = policy.mlp_extractor
    _, _, _cobs, enc = _batch(policy)
    sent = enc.messages.clone()
    sent[:, 1] = 1.0
    received, valid = sanitize_messages(sent)
    expected = net.trust_net(consistency_bound(received, enc.predicted, 0.1), enc.predicted)
    torch.testing.assert_close(net.trust_scores(received, valid, enc), expected)


# ------------------------------------------------------------------------------------------------ bad input
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf"), 5.0])
def test_nan_inf_and_out_of_box_messages_act_as_a_blocked_sender(bad):
    policy = _policy(tom_radius=0.3)
    net = policy.mlp_extractor
    _, _, cobs, enc = _batch(policy, seed=1)
    sent = enc.messages.clone()
    sent[:, 0, 0] = bad
    with torch.no_grad():
        out = net.communicate(cobs, enc, sent)
        # the same sender blocked by TrustNet (trust 0) with a valid message: what "blocked" means
        original = net.trust_scores

        def zero_trust_for_0(received, valid, enc_):
            trust = original(received, valid, enc_).clone()
            trust[:, 0] = 0.0
            return trust

        net.trust_scores = zero_trust_for_0
        try:
            blocked = net.communicate(cobs, enc, enc.messages)
        finally:
            del net.trust_scores
    assert bool(out.blocked[0, 0]) and not bool(out.valid[0, 0])
    assert torch.isfinite(out.latent_pi).all() and torch.isfinite(out.latent_vf).all()
    torch.testing.assert_close(out.latent_pi, blocked.latent_pi)


@pytest.mark.parametrize("attack", ["nan", "inf", "huge"])
def test_the_team_never_crashes_or_emits_nan_actions_under_bad_messages(attack):
    policy = _policy(tom_radius=0.3)
    policy.set_attack(make_attack(attack))
    env = CommRelayEnv(TOY)
    obs, _ = env.reset(seed=0)
    for _ in range(6):
        actions, _ = policy.predict(obs, deterministic=True)
        assert np.all(np.isfinite(actions)) and env.action_space.contains(actions)
        obs, _, terminated, truncated, _ = env.step(actions)
        if terminated or truncated:
            break


# ------------------------------------------------------------------------------------------------ dropout
def test_dropout_mask_is_a_deterministic_function_of_the_observation_at_its_rate():
    h = torch.randn(4000, 4, 8)
    mask = dropout_mask(h, 0.25)
    assert torch.equal(mask, dropout_mask(h.clone(), 0.25))
    assert abs(mask.float().mean().item() - 0.25) < 0.02
    assert not dropout_mask(h, 0.0).any()
    assert not torch.equal(mask, dropout_mask(h + 1.0, 0.25))


def test_dropout_blocks_senders_in_the_training_passes_only_and_keeps_the_first_ppo_ratio_at_1():
    policy = _policy(tom_radius=2.0, message_dropout=0.6)
    reference = _policy(tom_radius=2.0, message_dropout=0.0)
    reference.load_state_dict(policy.state_dict())
    obs, obs_t, _, _ = _batch(policy, seed=2)
    with torch.no_grad():
        actions, _, log_prob = policy(obs_t)  # SB3's rollout pass
        rollout_blocked = policy.last_comm["blocked"].clone()
        _, log_prob_train, _ = policy.evaluate_actions(obs_t, actions)  # train()'s pass
        train_blocked = policy.last_comm["blocked"].clone()
        reference(obs_t)
        untouched = reference.last_comm["blocked"]
    torch.testing.assert_close(log_prob, log_prob_train)
    assert torch.equal(rollout_blocked, train_blocked)
    assert rollout_blocked.sum() > untouched.sum()  # dropped senders, more than TrustNet blocks by itself
    assert policy.mlp_extractor.dropout_active is False
    # acting (predict, hence every evaluation): no dropout
    np.testing.assert_array_equal(policy.predict(obs, deterministic=True)[0], reference.predict(obs, deterministic=True)[0])
    assert torch.equal(policy.last_comm["blocked"], reference.last_comm["blocked"])


# ------------------------------------------------------------------------------------- registration, save/load
def test_registered_as_a_method_a_policy_alias_and_an_export():
    from sb3_trustcomm.config import policy_class
    from sb3_trustcomm.experiment.run_resolve import model_method
    from sb3_trustcomm.ppo_trustcomm import TrustCommRobustPolicy as FromPPO

    assert METHODS["trustcomm_robust"] == "TrustCommRobustPolicy"
    assert policy_class("TrustCommRobustPolicy") is TrustCommRobustPolicy is FromPPO
    model = TrustCommPPO("TrustCommRobustPolicy", CommRelayEnv(TOY), n_steps=16, batch_size=16, seed=0, device="cpu")
    assert model_method(model) == "trustcomm_robust"
    assert isinstance(model.policy.mlp_extractor, TrustCommRobustNetwork)


def test_save_load_round_trip_keeps_the_options_and_the_actions(tmp_path):
    model = TrustCommPPO("TrustCommRobustPolicy", CommRelayEnv(TOY), n_steps=16, batch_size=16, seed=0, device="cpu",
                         policy_kwargs={"tom_radius": 0.25, "message_dropout": 0.3})  # fmt: skip
    model.learn(32)
    model.save(tmp_path / "m.zip")
    loaded = TrustCommPPO.load(tmp_path / "m.zip", device="cpu")
    assert type(loaded.policy) is TrustCommRobustPolicy
    assert loaded.policy.tom_radius == 0.25 and loaded.policy.comm_config["message_dropout"] == 0.3
    obs, _ = CommRelayEnv(TOY).reset(seed=4)
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])


CONFIG = """
TrustComm/CommRelay-v0:
  policy: TrustCommRobustPolicy
  n_timesteps: !!float 64
  n_envs: 2
  n_steps: 16
  batch_size: 32
  n_epochs: 1
  policy_kwargs: {{graph: complete, msg_dim: 4, hidden_dim: 16, latent_dim: 16, critic_dim: 16, tom_radius: 0.3,
                  message_dropout: 0.2}}
  env_kwargs:
    config: {{n_agents: 4, horizon: 6, comm_range: 1.2, speed: 0.5, dead_prob: 0.3, attackers: [0]}}
"""


def test_trains_a_few_steps_from_a_trustcomm_checkpoint_with_the_cli(tmp_path):
    from sb3_trustcomm.experiment.cli import main

    plain = tmp_path / "plain.yml"
    plain.write_text(CONFIG.format().replace("TrustCommRobustPolicy", "TrustCommPolicy").replace(
        ", tom_radius: 0.3,\n                  message_dropout: 0.2", ""))  # fmt: skip
    robust = tmp_path / "robust.yml"
    robust.write_text(CONFIG.format())
    base = ["train", "--env", "TrustComm/CommRelay-v0", "--no-progress-bar"]
    assert main([*base, "-c", str(plain), "--out", str(tmp_path / "tc")]) == 0
    init = tmp_path / "tc" / "model.zip"
    assert main([*base, "-c", str(robust), "--out", str(tmp_path / "rb"), "--init-from", str(init)]) == 0
    loaded = TrustCommPPO.load(tmp_path / "rb" / "model.zip", device="cpu")
    assert type(loaded.policy) is TrustCommRobustPolicy and loaded.policy.tom_radius == 0.3
    start = TrustCommPPO.load(init, device="cpu").policy.state_dict()
    assert set(loaded.policy.state_dict()) == set(start)  # TrustComm's modules: the checkpoint loads exactly
    assert any(not torch.equal(loaded.policy.state_dict()[k], start[k]) for k in start)  # and it trained


# --------------------------------------------------------------------------------- the attacks know the bound
def test_the_view_exposes_the_bound_and_trustnet_as_the_policy_applies_it():
    policy = _policy(tom_radius=0.2)
    _obs, obs_t, _, enc = _batch(policy)
    view = policy.comm_view(obs_t)
    assert view.tom_radius == 0.2
    far = enc.messages.clone()
    far[:, 0] = 1.0
    with torch.no_grad():
        policy.mlp_extractor.trust_net.logits  # noqa: B018  (exists)
        expected = policy.mlp_extractor.trust_net.logits(consistency_bound(far, enc.predicted, 0.2), enc.predicted)
        torch.testing.assert_close(view.trust_logits(far), expected)
        torch.testing.assert_close(torch.sigmoid(view.trust_logits(far)), view.trust(far))


def test_white_box_attacks_search_the_band_and_lose_nothing_by_it():
    policy = _policy(tom_radius=0.2)
    _, obs_t, _, enc = _batch(policy, seed=5)
    view = policy.comm_view(obs_t)
    attack = make_attack("adaptive_pgd", epsilon=1.0)
    attack._view = view
    attacker = torch.zeros(enc.messages.shape[:2], dtype=torch.bool)
    attacker[:, 0] = True
    comm = policy.comm_obs(obs_t).comm_mask
    ctx = _Context(attack, enc.messages.detach(), attacker, comm)
    g = torch.Generator().manual_seed(0)
    for _ in range(20):
        x = (torch.rand(enc.messages.shape, generator=g) * 2 - 1) * 1.5
        in_ball = ctx.center + (x - ctx.center).clamp(-1.0, 1.0)
        in_ball = in_ball.clamp(-1.0, 1.0)
        searched = ctx.project(x)
        rows = ctx.slots.bool().expand_as(searched)
        assert ((searched - ctx.clean).abs()[rows] <= 1.0 + 1e-6).all() and (searched.abs() <= 1.0).all()
        # the searched message and the unrestricted budget message are received identically
        received = consistency_bound(torch.where(rows, in_ball, ctx.clean), enc.predicted, 0.2)
        torch.testing.assert_close(consistency_bound(searched, enc.predicted, 0.2), received)


def test_adaptive_pgd_differentiates_through_the_bound_and_stays_in_budget():
    policy = _policy(tom_radius=0.3)
    _obs, obs_t, _, enc = _batch(policy, seed=6)
    view = policy.comm_view(obs_t)
    m = enc.messages.detach().clone().requires_grad_(True)
    view.victim_logits(m, gate="straight_through").sum().backward()
    assert m.grad[:, 0].abs().sum() > 0  # clean message: inside the band (or on its edge) and the gradient flows
    policy.set_attack(make_attack("adaptive_pgd", epsilon=1.0, steps=3, restarts=2))
    with torch.no_grad():
        out = policy.comm_forward(obs_t)
    assert ((out.sent - out.messages).abs() <= 1.0 + 1e-6).all()
    assert torch.isfinite(out.latent_pi).all()


def test_every_member_of_the_ensemble_fits_it():
    from sb3_trustcomm.attacks import WorstCaseEnsemble
    from sb3_trustcomm.evaluation.ensemble import runnable_members

    members, skipped = runnable_members(_policy(tom_radius=0.3), WorstCaseEnsemble(epsilon=1.0))
    assert skipped == {} and len(members) == 9


@pytest.mark.slow
def test_the_worst_case_ensemble_runs_every_member_against_it():
    model = TrustCommPPO("TrustCommRobustPolicy", CommRelayEnv({**TOY, "n_agents": 3}), n_steps=16, batch_size=16,
                         seed=0, device="cpu", policy_kwargs={"tom_radius": 0.3})  # fmt: skip
    w = evaluate(model, CommRelayEnv, attack=("worst_case", {"epsilon": 0.5}), n_episodes=1, seeds=[0],
                 env_kwargs={"config": {**TOY, "n_agents": 3}})  # fmt: skip
    assert w.skipped_members == {} and len(w.members) == 9
    assert w.success_rate_mean <= min(m.success_rate_mean for m in w.members)
    assert model.policy.attack is None


def test_a_campaign_spec_can_name_the_method(tmp_path):
    import yaml

    from sb3_trustcomm.experiment.campaign import load_spec
    from sb3_trustcomm.experiment.campaign.spec import check_spec

    spec = {
        "name": "robust",
        "out": str(tmp_path / "out"),
        "scenarios": {"TrustComm/Intersection-v1": {"ceiling": None}},
        "methods": {"trustcomm_robust": {"config": str(ROOT / "zoo_configs" / "trustcomm_robust_ppo.yml")}},
        "seeds": [0],
        "pretrain": {"budget": 384, "eval_freq": 128, "eval_episodes": 2, "eval_seeds": [100]},
        "evaluation": {"n_episodes": 2, "seeds": [0], "attacks": ["worst_case:epsilon=0.5"]},
    }
    path = tmp_path / "spec.yml"
    path.write_text(yaml.safe_dump(spec))
    loaded = load_spec(path)
    check_spec(loaded)
    (cell,) = loaded.cells()
    assert cell.method == "trustcomm_robust"
    assert loaded.entry(cell, "pretrain")["policy"] == "TrustCommRobustPolicy"


def test_with_every_sender_blocked_no_message_reaches_an_action():
    """``eta_trust = 1.0`` (TrustNet's sigmoid is below 1): the team reads no message, only the ToM reconstruction,
    so nothing an attacker sends changes a latent (the all-blocked row of ``benchmarks/all_blocked.py``)."""
    policy = _policy(tom_radius=0.3)
    policy.eta_trust = 1.0
    net = policy.mlp_extractor
    _, _, cobs, enc = _batch(policy, seed=7)
    g = torch.Generator().manual_seed(0)
    with torch.no_grad():
        reference = net.communicate(cobs, enc, enc.messages)
        assert reference.blocked[cobs.alive > 0.5].all()
        for value in (None, float("nan"), 1e9):
            sent = enc.messages.clone()
            sent[:, 0] = torch.rand(sent[:, 0].shape, generator=g) * 2 - 1 if value is None else value
            torch.testing.assert_close(net.communicate(cobs, enc, sent).latent_pi, reference.latent_pi)
