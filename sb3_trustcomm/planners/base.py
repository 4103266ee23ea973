"""Reference-planner interface (issue 9, item 5) and the generic baselines: random and all-IDLE.

A planner maps the env (a :class:`~sb3_trustcomm.envs.CentralisedEnv`, a gymnasium wrapper of one, or a bare scenario)
to a joint meta-action ``(N,)`` of ints in [0, 7): it acts only through the 7 meta-actions, like a learner.
:func:`evaluate_planner` runs one over fixed seeds and returns success, crash and timeout rates.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from typing import Any

import gymnasium as gym
import numpy as np

from sb3_trustcomm.envs.actions import ACTION_INDEX, N_ACTIONS

__all__ = ["IdlePlanner", "Planner", "RandomPlanner", "evaluate_planner", "scenario_of"]


def scenario_of(env: Any) -> Any:
    """The scenario behind ``env`` (CentralisedEnv, gymnasium wrapper or the scenario itself)."""
    env = getattr(env, "unwrapped", env)
    return getattr(env, "scenario", env)


class Planner:
    """Base class: ``act(env) -> (N,) int64`` joint meta-action; ``reset(env)`` is called after every ``env.reset``."""

    name: str = "planner"

    def reset(self, env: Any) -> None:
        """Per-episode set-up (default: nothing, the planner is memoryless)."""

    def act(self, env: Any) -> np.ndarray:
        raise NotImplementedError

    def __call__(self, env: Any) -> np.ndarray:
        return self.act(env)


class RandomPlanner(Planner):
    """Uniform random meta-action per agent (its own seeded generator, reset per episode with the env seed)."""

    name = "random"

    def __init__(self, seed: int = 0) -> None:
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)

    def reset(self, env: Any, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(self.seed if seed is None else (self.seed, int(seed)))

    def act(self, env: Any) -> np.ndarray:
        return self.rng.integers(0, N_ACTIONS, size=scenario_of(env).n_agents).astype(np.int64)


class IdlePlanner(Planner):
    """Every agent IDLE (keep the initial set-point and lane) every step."""

    name = "idle"

    def act(self, env: Any) -> np.ndarray:
        return np.full(scenario_of(env).n_agents, ACTION_INDEX["IDLE"], dtype=np.int64)


def evaluate_planner(
    env_id: str, planner: Planner, seeds: Iterable[int], config: dict[str, Any] | None = None
) -> dict[str, Any]:
    """Run ``planner`` for one episode per seed on ``gym.make(env_id, config=config)``.

    :return: ``{"episodes", "success", "crash", "timeout", "return", "seconds", "mean_s", "max_success_s"}``; rates in
        [0, 1]; an episode that ends without success and without a crash counts as a timeout; ``seconds`` = wall
        time, ``mean_s`` = mean simulated episode length, ``max_success_s`` = longest successful episode (simulated
        seconds, NaN without a success), ``return`` = mean undiscounted team return per episode (the reward the
        learners are trained on, so planner and learner returns compare directly)
    """
    env = gym.make(env_id, config=config or {})
    seeds = [int(s) for s in seeds]
    success = crash = 0
    lengths, success_lengths, returns = [], [], []
    step_s = 1.0 / float(scenario_of(env).config["policy_frequency"])
    start = time.perf_counter()
    for seed in seeds:
        env.reset(seed=seed)
        if isinstance(planner, RandomPlanner):
            planner.reset(env, seed=seed)
        else:
            planner.reset(env)
        done = False
        info: dict = {}
        steps, total = 0, 0.0
        while not done:
            _, reward, terminated, truncated, info = env.step(planner.act(env))
            done = terminated or truncated
            steps += 1
            total += float(reward)
        returns.append(total)
        lengths.append(steps * step_s)
        if info.get("is_success", False):
            success_lengths.append(steps * step_s)
        success += bool(info.get("is_success", False))
        crash += bool(np.any(info.get("crashed", False)))
    env.close()
    n = max(len(seeds), 1)
    return {
        "episodes": len(seeds),
        "success": success / n,
        "crash": crash / n,
        "timeout": (len(seeds) - success - crash) / n,
        "return": float(np.mean(returns)) if returns else float("nan"),
        "seconds": time.perf_counter() - start,
        "mean_s": float(np.mean(lengths)) if lengths else float("nan"),
        "max_success_s": float(max(success_lengths)) if success_lengths else float("nan"),
    }
