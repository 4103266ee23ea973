"""Model zips saved by an earlier version (``tests/fixtures/legacy_*.zip``, see ``make_legacy_models.py``) still load.

A zip pickles its policy class and schedules *by module path*, so moving or renaming a class breaks every saved model
while the round-trip tests of ``test_save_load.py`` (save and load with the same code) stay green. These fixtures were
written before the issue-11 re-layout and must load, unchanged, with the current code and predict the same.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch as th

from sb3_trustcomm import IC3NetPolicy, MagicPolicy, NoCommPolicy, TrustCommA2C, TrustCommPolicy, TrustCommPPO
from sb3_trustcomm.envs.toy import CommRelayEnv

FIXTURES = Path(__file__).parent / "fixtures"
EXPECTED = json.loads((FIXTURES / "legacy_expected.json").read_text())
CLASSES = {
    "ppo_trustcomm": (TrustCommPPO, TrustCommPolicy),
    "ppo_magic": (TrustCommPPO, MagicPolicy),
    "a2c_ic3net": (TrustCommA2C, IC3NetPolicy),
    "a2c_nocomm": (TrustCommA2C, NoCommPolicy),
}


def _observations(n: int = 4) -> list[dict[str, np.ndarray]]:
    env = CommRelayEnv({"n_agents": 3, "horizon": 8})
    obs, _ = env.reset(seed=11)
    out = []
    for _ in range(n):
        out.append(obs)
        obs, *_ = env.step(env.action_space.sample())
    return out


@pytest.mark.parametrize("name", sorted(CLASSES))
def test_legacy_zip_loads_and_predicts_the_same(name):
    algo, policy_class = CLASSES[name]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model = algo.load(FIXTURES / f"legacy_{name}.zip", device="cpu")
    problems = [str(w.message) for w in caught if "deserializ" in str(w.message).lower()]
    assert not problems, problems  # SB3 only warns when a pickled class moved
    assert type(model) is algo and type(model.policy) is policy_class
    expected = EXPECTED[name]
    for i, obs in enumerate(_observations()):
        np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], expected["actions"][i])
        obs_t, _ = model.policy.obs_to_tensor(obs)
        with th.no_grad():
            values = model.policy.predict_values(obs_t).flatten().numpy()
        np.testing.assert_allclose(values, expected["values"][i], rtol=0, atol=1e-5)
        trust = model.policy.last_comm.get("trust")
        if expected["trust"][i] is None:
            assert trust is None
        else:
            np.testing.assert_allclose(trust.flatten().numpy(), expected["trust"][i], rtol=0, atol=1e-5)


def test_legacy_linear_schedule_unpickles_to_the_same_values():
    model = TrustCommPPO.load(FIXTURES / "legacy_ppo_trustcomm.zip", device="cpu")
    assert type(model.learning_rate).__name__ == "LinearDecay"  # pickled as sb3_trustcomm.config.LinearSchedule
    for progress in (1.0, 0.5, 0.0):
        assert model.learning_rate(progress) == progress * 3e-4
    assert model.policy.eta_trust == 0.4
    model.set_env(CommRelayEnv({"n_agents": 3, "horizon": 8}))
    model.learn(16)  # resumes training with the aux losses
