"""Seeds of the evaluation protocol: one per episode of a seed block, and the attack's stream within a block."""

from __future__ import annotations

import numpy as np

__all__ = ["ATTACK_STREAM", "derive_seed", "episode_seeds", "overlapping_episodes"]

ATTACK_STREAM = 1_000_003
"""Episode index reserved for the attack's generator seed within a block (never used as an episode)."""


def derive_seed(seed: int, index: int) -> int:
    """Deterministic 32-bit seed for episode ``index`` of block ``seed`` (``numpy.random.SeedSequence``)."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1, dtype=np.uint32)[0])


def episode_seeds(blocks: list[int] | tuple[int, ...], n_episodes: int) -> set[int]:
    """The reset seeds of ``n_episodes`` episodes in each seed block of ``blocks`` (what :func:`evaluate` plays)."""
    return {derive_seed(b, i) for b in blocks for i in range(int(n_episodes))}


def overlapping_episodes(
    test_blocks: list[int] | tuple[int, ...], n_test: int, other_blocks: list[int] | tuple[int, ...], n_other: int
) -> set[int]:
    """Reset seeds that a test evaluation shares with another episode set (the episodes that stopped or chose a
    model); empty when the two are disjoint. Checks episodes, not only block ids: two block ids that differ could in
    principle derive a common episode seed, and one test block shared with the stopping blocks replays its episodes."""
    return episode_seeds(test_blocks, n_test) & episode_seeds(other_blocks, n_other)
