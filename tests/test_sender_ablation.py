"""TrustCommRobust's sender ablation (``sender_ablation: fallback``, issue 25): the rule by hand, its certificate
against one attacker (and the case it does not cover), acting, statistics, save / load, and the attack written
against it (``ablation_trigger``)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import sb3_trustcomm  # noqa: F401  (registers the env ids)
from sb3_trustcomm import TrustCommPPO, TrustCommRobustPolicy, make_attack
from sb3_trustcomm.envs.toy import CommRelayEnv
from sb3_trustcomm.policies import TrustCommRobustConfig
from sb3_trustcomm.policies.robust import sender_ablation_actions

TOY = {"n_agents": 4, "horizon": 6, "attackers": [0]}
NAN = float("nan")


def _policy(**kwargs) -> TrustCommRobustPolicy:
    env = CommRelayEnv(TOY)
    torch.manual_seed(0)
    kwargs = {"tom_radius": 2.0, "eta_trust": 0.0, "sender_ablation": "fallback", **kwargs}  # every message believed
    return TrustCommRobustPolicy(env.observation_space, env.action_space, lambda _: 1e-3, **kwargs)


def _batch(policy, seeds=range(8)):
    """One observation per reset seed, stacked into a batch of ``len(seeds)`` rows."""
    env = CommRelayEnv(TOY)
    obs = [env.reset(seed=s)[0] for s in seeds]
    stacked = {k: np.stack([o[k] for o in obs]) for k in obs[0]}
    obs_t, _ = policy.obs_to_tensor(stacked)
    cobs = policy.comm_obs(obs_t)
    return obs_t, cobs, policy.mlp_extractor.encode(cobs)


def _greedy(policy, cobs, enc, sent):
    return policy.action_net.per_agent(policy.mlp_extractor.communicate(cobs, enc, sent).latent_pi).argmax(dim=-1)


def _without(sent, senders):
    out = sent.clone()
    out[:, senders] = NAN
    return out


def test_bad_option_is_refused_naming_it():
    with pytest.raises(ValueError, match="sender_ablation"):
        TrustCommRobustConfig.from_kwargs({"sender_ablation": "on"})
    with pytest.raises(ValueError, match="sender_ablation"):
        _policy(sender_ablation=True)
    assert TrustCommRobustConfig().sender_ablation == "off"


def test_the_rule_by_hand():
    """A receiver whose action no single other sender changes keeps the full pass's action; any other takes the
    all-blocked pass's; a receiver's own message is not among the senders it is checked against."""
    policy = _policy()
    _, cobs, enc = _batch(policy)
    sent = enc.messages
    n = sent.shape[1]
    with torch.no_grad():
        actions, fallback, _ = sender_ablation_actions(policy.mlp_extractor, cobs, enc, sent, policy.action_net.per_agent)
        full = _greedy(policy, cobs, enc, sent)
        alone = _greedy(policy, cobs, enc, _without(sent, list(range(n))))
        expected = torch.zeros_like(fallback)
        for j in range(n):
            changed = _greedy(policy, cobs, enc, _without(sent, [j])) != full
            changed[:, j] = False
            expected |= changed
    assert torch.equal(fallback, expected)
    assert torch.equal(actions, torch.where(expected, alone, full))
    assert expected.any() and not expected.all()  # the batch exercises both branches


def test_one_attacker_cannot_move_a_receiver_outside_two_actions_it_does_not_reach():
    """The certificate: whatever attacker 0 sends (random points across the box, corners, NaN, inf, huge values),
    each other receiver acts ``a_i(-0)`` or ``a_i(-all)``, both computed without its message. The plain pass on the
    same messages leaves that set (so the property is not vacuous here), and two attackers are not covered."""
    policy = _policy()
    _, cobs, enc = _batch(policy)
    net, logits = policy.mlp_extractor, policy.action_net.per_agent
    n = enc.messages.shape[1]
    g = torch.Generator().manual_seed(0)
    with torch.no_grad():
        a_minus = _greedy(policy, cobs, enc, _without(enc.messages, [0]))
        a_all = _greedy(policy, cobs, enc, _without(enc.messages, list(range(n))))
        plain_escapes = two_escape = False
        for trial in range(40):
            sent = enc.messages.clone()
            if trial < 30:  # uniform points of the box, then its corners
                u = torch.rand(sent[:, 0].shape, generator=g) * 2 - 1
                sent[:, 0] = u.sign() if trial % 2 else u
            else:
                sent[:, 0] = [NAN, float("inf"), -float("inf"), 1e9, -1e9, 3.0, 0.0, 1.0, -1.0, 0.5][trial - 30]
            actions, _, _ = sender_ablation_actions(net, cobs, enc, sent, logits)
            allowed = (actions == a_minus) | (actions == a_all)
            assert allowed[:, 1:].all(), trial
            plain = _greedy(policy, cobs, enc, sent)
            plain_escapes |= bool(((plain != a_minus) & (plain != a_all))[:, 1:].any())
            both = sent.clone()
            both[:, 1] = sent[:, 0]  # agent 1 joins the attack: the one-attacker certificate says nothing
            two = sender_ablation_actions(net, cobs, enc, both, logits)[0]
            a_minus_two = _greedy(policy, cobs, enc, _without(enc.messages, [0, 1]))
            two_escape |= bool(((two != a_minus_two) & (two != a_all))[:, 2:].any())
    assert plain_escapes
    assert two_escape  # two attackers that send the same message get out of it


def test_predict_applies_the_rule_only_when_greedy_and_switched_on():
    policy = _policy()
    obs_t, cobs, enc = _batch(policy)
    with torch.no_grad():
        expected, fallback, _ = sender_ablation_actions(
            policy.mlp_extractor, cobs, enc, enc.messages, policy.action_net.per_agent
        )
        greedy = policy._predict(obs_t, deterministic=True)
    assert torch.equal(greedy, expected)
    hears = (cobs.comm_mask.sum(dim=-1) > 0) & (cobs.alive > 0.5)
    share = float((fallback & hears).sum() / hears.sum())
    assert policy.last_stats["sender_fallback_frac"] == pytest.approx(share)
    assert policy.last_stats["hearing_receivers"] == float(hears.sum())
    off = _policy(sender_ablation="off")
    with torch.no_grad():
        plain = off._predict(obs_t, deterministic=True)
    assert torch.equal(plain, _greedy(off, cobs, enc, enc.messages))
    assert "sender_fallback_frac" not in off.last_stats


def test_the_team_never_crashes_or_emits_nan_actions_under_bad_messages():
    policy = _policy()
    env = CommRelayEnv(TOY)
    for attack in ("nan", "inf", "huge", "ablation_trigger"):
        policy.set_attack(make_attack(attack))
        obs, _ = env.reset(seed=0)
        for _ in range(6):
            actions, _ = policy.predict(obs, deterministic=True)
            assert np.all(np.isfinite(actions)) and env.action_space.contains(actions), attack
            obs, _, terminated, truncated, _ = env.step(actions)
            if terminated or truncated:
                break


def test_save_load_keeps_the_rule_and_the_actions(tmp_path):
    env = CommRelayEnv(TOY)
    model = TrustCommPPO("TrustCommRobustPolicy", env, n_steps=16, batch_size=16, seed=0, device="cpu",
                         policy_kwargs={"sender_ablation": "fallback", "tom_radius": 0.3})  # fmt: skip
    model.learn(32)
    model.save(tmp_path / "m.zip")
    loaded = TrustCommPPO.load(tmp_path / "m.zip", device="cpu")
    assert loaded.policy.mlp_extractor.config.sender_ablation == "fallback"
    obs, _ = env.reset(seed=3)
    assert np.array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])


# ----------------------------------------------------------------------------------------------- the trigger attack
def test_the_trigger_sets_the_fallback_off_only_where_it_changes_an_action_and_stays_in_budget():
    """Rows the trigger attacks: some receiver whose two actions differ now falls back; every other row is sent
    clean. In the ``epsilon`` ball and the message box."""
    policy = _policy(eta_trust=0.5, tom_radius=0.5)
    net, logits = policy.mlp_extractor, policy.action_net.per_agent
    _, cobs, enc = _batch(policy, seeds=range(16))
    attack = make_attack("ablation_trigger", epsilon=1.0, seed=0)
    policy.set_attack(attack)
    with torch.no_grad():
        sent = net.send(cobs, enc, logits)
    policy.set_attack(None)
    clean = enc.messages
    assert torch.equal(sent[:, 1:], clean[:, 1:])
    assert ((sent - clean).abs() <= 1.0 + 1e-6).all() and sent.abs().max() <= 1.0
    n = clean.shape[1]
    with torch.no_grad():
        a_minus = _greedy(policy, cobs, enc, _without(clean, [0]))
        a_all = _greedy(policy, cobs, enc, _without(clean, list(range(n))))
        _, fallback, _ = sender_ablation_actions(net, cobs, enc, sent, logits)
    attacked = (sent != clean).flatten(1).any(dim=1)
    lever = (a_minus != a_all)[:, 1:]
    assert attacked.any()
    assert (fallback[:, 1:] & lever).any(dim=1)[attacked].all()
    assert not attacked[~lever.any(dim=1)].any()  # nothing to gain, nothing sent


# ---------------------------------------------------------------------------------------------------------- the CLI
def test_evaluate_sets_acting_options_records_them_and_refuses_bad_ones_before_any_write(tmp_path, capsys):
    import json

    from sb3_trustcomm.experiment.cli import main

    env = CommRelayEnv(TOY)
    model = TrustCommPPO("TrustCommRobustPolicy", env, n_steps=16, batch_size=16, seed=0, device="cpu")
    model.save(tmp_path / "m.zip")
    base = ["evaluate", str(tmp_path / "m.zip"), "--env", "TrustComm/CommRelay-v0", "--n-episodes", "1", "--seeds", "0"]
    out = tmp_path / "eval.json"
    assert main([*base, "--policy-option", "sender_ablation=fallback", "--attack", "ablation_trigger", "--out", str(out)]) == 0
    payload = json.loads(out.read_text())
    assert payload["policy_options"] == {"sender_ablation": "fallback"}
    attacked = next(r for r in payload["results"] if r["label"] != "clean")
    assert "sender_fallback_frac" in attacked["comm_stats"]
    for bad, says in [
        ("sender_ablation=on", "sender_ablation"),  # the config refuses the value
        ("hidden_dim=8", "hidden_dim"),  # not an acting option: it would change the parameters
        ("sender_ablation", "KEY=VALUE"),
    ]:
        target = tmp_path / "refused.json"
        with pytest.raises(SystemExit):
            main([*base, "--policy-option", bad, "--out", str(target)])
        assert says in capsys.readouterr().err and not target.exists(), bad
    magic = TrustCommPPO("MagicPolicy", env, n_steps=16, batch_size=16, seed=0, device="cpu")
    magic.save(tmp_path / "magic.zip")
    with pytest.raises(SystemExit):
        main([*base[:1], str(tmp_path / "magic.zip"), *base[2:], "--policy-option", "sender_ablation=fallback",
              "--out", str(tmp_path / "refused.json")])  # fmt: skip
    assert "MagicPolicy has no option 'sender_ablation'" in capsys.readouterr().err


def test_an_aimed_trigger_pulls_the_lever_only_towards_its_action():
    policy = _policy(eta_trust=0.5, tom_radius=0.5)
    net, logits = policy.mlp_extractor, policy.action_net.per_agent
    _, cobs, enc = _batch(policy, seeds=range(16))
    clean, n = enc.messages, enc.messages.shape[1]
    with torch.no_grad():
        a_minus = _greedy(policy, cobs, enc, _without(clean, [0]))
        a_all = _greedy(policy, cobs, enc, _without(clean, list(range(n))))
    lever = (a_minus != a_all)[:, 1:]
    counts = torch.bincount(a_all[:, 1:][lever], minlength=7)
    aim = int(counts.argmax())
    for action, expect_any in [(aim, True), (int((counts == 0).nonzero()[0]), False)]:
        policy.set_attack(make_attack("ablation_trigger", epsilon=1.0, fallback_action=action, seed=0))
        with torch.no_grad():
            sent = net.send(cobs, enc, logits)
        policy.set_attack(None)
        attacked = (sent != clean).flatten(1).any(dim=1)
        aimed_rows = (lever & (a_all[:, 1:] == action)).any(dim=1)
        assert not attacked[~aimed_rows].any(), action
        assert bool(attacked.any()) == expect_any, action
    with pytest.raises(ValueError, match="fallback_action"):
        make_attack("ablation_trigger", fallback_action=-1)
