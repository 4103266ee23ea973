"""TrustCommPPO / TrustCommA2C: vanilla parity at zero coefficients, aux losses, ratio check, logging, SB3 API."""

from __future__ import annotations

import csv
import glob
import os

import numpy as np
import pytest
import torch as th
from stable_baselines3 import A2C, PPO
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.logger import configure
from stable_baselines3.common.policies import MultiInputActorCriticPolicy

from sb3_trustcomm.a2c_trustcomm import TrustCommA2C
from sb3_trustcomm.envs.toy import CommRelayEnv
from sb3_trustcomm.ppo_trustcomm import IC3NetPolicy, MagicPolicy, NoCommPolicy, TrustCommPolicy, TrustCommPPO

ZERO = {"tom_coef": 0.0, "trust_coef": 0.0, "recon_coef": 0.0}
PPO_KW = {"n_steps": 32, "batch_size": 16, "n_epochs": 2, "gamma": 0.97, "ent_coef": 0.01, "seed": 3, "device": "cpu"}
A2C_KW = {"n_steps": 8, "gamma": 0.97, "ent_coef": 0.01, "seed": 3, "device": "cpu"}


def make_env(**config) -> CommRelayEnv:
    return CommRelayEnv({"n_agents": 3, "horizon": 8, **config})


def params(model) -> list[th.Tensor]:
    return [p.detach().clone() for p in model.policy.parameters()]


def all_equal(a: list[th.Tensor], b: list[th.Tensor]) -> bool:
    return len(a) == len(b) and all(th.equal(x, y) for x, y in zip(a, b, strict=True))


class StandInPolicy(MultiInputActorCriticPolicy):
    """Minimal implementation of the aux protocol: provides ``tom_kl`` only (an L2 term on the action head)."""

    def evaluate_actions_with_aux(self, obs, actions, aux_terms):
        values, log_prob, entropy = self.evaluate_actions(obs, actions)
        aux = {"tom_kl": self.action_net.weight.pow(2).mean()} if "tom_kl" in aux_terms else {}
        return values, log_prob, entropy, aux


# ------------------------------------------------------------------------------------------------ parity
@pytest.mark.parametrize("policy", [NoCommPolicy, TrustCommPolicy])
def test_ppo_zero_coefs_bit_identical_to_vanilla(policy):
    vanilla = PPO(policy, make_env(), **PPO_KW).learn(64)
    ours = TrustCommPPO(policy, make_env(), **ZERO, **PPO_KW).learn(64)
    assert all_equal(params(vanilla), params(ours))


@pytest.mark.parametrize("policy", [NoCommPolicy, TrustCommPolicy])
def test_a2c_zero_coefs_bit_identical_to_vanilla(policy):
    vanilla = A2C(policy, make_env(), **A2C_KW).learn(32)
    ours = TrustCommA2C(policy, make_env(), **ZERO, **A2C_KW).learn(32)
    assert all_equal(params(vanilla), params(ours))


@pytest.mark.parametrize(
    ("algo", "kwargs", "steps"), [(TrustCommPPO, PPO_KW, 32), (TrustCommA2C, A2C_KW, 16)], ids=["ppo", "a2c"]
)
@pytest.mark.parametrize("coef", ["tom_coef", "trust_coef", "recon_coef"])
def test_positive_coef_changes_training(algo, kwargs, steps, coef):
    base = algo(TrustCommPolicy, make_env(), **ZERO, **kwargs).learn(steps)
    with_aux = algo(TrustCommPolicy, make_env(), **{**ZERO, coef: 1.0}, **kwargs).learn(steps)
    assert not all_equal(params(base), params(with_aux))


def test_same_seed_twice_identical_with_aux():
    a = TrustCommPPO(TrustCommPolicy, make_env(), **PPO_KW).learn(64)
    b = TrustCommPPO(TrustCommPolicy, make_env(), **PPO_KW).learn(64)
    assert all_equal(params(a), params(b))


@pytest.mark.parametrize("policy", [TrustCommPolicy, MagicPolicy, IC3NetPolicy, NoCommPolicy])
def test_first_minibatch_ratio_exactly_one(policy):
    """The rollout-time forward is deterministic outside the action distribution (no Gumbel / corruption noise
    leaks into the actions), so at the first epoch of the first update every ratio is exactly 1."""
    model = TrustCommPPO(policy, make_env(dead_prob=0.3), **PPO_KW)
    model.learn(PPO_KW["n_steps"])  # exactly one train() call
    assert model.first_ratio_max_dev == 0.0


# ------------------------------------------------------------------------------------------------ arguments
@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf")])
def test_coefficients_validated(bad):
    with pytest.raises(ValueError, match="tom_coef"):
        TrustCommPPO(TrustCommPolicy, make_env(), tom_coef=bad)
    with pytest.raises(ValueError, match="recon_coef"):
        TrustCommA2C(TrustCommPolicy, make_env(), recon_coef=bad)
    with pytest.raises(TypeError, match="trust_coef"):
        TrustCommPPO(TrustCommPolicy, make_env(), trust_coef="1")


def test_policy_without_aux_method_needs_zero_coefs():
    with pytest.raises(TypeError, match=r"tom_coef=1.0.*evaluate_actions_with_aux"):
        TrustCommPPO("MultiInputPolicy", make_env())
    model = TrustCommPPO("MultiInputPolicy", make_env(), **ZERO, **PPO_KW).learn(32)
    # SB3's MLP is batch-size dependent at float precision (rollout batch 1, train batch 16): ~1 ulp, not 0
    assert model.first_ratio_max_dev < 1e-5


def test_missing_aux_term_warns_once_and_others_apply():
    model = TrustCommPPO(StandInPolicy, make_env(), **PPO_KW)  # provides tom_kl, lacks trust_bce/recon_mse
    with pytest.warns(UserWarning, match=r"did not return.*\['recon_mse', 'trust_bce'\]"):
        model.learn(32)
    base = TrustCommPPO(StandInPolicy, make_env(), **ZERO, **PPO_KW).learn(32)
    assert not all_equal(params(base), params(model))


def test_baselines_request_only_supported_terms(recwarn):
    """MAGIC has no ToM / TrustNet: default coefficients are a no-op, so it trains exactly like all-zero coefs."""
    default = TrustCommPPO(MagicPolicy, make_env(), **PPO_KW).learn(32)
    zero = TrustCommPPO(MagicPolicy, make_env(), **ZERO, **PPO_KW).learn(32)
    assert all_equal(params(default), params(zero))
    assert not [w for w in recwarn if "auxiliary term" in str(w.message)]


@pytest.mark.parametrize("name", ["TrustCommPolicy", "MagicPolicy", "IC3NetPolicy", "NoCommPolicy"])
@pytest.mark.parametrize("algo", [TrustCommPPO, TrustCommA2C])
def test_policies_by_name(algo, name):
    model = algo(name, make_env(), device="cpu")
    assert type(model.policy).__name__ == name


def test_plain_sb3_with_our_policy():
    """Given the class, plain PPO trains our policy as the no-aux ablation (names: see the test below)."""
    model = PPO(TrustCommPolicy, make_env(), **PPO_KW)
    before = params(model)
    model.learn(32)
    assert isinstance(model.policy, TrustCommPolicy) and not all_equal(before, params(model))


# ------------------------------------------------------------------------------------------------ SB3 API
def test_learn_with_progress_bar_and_evaluate_policy():
    env = make_env()
    model = TrustCommPPO(TrustCommPolicy, env, **PPO_KW).learn(32, progress_bar=True)
    mean_reward, std_reward = evaluate_policy(model, make_env(), n_eval_episodes=2, deterministic=True)
    assert 0.0 <= mean_reward <= 8.0 and np.isfinite(std_reward)
    obs, _ = env.reset(seed=0)
    first, _ = model.predict(obs, deterministic=True)
    again, _ = model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(first, again)


def _csv_keys(folder: str) -> tuple[set[str], list[dict[str, str]]]:
    with open(os.path.join(folder, "progress.csv")) as f:
        rows = list(csv.DictReader(f))
    return set(rows[0]), rows


def test_csv_logs_aux_losses_and_comm_stats(tmp_path):
    model = TrustCommPPO(TrustCommPolicy, make_env(), **PPO_KW)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(96)
    keys, rows = _csv_keys(str(tmp_path))
    for key in ("train/aux_tom_kl", "train/aux_trust_bce", "train/aux_recon_mse", "train/first_ratio_max_dev"):
        assert key in keys
    assert "comm/trust_mean" in keys
    values = [float(r["train/aux_tom_kl"]) for r in rows if r["train/aux_tom_kl"]]
    trust = [float(r["comm/trust_mean"]) for r in rows if r["comm/trust_mean"]]
    assert values and all(v >= 0 for v in values)
    assert trust and all(0.0 <= t <= 1.0 for t in trust)


def test_a2c_logs_aux_and_zero_coefs_log_nothing(tmp_path):
    model = TrustCommA2C(TrustCommPolicy, make_env(), trust_coef=0.0, **A2C_KW)
    model.set_logger(configure(str(tmp_path / "a"), ["csv"]))
    model.learn(32, log_interval=1)
    keys, _ = _csv_keys(str(tmp_path / "a"))
    assert {"train/aux_tom_kl", "train/aux_recon_mse"} <= keys and "train/aux_trust_bce" not in keys


def test_tensorboard_has_aux_and_trust_tags(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    model = TrustCommPPO(TrustCommPolicy, make_env(), tensorboard_log=str(tmp_path), **PPO_KW)
    model.learn(96)
    (event_file,) = glob.glob(str(tmp_path / "trustcomm_ppo*_1" / "events.out.tfevents.*"))  # <method>_<learner>_<env>
    accumulator = EventAccumulator(event_file)
    accumulator.Reload()
    tags = set(accumulator.Tags()["scalars"])
    assert {"train/aux_tom_kl", "train/aux_trust_bce", "train/aux_recon_mse", "comm/trust_mean"} <= tags


def test_copied_train_matches_installed_sb3():
    """train() of both algorithms is a copy of SB3 2.9.x's; re-diff it (and bump this) on an SB3 upgrade."""
    import stable_baselines3

    assert stable_baselines3.__version__.startswith("2.9."), stable_baselines3.__version__


def test_import_leaves_plain_sb3_algorithms_alone():
    """``import sb3_trustcomm`` mutates no third-party class: plain PPO/A2C keep SB3's own policy names only (give
    them the class instead), while our algorithms add ours to SB3's."""
    import subprocess
    import sys

    code = (
        "from stable_baselines3 import A2C, PPO; before = {c: dict(c.policy_aliases) for c in (PPO, A2C)}; "
        "import sb3_trustcomm; assert all(c.policy_aliases == d for c, d in before.items()), 'policy_aliases changed'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
    with pytest.raises(ValueError, match="TrustCommPolicy"):
        PPO("TrustCommPolicy", make_env(), **PPO_KW)
    for algo, base in ((TrustCommPPO, PPO), (TrustCommA2C, A2C)):
        assert set(algo.policy_aliases) == set(base.policy_aliases) | {
            "TrustCommPolicy",
            "MagicPolicy",
            "IC3NetPolicy",
            "NoCommPolicy",
            "AMEPolicy",
            "TrustCommRobustPolicy",
        }
