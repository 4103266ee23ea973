"""Vectorised seed blocks: ``evaluate(..., n_envs=K)`` plays ``K`` episodes of a block at once.

Why hand-written rather than SB3's ``DummyVecEnv``: a VecEnv resets an env as soon as its episode ends, with a seed
of its own choosing, and the evaluation protocol needs every episode reset with exactly its sequential seed
``derive_seed(s, e)`` and no episode past ``n_episodes``. Here ``K`` envs are stepped in lockstep: slot ``k`` starts
with episode ``k``; when its episode ends it takes the block's next episode index (``reset(seed=derive_seed(s, e))``
and ``attack.reset_episode(env=k)``) or idles once all ``n_episodes`` have started. Every step, the observations of
the envs still playing are stacked into one ``(B, ...)`` batch (``B <= K``) and the policy, and the attack inside
it, run once on that batch (``attack.env_rows`` says which env each row is).

What is the same as the sequential path (``n_envs=1``): the episodes (seeds), the attack's seed per block, and every
per-episode record, which is then aggregated in episode order with the sequential code's own arithmetic (sums in
the same order), so block metrics, detection samples (pooled in episode, then step order) and comm-stat means come
out as the sequential run's whenever the per-step decisions agree. They agree for clean runs and the deterministic
attacks (:mod:`sb3_trustcomm.attacks.base`, "Batch independence") up to float32 rounding: a batched forward can
differ from a one-row one by ~1e-6 in the logits, which changes a greedy action only at an exact near-tie. The
random attacks draw their noise per batch, so their episodes differ from the sequential ones (same distribution).
The attack's per-call counters (``stats.calls``, ``last_rows_*``) count batched calls. Greedy actions only
(``deterministic=True``): the sequential path seeds the global torch RNG per episode, which a shared batch cannot.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from sb3_trustcomm.attacks.base import MessageAttack
from sb3_trustcomm.comm.stats import StatsPool
from sb3_trustcomm.envs.config import ConfigError
from sb3_trustcomm.evaluation.blocks import block_summary
from sb3_trustcomm.evaluation.policy_access import policy_trust_scores
from sb3_trustcomm.evaluation.seeding import ATTACK_STREAM, derive_seed

__all__ = ["check_n_envs", "run_block_vectorised"]


def check_n_envs(n_envs: Any, deterministic: bool = True) -> int:
    """:raises ConfigError: naming ``n_envs`` unless it is an int >= 1, or when ``n_envs > 1`` with sampled actions."""
    if isinstance(n_envs, bool) or not isinstance(n_envs, int | np.integer) or int(n_envs) < 1:
        raise ConfigError(f"n_envs must be an int >= 1 (envs stepped in lockstep per seed block), got n_envs={n_envs!r}")
    if int(n_envs) > 1 and not deterministic:
        raise ConfigError(
            f"n_envs={n_envs} needs deterministic=True: sampled actions are seeded per episode from the global torch "
            "RNG, which envs sharing one batch cannot reproduce; use n_envs=1 for stochastic evaluation"
        )
    return int(n_envs)


class _Episode:
    """What the sequential loop records for one episode, kept until the block is aggregated in episode order."""

    def __init__(self, attackers: int | None) -> None:
        self.attackers = attackers
        self.ret, self.length, self.crashed, self.success = 0.0, 0, False, False
        self.stats: list[dict[str, float]] = []  # per step: the policy's comm stats of this env's row
        self.detect: list[tuple[np.ndarray, np.ndarray]] = []


def _stack(observations: list[Any]) -> Any:
    if isinstance(observations[0], Mapping):
        return {key: np.stack([np.asarray(o[key]) for o in observations]) for key in observations[0]}
    return np.stack([np.asarray(o) for o in observations])


def _row_stats(policy: Any, batch: int) -> list[dict[str, float]]:
    rows = getattr(policy, "last_stats_rows", None)
    if rows is not None:
        return rows
    if getattr(policy, "last_stats", None):
        raise ConfigError(
            f"n_envs > 1: {type(policy).__name__} reports comm stats for the whole batch only (last_stats) and has no "
            "per-row last_stats_rows; evaluate it with n_envs=1"
        )
    return [{} for _ in range(batch)]


def run_block_vectorised(
    model: Any,
    policy: Any,
    envs: list[gym.Env],
    seed: int,
    n_episodes: int,
    attack: MessageAttack | None,
    n_agents: int,
    detect: list[tuple[np.ndarray, np.ndarray]] | None,
    normalize_obs: Callable[[Any], Any] | None = None,
) -> dict[str, Any]:
    """``n_episodes`` greedy episodes of block ``seed`` on ``len(envs)`` envs in lockstep (see the module docstring).

    Returns the block summary of :func:`sb3_trustcomm.evaluation.runner._run_block` (same keys, same arithmetic) and
    appends the block's detection samples to ``detect`` in episode order.
    """
    if attack is not None:
        attack.reset(seed=derive_seed(seed, ATTACK_STREAM))
        attack.recording = True
    episodes: list[_Episode] = []
    slot_episode: list[int] = []  # episode index played by each slot, -1 when idle
    observations: list[Any] = []

    def start(slot: int) -> None:
        e = len(episodes)
        if attack is not None:
            attack.reset_episode(env=slot)
        obs, _ = envs[slot].reset(seed=derive_seed(seed, e))
        labelled = isinstance(obs, Mapping) and "attacker" in obs
        episodes.append(_Episode(int(np.sum(np.asarray(obs["attacker"]) > 0.5)) if labelled else None))
        slot_episode[slot], observations[slot] = e, obs

    for slot in range(min(len(envs), n_episodes)):
        slot_episode.append(-1)
        observations.append(None)
        start(slot)
    try:
        while any(e >= 0 for e in slot_episode):
            active = [k for k, e in enumerate(slot_episode) if e >= 0]
            batch = _stack([observations[k] for k in active])
            if attack is not None:
                attack.env_rows = active
            actions, _ = model.predict(batch if normalize_obs is None else normalize_obs(batch), deterministic=True)
            stats = _row_stats(policy, len(active))
            trust = policy_trust_scores(policy, n_agents, all_rows=True) if detect is not None else None
            for row, slot in enumerate(active):
                ep = episodes[slot_episode[slot]]
                ep.stats.append(stats[row])
                obs = observations[slot]
                if trust is not None:
                    heard = (np.asarray(obs["comm_mask"]) > 0.5).any(axis=0)  # sender j is heard by someone
                    if heard.any():
                        ep.detect.append((np.asarray(obs["attacker"])[heard] > 0.5, trust[row][heard]))
                obs, reward, terminated, truncated, info = envs[slot].step(actions[row])
                observations[slot] = obs
                ep.ret += float(reward)
                ep.length += 1
                ep.crashed = ep.crashed or bool(np.any(info.get("crashed", False)))
                if terminated or truncated:
                    ep.success = bool(info.get("is_success", False))
                    if len(episodes) < n_episodes:
                        start(slot)
                    else:
                        slot_episode[slot] = -1
    finally:
        if attack is not None:
            attack.env_rows = None
    return _summarise(seed, episodes, attack, detect)


def _summarise(
    seed: int, episodes: list[_Episode], attack: MessageAttack | None, detect: list[tuple[np.ndarray, np.ndarray]] | None
) -> dict[str, Any]:
    """The block dict of the sequential ``_run_block``, from per-episode records in episode order."""
    comm_pool = StatsPool()
    for ep in episodes:
        for step in ep.stats:
            comm_pool.add(step)
        if detect is not None:
            detect.extend(ep.detect)
    attackers = [ep.attackers for ep in episodes if ep.attackers is not None]
    return block_summary(
        seed,
        [ep.success for ep in episodes],
        [ep.ret for ep in episodes],
        [ep.crashed for ep in episodes],
        [ep.length for ep in episodes],
        attackers,
        comm_pool,
        attack,
    )
