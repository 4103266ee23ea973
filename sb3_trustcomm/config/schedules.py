"""rl-zoo's ``lin_<x>`` learning-rate / clip-range schedule as a picklable callable."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["LinearSchedule"]


@dataclass(frozen=True)
class LinearSchedule:
    """rl-zoo's ``lin_<x>``: ``progress_remaining * initial`` (picklable, unlike a closure)."""

    initial: float

    def __call__(self, progress_remaining: float) -> float:
        return progress_remaining * self.initial


# Saved models pickle the schedule by reference: keep the pre-split path so model zips load on either side of the split.
LinearSchedule.__module__ = "sb3_trustcomm.config"
