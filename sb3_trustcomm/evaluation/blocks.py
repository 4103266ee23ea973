"""The result dict of one seed block, shared by the sequential and the vectorised evaluation loops.

Both loops (:func:`sb3_trustcomm.evaluation.runner._run_block` and
:func:`sb3_trustcomm.evaluation.vectorised.run_block_vectorised`) reduce their per-episode records here, so the two
paths cannot drift apart in what a block reports.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from sb3_trustcomm.comm.stats import StatsPool
from sb3_trustcomm.evaluation.metrics import _mean_std

__all__ = ["block_outcome_means", "block_summary"]


def block_summary(
    seed: int,
    successes: Sequence[bool],
    returns: Sequence[float],
    collisions: Sequence[bool],
    lengths: Sequence[int],
    attackers: Sequence[int],
    comm: StatsPool,
    attack: Any | None,
) -> dict[str, Any]:
    """Block means (success, return, collision, length, attackers as labelled in the observations), the policy's comm
    statistics pooled over the block's decision steps (``comm``: ratios of sums, e.g. adjacency_density = scheduled
    pairs / in-range pairs, see :mod:`sb3_trustcomm.comm.stats`), the per-episode outcomes in episode order
    (``episodes``: lists ``success``, ``return``, ``collision``, ``length``; what a per-episode worst case over several
    attacks combines) and, under an attack, its counters (``attack.stats``)."""
    block: dict[str, Any] = {
        "seed": int(seed),
        "success_rate": float(np.mean(successes)),
        "return": float(np.mean(returns)),
        "collision_rate": float(np.mean(collisions)),
        "episode_length": float(np.mean(lengths)),
        "n_attackers": float(np.mean(attackers)) if len(attackers) else math.nan,
        "comm_stats": comm.means(),
        "episodes": {
            "success": [bool(x) for x in successes],
            "return": [float(x) for x in returns],
            "collision": [bool(x) for x in collisions],
            "length": [int(x) for x in lengths],
        },
    }
    if attack is not None:
        stats = attack.stats
        block["attacked_fraction"] = stats.fraction_attacked
        block["attacked_fraction_with_victims"] = stats.fraction_attacked_with_victims
        block["action_flip_rate"] = stats.action_flip_rate
        block["attack_stats"] = stats.as_dict()
    return block


def block_outcome_means(blocks: Sequence[dict[str, Any]]) -> dict[str, float]:
    """Mean and std over seed blocks of the four episode outcomes, as :class:`EvaluationResult` keyword arguments
    (``success_rate_mean``, ``success_rate_std``, ``return_mean``, ... ``episode_length_std``)."""
    out: dict[str, float] = {}
    for key in ("success_rate", "return", "collision_rate", "episode_length"):
        out[f"{key}_mean"], out[f"{key}_std"] = _mean_std([b[key] for b in blocks])
    return out
