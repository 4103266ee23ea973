"""Run a planner over fixed seeds and count outcomes (used by ``benchmarks/scenario_ceiling.py`` and the tests)."""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium as gym
import numpy as np

from sb3_trustcomm.planners.base import make_planner

__all__ = ["evaluate_planner"]


def evaluate_planner(env_id: str, planner: str, episodes: int, config: dict[str, Any] | None = None) -> dict[str, float]:
    """Success / crash / timeout rates [%] and times [s] of ``planner`` on ``env_id``, seeds ``0 .. episodes - 1``.

    Episode ``k`` runs ``env.reset(seed=k)`` and ``planner.reset(seed=k)``. Success: every agent arrived, none crashed;
    crash: any agent crashed; timeout: the rest (truncated at ``duration``).

    :return: ``success``, ``crash``, ``timeout`` [%], ``mean_s`` (mean episode length), ``p95_success_s`` and
        ``max_success_s`` (95th percentile / maximum length of the successful episodes, NaN without one) [s]
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make(env_id, config=dict(config or {}))
    agent = make_planner(planner, env)
    dt = 1.0 / float(env.unwrapped.scenario.config["policy_frequency"])
    counts = {"success": 0, "crash": 0, "timeout": 0}
    lengths, success_times = [], []
    try:
        for seed in range(episodes):
            obs, _ = env.reset(seed=seed)
            agent.reset(seed=seed)
            steps, done, info = 0, False, {}
            while not done:
                obs, _, terminated, truncated, info = env.step(agent.act(obs))
                steps += 1
                done = terminated or truncated
            outcome = "success" if info["is_success"] else ("crash" if np.any(info["crashed"]) else "timeout")
            counts[outcome] += 1
            lengths.append(steps * dt)
            if outcome == "success":
                success_times.append(steps * dt)
    finally:
        env.close()
    row = {k: 100.0 * v / episodes for k, v in counts.items()}
    row["mean_s"] = float(np.mean(lengths))
    row["p95_success_s"] = float(np.percentile(success_times, 95)) if success_times else float("nan")
    row["max_success_s"] = float(np.max(success_times)) if success_times else float("nan")
    return row
