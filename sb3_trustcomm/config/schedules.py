"""rl-zoo's ``lin_<x>`` learning-rate / clip-range schedule as a picklable callable."""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["LinearSchedule"]


@dataclass(frozen=True)
class LinearSchedule:
    """rl-zoo's ``lin_<x>``: ``progress_remaining * initial`` (picklable, unlike a closure)."""

    initial: float

    def __post_init__(self) -> None:
        if isinstance(self.initial, bool) or not isinstance(self.initial, (int, float)) or not math.isfinite(self.initial):
            raise ValueError(f"LinearSchedule(initial={self.initial!r}): initial must be a finite float > 0")
        if self.initial <= 0:
            raise ValueError(f"LinearSchedule(initial={self.initial!r}): initial must be > 0 (0 would never learn)")

    def __call__(self, progress_remaining: float) -> float:
        return progress_remaining * self.initial


# Saved models pickle the schedule by reference: keep the pre-split path so model zips load on either side of the split.
LinearSchedule.__module__ = "sb3_trustcomm.config"
