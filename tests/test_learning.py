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


TOY_PPO = {"learning_rate": 1e-3, "gamma": 0.0, "ent_coef": 0.0, "n_steps": 256, "batch_size": 64, "n_epochs": 5}
"""CommRelay's reward is immediate, so ``gamma=0``; a high learning rate makes the smoke test short."""


def test_trustcomm_ppo_learns_to_communicate_fast():
    """Fast version (about 12 s on the shared 2-core machine): TrustCommPolicy with default sizes, 4 agents,
    2048 steps.

    Measured (30 evaluation episodes): success 0.00 (random) -> 0.97, team accuracy 0.14 -> 0.91 (seed 0; seeds 1
    and 2 with 50 episodes: 1.00 / 0.94 and 0.98 / 0.85), far above the 0.36 accuracy ceiling (and 0.0 success)
    of any policy that does not communicate.
    Asserted with a margin: success >= 0.5, accuracy >= 0.6.
    """
    model = TrustCommPPO("TrustCommPolicy", CommRelayEnv(), seed=0, device="cpu", **TOY_PPO)
    model.learn(2048)
    success, accuracy = team_scores(model, {}, n_episodes=30)
    print(f"fast learning: success {success:.2f}, team accuracy {accuracy:.3f}")
    assert success >= 0.5
    assert accuracy >= 0.6 > (1 + 3 / N_SYMBOLS) / 4


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_communication_is_what_makes_the_team_succeed(seed):
    """Slow version (about 30 s per seed on the shared machine): TrustCommPolicy vs NoCommPolicy, 4096 steps each.

    Measured (50 evaluation episodes), success / team accuracy:
    TrustComm seed 0: 1.00 / 0.98, seed 1: 1.00 / 0.99, seed 2: 1.00 / 0.85;
    NoComm seeds 0-2: 0.00 / 0.35, 0.35, 0.36 (it reaches, but cannot pass, the no-communication ceiling 0.357);
    random: 0.00 / 0.14. Asserted: TrustComm success >= 0.8; NoComm success 0 and accuracy <= ceiling + 0.03.
    """
    comm = TrustCommPPO("TrustCommPolicy", CommRelayEnv(), seed=seed, device="cpu", **TOY_PPO).learn(4096)
    no_comm = TrustCommPPO("NoCommPolicy", CommRelayEnv(), seed=seed, device="cpu", **TOY_PPO).learn(4096)
    comm_success, comm_accuracy = team_scores(comm, {})
    no_comm_success, no_comm_accuracy = team_scores(no_comm, {})
    ceiling = (1 + 3 / N_SYMBOLS) / 4
    assert comm_success >= 0.8 and comm_accuracy >= 0.8
    assert no_comm_success == 0.0 and no_comm_accuracy <= ceiling + 0.03
