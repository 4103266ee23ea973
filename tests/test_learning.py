"""Learning smoke tests: TrustCommPPO learns CommRelay, where the team can only succeed by communicating.

CommRelay facts used below (``sb3_trustcomm/envs/toy.py``): a random policy has team accuracy 1/7 = 0.14 and never
succeeds (success = episode accuracy >= 0.7); a policy without communication can at best reach
``(1 + (N - 1) / 7) / N`` = 0.36 for N = 4 (only the scout knows the symbol), so it never succeeds either.
"""

from __future__ import annotations

import numpy as np
import pytest

from sb3_trustcomm.envs.toy import N_SYMBOLS, CommRelayEnv
from sb3_trustcomm.ppo_trustcomm import TrustCommPPO


def team_scores(model, config: dict, n_episodes: int = 50) -> tuple[float, float]:
    """(success rate, mean team accuracy) of the deterministic policy, or of a random one if ``model`` is None."""
    env = CommRelayEnv(config)
    env.action_space.seed(0)
    successes, accuracies = [], []
    for episode in range(n_episodes):
        obs, _ = env.reset(seed=10_000 + episode)
        done, info = False, {}
        while not done:
            action = env.action_space.sample() if model is None else model.predict(obs, deterministic=True)[0]
            obs, _, done, _, info = env.step(action)
        successes.append(info["is_success"])
        accuracies.append(info["team_accuracy"])
    return float(np.mean(successes)), float(np.mean(accuracies))


def test_random_policy_baseline():
    success, accuracy = team_scores(None, {}, n_episodes=30)
    assert success == 0.0
    assert accuracy == pytest.approx(1 / N_SYMBOLS, abs=0.04)


def test_trustcomm_ppo_learns_to_communicate_fast():
    """Fast version (about 5 s on a free core, 18 s on the shared machine): 1536 steps, 2 agents, small networks,
    ``gamma=0`` (CommRelay's reward is immediate) and a high learning rate.

    Measured (seed 0, 30 evaluation episodes): success 0.00 (random) -> 0.77, team accuracy 0.14 -> 0.82,
    above the 0.57 ceiling of a policy that does not communicate (N = 2). Asserted: success >= 0.3, accuracy >= 0.6.
    """
    config = {"n_agents": 2, "horizon": 8}
    model = TrustCommPPO(
        "TrustCommPolicy",
        CommRelayEnv(config),
        learning_rate=3e-3,
        gamma=0.0,
        ent_coef=0.0,
        n_steps=128,
        batch_size=64,
        n_epochs=5,
        seed=0,
        device="cpu",
        policy_kwargs={"hidden_dim": 32, "msg_dim": 8, "latent_dim": 32, "critic_dim": 32},
    )
    model.learn(1536)
    success, accuracy = team_scores(model, config, n_episodes=30)
    print(f"fast learning: success {success:.2f}, team accuracy {accuracy:.3f}")
    assert success >= 0.3
    assert accuracy >= 0.6 > (1 + 1 / N_SYMBOLS) / 2


@pytest.mark.slow
def test_trustcomm_ppo_learns_to_communicate():
    """Slow version (about 2.5 min on a shared 2-core machine): default TrustCommPPO and TrustCommPolicy, 4 agents.

    Measured (seed 0, 16384 steps): success rate 0.00 (random) -> 0.96, team accuracy 0.14 -> 0.84, well above the
    0.36 ceiling of any policy that does not communicate. Asserted with a margin: success >= 0.5, accuracy >= 0.5.
    """
    model = TrustCommPPO("TrustCommPolicy", CommRelayEnv(), seed=0, device="cpu")
    model.learn(16384)
    success, accuracy = team_scores(model, {})
    assert success >= 0.5
    assert accuracy >= 0.5 > (1 + 3 / N_SYMBOLS) / 4
