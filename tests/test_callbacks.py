"""AttackCallback: switch exactly at a rollout boundary, never mid-rollout; logging; reload is clean."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from stable_baselines3.common.policies import ActorCriticPolicy

from sb3_trustcomm.attacks import make_attack
from sb3_trustcomm.callbacks import AttackCallback, CommMetricsCallback


class FakeCommPolicy(ActorCriticPolicy):
    """Stand-in communication policy: MLP policy + a plain-attribute attack slot + a fake comm step.

    Each forward treats the observation as 2 agents x 2 message dims and calls the attack, so ``AttackStats``
    fill up exactly as with the real policies; the actions do not depend on the attack (SB3's own MLP decides).
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._attack = None
        self.last_stats = {"trust_mean": 0.75, "blocked_frac": 0.25, "not_a_scalar": [1, 2]}

    @property
    def attack(self):
        return self._attack

    def set_attack(self, attack):
        self._attack = attack  # a plain attribute: never in the state_dict

    def forward(self, obs, deterministic=False):
        if self._attack is not None:
            m = torch.tanh(obs[:, :4].reshape(-1, 2, 2))
            att = torch.zeros(m.shape[0], 2, dtype=torch.bool)
            att[:, 0] = True
            comm = torch.ones(m.shape[0], 2, 2) - torch.eye(2)
            w = torch.arange(12, dtype=torch.float32).reshape(2, 6) / 10

            def fn(x):
                return (x @ w).reshape(-1, 2, 6)[..., :6].reshape(-1, 2, 6)

            self._attack.perturb(m, att, fn, comm)
        return super().forward(obs, deterministic)


class Recorder(BaseCallback):
    """Records (num_timesteps, attack on?) after every env step and at every rollout start."""

    def __init__(self):
        super().__init__()
        self.steps: list[tuple[int, bool]] = []
        self.rollout_starts: list[tuple[int, bool]] = []

    def _on_rollout_start(self) -> None:
        self.rollout_starts.append((self.model.num_timesteps, self.model.policy.attack is not None))

    def _on_step(self) -> bool:
        self.steps.append((self.model.num_timesteps, self.model.policy.attack is not None))
        return True


def _model(tmp_path, n_envs=4, n_steps=100, seed=0):
    env = make_vec_env("CartPole-v1", n_envs=n_envs, seed=seed)
    model = PPO(FakeCommPolicy, env, n_steps=n_steps, batch_size=n_steps * n_envs, n_epochs=1, seed=seed, device="cpu")
    model.set_logger(configure(str(tmp_path), ["csv"]))
    return model


def _rows(tmp_path) -> list[dict[str, str]]:
    with open(tmp_path / "progress.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_switch_exactly_at_4000_with_4_envs_x_100_steps(tmp_path):
    model = _model(tmp_path)
    attack = make_attack("constant", value=0.9)
    cb = AttackCallback(attack, start_timestep=4000)
    rec = Recorder()
    model.learn(4800, callback=[cb, rec])  # 12 rollouts of 400 steps
    assert cb.switched_at == 4000
    # rollout starts: clean up to 3600, attacked from exactly 4000
    assert [t for t, on in rec.rollout_starts if on] == [4000, 4400]
    assert all(not on for t, on in rec.rollout_starts if t < 4000)
    # never mid-rollout: every step of the rollout [3600, 4000) was clean, every step after 4000 attacked
    assert all(not on for t, on in rec.steps if t <= 4000)
    assert all(on for t, on in rec.steps if t > 4000)
    rows = _rows(tmp_path)
    assert len(rows) == 12
    enabled = [float(r["attack/enabled"]) for r in rows]
    assert enabled == [0.0] * 10 + [1.0, 1.0]
    rates = [float(r["attack/rate"]) for r in rows]
    assert rates == [0.0] * 10 + [1.0, 1.0]  # constant attack acts on every step with an attacker
    flips = [r["attack/action_flip_rate"] for r in rows]
    assert all(f == "" for f in flips[:10]) and all(0.0 <= float(f) <= 1.0 for f in flips[10:])
    # stats only count rollout steps, not train()'s minibatch recomputation: 400 rows in the last rollout
    assert cb.rollout_stats.rows_seen == 400


def test_not_a_multiple_switches_at_the_next_boundary(tmp_path):
    model = _model(tmp_path, n_envs=2, n_steps=64)  # 128 per rollout
    cb = AttackCallback(make_attack("sign_flip"), start_timestep=200)
    rec = Recorder()
    model.learn(512, callback=[cb, rec])
    assert cb.switched_at == 256
    assert all(not on for t, on in rec.steps if t <= 256) and all(on for t, on in rec.steps if t > 256)


def test_mid_rollout_mode_switches_inside_a_rollout(tmp_path):
    model = _model(tmp_path, n_envs=2, n_steps=64)
    cb = AttackCallback(make_attack("sign_flip"), start_timestep=200, at_rollout_boundary=False)
    model.learn(256, callback=cb)
    assert cb.switched_at == 200


def test_resumed_run_switches_on_at_training_start_and_saved_model_reloads_clean(tmp_path):
    model = _model(tmp_path, n_envs=2, n_steps=64)
    attack = make_attack("pgd", epsilon=0.1, steps=2)
    cb = AttackCallback(attack, start_timestep=128)
    model.learn(256, callback=cb)
    assert model.policy.attack is attack
    path = tmp_path / "model.zip"
    model.save(path)
    # explicit decision: the attack is not in the state_dict, a reloaded model is clean
    assert not any("attack" in k for k in model.policy.state_dict())
    loaded = PPO.load(path, device="cpu")
    assert loaded.policy.attack is None
    obs = np.random.default_rng(0).normal(size=(5, 4)).astype(np.float32)
    assert np.array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    # resuming with the callback re-attaches it before the first rollout (num_timesteps 256 >= 128)
    loaded.set_env(make_vec_env("CartPole-v1", n_envs=2, seed=1))
    loaded.set_logger(configure(str(tmp_path / "resumed"), ["csv"]))
    cb2 = AttackCallback(attack, start_timestep=128)
    rec = Recorder()
    loaded.learn(128, callback=[cb2, rec], reset_num_timesteps=False)
    assert cb2.switched_at == 256 and all(on for _, on in rec.rollout_starts)


def test_attack_callback_errors():
    with pytest.raises(ValueError, match="start_timestep=-1"):
        AttackCallback(make_attack("nan"), start_timestep=-1)
    with pytest.raises(ValueError, match="needs an attack"):
        AttackCallback(None)
    model = PPO("MlpPolicy", "CartPole-v1", n_steps=16, batch_size=16, device="cpu")
    with pytest.raises(TypeError, match="set_attack"):
        model.learn(16, callback=AttackCallback("nan"))


def test_comm_metrics_callback_records_scalar_means(tmp_path):
    model = _model(tmp_path, n_envs=2, n_steps=32)
    model.learn(64, callback=CommMetricsCallback())
    rows = _rows(tmp_path)
    assert float(rows[-1]["comm/trust_mean"]) == pytest.approx(0.75)
    assert float(rows[-1]["comm/blocked_frac"]) == pytest.approx(0.25)
    assert "comm/not_a_scalar" not in rows[-1]


def test_our_algorithms_log_comm_metrics_once():
    """TrustCommPPO adds one CommMetricsCallback, and none when the user passed one (no key recorded twice)."""
    from stable_baselines3.common.callbacks import CallbackList

    from sb3_trustcomm.envs.toy import CommRelayEnv
    from sb3_trustcomm.ppo_trustcomm import TrustCommPolicy, TrustCommPPO

    model = TrustCommPPO(TrustCommPolicy, CommRelayEnv({"n_agents": 3}), n_steps=16, batch_size=16, device="cpu")

    def count(callback) -> int:
        cb = model._init_callback(callback)
        assert isinstance(cb, CallbackList)
        return sum(isinstance(c, CommMetricsCallback) for c in cb.callbacks)

    assert count(None) == 1
    assert count([AttackCallback("nan")]) == 1
    assert count([AttackCallback("nan"), CommMetricsCallback(prefix="x")]) == 1
    assert count(CallbackList([CommMetricsCallback()])) == 0  # the user's is inside their list


# -------------------------------------------------------------------------------- with the real policies
def test_pgd_training_under_attack_keeps_first_ratio_exactly_one(tmp_path):
    """PGD is deterministic, so train()'s recomputation reproduces the rollout's attacked messages."""
    from sb3_trustcomm.envs.toy import CommRelayEnv
    from sb3_trustcomm.ppo_trustcomm import TrustCommPolicy, TrustCommPPO

    env = CommRelayEnv({"n_agents": 3, "horizon": 8, "attackers": (0,)})
    model = TrustCommPPO(TrustCommPolicy, env, n_steps=32, batch_size=16, n_epochs=1, seed=0, device="cpu")
    model.set_logger(configure(str(tmp_path), ["csv"]))
    attack = make_attack("pgd", epsilon=0.3, steps=3)
    cb = AttackCallback(attack, start_timestep=0)
    model.learn(32, callback=[cb, CommMetricsCallback()])
    # 32 env steps; SB3's bootstrap-value forward after the last step (attack stats 33) is not counted
    assert cb.rollout_stats.rows_seen == 32 and cb.rollout_stats.rows_attacked > 0
    assert attack.stats.rows_seen == 33
    row = _rows(tmp_path)[-1]
    assert float(row["attack/enabled"]) == 1.0
    assert "comm/attacked_frac" in row and float(row["comm/attacked_frac"]) > 0
    # deterministic PGD: the recomputed attacked forward in train() is bit-identical to the rollout's
    assert model.first_ratio_max_dev == 0.0


def test_real_policy_saved_under_attack_reloads_clean(tmp_path):
    from sb3_trustcomm.envs.toy import CommRelayEnv
    from sb3_trustcomm.ppo_trustcomm import MagicPolicy, TrustCommPPO

    env = CommRelayEnv({"n_agents": 3, "horizon": 8, "attackers": (1,)})
    model = TrustCommPPO(MagicPolicy, env, n_steps=16, batch_size=16, n_epochs=1, seed=0, device="cpu")
    attack = make_attack("pgd", steps=2)
    model.learn(32, callback=AttackCallback(attack, start_timestep=16))
    assert model.policy.attack is attack
    model.save(tmp_path / "m.zip")
    loaded = TrustCommPPO.load(tmp_path / "m.zip", device="cpu")
    assert loaded.policy.attack is None
    obs, _ = env.reset(seed=0)
    model.policy.set_attack(None)
    assert np.array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
