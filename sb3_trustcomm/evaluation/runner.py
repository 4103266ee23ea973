"""The evaluation loop: :func:`evaluate` runs seed blocks of episodes and aggregates them into a result.

The protocol and the metrics are described in the :mod:`sb3_trustcomm.evaluation` docstring.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from sb3_trustcomm.attacks.base import MessageAttack
from sb3_trustcomm.attacks.registry import AttackLike, resolve_attack
from sb3_trustcomm.comm.stats import StatsPool
from sb3_trustcomm.evaluation.blocks import block_outcome_means, block_summary
from sb3_trustcomm.evaluation.ensemble import combine_worst_case, is_ensemble, runnable_members
from sb3_trustcomm.evaluation.eval_env import EnvSpec, _env_name, make_eval_env
from sb3_trustcomm.evaluation.metrics import _mean_std, precision_recall, roc_auc
from sb3_trustcomm.evaluation.policy_access import (
    _policy_of,
    _set_policy_attack,
    get_policy_attack,
    policy_eta_trust,
    policy_trust_scores,
)
from sb3_trustcomm.evaluation.results import DetectionResult, EvaluationResult
from sb3_trustcomm.evaluation.seeding import ATTACK_STREAM, derive_seed
from sb3_trustcomm.evaluation.vectorised import check_n_envs, run_block_vectorised

__all__ = ["evaluate", "evaluate_many"]


def _run_block(
    model: Any,
    policy: Any,
    env: gym.Env,
    seed: int,
    n_episodes: int,
    deterministic: bool,
    attack: MessageAttack | None,
    n_agents: int,
    detect: list[tuple[np.ndarray, np.ndarray]] | None,
    normalize_obs: Callable[[Any], Any] | None = None,
) -> dict[str, Any]:
    """``n_episodes`` episodes of one seed block; appends (labels, trust) samples to ``detect``."""
    if attack is not None:
        attack.reset(seed=derive_seed(seed, ATTACK_STREAM))
        attack.recording = True
    successes, returns, lengths, collisions, attackers = [], [], [], [], []
    comm_pool = StatsPool()
    for ep in range(n_episodes):
        ep_seed = derive_seed(seed, ep)
        if not deterministic:
            torch.manual_seed(ep_seed)
        if attack is not None:
            attack.reset_episode()
        obs, info = env.reset(seed=ep_seed)
        if isinstance(obs, Mapping) and "attacker" in obs:
            attackers.append(int(np.sum(np.asarray(obs["attacker"]) > 0.5)))
        done, ep_return, ep_len, crashed, success = False, 0.0, 0, False, False
        while not done:
            action, _ = model.predict(obs if normalize_obs is None else normalize_obs(obs), deterministic=deterministic)
            comm_pool.add(getattr(policy, "last_stats", None) or {})
            if detect is not None:
                trust = policy_trust_scores(policy, n_agents)
                if trust is not None:
                    comm = np.asarray(obs["comm_mask"]) > 0.5
                    heard = comm.any(axis=0)  # sender j is heard by someone
                    if heard.any():
                        detect.append((np.asarray(obs["attacker"])[heard] > 0.5, trust[heard]))
            obs, reward, terminated, truncated, info = env.step(action)
            ep_return += float(reward)
            ep_len += 1
            crashed = crashed or bool(np.any(info.get("crashed", False)))
            done = bool(terminated or truncated)
        success = bool(info.get("is_success", False))
        successes.append(success)
        returns.append(ep_return)
        lengths.append(ep_len)
        collisions.append(crashed)
    return block_summary(seed, successes, returns, collisions, lengths, attackers, comm_pool, attack)


def _block_means(per_block: list[Mapping[str, float]]) -> dict[str, float]:
    """Mean over the seed blocks of each comm statistic, over the blocks where it is defined (finite): a block in
    which, e.g., the attacker never sent gives no ``attacker_scheduled_share``; NaN when no block has it."""
    keys = sorted({key for stats in per_block for key in stats})
    values = {key: [v for stats in per_block if math.isfinite(v := stats.get(key, math.nan))] for key in keys}
    return {key: float(np.mean(v)) if v else math.nan for key, v in values.items()}


def _attackers_seen(blocks: list[dict[str, Any]], requested: int) -> int:
    """Attackers per episode as the observations label them (a config with fixed ``attackers`` indices overrides the
    requested count); ``requested`` when the env has no ``attacker`` key."""
    seen = [b["n_attackers"] for b in blocks if math.isfinite(b["n_attackers"])]
    return round(float(np.mean(seen))) if seen else int(requested)


def _evaluate_ensemble(
    model: Any,
    env_id: EnvSpec,
    ensemble: Any,
    label: str | None,
    on_block: Callable[[list[dict[str, Any]]], None] | None,
    kwargs: dict[str, Any],
) -> EvaluationResult:
    """Every member the policy can take (checked first, before any episode), on the same seeds; their worst case."""
    members, skipped = runnable_members(_policy_of(model), ensemble)
    results = []
    for k, (member_label, member) in enumerate(members):

        def member_block(blocks: list[dict[str, Any]], k: int = k) -> None:
            assert on_block is not None
            on_block([{**b, "member": members[k][0], "member_index": k, "n_members": len(members)} for b in blocks])

        results.append(
            evaluate(model, env_id, member, label=member_label, on_block=member_block if on_block else None, **kwargs)
        )
    return combine_worst_case(results, label or ensemble.name, ensemble.spec(), skipped)


def evaluate(
    model: Any,
    env_id: EnvSpec,
    attack: AttackLike = None,
    n_episodes: int = 100,
    seeds: Iterable[int] = (0, 1, 2),
    env_kwargs: Mapping[str, Any] | None = None,
    deterministic: bool = True,
    n_attackers: int = 1,
    eta_trust: float | None = None,
    label: str | None = None,
    normalize_obs: Callable[[Any], Any] | None = None,
    on_block: Callable[[list[dict[str, Any]]], None] | None = None,
    n_envs: int = 1,
) -> EvaluationResult:
    """Evaluate ``model`` on ``env_id`` (clean if ``attack`` is None) over seed blocks. See the module docstring.

    :param model: an SB3 algorithm (``model.policy``) or a policy; must have ``predict``.
    :param env_id: gymnasium id or env constructor (called with ``config=...`` and ``env_kwargs``).
    :param attack: None, a :class:`MessageAttack`, ``(name, params)``, a name or a ``{"name": ...}`` mapping. An
        ensemble (``"worst_case"``) plays each member the policy can take on the same episodes and returns their
        per-episode worst case, the members' own results in ``members`` and the skipped ones in ``skipped_members``
        (:mod:`~sb3_trustcomm.evaluation.ensemble`).
    :param n_episodes: episodes *per seed*.
    :param seeds: one block per seed.
    :param env_kwargs: constructor kwargs (``{"config": {...}}`` for our envs).
    :param deterministic: greedy actions.
    :param n_attackers: attackers drawn per episode (also labelled in clean runs; 0 = env default). A config with
        fixed ``attackers`` indices wins; the result's ``n_attackers`` is the count the observations labelled.
    :param eta_trust: threshold for precision/recall; default: the policy's own ``eta_trust`` (0.5 if it has none).
    :param label: row name in tables (default: the attack name or ``"clean"``).
    :param normalize_obs: applied to each observation before ``predict`` (e.g. a trained ``VecNormalize``'s
        ``normalize_obs``, for a model trained with ``normalize``); detection reads the raw labels.
    :param on_block: called after each seed block with the per-seed summaries so far (progress reports).
    :param n_envs: envs stepped in lockstep within a seed block, the policy and the attack running on their stacked
        ``(K, ...)`` batch (:mod:`~sb3_trustcomm.evaluation.vectorised`: same episodes and seeds; per-episode
        results equal to the sequential run's for clean and deterministic attacks). 1 (default): one episode at a
        time, the reference path. Greedy actions only.
    :raises ValueError: for ``n_episodes < 1`` or an empty seed list.
    :raises ConfigError: ``n_envs`` not an int >= 1, or ``n_envs > 1`` with ``deterministic=False``.
    """
    n_envs = check_n_envs(n_envs, deterministic)
    seeds = [int(s) for s in seeds]
    if int(n_episodes) < 1:
        raise ValueError(f"n_episodes must be >= 1, got n_episodes={n_episodes!r}")
    if not seeds:
        raise ValueError("seeds must contain at least one seed, got an empty list")
    duplicates = sorted({s for s in seeds if seeds.count(s) > 1})
    if duplicates:
        raise ValueError(
            f"seeds={seeds} repeats seed(s) {duplicates}: a repeated block replays the same episodes "
            "and understates the spread; give distinct seeds"
        )
    attack_obj = resolve_attack(attack)
    policy = _policy_of(model)
    if is_ensemble(attack_obj):
        kwargs = {
            "n_episodes": n_episodes, "seeds": seeds, "env_kwargs": env_kwargs, "deterministic": deterministic,
            "n_attackers": n_attackers, "eta_trust": eta_trust, "normalize_obs": normalize_obs, "n_envs": n_envs,
        }  # fmt: skip
        return _evaluate_ensemble(model, env_id, attack_obj, label, on_block, kwargs)
    env = make_eval_env(env_id, env_kwargs, n_attackers)
    envs = [env, *(make_eval_env(env_id, env_kwargs, n_attackers) for _ in range(min(n_envs, int(n_episodes)) - 1))]
    n_agents = int(env.observation_space["attacker"].shape[0]) if "attacker" in env.observation_space.spaces else 0
    previous = get_policy_attack(policy)
    previous_recording = getattr(attack_obj, "recording", True)
    rng_state = torch.get_rng_state()
    previous_row_stats = getattr(policy, "record_row_stats", None)
    detect: list[tuple[np.ndarray, np.ndarray]] = []
    start = time.perf_counter()
    try:
        _set_policy_attack(policy, attack_obj)
        if n_envs > 1 and previous_row_stats is not None:
            policy.record_row_stats = True
        blocks = []
        for s in seeds:
            episodes = int(n_episodes)
            if n_envs > 1:
                block = run_block_vectorised(model, policy, envs, s, episodes, attack_obj, n_agents, detect, normalize_obs)
            else:
                block = _run_block(model, policy, env, s, episodes, deterministic, attack_obj, n_agents, detect, normalize_obs)
            blocks.append(block)
            if on_block is not None:
                on_block(list(blocks))
    finally:
        _set_policy_attack(policy, previous)
        if attack_obj is not None:
            attack_obj.recording = previous_recording
        torch.set_rng_state(rng_state)
        if previous_row_stats is not None:
            policy.record_row_stats = previous_row_stats
        for e in envs:
            e.close()

    def ms(key: str) -> tuple[float, float]:
        return _mean_std([b[key] for b in blocks])

    detection = None
    if detect:
        labels = np.concatenate([d[0] for d in detect])
        trust = np.concatenate([d[1] for d in detect])
        threshold = eta_trust if eta_trust is not None else policy_eta_trust(policy)
        threshold_used = 0.5 if threshold is None else float(threshold)
        precision, recall = precision_recall(labels, trust < threshold_used)
        detection = DetectionResult(
            roc_auc=roc_auc(labels, 1.0 - trust),
            precision=precision,
            recall=recall,
            eta_trust=threshold_used,
            n_samples=int(labels.size),
            n_attacker_samples=int(labels.sum()),
            attacker_trust_mean=float(trust[labels].mean()) if labels.any() else math.nan,
            benign_trust_mean=float(trust[~labels].mean()) if (~labels).any() else math.nan,
        )
    result = EvaluationResult(
        label=label or (attack_obj.name if attack_obj is not None else "clean"),
        env_id=_env_name(env_id),
        attack=attack_obj.spec() if attack_obj is not None else None,
        n_episodes=int(n_episodes),
        seeds=seeds,
        deterministic=bool(deterministic),
        n_attackers=_attackers_seen(blocks, n_attackers),
        **block_outcome_means(blocks),
        detection=detection,
        comm_stats=_block_means([b["comm_stats"] for b in blocks]),
        per_seed=blocks,
        wall_time_s=time.perf_counter() - start,
    )
    if attack_obj is not None:
        result.attacked_fraction_mean, result.attacked_fraction_std = ms("attacked_fraction")
        result.action_flip_rate_mean, result.action_flip_rate_std = ms("action_flip_rate")
    return result


def evaluate_many(model: Any, env_id: EnvSpec, attacks: Mapping[str, AttackLike], **kwargs: Any) -> list[EvaluationResult]:
    """:func:`evaluate` once per ``{label: attack}`` entry (same seeds, hence the same episodes)."""
    return [evaluate(model, env_id, attack=spec, label=name, **kwargs) for name, spec in attacks.items()]
