"""Statistics over training seeds: mean ± std, and a 95 % bootstrap interval for a method-vs-method difference.

The unit is the training seed: one number per trained model (its success rate over the evaluation episodes). For
two methods A and B with per-seed values ``a`` (n_a seeds) and ``b`` (n_b seeds), the difference is
``mean(a) - mean(b)``; its interval is the percentile bootstrap over seeds, resampling ``a`` and ``b`` independently
with replacement (the seeds of two methods are independent trainings, so the samples are unpaired). A difference is
*called* only where the interval excludes 0; with fewer than 2 seeds on either side nothing is called.

Hand-written (a dozen numpy lines) because scipy is not a dependency; the resampling is vectorised and seeded, so a
report is reproducible.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["Difference", "bootstrap_difference", "format_pct", "mean_std", "success_trend"]


def mean_std(values: Sequence[float]) -> tuple[float, float]:
    """Mean and sample std (``ddof=1``; 0 for one value, NaN for none) of the finite values."""
    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if x.size == 0:
        return math.nan, math.nan
    return float(x.mean()), float(x.std(ddof=1)) if x.size > 1 else 0.0


def format_pct(values: Sequence[float], missing: str = "-", n: bool = False) -> str:
    """``"85.5 ± 4.5"`` for success rates in [0, 1] (percent, one decimal; ``" (n=5)"`` appended with ``n``); the
    mean alone for one value, ``missing`` for none."""
    m, s = mean_std(values)
    if not math.isfinite(m):
        return missing
    count = sum(1 for v in values if v is not None and math.isfinite(v))
    text = f"{100 * m:.1f} ± {100 * s:.1f}" if count > 1 else f"{100 * m:.1f}"
    return f"{text} (n={count})" if n else text


@dataclass(frozen=True)
class Difference:
    """``mean(a) - mean(b)`` with its bootstrap interval; ``called`` is ``"a>b"``, ``"b>a"`` or ``None``."""

    diff: float
    low: float
    high: float
    n_a: int
    n_b: int
    level: float

    @property
    def called(self) -> str | None:
        if min(self.n_a, self.n_b) < 2 or not (math.isfinite(self.low) and math.isfinite(self.high)):
            return None
        if self.low > 0:
            return "a>b"
        if self.high < 0:
            return "b>a"
        return None


def bootstrap_difference(
    a: Sequence[float], b: Sequence[float], level: float = 0.95, n_boot: int = 10_000, seed: int = 0
) -> Difference:
    """Percentile-bootstrap interval of ``mean(a) - mean(b)`` (see the module docstring)."""
    xa = np.asarray([v for v in a if v is not None and math.isfinite(v)], dtype=float)
    xb = np.asarray([v for v in b if v is not None and math.isfinite(v)], dtype=float)
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1), got {level}")
    if xa.size == 0 or xb.size == 0:
        return Difference(math.nan, math.nan, math.nan, int(xa.size), int(xb.size), level)
    rng = np.random.default_rng(seed)
    ma = xa[rng.integers(0, xa.size, size=(n_boot, xa.size))].mean(axis=1)
    mb = xb[rng.integers(0, xb.size, size=(n_boot, xb.size))].mean(axis=1)
    low, high = np.quantile(ma - mb, [(1 - level) / 2, (1 + level) / 2])
    return Difference(float(xa.mean() - xb.mean()), float(low), float(high), int(xa.size), int(xb.size), level)


def success_trend(evals: Sequence[dict], per_steps: float = 1e5) -> float | None:
    """Where a budget-stopped pretraining was heading: the least-squares slope of test success (points per
    ``per_steps`` steps) over the later half of its evaluations (``[{"timesteps", "success"}, ...]`` as in
    ``ceiling.json``); ``None`` with fewer than 4 evaluations. A slope, not a forecast: each evaluation is a few
    dozen episodes, so a single cell's value is noisy; read it over seeds."""
    points = [(float(e["timesteps"]), float(e["success"])) for e in evals if e.get("success") is not None]
    if len(points) < 4:
        return None
    x, y = np.asarray(points[len(points) // 2 :]).T
    return float(np.polyfit(x / per_steps, 100 * y, 1)[0])
