"""A per-episode worst case over an attack ensemble (:class:`~sb3_trustcomm.attacks.ensemble.WorstCaseEnsemble`).

:func:`sb3_trustcomm.evaluation.evaluate` plays every member on the same episodes (same seed blocks, hence the same
``env.reset(seed=derive_seed(s, e))``), then this module combines them episode by episode:

* ``success``: the episode succeeds only if it succeeds under every member (the minimum);
* ``return``: the minimum over members; ``collision``: any member's episode had a collision (the maximum);
* ``episode_length``: that of the episode's *worst member*, the first member (in the ensemble's order) with the
  lowest ``(success, return)``; ``per_seed[...]["worst_member"]`` counts the episodes each member was worst on.

Members a policy cannot take (:func:`~sb3_trustcomm.evaluation.policy_access.check_attack_fits`: e.g. a white-box
attack on MAGIC) are skipped before any episode is played and named in the result (``skipped_members``, with the
reason).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from sb3_trustcomm.attacks.base import MessageAttack
from sb3_trustcomm.comm.stats import StatsPool
from sb3_trustcomm.comm.view import MissingModuleError
from sb3_trustcomm.evaluation.blocks import block_outcome_means, block_summary
from sb3_trustcomm.evaluation.policy_access import check_attack_fits
from sb3_trustcomm.evaluation.results import EvaluationResult

__all__ = ["combine_worst_case", "is_ensemble", "runnable_members"]


def is_ensemble(attack: Any) -> bool:
    """Whether ``attack`` is an ensemble scored per episode (played member by member by the harness)."""
    return bool(getattr(attack, "per_episode_ensemble", False)) and callable(getattr(attack, "members", None))


def runnable_members(policy: Any, ensemble: Any) -> tuple[list[tuple[str, MessageAttack]], dict[str, str]]:
    """``(members the policy can take, {skipped label: reason})`` of an ensemble, in the ensemble's order.

    :raises ValueError: when the policy can take none of the members.
    """
    runnable: list[tuple[str, MessageAttack]] = []
    skipped: dict[str, str] = {}
    for label, attack in ensemble.members():
        try:
            check_attack_fits(policy, attack)
        except (MissingModuleError, TypeError) as exc:
            skipped[label] = str(exc)
            continue
        runnable.append((label, attack))
    if not runnable:
        raise ValueError(f"attack {ensemble.name!r}: {type(policy).__name__} can take none of its members: {skipped}")
    return runnable, skipped


def _worst_block(blocks: Sequence[dict[str, Any]], labels: Sequence[str]) -> dict[str, Any]:
    """One seed block's per-episode worst case over the members' blocks of that seed."""
    seed = blocks[0]["seed"]
    episodes = [b["episodes"] for b in blocks]
    lengths = {len(e["success"]) for e in episodes}
    if {b["seed"] for b in blocks} != {seed} or len(lengths) != 1:
        raise ValueError(
            f"worst case over members played on different episodes: seeds {[b['seed'] for b in blocks]}, "
            f"episode counts {[len(e['success']) for e in episodes]}"
        )
    success = np.array([e["success"] for e in episodes], dtype=bool)  # (K members, E episodes)
    returns = np.array([e["return"] for e in episodes], dtype=float)
    collision = np.array([e["collision"] for e in episodes], dtype=bool)
    length = np.array([e["length"] for e in episodes], dtype=int)
    # worst member per episode: lowest (success, return), the first such member on ties
    worst = np.lexsort((np.arange(len(blocks))[:, None].repeat(success.shape[1], 1), returns, success), axis=0)[0]
    cols = np.arange(success.shape[1])
    attackers = [b["n_attackers"] for b in blocks if np.isfinite(b["n_attackers"])]
    block = block_summary(
        seed, success.all(axis=0), returns.min(axis=0), collision.any(axis=0), length[worst, cols], [], StatsPool(), None
    )
    block["n_attackers"] = float(attackers[0]) if attackers else float("nan")
    block["worst_member"] = {label: int((worst == k).sum()) for k, label in enumerate(labels)}
    return block


def combine_worst_case(
    members: Sequence[EvaluationResult], label: str, attack: dict[str, Any] | None, skipped: dict[str, str]
) -> EvaluationResult:
    """The per-episode worst case over ``members`` (played on the same seeds and episode counts), as one result
    holding the members (``members``) and the skipped ones (``skipped_members``).

    :raises ValueError: when the members did not play the same seed blocks and episode counts.
    """
    if not members:
        raise ValueError("worst case over an empty list of members")
    first = members[0]
    for m in members[1:]:
        if m.seeds != first.seeds or m.n_episodes != first.n_episodes or m.env_id != first.env_id:
            raise ValueError(
                f"worst case over members played on different episodes: {m.label!r} ran {m.env_id} seeds {m.seeds} "
                f"x {m.n_episodes}, {first.label!r} ran {first.env_id} seeds {first.seeds} x {first.n_episodes}"
            )
    labels = [m.label for m in members]
    blocks = [_worst_block([m.per_seed[i] for m in members], labels) for i in range(len(first.seeds))]

    return EvaluationResult(
        label=label,
        env_id=first.env_id,
        attack=attack,
        n_episodes=first.n_episodes,
        seeds=list(first.seeds),
        deterministic=first.deterministic,
        n_attackers=first.n_attackers,
        **block_outcome_means(blocks),
        per_seed=blocks,
        members=list(members),
        skipped_members=dict(skipped),
        wall_time_s=float(sum(m.wall_time_s for m in members)),
    )
