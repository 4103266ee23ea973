"""Evaluation harness: determinism per seed list, metrics, detection quality, attack restored, JSON and table."""

from __future__ import annotations

import json
from itertools import product

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sb3_trustcomm.attacks import make_attack
from sb3_trustcomm.envs.toy import CommRelayEnv
from sb3_trustcomm.evaluation import (
    DrawAttackersWrapper,
    EvaluationResult,
    derive_seed,
    evaluate,
    format_table,
    get_policy_attack,
    load_results,
    make_eval_env,
    precision_recall,
    roc_auc,
    save_results,
)

TOY = {"config": {"n_agents": 3, "horizon": 6}}


def _comparable(result: EvaluationResult) -> str:
    d = result.to_dict()
    d.pop("wall_time_s")
    from sb3_trustcomm.io import to_jsonable

    return json.dumps(to_jsonable(d), sort_keys=True)


# ------------------------------------------------------------------------------------------------ statistics
@given(
    labels=st.lists(st.booleans(), min_size=2, max_size=40),
    data=st.data(),
)
def test_roc_auc_matches_pairwise_definition(labels, data):
    scores = data.draw(st.lists(st.sampled_from([0.0, 0.1, 0.5, 0.9, 1.0]), min_size=len(labels), max_size=len(labels)))
    y, s = np.array(labels), np.array(scores)
    if y.all() or not y.any():
        assert np.isnan(roc_auc(y, s))
        return
    pos, neg = s[y], s[~y]
    brute = np.mean([1.0 if p > n else 0.5 if p == n else 0.0 for p, n in product(pos, neg)])
    assert roc_auc(y, s) == pytest.approx(brute)


def test_precision_recall():
    assert precision_recall([1, 1, 0, 0], [1, 0, 1, 0]) == (0.5, 0.5)
    p, r = precision_recall([1, 0], [0, 0])
    assert np.isnan(p) and r == 0.0


def test_derive_seed_is_stable_and_distinct():
    assert derive_seed(0, 0) == derive_seed(0, 0)
    assert len({derive_seed(s, e) for s in range(3) for e in range(50)}) == 150


# ------------------------------------------------------------------------------------------------ env
def test_toy_env_gets_attackers_drawn_per_episode_reproducibly():
    env = make_eval_env(CommRelayEnv, TOY, n_attackers=1)
    assert isinstance(env, DrawAttackersWrapper)
    labels = []
    for ep in range(6):
        obs, _ = env.reset(seed=derive_seed(0, ep))
        assert obs["attacker"].sum() == 1
        obs, *_ = env.step(env.action_space.sample())
        assert obs["attacker"].sum() == 1
        labels.append(obs["attacker"].argmax())
    again = [make_eval_env(CommRelayEnv, TOY, 1).reset(seed=derive_seed(0, ep))[0]["attacker"].argmax() for ep in range(6)]
    assert labels == again and len(set(labels)) > 1
    with pytest.raises(ValueError, match="n_attackers=4"):
        make_eval_env(CommRelayEnv, TOY, n_attackers=4)


def test_explicit_attackers_in_config_win():
    env = make_eval_env(CommRelayEnv, {"config": {"n_agents": 3, "attackers": (2,)}}, n_attackers=1)
    assert not isinstance(env, DrawAttackersWrapper)
    assert env.reset(seed=0)[0]["attacker"].tolist() == [0, 0, 1]


# ------------------------------------------------------------------------------------------------ fake model
class OracleModel:
    """Stand-in model: constant actions, trust 0.1 for attackers and 0.9 otherwise (a perfect detector)."""

    def __init__(self):
        self._attack = None
        self.eta_trust = 0.5
        self.seen_labels: list[list[float]] = []
        self.attack_seen: list[object] = []

    @property
    def attack(self):
        return self._attack

    def set_attack(self, attack):
        self._attack = attack

    def predict(self, obs, deterministic=True):
        self.seen_labels.append(obs["attacker"].tolist())
        self.attack_seen.append(self._attack)
        self.trust_scores = np.where(obs["attacker"] > 0.5, 0.1, 0.9)[None]  # (B=1, N)
        return np.zeros(len(obs["attacker"]), dtype=np.int64), None


def test_detection_metrics_with_a_perfect_detector():
    model = OracleModel()
    r = evaluate(model, CommRelayEnv, attack=None, n_episodes=3, seeds=[0, 1], env_kwargs=TOY)
    assert r.detection is not None
    assert r.detection.roc_auc == 1.0 and r.detection.precision == 1.0 and r.detection.recall == 1.0
    assert r.detection.eta_trust == 0.5
    assert r.detection.n_attacker_samples > 0 and r.detection.n_samples > r.detection.n_attacker_samples
    assert r.success_rate_mean == 0.0 and r.episode_length_mean == 6.0 and r.collision_rate_mean == 0.0
    assert r.attacked_fraction_mean is None and r.attack is None and r.label == "clean"


def test_clean_and_attacked_play_the_same_episodes_and_attack_is_restored():
    model = OracleModel()
    sentinel = make_attack("constant")
    model.set_attack(sentinel)
    evaluate(model, CommRelayEnv, attack=None, n_episodes=2, seeds=[5], env_kwargs=TOY)
    clean_labels, model.seen_labels = model.seen_labels, []
    assert all(a is None for a in model.attack_seen)
    model.attack_seen = []
    r = evaluate(model, CommRelayEnv, attack=("gaussian", {"sigma": 0.1}), n_episodes=2, seeds=[5], env_kwargs=TOY)
    assert model.seen_labels == clean_labels
    assert all(a is not None and a.name == "gaussian" for a in model.attack_seen)
    assert model.attack is sentinel and get_policy_attack(model) is sentinel
    assert r.attack["name"] == "gaussian" and r.attack["params"]["sigma"] == 0.1


def test_attack_restored_on_error():
    class Boom(OracleModel):
        def predict(self, obs, deterministic=True):
            raise RuntimeError("policy crashed")

    model = Boom()
    with pytest.raises(RuntimeError, match="policy crashed"):
        evaluate(model, CommRelayEnv, attack="nan", n_episodes=1, seeds=[0], env_kwargs=TOY)
    assert model.attack is None


def test_result_counts_the_attackers_the_observations_label():
    drawn = evaluate(OracleModel(), CommRelayEnv, n_episodes=2, seeds=[0], env_kwargs=TOY, n_attackers=2)
    assert drawn.n_attackers == 2
    fixed = {"config": {**TOY["config"], "attackers": (0, 1, 2)}}  # fixed indices win over the requested count
    assert evaluate(OracleModel(), CommRelayEnv, n_episodes=2, seeds=[0], env_kwargs=fixed, n_attackers=1).n_attackers == 3


def test_argument_errors():
    with pytest.raises(ValueError, match="n_episodes=0"):
        evaluate(OracleModel(), CommRelayEnv, n_episodes=0, env_kwargs=TOY)
    with pytest.raises(ValueError, match="seeds"):
        evaluate(OracleModel(), CommRelayEnv, seeds=[], env_kwargs=TOY)


# ------------------------------------------------------------------------------------------------ real policy
@pytest.fixture(scope="module")
def trustcomm_model():
    from sb3_trustcomm.ppo_trustcomm import TrustCommPolicy, TrustCommPPO

    env = CommRelayEnv(TOY["config"])
    return TrustCommPPO(TrustCommPolicy, env, n_steps=16, batch_size=16, seed=0, device="cpu")


@pytest.mark.parametrize(
    "attack", [None, ("pgd", {"epsilon": 0.3, "steps": 3}), ("gaussian", {"sigma": 0.5}), ("replay", {"delay": 2})]
)
def test_identical_seeds_give_identical_results(trustcomm_model, attack):
    kw = {"n_episodes": 2, "seeds": [0, 1], "env_kwargs": TOY}
    a = evaluate(trustcomm_model, CommRelayEnv, attack=attack, **kw)
    b = evaluate(trustcomm_model, CommRelayEnv, attack=attack, **kw)
    assert _comparable(a) == _comparable(b)
    assert trustcomm_model.policy.attack is None
    assert a.detection is not None and a.detection.n_samples > 0  # TrustComm exposes per-sender trust
    if attack is not None:
        assert 0.0 < a.attacked_fraction_mean <= 1.0
        assert a.action_flip_rate_mean is not None and 0.0 <= a.action_flip_rate_mean <= 1.0


def test_stochastic_actions_reproducible_too(trustcomm_model):
    kw = {"n_episodes": 2, "seeds": [3], "env_kwargs": TOY, "deterministic": False}
    a = evaluate(trustcomm_model, CommRelayEnv, **kw)
    b = evaluate(trustcomm_model, CommRelayEnv, **kw)
    assert _comparable(a) == _comparable(b)


def test_pgd_beta_one_never_attacks(trustcomm_model):
    r = evaluate(trustcomm_model, CommRelayEnv, attack=("pgd", {"beta": 1.0}), n_episodes=1, seeds=[0], env_kwargs=TOY)
    assert r.attacked_fraction_mean == 0.0 and r.action_flip_rate_mean == 0.0


def test_save_load_and_table(tmp_path, trustcomm_model):
    results = [
        evaluate(trustcomm_model, CommRelayEnv, n_episodes=1, seeds=[0], env_kwargs=TOY),
        evaluate(trustcomm_model, CommRelayEnv, attack=("pgd", {"steps": 2}), n_episodes=1, seeds=[0], env_kwargs=TOY),
    ]
    path = tmp_path / "eval.json"
    save_results(str(path), results)
    data = json.loads(path.read_text())  # strict JSON
    assert [r["label"] for r in data["results"]] == ["clean", "pgd"]
    loaded = load_results(str(path))
    assert loaded[1].attack == results[1].attack and loaded[0].success_rate_mean == results[0].success_rate_mean
    table = format_table(loaded)
    lines = table.splitlines()
    assert lines[0].startswith("| run |") and lines[2].startswith("| clean |") and lines[3].startswith("| pgd |")
    assert "100.0%" in lines[3]  # steps attacked with beta = 0


@pytest.mark.slow
def test_intersection_env_smoke():
    """One episode on the real driving scenario (slow: highway-env)."""
    import gymnasium as gym

    import sb3_trustcomm.envs  # noqa: F401  (registers ids)
    from sb3_trustcomm.ppo_trustcomm import MagicPolicy, TrustCommPPO

    env = gym.make("TrustComm/Intersection-v0")
    model = TrustCommPPO(MagicPolicy, env, n_steps=16, batch_size=16, seed=0, device="cpu")
    r = evaluate(model, "TrustComm/Intersection-v0", attack=("pgd", {"steps": 2}), n_episodes=1, seeds=[0])
    assert r.episode_length_mean >= 1 and r.n_attackers == 1 and r.attack["name"] == "pgd"
    # PGD with beta = 0 acts on every step where the attacker has a listener: it really ran on the scenario
    assert 0.0 < r.attacked_fraction_mean <= 1.0 and r.comm_stats["attacked_frac"] > 0.0
    assert 0.0 <= r.action_flip_rate_mean <= 1.0
    assert r.detection is None  # MAGIC has no trust scores


def test_comm_stats_are_recorded_per_step_means():
    """The policy's comm statistics (e.g. adjacency_density) are averaged over evaluation steps."""
    from sb3_trustcomm.envs.toy import CommRelayEnv
    from sb3_trustcomm.evaluation import evaluate
    from sb3_trustcomm.ppo_trustcomm import TrustCommPPO

    model = TrustCommPPO("MagicPolicy", CommRelayEnv({"n_agents": 3, "horizon": 4}), n_steps=16, batch_size=16, seed=0)
    result = evaluate(model, CommRelayEnv, n_episodes=2, seeds=[0], env_kwargs={"config": {"n_agents": 3, "horizon": 4}})
    density = result.comm_stats["adjacency_density"]
    assert 0.0 <= density <= 1.0
    assert result.to_dict()["comm_stats"]["adjacency_density"] == density
