"""Save / load of TrustCommPPO and TrustCommA2C: identical actions, coefficients kept, wrong-class loads refused."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO

from sb3_trustcomm.a2c_trustcomm import TrustCommA2C
from sb3_trustcomm.envs.toy import CommRelayEnv
from sb3_trustcomm.ppo_trustcomm import NoCommPolicy, TrustCommPolicy, TrustCommPPO

KW = {
    TrustCommPPO: {"n_steps": 32, "batch_size": 16, "n_epochs": 1, "seed": 0, "device": "cpu"},
    TrustCommA2C: {"n_steps": 8, "seed": 0, "device": "cpu"},
}


def make_env() -> CommRelayEnv:
    return CommRelayEnv({"n_agents": 3, "horizon": 8, "dead_prob": 0.2})


def observations(n: int = 10) -> list[dict[str, np.ndarray]]:
    env = make_env()
    obs, _ = env.reset(seed=1)
    out = []
    for _ in range(n):
        out.append(obs)
        obs, _, done, _, _ = env.step(env.action_space.sample())
        if done:
            obs, _ = env.reset()
    return out


def actions(model, obs_list) -> np.ndarray:
    return np.stack([model.predict(obs, deterministic=True)[0] for obs in obs_list])


@pytest.mark.parametrize("algo", [TrustCommPPO, TrustCommA2C])
def test_round_trip_identical_actions_and_coefs(algo, tmp_path):
    model = algo(TrustCommPolicy, make_env(), tom_coef=0.3, trust_coef=0.2, recon_coef=0.1, **KW[algo]).learn(32)
    path = tmp_path / "model.zip"
    model.save(path)
    loaded = algo.load(path, env=make_env(), device="cpu")
    assert type(loaded) is algo and type(loaded.policy) is TrustCommPolicy
    assert (loaded.tom_coef, loaded.trust_coef, loaded.recon_coef) == (0.3, 0.2, 0.1)
    obs = observations()
    np.testing.assert_array_equal(actions(model, obs), actions(loaded, obs))
    for a, b in zip(model.policy.state_dict().values(), loaded.policy.state_dict().values(), strict=True):
        assert th.equal(a, b)
    loaded.learn(16)  # continues training with the aux losses


def test_load_from_buffer():
    model = TrustCommPPO(NoCommPolicy, make_env(), **KW[TrustCommPPO])
    buffer = io.BytesIO()
    model.save(buffer)
    buffer.seek(0)
    loaded = TrustCommPPO.load(buffer, device="cpu")
    obs = observations(3)
    np.testing.assert_array_equal(actions(model, obs), actions(loaded, obs))


def test_wrong_class_load_is_refused(tmp_path):
    TrustCommPPO(NoCommPolicy, make_env(), **KW[TrustCommPPO]).save(tmp_path / "ppo.zip")
    with pytest.raises(ValueError, match=r"saved by TrustCommPPO, not by TrustCommA2C.*TrustCommPPO.load"):
        TrustCommA2C.load(tmp_path / "ppo.zip")
    PPO("MultiInputPolicy", make_env(), n_steps=32, batch_size=16).save(tmp_path / "plain.zip")
    with pytest.raises(ValueError, match=r"plain SB3 algorithm.*PPO.load"):
        TrustCommPPO.load(tmp_path / "plain.zip")


def test_plain_ppo_load_keeps_predictions_but_marks_origin(tmp_path):
    """Documented limitation: SB3's ``PPO.load`` cannot be stopped from loading our zip. It predicts identically
    (fine for evaluation), and the saved ``trustcomm_algorithm`` tells that TrustCommPPO.load is the right call."""
    model = TrustCommPPO(TrustCommPolicy, make_env(), **KW[TrustCommPPO])
    model.save(tmp_path / "m.zip")
    plain = PPO.load(tmp_path / "m.zip", device="cpu")
    assert plain.trustcomm_algorithm == "TrustCommPPO"
    obs = observations(4)
    np.testing.assert_array_equal(actions(model, obs), actions(plain, obs))
