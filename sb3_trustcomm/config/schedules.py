"""rl-zoo's ``lin_<x>`` learning-rate / clip-range schedule as a picklable callable."""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["LinearDecay"]


@dataclass(frozen=True)
class LinearDecay:
    """rl-zoo's ``lin_<x>``: ``progress_remaining * initial`` (picklable, unlike a closure).

    Not SB3's ``LinearSchedule(start, end, end_fraction)``: that computes ``start + (1 - p) * (end - start)``, which
    differs from ``p * initial`` in the last bits, and runs must stay bit-identical to rl-zoo's (and to our RESULTS).
    Zips saved before the rename pickled this class as ``sb3_trustcomm.config.LinearSchedule``; that name still
    resolves (to this class) for unpickling only.
    """

    initial: float

    def __post_init__(self) -> None:
        if isinstance(self.initial, bool) or not isinstance(self.initial, (int, float)) or not math.isfinite(self.initial):
            raise ValueError(f"LinearDecay(initial={self.initial!r}): initial must be a finite float > 0")
        if self.initial <= 0:
            raise ValueError(f"LinearDecay(initial={self.initial!r}): initial must be > 0 (0 would never learn)")

    def __call__(self, progress_remaining: float) -> float:
        return progress_remaining * self.initial


# Saved models pickle the schedule by reference: pickle it under the package path, which does not move.
LinearDecay.__module__ = "sb3_trustcomm.config"
