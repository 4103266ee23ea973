"""Pooling the per-forward communication statistics over many steps: one definition for training logs and evaluation.

A policy's forward pass reports summary floats (``policy.last_stats``, see
:func:`sb3_trustcomm.policies.networks.comm_stats`). Most are ratios over a population that changes from step to step:
``adjacency_density`` is scheduled pairs over in-range pairs, ``attacked_frac`` attacked senders over alive agents,
and so on. Averaging the per-step ratios would weigh a step with one in-range pair like one with twelve, and count a
step with no in-range pair at all as density 0. So every ratio names its denominator (:data:`STAT_WEIGHTS`), the
forward pass reports that count next to it, and :class:`StatsPool` returns the ratio of the sums over the steps it
saw: ``sum(scheduled pairs) / sum(in-range pairs)``. A ratio whose denominator summed to 0 (no in-range pair in the
whole span) is NaN, not 0. Keys without a declared denominator (the counts themselves, a policy's own extras) are
plain per-step means.

The training log (:class:`~sb3_trustcomm.common.aux.CommMetricsCallback`, one pool per logging window) and the
evaluation (one pool per seed block) both use this class, so ``comm/adjacency_density`` in ``progress.csv`` and
``comm_stats["adjacency_density"]`` of an evaluation result are the same quantity.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping

__all__ = ["STAT_WEIGHTS", "StatsPool"]

STAT_WEIGHTS: Mapping[str, str] = {
    "adjacency_density": "in_range_pairs",
    "trust_mean": "in_range_pairs",
    "blocked_frac": "in_range_pairs",
    "attacked_frac": "alive_agents",
    "invalid_frac": "alive_agents",
    "attacker_scheduled_share": "attacked_senders",
    "ame_certified_radius": "hearing_receivers",
    "ame_certified_frac": "hearing_receivers",
    "sender_fallback_frac": "hearing_receivers",
}
"""Ratio statistic -> the count it is a share of (the count is reported in the same stats dict)."""


def _number(value: object) -> float | None:
    """``value`` as a finite float, or None for anything else (bools, lists, strings, NaN, inf)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return None
    number = float(value)
    return number if math.isfinite(number) else None


class StatsPool:
    """Accumulates per-step stats dicts; :meth:`means` gives pooled ratios (see the module docstring).

    A ratio key is pooled only when its denominator key is in the same dict; otherwise (a policy that reports no
    counts) it falls back to the per-step mean.
    """

    def __init__(self) -> None:
        self._numerators: dict[str, float] = {}
        self._denominators: dict[str, float] = {}

    def add(self, stats: Mapping[str, object]) -> None:
        """Add the stats of one step (non-numeric and non-finite entries are skipped)."""
        values = {key: v for key, raw in stats.items() if (v := _number(raw)) is not None}
        for key, value in values.items():
            weight_key = STAT_WEIGHTS.get(key)
            weight = values.get(weight_key, 1.0) if weight_key is not None else 1.0  # 1.0: a per-step mean
            self._numerators[key] = self._numerators.get(key, 0.0) + value * weight
            self._denominators[key] = self._denominators.get(key, 0.0) + weight

    def means(self) -> dict[str, float]:
        """``{key: pooled ratio or per-step mean}``, keys sorted; NaN where the denominator summed to 0."""
        return {
            key: self._numerators[key] / den if (den := self._denominators[key]) > 0 else math.nan
            for key in sorted(self._numerators)
        }

    def __bool__(self) -> bool:
        return bool(self._numerators)
