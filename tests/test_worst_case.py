"""The worst-case ensemble (issue 25): members inside their budget, the block-or-steer hybrid's choice, the
per-episode minimum over identical episodes, skipped members; attack specs in both spellings (issue 26)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from test_adaptive_attacks import ToyDefence

import sb3_trustcomm  # noqa: F401  (registers the env ids)
from sb3_trustcomm.attacks import ATTACK_REGISTRY, HybridAttack, WorstCaseEnsemble, make_attack
from sb3_trustcomm.comm.view import GATE_MODES, CommView
from sb3_trustcomm.config import ConfigError, parse_attack_spec
from sb3_trustcomm.config.attack_spec import attack_cli_form
from sb3_trustcomm.envs.toy import CommRelayEnv
from sb3_trustcomm.evaluation import EvaluationResult, evaluate, format_table
from sb3_trustcomm.evaluation.ensemble import combine_worst_case

N = 4
TOY = {"config": {"n_agents": 3, "horizon": 6}}


# ------------------------------------------------------------------------------------- members inside their budget
@pytest.mark.slow
@settings(max_examples=12, deadline=None)
@given(epsilon=st.floats(0.05, 2.0), seed=st.integers(0, 1000), b=st.integers(1, 3), scale=st.floats(0.1, 3.0))
def test_every_member_stays_in_its_ball_and_the_box(epsilon, seed, b, scale):
    _check_members_in_budget(epsilon, seed, b, scale)


@pytest.mark.parametrize(("epsilon", "seed", "scale"), [(0.3, 0, 1.0), (2.0, 1, 3.0)])
def test_every_member_stays_in_its_ball_and_the_box_fast(epsilon, seed, scale):
    _check_members_in_budget(epsilon, seed, 2, scale)


def _check_members_in_budget(epsilon: float, seed: int, b: int, scale: float) -> None:
    defence = ToyDefence(b, seed)
    g = torch.Generator().manual_seed(seed)
    defence.clean = torch.tanh(scale * torch.randn(b, N, 3, generator=g))  # random messages across the box
    att = torch.rand(b, N, generator=g) < 0.4
    att[:, 0] = True
    for label, attack in WorstCaseEnsemble(epsilon=epsilon, seed=seed).members():
        if label.startswith("replay"):  # replay needs a history: give it one first
            defence.run(attack, att)
        sent = defence.run(attack, att)
        assert torch.equal(sent[~att], defence.clean[~att]), label  # only attacker rows change
        if label == "nan":
            assert torch.isnan(sent[att]).all()  # outside the box on purpose: the sanitiser's case
            continue
        assert sent.abs().max() <= 1.0, label  # message box, exact
        budget = getattr(attack, "epsilon", None)
        if budget is not None:
            assert ((sent - defence.clean).abs().amax(dim=-1) <= budget + 1e-6).all(), label


def test_the_ensemble_has_the_fixed_members_and_refuses_to_be_attached():
    ensemble = make_attack("worst_case", epsilon=1.0)
    labels = [label for label, _ in ensemble.members()]
    assert labels == [
        "pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.3", "pgd:epsilon=1.0,steps=10", "adaptive_pgd:epsilon=1.0",
        "mimic:epsilon=1.0", "selective:epsilon=1.0", "hybrid:epsilon=1.0", "ablation_trigger:epsilon=1.0", "nan",
        "replay",
    ]  # fmt: skip
    for label, attack in ensemble.members():  # each label rebuilds its member
        assert parse_attack_spec(label).build().spec() == attack.spec()
    with pytest.raises(TypeError, match="per episode"):
        ensemble.perturb(torch.zeros(1, 2, 3), torch.ones(1, 2, dtype=torch.bool), lambda m: m, torch.ones(1, 2, 2))
    with pytest.raises(ValueError, match=r"epsilon must be in \(0, 2\]"):
        make_attack("worst_case", epsilon=0.0)


# ------------------------------------------------------------------------------------------- the hybrid's choice
class TwoRowGate:
    """Hand-built defence, one message dim: sender 0 (the attacker) is trusted iff ``|m| < 0.5``; victim 1's logit of
    action 1 is ``m + c`` when it trusts the sender and ``b`` (the fallback) when the sender is blocked.

    Row 0: c = -1, b = +2: no trusted message flips the victim (at most -0.5), the fallback does: block.
    Row 1: c = -0.2, b = -3: a trusted message near 0.5 flips it, the fallback does not: steer.
    """

    def __init__(self) -> None:
        self.clean = torch.zeros(2, 2, 1)
        self.c = torch.tensor([-1.0, -0.2])
        self.b = torch.tensor([2.0, -3.0])
        self.predicted = torch.zeros(2, 2, 1)
        self.comm = torch.tensor([[0.0, 0.0], [1.0, 0.0]]).expand(2, 2, 2).contiguous()

    def trust_logits(self, m):
        return 20.0 * (0.5 - m[..., 0].abs())

    def trust(self, m):
        return torch.sigmoid(self.trust_logits(m))

    def victim_logits(self, m, gate="hard", temperature=0.05):
        t = self.trust(m)[:, 0]
        hard = (t >= 0.5).to(m.dtype)
        w = (
            hard
            if gate == "hard"
            else hard + torch.sigmoid((t - 0.5) / temperature) - torch.sigmoid((t - 0.5) / temperature).detach()
        )
        one = w * (m[:, 0, 0] + self.c) + (1 - w) * self.b
        victim = torch.stack([torch.zeros_like(one), one], dim=-1)
        return torch.stack([torch.zeros_like(victim), victim], dim=1)  # (B, 2, 2)

    def view(self):
        return CommView("TwoRowGate", self.clean, self.comm, self.victim_logits, self.predicted, self.trust,
                        self.trust_logits, 0.5, GATE_MODES)  # fmt: skip


def test_hybrid_blocks_where_the_fallback_hurts_more_and_steers_where_a_trusted_message_does():
    defence = TwoRowGate()
    att = torch.tensor([[True, False], [True, False]])
    attack = HybridAttack(epsilon=1.0, steps=10, restarts=2)
    with torch.no_grad():
        sent = attack.perturb(defence.clean, att, defence.victim_logits, defence.comm, view=defence.view())
    trust = defence.trust(sent)[:, 0]
    assert trust[0] < 0.5 and trust[1] >= 0.5  # row 0 blocked on purpose, row 1 trusted
    actions = defence.victim_logits(sent).argmax(-1)[:, 1]
    assert actions.tolist() == [1, 1]  # both victims flipped (clean: action 0)
    assert attack.stats.rows_blocked_on_purpose == 1 and attack.stats.rows_feasible == 1
    assert (sent - defence.clean).abs().max() <= 1.0
    # adaptive_pgd (never blocked on purpose) flips only row 1
    adaptive = make_attack("adaptive_pgd", epsilon=1.0, steps=10, restarts=2)
    with torch.no_grad():
        sent_a = adaptive.perturb(defence.clean, att, defence.victim_logits, defence.comm, view=defence.view())
    assert defence.victim_logits(sent_a).argmax(-1)[:, 1].tolist() == [0, 1]


def test_hybrid_chooses_per_attacker():
    """Two attackers heard by one victim: attacker 0 helps most blocked, attacker 1 steered; neither all-blocked
    nor all-steer flips the victim, the mix does."""

    class TwoAttackers:
        clean = torch.zeros(1, 3, 1)
        predicted = torch.zeros(1, 3, 1)
        comm = torch.tensor([[[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 1.0, 0.0]]])

        def trust_logits(self, m):
            return 20.0 * (0.5 - m[..., 0].abs())

        def trust(self, m):
            return torch.sigmoid(self.trust_logits(m))

        def victim_logits(self, m, gate="hard", temperature=0.05):
            t = self.trust(m)
            hard = (t >= 0.5).to(m.dtype)
            soft = torch.sigmoid((t - 0.5) / temperature)
            w = hard if gate == "hard" else hard + soft - soft.detach()
            # attacker 0: trusted adds m0 - 0.6, blocked adds +0.6; attacker 1: trusted adds m1, blocked adds -0.9
            one = w[:, 0] * (m[:, 0, 0] - 0.6) + (1 - w[:, 0]) * 0.6 + w[:, 1] * m[:, 1, 0] + (1 - w[:, 1]) * -0.9
            one = one - 0.5
            victim = torch.stack([torch.zeros_like(one), one], dim=-1)
            return torch.stack([torch.zeros_like(victim), torch.zeros_like(victim), victim], dim=1)

    d = TwoAttackers()
    view = CommView("TwoAttackers", d.clean, d.comm, d.victim_logits, d.predicted, d.trust, d.trust_logits, 0.5,
                    GATE_MODES)  # fmt: skip
    att = torch.tensor([[True, True, False]])
    attack = HybridAttack(epsilon=1.0, steps=10, restarts=2)
    with torch.no_grad():
        sent = attack.perturb(d.clean, att, d.victim_logits, d.comm, view=view)
    trust = d.trust(sent)[0]
    assert trust[0] < 0.5 and trust[1] >= 0.5  # 0 blocked, 1 steered (+0.6 + 0.49 - 0.5 > 0: flipped)
    assert d.victim_logits(sent).argmax(-1)[0, 2] == 1
    selective = make_attack("selective", epsilon=1.0, steps=10, restarts=2)  # row-level choice: no flip
    with torch.no_grad():
        sent_s = selective.perturb(d.clean, att, d.victim_logits, d.comm, view=view)
    assert d.victim_logits(sent_s).argmax(-1)[0, 2] == 0


# ------------------------------------------------------------------------------ the per-episode minimum
def _result(label, success, returns, seeds=(0,), lengths=None):
    blocks = []
    for i, s in enumerate(seeds):
        ep = {"success": success[i], "return": returns[i], "collision": [not x for x in success[i]],
              "length": (lengths or [[5] * len(success[i])] * len(seeds))[i]}  # fmt: skip
        blocks.append({"seed": s, "success_rate": float(np.mean(ep["success"])), "n_attackers": 1.0, "episodes": ep})
    return EvaluationResult(label, "toy", {"name": label}, len(success[0]), list(seeds), True, 1, *[0.0] * 8,
                            per_seed=blocks)  # fmt: skip


def test_worst_case_is_the_per_episode_minimum_not_the_minimum_of_means():
    a = _result("a", [[True, False, True, True]], [[3.0, 0.0, 2.0, 5.0]], lengths=[[1, 2, 3, 4]])
    b = _result("b", [[False, True, True, True]], [[1.0, 4.0, 1.0, 5.0]], lengths=[[5, 6, 7, 8]])
    w = combine_worst_case([a, b], "worst", {"name": "worst"}, {"mimic": "needs TrustNet"})
    ep = w.per_seed[0]["episodes"]
    assert ep["success"] == [False, False, True, True] and ep["return"] == [1.0, 0.0, 1.0, 5.0]
    assert ep["length"] == [5, 2, 7, 4]  # of the worst member (ties: the first)
    assert w.success_rate_mean == 0.5 < min(0.75, 0.75)  # each member alone: 75 %
    assert w.per_seed[0]["worst_member"] == {"a": 2, "b": 2}
    assert w.skipped_members == {"mimic": "needs TrustNet"} and [m.label for m in w.members] == ["a", "b"]
    back = EvaluationResult.from_dict(w.to_dict())
    assert back.members[1].per_seed == b.per_seed and back.skipped_members == w.skipped_members
    table = format_table(back)
    assert "| worst / a |" in table and "| worst (worst of 2) |" in table and "skipped member mimic" in table
    with pytest.raises(ValueError, match="different episodes"):
        combine_worst_case([a, _result("c", [[True] * 3], [[1.0] * 3])], "w", None, {})
    with pytest.raises(ValueError, match="different episodes"):
        combine_worst_case([a, _result("d", [[True] * 4], [[1.0] * 4], seeds=(1,))], "w", None, {})


class _Pair(WorstCaseEnsemble):
    """Two deterministic members (the harness plays any ensemble with ``members()``)."""

    def members(self):
        return [("constant:value=1.0", make_attack("constant", value=1.0)), ("sign_flip", make_attack("sign_flip"))]


class _SeedLog(gym.Wrapper):
    def __init__(self, env, log):
        super().__init__(env)
        self.log = log

    def reset(self, *, seed=None, options=None):
        self.log.append(seed)
        return self.env.reset(seed=seed, options=options)


@pytest.fixture(scope="module")
def trustcomm_model():
    from sb3_trustcomm.ppo_trustcomm import TrustCommPolicy, TrustCommPPO

    return TrustCommPPO(TrustCommPolicy, CommRelayEnv(TOY["config"]), n_steps=16, batch_size=16, seed=0, device="cpu")


@pytest.mark.parametrize("n_envs", [1, 3])
def test_members_play_identical_episodes_and_the_worst_case_combines_them(trustcomm_model, n_envs):
    log: list = []

    def env(config=None, **kwargs):
        return _SeedLog(CommRelayEnv(config, **kwargs), log)

    kw = {"n_episodes": 3, "seeds": [0, 1], "env_kwargs": TOY, "n_envs": n_envs}
    w = evaluate(trustcomm_model, env, attack=_Pair(), **kw)
    per_member = len(log) // 2
    assert sorted(log[:per_member], key=str) == sorted(log[per_member:], key=str)  # the same episode seeds
    assert [m.label for m in w.members] == ["constant:value=1.0", "sign_flip"] and w.skipped_members == {}
    alone = [evaluate(trustcomm_model, CommRelayEnv, attack=a, **kw) for a in (("constant", {"value": 1.0}), "sign_flip")]
    for i in range(2):
        eps = [r.per_seed[i]["episodes"] for r in alone]
        ok = zip(eps[0]["success"], eps[1]["success"], strict=True)
        assert w.per_seed[i]["episodes"]["success"] == [x and y for x, y in ok]
        returns = zip(eps[0]["return"], eps[1]["return"], strict=True)
        assert w.per_seed[i]["episodes"]["return"] == [min(x, y) for x, y in returns]
        assert [m.per_seed[i]["episodes"] for m in w.members] == eps  # members equal their own evaluations
    assert w.success_rate_mean <= min(r.success_rate_mean for r in alone)
    assert trustcomm_model.policy.attack is None


def test_members_a_policy_cannot_take_are_skipped_and_named_before_any_episode():
    from sb3_trustcomm.ppo_trustcomm import MagicPolicy, TrustCommPPO

    magic = TrustCommPPO(MagicPolicy, CommRelayEnv(TOY["config"]), n_steps=16, batch_size=16, seed=0, device="cpu")
    w = evaluate(magic, CommRelayEnv, attack=("worst_case", {"epsilon": 0.5}), n_episodes=1, seeds=[0], env_kwargs=TOY)
    assert sorted(w.skipped_members) == ["ablation_trigger:epsilon=0.5", "adaptive_pgd:epsilon=0.5", "hybrid:epsilon=0.5",
                                         "mimic:epsilon=0.5", "selective:epsilon=0.5"]  # fmt: skip
    assert all("MagicPolicy" in reason and "TrustNet" in reason for reason in w.skipped_members.values())
    assert len(w.members) == 4

    class Unattackable:  # no set_attack: no member can run; refused before the env is built
        def predict(self, obs, deterministic=True):
            raise AssertionError("an episode was played")

    built = []
    with pytest.raises(ValueError, match="none of its members"):
        evaluate(Unattackable(), lambda **kw: built.append(1), attack="worst_case", n_episodes=1, seeds=[0])
    assert built == []


# ------------------------------------------------------------------------------------------------ attack specs
@pytest.mark.parametrize(
    "text,name,params",
    [
        ("adaptive_pgd(epsilon=1.0)", "adaptive_pgd", {"epsilon": 1.0}),
        ("pgd(epsilon=1.0,alpha=0.2,steps=10,beta=0.0)", "pgd", {"epsilon": 1.0, "alpha": 0.2, "steps": 10, "beta": 0.0}),
        ("pgd:epsilon=1.0,alpha=0.2,steps=10,beta=0.0", "pgd", {"epsilon": 1.0, "alpha": 0.2, "steps": 10, "beta": 0.0}),
        (" pgd ( epsilon = 0.5 ) ", "pgd", {"epsilon": 0.5}),
        ("pgd()", "pgd", {}),
        ("worst_case:epsilon=0.5", "worst_case", {"epsilon": 0.5}),
        ("uniform(epsilon=0.5,replace=true)", "uniform", {"epsilon": 0.5, "replace": True}),
    ],
)
def test_both_spellings_parse_and_round_trip(text, name, params):
    spec = parse_attack_spec(text)
    assert (spec.name, spec.params) == (name, params)
    for again in (spec.cli(), spec.label()):
        assert parse_attack_spec(again) == spec
    assert attack_cli_form(spec.label()) == spec.cli()


@pytest.mark.parametrize(
    "text,key",
    [
        ("pgd(epsilon=abc)", "attack.epsilon"), ("pgd:epsilon=abc", "attack.epsilon"),
        ("adaptive_pgd(steps=2.5)", "attack.steps"), ("hybrid:restarts=x", "attack.restarts"),
        ("worst_case(epsilon=3)", "attack.epsilon"), ("pgd(epsilon=0.5", "attack"), ("pgd(epsilon=0.5)x", "attack"),
        ("pgd:epsilon", "attack"), ("pgd:epsilon=1,epsilon=2", "attack"), ("pgd:epsilon=[", "attack"),
        ("pgd(colour=1)", "attack.colour"),
    ],
)  # fmt: skip
def test_bad_specs_name_the_key(text, key):
    with pytest.raises(ConfigError) as info:
        parse_attack_spec(text)
    assert info.value.key == key


def _wrong_value(kind: str):
    return {"float": "abc", "int": 2.5, "bool": 1, "str": 3, "optional int": "x", "optional float": "abc"}[kind]


def _kind(hint) -> str | None:
    names = {float: "float", int: "int", bool: "bool", str: "str", float | None: "optional float",
             int | None: "optional int"}  # fmt: skip
    return names.get(hint)


@pytest.mark.parametrize("name", sorted(ATTACK_REGISTRY))
def test_every_parameter_of_every_attack_refuses_a_wrong_type_by_name(name):
    import typing

    cls, _ = ATTACK_REGISTRY[name]
    hints = {k: v for k, v in typing.get_type_hints(cls.__init__).items() if k != "return"}
    assert hints, name
    for key, hint in hints.items():
        kind = _kind(hint)
        assert kind is not None, (name, key, hint)
        value = _wrong_value(kind)
        with pytest.raises(ValueError, match=rf"{key} must be .*{kind.split()[-1]}.*got {key}={value!r}"):
            make_attack(name, **{key: value})
    make_attack(name)  # the defaults pass


def test_pgd_epsilon_abc_is_named():
    with pytest.raises(ValueError, match=r"epsilon must be a float .*got epsilon='abc' \(str\)"):
        make_attack("pgd", epsilon="abc")
    assert make_attack("pgd", epsilon=np.float32(0.5)).epsilon == 0.5 and make_attack("pgd", epsilon=1).epsilon == 1.0
    assert math.isclose(make_attack("hybrid", epsilon=np.float64(0.25)).epsilon, 0.25)


# ---------------------------------------------------------------------------------------------------- the CLI
TINY_ZOO = """
TrustComm/CommRelay-v0:
  policy: {policy}
  n_timesteps: !!float 512
  policy_kwargs: {{msg_dim: 4, hidden_dim: 16, latent_dim: 16, critic_dim: 16}}
  env_kwargs:
    config: {{n_agents: 3, horizon: 4, attackers: [0]}}
"""


def _saved(tmp_path, policy: str):
    from sb3_trustcomm.policies import policies
    from sb3_trustcomm.ppo_trustcomm import TrustCommPPO

    config = tmp_path / f"{policy}.yml"
    config.write_text(TINY_ZOO.format(policy=policy))
    env = CommRelayEnv({"n_agents": 3, "horizon": 4, "attackers": [0]})
    model = TrustCommPPO(getattr(policies, policy), env, n_steps=16, batch_size=16, seed=0, device="cpu",
                         policy_kwargs={"msg_dim": 4, "hidden_dim": 16, "latent_dim": 16, "critic_dim": 16})  # fmt: skip
    model.save(tmp_path / f"{policy}.zip")
    return tmp_path / f"{policy}.zip", config


def _cli_eval(tmp_path, policy: str, *attacks: str, n_episodes: int = 2):
    import json

    from sb3_trustcomm.experiment.cli import main

    model, config = _saved(tmp_path, policy)
    out = tmp_path / "eval.json"
    argv = ["evaluate", str(model), "--env", "TrustComm/CommRelay-v0", "-c", str(config), "--n-episodes",
            str(n_episodes), "--seeds", "0", "--out", str(out)]  # fmt: skip
    for attack in attacks:
        argv += ["--attack", attack]
    assert main(argv) == 0
    return json.loads(out.read_text())["results"]


def test_cli_takes_the_label_spelling_and_prints_the_cli_form(tmp_path, capsys):
    rows = _cli_eval(tmp_path, "TrustCommPolicy", "pgd(epsilon=0.5,steps=2)")
    assert [r["attack_label"] for r in rows] == ["clean", "pgd(epsilon=0.5,steps=2)"]  # stored key unchanged
    assert "| pgd:epsilon=0.5,steps=2 |" in capsys.readouterr().out  # the table prints the --attack form


@pytest.mark.slow
def test_cli_worst_case_on_trustcomm_runs_every_member(tmp_path, capsys):
    rows = _cli_eval(tmp_path, "TrustCommPolicy", "worst_case:epsilon=0.5", n_episodes=1)
    worst = rows[1]
    assert worst["attack_label"] == "worst_case(epsilon=0.5)"
    assert len(worst["members"]) == 9 and worst["skipped_members"] == {}
    assert worst["success_rate_mean"] <= min(m["success_rate_mean"] for m in worst["members"])
    printed = capsys.readouterr().out
    assert "| worst_case:epsilon=0.5 / hybrid:epsilon=0.5 |" in printed and "(worst of 8)" in printed


def test_cli_refuses_an_attack_the_policy_cannot_take_before_any_episode(tmp_path, capsys):
    from sb3_trustcomm.experiment.cli import main

    model, config = _saved(tmp_path, "MagicPolicy")
    out = tmp_path / "eval.json"
    base = ["evaluate", str(model), "--env", "TrustComm/CommRelay-v0", "-c", str(config), "--n-episodes", "1",
            "--seeds", "0", "--out", str(out)]  # fmt: skip
    with pytest.raises(SystemExit) as info:
        main([*base, "--attack", "adaptive_pgd(epsilon=0.5)"])
    assert info.value.code == 2 and not out.exists()
    err = capsys.readouterr().err
    assert "adaptive_pgd:epsilon=0.5" in err and "MagicPolicy" in err and "[evaluate] 1/" not in err
    assert main([*base, "--attack", "worst_case:epsilon=0.5"]) == 0
    err = capsys.readouterr().err
    first_episode = err.index("[evaluate] 1/")
    for member in ("adaptive_pgd", "mimic", "selective", "hybrid"):
        assert err.index(f"skipping member {member}:epsilon=0.5") < first_episode  # named before any episode


def test_an_ensemble_cannot_be_trained_against_rendered_or_tuned(capsys):
    from sb3_trustcomm.config import validate_entry
    from sb3_trustcomm.experiment.cli import main

    entry = {"policy": "TrustCommPolicy", "n_timesteps": 256, "env_kwargs": {"config": {"n_agents": 3}},
             "callback": [{"sb3_trustcomm.callbacks.AttackCallback": {"attack": "worst_case:epsilon=0.5"}}]}  # fmt: skip
    with pytest.raises(ConfigError, match="per episode") as info:
        validate_entry(entry, "TrustComm/CommRelay-v0", "cfg.yml", "ppo")
    assert info.value.key.endswith("attack.name")
    for argv in (["render", "m.zip", "--attack", "worst_case"], ["tune", "--attack", "worst_case:epsilon=0.5"]):
        with pytest.raises(SystemExit) as exit_info:
            main(argv)
        assert exit_info.value.code == 2 and "per episode" in capsys.readouterr().err


def test_the_margin_objective_stays_in_budget_and_flips_victims():
    defence = ToyDefence(16, seed=1, sharp=8.0)
    att = torch.zeros(16, N, dtype=torch.bool)
    att[:, 0] = True
    attack = make_attack("adaptive_pgd", epsilon=1.0, objective="margin", restarts=2)
    sent = defence.run(attack, att)
    assert ((sent - defence.clean).abs().amax(dim=-1) <= 1.0 + 1e-6).all() and sent.abs().max() <= 1.0
    assert attack.stats.victims_flipped > 0
    moved = (sent != defence.clean).any(dim=-1)[:, 0]
    assert (defence.trust(sent)[moved, 0] >= defence.eta).all()  # still only trusted iterates
