"""Seeds of the evaluation protocol: one per episode of a seed block, and the attack's stream within a block."""

from __future__ import annotations

import numpy as np

__all__ = ["ATTACK_STREAM", "derive_seed"]

ATTACK_STREAM = 1_000_003
"""Episode index reserved for the attack's generator seed within a block (never used as an episode)."""


def derive_seed(seed: int, index: int) -> int:
    """Deterministic 32-bit seed for episode ``index`` of block ``seed`` (``numpy.random.SeedSequence``)."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1, dtype=np.uint32)[0])
