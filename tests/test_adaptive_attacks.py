"""White-box attacks on the trust gate (issue 13): adaptive_pgd, mimic, selective, the gate modes and the CommView."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import sb3_trustcomm  # noqa: F401  (registers the env ids)
from sb3_trustcomm.attacks import AdaptivePGDAttack, MimicAttack, SelectiveAttack, make_attack
from sb3_trustcomm.comm.reconstruction import apply_trust_gate
from sb3_trustcomm.comm.view import GATE_MODES, CommView, MissingModuleError
from sb3_trustcomm.policies import MagicPolicy, TrustCommPolicy

N, D, A = 4, 3, 5
WHITE_BOX = ("adaptive_pgd", "mimic", "selective")


class ToyDefence:
    """A tiny differentiable 'TrustComm': trust falls with the distance to the prediction, blocked senders are
    replaced by the prediction, victims read the mean of what they receive through a fixed random MLP."""

    def __init__(self, b: int, seed: int = 0, eta: float = 0.5, sharp: float = 6.0) -> None:
        g = torch.Generator().manual_seed(seed)
        self.clean = torch.tanh(torch.randn(b, N, D, generator=g))
        self.predicted = (self.clean + 0.1 * torch.randn(b, N, D, generator=g)).clamp(-0.99, 0.99)
        self.w1 = torch.randn(N * D, 16, generator=g)
        self.w2 = torch.randn(16, N * A, generator=g) * 2.0
        self.eta, self.sharp = eta, sharp
        self.comm = (torch.ones(b, N, N) - torch.eye(N)).contiguous()

    def trust_logits(self, m: torch.Tensor) -> torch.Tensor:
        return 2.0 - self.sharp * (m.clamp(-1, 1) - self.predicted).abs().amax(dim=-1)

    def trust(self, m: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.trust_logits(m))

    def victim_logits(self, m: torch.Tensor, gate: str = "hard", temperature: float = 0.05) -> torch.Tensor:
        rec = self.predicted.unsqueeze(1).expand(-1, N, -1, -1)
        received, _ = apply_trust_gate(m, self.trust(m), rec, self.eta, None, gate, temperature)
        h = torch.tanh(received.mean(dim=1).reshape(m.shape[0], -1) @ self.w1)
        return (h @ self.w2).reshape(m.shape[0], N, A)

    def view(self) -> CommView:
        return CommView(
            "ToyDefence", self.clean, self.comm, self.victim_logits, self.predicted, self.trust, self.trust_logits,
            self.eta, GATE_MODES,
        )  # fmt: skip

    def run(self, attack, att: torch.Tensor) -> torch.Tensor:
        def fn(m):
            return self.victim_logits(m)

        with torch.no_grad():
            return attack.perturb(self.clean, att, fn, self.comm, view=self.view())


@settings(max_examples=25, deadline=None)
@given(
    name=st.sampled_from(WHITE_BOX),
    epsilon=st.floats(0.01, 2.0),
    threat_model=st.sampled_from(["message", "tom"]),
    gate=st.sampled_from(GATE_MODES),
    seed=st.integers(0, 1000),
    b=st.integers(1, 4),
)
def test_every_sent_message_is_inside_the_budget_and_the_box(name, epsilon, threat_model, gate, seed, b):
    defence = ToyDefence(b, seed)
    att = torch.rand(b, N, generator=torch.Generator().manual_seed(seed)) < 0.4
    att[:, 0] = True
    kwargs = {"restarts": 3, "steps": 3} if name != "mimic" else {"rounds": 2, "candidates": 3, "jitter": 0.5}
    attack = make_attack(name, epsilon=epsilon, threat_model=threat_model, gate=gate, seed=seed, **kwargs)
    sent = defence.run(attack, att)
    center = defence.predicted if threat_model == "tom" else defence.clean
    moved = (sent != defence.clean).any(dim=-1)
    assert not moved[~att].any()  # only attacker rows change
    assert sent.abs().max() <= 1.0  # message box, exact
    dist = (sent - center).abs().amax(dim=-1)
    assert (dist[moved] <= epsilon + 1e-6).all()  # l_inf ball around the threat model's centre


@pytest.mark.parametrize("name", WHITE_BOX)
def test_white_box_attacks_are_deterministic_for_a_seed(name):
    defence = ToyDefence(3, seed=4)
    att = torch.zeros(3, N, dtype=torch.bool)
    att[:, 1] = True
    kwargs = {"restarts": 3} if name != "mimic" else {"jitter": 0.3}
    out = [defence.run(make_attack(name, epsilon=0.6, seed=7, **kwargs), att) for _ in range(2)]
    assert torch.equal(out[0], out[1])
    other = defence.run(make_attack(name, epsilon=0.6, seed=8, **kwargs), att)
    assert other.shape == out[0].shape


def test_adaptive_pgd_sends_only_trusted_iterates_and_beats_plain_pgd_there():
    defence = ToyDefence(16, seed=1, sharp=8.0)
    att = torch.zeros(16, N, dtype=torch.bool)
    att[:, 0] = True
    attack = AdaptivePGDAttack(epsilon=1.0, steps=20)
    sent = defence.run(attack, att)
    moved = (sent != defence.clean).any(dim=-1).any(dim=-1)
    assert moved.any()
    trust = defence.trust(sent)[:, 0]
    assert (trust[moved] >= defence.eta).all()  # every row that was attacked passes the gate
    assert attack.stats.rows_feasible == int(moved.sum())
    pgd = make_attack("pgd", epsilon=1.0, steps=20)
    sent_pgd = defence.run(pgd, att)
    # the bundled PGD ignores TrustNet: it ends blocked in most rows
    assert (defence.trust(sent_pgd)[:, 0] < defence.eta).float().mean() > 0.5
    assert attack.stats.victims_flipped >= pgd.stats.victims_flipped


def test_selective_gets_blocked_on_purpose_when_it_cannot_stay_trusted():
    defence = ToyDefence(8, seed=2, eta=0.999)  # nothing passes: trust < 0.999 everywhere
    att = torch.zeros(8, N, dtype=torch.bool)
    att[:, 2] = True
    adaptive = AdaptivePGDAttack(epsilon=0.5, steps=5)
    sent = defence.run(adaptive, att)
    assert torch.equal(sent, defence.clean) and adaptive.stats.rows_attacked == 0  # no feasible iterate: clean
    selective = SelectiveAttack(epsilon=0.5, steps=5)
    sent = defence.run(selective, att)
    assert selective.stats.rows_blocked_on_purpose == 8
    assert (defence.trust(sent)[:, 2] < defence.eta).all()


def test_mimic_starts_from_the_prediction_and_never_uses_trust_gradients():
    defence = ToyDefence(6, seed=3)
    att = torch.zeros(6, N, dtype=torch.bool)
    att[:, 0] = True
    view = defence.view()
    no_grad_trust = CommView(
        view.method, view.messages, view.comm_mask, view.victim_logits, view.predicted,
        lambda m: defence.trust(m).detach(), None, view.eta_trust, view.gate_modes,
    )  # fmt: skip
    attack = MimicAttack(epsilon=0.5, gate="bpda")
    with torch.no_grad():
        sent = attack.perturb(defence.clean, att, defence.victim_logits, defence.comm, view=no_grad_trust)
    moved = (sent != defence.clean).any(dim=-1)[:, 0]
    assert moved.all()  # the projected prediction itself is already a trusted candidate
    assert (defence.trust(sent)[:, 0] >= defence.eta).all()


# ---------------------------------------------------------------------------------------------- the gate modes
def test_gate_modes_share_the_forward_value_and_differ_in_gradient():
    m = torch.tensor([[[0.9, -0.2], [0.1, 0.1]]], requires_grad=True)  # (1, 2, 2)
    rec = torch.zeros(1, 2, 2, 2)
    trust = torch.tensor([[0.2, 0.9]])  # sender 0 blocked
    grads, values = {}, {}
    for mode in GATE_MODES:
        received, blocked = apply_trust_gate(m, trust, rec, 0.5, None, mode)
        assert blocked.tolist() == [[True, False]]
        (g,) = torch.autograd.grad(received.sum(), m)
        grads[mode], values[mode] = g, received.detach()
    for mode in ("bpda", "straight_through"):
        assert torch.equal(values[mode], values["hard"])  # forward is the real policy's
    assert torch.equal(grads["hard"][0, 0], torch.zeros(2))  # gradient masking through a blocked sender
    assert torch.equal(grads["bpda"][0, 0], torch.full((2,), 2.0))  # identity, two receivers
    assert not torch.equal(values["soft"], values["hard"])
    with pytest.raises(ValueError, match="gate mode"):
        apply_trust_gate(m, trust, rec, 0.5, None, "fuzzy")


# ---------------------------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("name", WHITE_BOX)
@pytest.mark.parametrize("epsilon", [0.0, -0.1, 2.01, 5, math.nan, math.inf, True])
def test_epsilon_outside_zero_two_is_an_error(name, epsilon):
    # a bool is refused by type (make_attack's check), the others by range (the constructor's)
    with pytest.raises(ValueError, match=r"epsilon must be (in \(0, 2\]|a float)"):
        make_attack(name, epsilon=epsilon)


@pytest.mark.parametrize(
    "name,key,value",
    [("adaptive_pgd", "threat_model", "ball"), ("adaptive_pgd", "gate", "x"), ("mimic", "rounds", 0),
     ("selective", "block_steps", 0), ("adaptive_pgd", "restarts", 0), ("adaptive_pgd", "margin", 1.0),
     ("mimic", "objective", "best")],
)  # fmt: skip
def test_bad_parameters_name_the_key(name, key, value):
    with pytest.raises(ValueError, match=key):
        make_attack(name, **{key: value})


def _policy(cls, env):
    return cls(env.observation_space, env.action_space, lambda _: 1e-3)


@pytest.mark.parametrize("name", WHITE_BOX)
def test_white_box_attack_on_magic_names_the_attack_and_the_policy(name):
    env = gym.make("TrustComm/CommRelay-v0", config={"n_agents": 4, "attackers": [0]})
    policy = _policy(MagicPolicy, env)
    with pytest.raises(MissingModuleError, match=rf"MagicPolicy.*{name}.*TrustNet"):
        policy.set_attack(make_attack(name))
    with pytest.raises(MissingModuleError, match="view"):  # called by hand without a view
        make_attack(name).perturb(torch.zeros(1, 4, 16), torch.ones(1, 4, dtype=torch.bool), lambda m: m, torch.ones(1, 4, 4))


@pytest.mark.parametrize("name", WHITE_BOX)
def test_white_box_attacks_run_inside_a_real_trustcomm_policy(name):
    env = gym.make("TrustComm/CommRelay-v0", config={"n_agents": 4, "attackers": [0]})
    policy = _policy(TrustCommPolicy, env)
    obs, _ = env.reset(seed=0)
    obs_t, _ = policy.obs_to_tensor(obs)
    view = policy.comm_view(obs_t)
    assert view.available == {"predicted", "trust", "trust_logits", "eta_trust"} and view.eta_trust == 0.5
    attack = make_attack(name, epsilon=0.5, steps=3) if name != "mimic" else make_attack(name, rounds=2, candidates=2)
    policy.set_attack(attack)
    for _ in range(3):
        action, _ = policy.predict(obs, deterministic=True)
        obs, *_ = env.step(action)
    assert attack.stats.calls == 3 and attack.stats.rows_seen == 3
    assert np.isfinite(attack.stats.as_dict()["rows_feasible"])
    with pytest.raises(ValueError, match="no trust gate"):
        _policy(MagicPolicy, env).comm_view(obs_t).victim_logits(view.messages, gate="bpda")
