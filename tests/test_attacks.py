"""Message attacks: PGD (eq. 1) + when-to-attack (eq. 2), noise attacks, registry, and robustness of real policies."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from sb3_trustcomm.attacks import (
    AttackStats,
    MessageAttack,
    PGDAttack,
    ReplayAttack,
    available_attacks,
    make_attack,
    pgd_objective,
    policy_disparity,
    resolve_attack,
    victim_mask,
)
from sb3_trustcomm.evaluation.ensemble import is_ensemble

N_AGENTS, MSG_DIM, N_ACTIONS = 4, 3, 7


class FixedVictim(torch.nn.Module):
    """A fixed random MLP: messages (B, N, D) -> logits (B, N, A). Each agent sees all messages (like a GAT would)."""

    def __init__(self, n: int = N_AGENTS, d: int = MSG_DIM, a: int = N_ACTIONS, seed: int = 0, scale: float = 1.0):
        super().__init__()
        g = torch.Generator().manual_seed(seed)
        self.n, self.d, self.a = n, d, a
        self.w1 = torch.randn(n * d, 32, generator=g) / math.sqrt(n * d) * 2.0
        self.w2 = torch.randn(32, n * a, generator=g) / math.sqrt(32) * 3.0 * scale
        self.bias = torch.randn(n * a, generator=g) * scale

    def forward(self, m: torch.Tensor) -> torch.Tensor:
        h = torch.tanh(m.reshape(m.shape[0], -1) @ self.w1)
        return (h @ self.w2 + self.bias).reshape(m.shape[0], self.n, self.a)


def _batch(b: int = 6, seed: int = 0, attackers=(0,)):
    g = torch.Generator().manual_seed(seed)
    messages = torch.tanh(torch.randn(b, N_AGENTS, MSG_DIM, generator=g) * 1.5)
    att = torch.zeros(b, N_AGENTS, dtype=torch.bool)
    att[:, list(attackers)] = True
    comm = (torch.ones(b, N_AGENTS, N_AGENTS) - torch.eye(N_AGENTS)).contiguous()
    return messages, att, comm


# ---------------------------------------------------------------------------------------------- PGD
@given(
    seed=st.integers(0, 10_000),
    epsilon=st.floats(0.0, 2.5),
    alpha=st.floats(0.0, 1.0),
    steps=st.integers(1, 6),
    random_start=st.booleans(),
    b=st.integers(1, 5),
)
def test_pgd_stays_in_epsilon_ball_and_message_range(seed, epsilon, alpha, steps, random_start, b):
    g = torch.Generator().manual_seed(seed)
    # random clean messages in the closed range, including the boundaries
    messages = torch.rand(b, N_AGENTS, MSG_DIM, generator=g) * 2 - 1
    messages[0, 0, 0] = 1.0
    att = torch.rand(b, N_AGENTS, generator=g) < 0.5
    att[0, 0] = True
    comm = (torch.rand(b, N_AGENTS, N_AGENTS, generator=g) < 0.7).float() * (1 - torch.eye(N_AGENTS))
    victim = FixedVictim(seed=seed % 7)
    attack = PGDAttack(epsilon=epsilon, alpha=alpha, steps=steps, random_start=random_start, seed=seed)
    with torch.no_grad():
        sent = attack.perturb(messages, att, victim, comm)
    assert torch.isfinite(sent).all()
    assert sent.abs().max() <= 1.0  # message range, exact
    assert ((sent - messages).abs() <= epsilon + 1e-6).all()  # epsilon ball (float32 rounding)
    assert torch.equal(sent[~att], messages[~att])  # non-attacker rows never change


def test_pgd_raises_the_attack_objective_on_a_fixed_policy():
    messages, att, comm = _batch(b=16)
    victim = FixedVictim()
    with torch.no_grad():
        clean_logits = victim(messages)
    worst = clean_logits.argmin(-1)
    victims = victim_mask(att, comm)
    attack = PGDAttack(epsilon=0.3, steps=10)
    with torch.no_grad():
        sent = attack.perturb(messages, att, victim, comm)
        before = pgd_objective(clean_logits, worst, victims)
        after = pgd_objective(victim(sent), worst, victims)
    assert (after > before).all(), (before, after)
    # worst-action probability goes up on average by a visible margin
    p_before = torch.softmax(clean_logits, -1).gather(-1, worst[..., None])[victims].mean()
    p_after = torch.softmax(victim(sent), -1).gather(-1, worst[..., None])[victims].mean()
    assert p_after > 1.2 * p_before
    assert attack.stats.rows_attacked == 16 and attack.stats.fraction_attacked == 1.0


def test_pgd_works_inside_no_grad_and_never_touches_parameter_grads():
    messages, att, comm = _batch()
    net = torch.nn.Linear(N_AGENTS * MSG_DIM, N_AGENTS * N_ACTIONS)

    def fn(m):
        return net(m.reshape(m.shape[0], -1)).reshape(m.shape[0], N_AGENTS, N_ACTIONS)

    with torch.no_grad():
        sent = PGDAttack(epsilon=0.2).perturb(messages, att, fn, comm)
    assert not torch.equal(sent, messages)
    assert all(p.grad is None for p in net.parameters())
    assert not sent.requires_grad


def test_pgd_straight_through_gradient_when_messages_require_grad():
    messages, att, comm = _batch()
    messages = messages.clone().requires_grad_(True)
    sent = PGDAttack(epsilon=0.2).perturb(messages, att, FixedVictim(), comm)
    sent.sum().backward()
    assert torch.allclose(messages.grad, torch.ones_like(messages))


def test_pgd_raises_under_inference_mode_and_for_non_differentiable_logits():
    messages, att, comm = _batch()
    with torch.inference_mode(), pytest.raises(RuntimeError, match="inference_mode"):
        PGDAttack().perturb(messages, att, FixedVictim(), comm)
    with pytest.raises(RuntimeError, match="require grad"):
        PGDAttack().perturb(messages, att, lambda m: FixedVictim()(m).detach(), comm)


@pytest.mark.parametrize("beta_reduce", ["max", "mean"])
def test_beta_rule_gates_exactly(beta_reduce):
    messages, att, comm = _batch(b=32, seed=3)
    victim = FixedVictim(seed=1, scale=0.7)
    with torch.no_grad():
        clean_logits = victim(messages)
    victims = victim_mask(att, comm)
    c = policy_disparity(clean_logits)
    row_c = c[victims].reshape(32, -1)
    row_c = row_c.amax(1) if beta_reduce == "max" else row_c.mean(1)
    beta = float(row_c.median())  # about half the rows above, half at or below
    attack = PGDAttack(epsilon=0.3, beta=beta, beta_reduce=beta_reduce)
    with torch.no_grad():
        sent = attack.perturb(messages, att, victim, comm)
    above = row_c > beta
    assert 0 < int(above.sum()) < 32
    changed = (sent != messages).flatten(1).any(1)
    assert torch.equal(changed, above)  # rows with c <= beta are byte-identical, rows above are attacked
    assert torch.equal(sent[~above], messages[~above])
    assert torch.equal(attack.last_attacked_rows, above)
    assert torch.allclose(attack.last_c, row_c)
    assert attack.stats.rows_attacked == int(above.sum())
    assert attack.stats.fraction_attacked == pytest.approx(float(above.float().mean()))


def test_pgd_rows_without_victims_or_attackers_are_untouched_and_not_counted():
    messages, att, comm = _batch(b=3)
    att[1] = False  # row 1: no attacker
    comm[2, :, 0] = 0  # row 2: nobody hears the attacker
    attack = PGDAttack(epsilon=0.5)
    with torch.no_grad():
        sent = attack.perturb(messages, att, FixedVictim(), comm)
    assert torch.equal(sent[1:], messages[1:])
    assert not torch.equal(sent[0], messages[0])
    assert attack.stats.rows_seen == 2 and attack.stats.rows_attacked == 1 and attack.stats.rows_total == 3
    assert attack.stats.rows_with_victims == 1 and attack.stats.fraction_attacked_with_victims == 1.0


def test_pgd_is_deterministic_by_default():
    messages, att, comm = _batch()
    with torch.no_grad():
        a = PGDAttack(epsilon=0.2).perturb(messages, att, FixedVictim(), comm)
        b = PGDAttack(epsilon=0.2).perturb(messages, att, FixedVictim(), comm)
    assert torch.equal(a, b)


def test_pgd_parameter_errors_name_the_value():
    with pytest.raises(ValueError, match=r"epsilon=-0\.1"):
        PGDAttack(epsilon=-0.1)
    with pytest.raises(ValueError, match=r"beta=1\.5"):
        PGDAttack(beta=1.5)
    with pytest.raises(ValueError, match="steps=0"):
        PGDAttack(steps=0)
    with pytest.raises(ValueError, match="beta_reduce='median'"):
        PGDAttack(beta_reduce="median")


# ---------------------------------------------------------------------------------------------- noise attacks
@pytest.mark.parametrize(
    "name", [n for n in available_attacks() if not (make_attack(n).white_box or is_ensemble(make_attack(n)))]
)
def test_every_attack_only_touches_attacker_rows(name):
    # the white-box attacks need a CommView: the same property is tested in test_adaptive_attacks.py
    messages, att, comm = _batch(b=5, attackers=(1, 3))
    att[4] = False
    attack = make_attack(name, seed=0)
    with torch.no_grad():
        for _ in range(3):  # several calls (replay needs history)
            sent = attack.perturb(messages, att, FixedVictim(), comm)
    assert sent.shape == messages.shape
    assert torch.equal(sent[~att], messages[~att])
    assert attack.stats.rows_seen == 3 * 4 and attack.stats.calls == 3


@pytest.mark.parametrize(
    ("name", "params", "check"),
    [
        ("nan", {}, lambda s: torch.isnan(s).all()),
        ("inf", {}, lambda s: torch.isposinf(s).all()),
        ("nonfinite", {"value": "-inf"}, lambda s: torch.isneginf(s).all()),
        ("huge", {"value": 1e6, "sign": "-"}, lambda s: (s == -1e6).all()),
        ("constant", {"value": 0.5}, lambda s: (s == 0.5).all()),
        ("gaussian", {"sigma": 0.3, "clip": True}, lambda s: (s.abs() <= 1).all()),
        ("uniform", {"replace": True}, lambda s: (s.abs() <= 1).all()),
    ],
)
def test_noise_attack_values(name, params, check):
    messages, att, comm = _batch()
    sent = make_attack(name, **params).perturb(messages, att, FixedVictim(), comm)
    assert check(sent[att])
    assert make_attack(name, **params).stats.fraction_attacked == 0.0  # fresh stats


def test_sign_flip_and_seeded_noise_reproducible():
    messages, att, comm = _batch()
    sent = make_attack("sign_flip").perturb(messages, att, FixedVictim(), comm)
    assert torch.equal(sent[att], -messages[att])
    a = make_attack("gaussian", seed=3).perturb(messages, att, FixedVictim(), comm)
    b = make_attack("gaussian", seed=3).perturb(messages, att, FixedVictim(), comm)
    assert torch.equal(a, b) and not torch.equal(a, messages)


def test_replay_sends_the_message_from_delay_calls_ago_per_row():
    attack = ReplayAttack(delay=2, track_flips=False)
    att = torch.zeros(2, N_AGENTS, dtype=torch.bool)
    att[:, 0] = True
    comm = torch.ones(2, N_AGENTS, N_AGENTS) - torch.eye(N_AGENTS)
    history = [torch.full((2, N_AGENTS, MSG_DIM), float(t) / 10) + torch.arange(2.0)[:, None, None] / 100 for t in range(5)]
    sent = [attack.perturb(m, att, FixedVictim(), comm) for m in history]
    assert torch.equal(sent[0][:, 0], history[0][:, 0])  # nothing stored yet: clean
    assert torch.equal(sent[1][:, 0], history[0][:, 0])  # buffer not full: oldest
    for t in range(2, 5):
        assert torch.equal(sent[t][:, 0], history[t - 2][:, 0])  # per batch row
        assert torch.equal(sent[t][:, 1:], history[t][:, 1:])
    attack.reset_episode()
    assert torch.equal(attack.perturb(history[4], att, FixedVictim(), comm), history[4])


def test_flip_rate_counts_argmax_changes_of_victims():
    messages, att, comm = _batch(b=8)
    victim = FixedVictim()
    attack = make_attack("huge", value=5.0)
    with torch.no_grad():
        sent = attack.perturb(messages, att, victim, comm)
        flips = (victim(sent).argmax(-1) != victim(messages).argmax(-1)) & victim_mask(att, comm)
    assert attack.stats.victims_seen == 8 * 3
    assert attack.stats.victims_flipped == int(flips.sum())
    assert attack.stats.action_flip_rate == pytest.approx(int(flips.sum()) / 24)


def test_flip_pairs_count_each_victim_decision_by_its_clean_and_sent_action():
    messages, att, comm = _batch(b=8)
    victim = FixedVictim()
    attack = make_attack("huge", value=5.0)
    with torch.no_grad():
        sent = attack.perturb(messages, att, victim, comm)
        clean_a, sent_a = victim(messages).argmax(-1), victim(sent).argmax(-1)
    victims = victim_mask(att, comm)
    expected: dict[tuple[int, int], int] = {}
    for a, b in zip(clean_a[victims].tolist(), sent_a[victims].tolist(), strict=True):
        expected[(a, b)] = expected.get((a, b), 0) + 1
    assert attack.stats.flip_pairs == expected
    off_diagonal = sum(n for (a, b), n in attack.stats.flip_pairs.items() if a != b)
    assert off_diagonal == attack.stats.victims_flipped
    as_json = attack.stats.as_dict()["flip_pairs"]
    assert sum(as_json.values()) == 24 and all("->" in k for k in as_json)
    attack.reset()
    assert attack.stats.flip_pairs == {}


def test_targeted_pgd_raises_the_target_action_and_checks_it():
    messages, att, comm = _batch(b=16)
    victim = FixedVictim()
    victims = victim_mask(att, comm)
    target = 1
    with torch.no_grad():
        clean_p = torch.softmax(victim(messages), -1)[..., target][victims].mean()
        sent = PGDAttack(epsilon=0.5, steps=10, target_action=target).perturb(messages, att, victim, comm)
        sent_p = torch.softmax(victim(sent), -1)[..., target][victims].mean()
        untargeted = PGDAttack(epsilon=0.5, steps=10).perturb(messages, att, victim, comm)
    assert sent_p > clean_p
    assert not torch.equal(sent, untargeted)  # a different objective
    assert PGDAttack(target_action=3).params()["target_action"] == 3
    assert "target_action" not in PGDAttack().params()  # the paper's attack keeps its spec
    with pytest.raises(ValueError, match="target_action"):
        PGDAttack(target_action=-1)
    with pytest.raises(ValueError, match="target_action=9 is not an action"):
        with torch.no_grad():
            PGDAttack(target_action=9).perturb(messages, att, victim, comm)


def test_recording_off_means_no_stats_but_still_attacks():
    messages, att, comm = _batch()
    attack = make_attack("constant", value=0.0)
    attack.recording = False
    sent = attack.perturb(messages, att, FixedVictim(), comm)
    assert (sent[att] == 0).all()
    assert attack.stats == AttackStats()


def test_registry_errors_and_specs():
    with pytest.raises(ValueError, match=r"valid names: .*pgd"):
        make_attack("pgdd")
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) \['eps'\].*epsilon"):
        make_attack("pgd", eps=0.1)
    assert resolve_attack(None) is None and resolve_attack("none") is None
    a = resolve_attack(("pgd", {"epsilon": 0.1}))
    assert isinstance(a, PGDAttack) and a.epsilon == 0.1
    b = resolve_attack({"name": "pgd", "params": {"beta": 0.2}, "steps": 3})
    assert b.beta == 0.2 and b.steps == 3
    assert resolve_attack(b) is b
    assert isinstance(make_attack(a.spec()["name"], **a.spec()["params"]), PGDAttack)
    with pytest.raises(TypeError):
        resolve_attack(3.0)


def test_messages_without_attackers_pass_through_untouched():
    messages, att, comm = _batch()
    att[:] = False
    attack = make_attack("nan")
    assert attack.perturb(messages, att, FixedVictim(), comm) is messages
    assert attack.stats.rows_seen == 0 and attack.stats.rows_total == messages.shape[0]


def test_shape_errors():
    messages, att, comm = _batch()
    with pytest.raises(ValueError, match="attacker_mask"):
        MessageAttack().perturb(messages, att[:, :2], FixedVictim(), comm)


# ---------------------------------------------------------------------------------------------- real policies
def _real_policy():
    from sb3_trustcomm.envs.toy import CommRelayEnv
    from sb3_trustcomm.policies import policies

    return CommRelayEnv, policies


NASTY = [
    ("nan", {}),
    ("inf", {}),
    ("nonfinite", {"value": "-inf"}),
    ("nonfinite", {"value": "mixed"}),
    ("huge", {"value": 1e30, "sign": "random"}),
    ("constant", {"value": 5.0}),  # finite but outside the (-1, 1) message box
    ("constant", {"value": -1.5}),
    ("pgd", {"epsilon": 0.5}),
]


@pytest.mark.parametrize("policy_name", ["TrustCommPolicy", "MagicPolicy", "IC3NetPolicy", "AMEPolicy"])
def test_nasty_attackers_never_give_nan_actions_through_predict(policy_name):
    CommRelayEnv, policies = _real_policy()
    from sb3_trustcomm.evaluation import make_eval_env
    from sb3_trustcomm.ppo_trustcomm import TrustCommPPO

    env = make_eval_env(CommRelayEnv, env_kwargs=None, n_attackers=1)
    model = TrustCommPPO(getattr(policies, policy_name), env, n_steps=16, batch_size=16, seed=0, device="cpu")
    obs, _ = env.reset(seed=0)
    assert obs["attacker"].sum() == 1
    for name, params in NASTY:
        attack = make_attack(name, **params)
        model.policy.set_attack(attack)
        obs, _ = env.reset(seed=1)
        for _ in range(5):
            action, _ = model.predict(obs, deterministic=True)
            assert np.all(np.isfinite(action)) and env.action_space.contains(action), (name, action)
            with torch.no_grad():
                obs_t, _ = model.policy.obs_to_tensor(obs)
                dist = model.policy.get_distribution(obs_t)
                assert all(torch.isfinite(d.logits).all() for d in dist.distribution), name
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                obs, _ = env.reset()
        assert attack.stats.rows_seen > 0, f"{name}: the policy never called the attack"
    model.policy.set_attack(None)
