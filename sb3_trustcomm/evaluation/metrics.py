"""Evaluation statistics: ROC AUC (Mann-Whitney, ties averaged), precision / recall, mean ± std over blocks, the Wilson
interval of a success rate and the disruption of a training curve under attack (Fig. 5)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["Disruption", "disruption", "precision_recall", "roc_auc", "wilson_interval"]


def roc_auc(labels: np.ndarray, scores: np.ndarray) -> float:
    """ROC AUC of ``scores`` for the positive class ``labels == 1`` (rank statistic, ties get average ranks).

    Equals P(score of a random positive > score of a random negative) + 0.5 P(tie). NaN if a class is empty.

    :param labels: ``(M,)`` 0/1 or bool.
    :param scores: ``(M,)`` floats, higher = more positive.
    """
    y = np.asarray(labels).astype(bool).ravel()
    s = np.asarray(scores, dtype=np.float64).ravel()
    if y.shape != s.shape:
        raise ValueError(f"labels and scores must have the same shape, got {y.shape} and {s.shape}")
    n_pos = int(y.sum())
    n_neg = y.size - n_pos
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    _, inverse, counts = np.unique(s, return_inverse=True, return_counts=True)
    ends = np.cumsum(counts).astype(np.float64)
    average_rank = ends - (counts - 1) / 2.0  # 1-based average rank of each distinct value
    ranks = average_rank[inverse]
    u = ranks[y].sum() - n_pos * (n_pos + 1) / 2.0
    return float(u / (n_pos * n_neg))


def precision_recall(labels: np.ndarray, predicted: np.ndarray) -> tuple[float, float]:
    """Precision and recall of boolean predictions for the positive class (NaN when undefined)."""
    y = np.asarray(labels).astype(bool).ravel()
    p = np.asarray(predicted).astype(bool).ravel()
    tp = int((y & p).sum())
    precision = tp / int(p.sum()) if p.any() else float("nan")
    recall = tp / int(y.sum()) if y.any() else float("nan")
    return precision, recall


def _mean_std(values: Sequence[float]) -> tuple[float, float]:
    v = np.asarray([x for x in values if x is not None and not math.isnan(x)], dtype=np.float64)
    if v.size == 0:
        return float("nan"), float("nan")
    return float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else 0.0


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval of a success rate (95 % by default): ``(low, high)`` in [0, 1].

    Written here rather than imported: three lines, and it keeps scipy / statsmodels out of the dependencies. Unlike
    the normal approximation it stays inside [0, 1] and is not degenerate at 0 or n successes (500 of 500 gives
    [0.992, 1.0], not [1.0, 1.0]), which is where the operating-point figures live.
    """
    if n <= 0:
        raise ValueError(f"wilson_interval: n must be >= 1, got {n}")
    if not 0 <= successes <= n:
        raise ValueError(f"wilson_interval: successes must be in [0, n={n}], got {successes}")
    p, z2 = successes / n, z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return max(0.0, centre - half), min(1.0, centre + half)


@dataclass(frozen=True)
class Disruption:
    """How much an attack switched on during training disrupts it (the paper's Fig. 5 "disruption", as numbers).

    All levels are success rates in [0, 1]; multiply by 100 for points.

    :ivar pre_level: mean success of the rollouts collected before the attack was switched on
    :ivar area: area of the success curve below ``pre_level`` over the attacked window, divided by the window's
        length: the mean shortfall, ``(1/T) sum_k max(0, pre_level - s_k) dt_k``; 0 when the curve never dips
    :ivar mean_change: the signed mean of ``s_k - pre_level`` over the window (recovery above the pre-attack level
        counts here, not in ``area``)
    :ivar lowest: the lowest rollout success in the window
    :ivar window: attacked timesteps covered (sum of ``dt_k``)
    :ivar n_pre: rollouts that gave ``pre_level``
    """

    pre_level: float
    area: float
    mean_change: float
    lowest: float
    window: int
    n_pre: int


def disruption(steps: Sequence[float], success: Sequence[float], attacked: Sequence[bool]) -> Disruption:
    """The disruption of one training run from its per-rollout success curve.

    Each row ``k`` is one rollout: ``steps[k]`` the timestep count at its end, ``success[k]`` the share of episodes
    that succeeded in it (``attack/success_rate`` of :class:`~sb3_trustcomm.callbacks.AttackCallback`: never a window
    that mixes clean and attacked episodes), ``attacked[k]`` whether it was collected under attack. A row covers the
    steps since the previous row (``dt_k``), so the area is that of a step function, unaffected by the logging
    interval. Rows with a non-finite success (no episode ended in that rollout) are dropped.

    A rollout's success is itself a sample (about 200 episodes per rollout of 64 x 64 steps), so a curve with no
    real dip still has ``area`` above 0; compare methods with it, and read ``mean_change`` for the direction.

    :raises ValueError: lengths differ, or no rollout before or under the attack has a finite success
    """
    x = np.asarray(steps, dtype=np.float64)
    y = np.asarray(success, dtype=np.float64)
    on = np.asarray(attacked, dtype=bool)
    if not x.shape == y.shape == on.shape or x.ndim != 1:
        shapes = f"{x.shape}, {y.shape}, {on.shape}"
        raise ValueError(f"disruption: steps, success and attacked must be 1-d of one length, got {shapes}")
    order = np.argsort(x, kind="stable")
    x, y, on = x[order], y[order], on[order]
    dt = np.diff(x, prepend=0.0)
    ok = np.isfinite(y)
    pre, post = ok & ~on, ok & on
    if not pre.any():
        raise ValueError("disruption: no rollout before the attack with a finite success (nothing to compare with)")
    if not post.any():
        raise ValueError("disruption: no rollout under attack with a finite success")
    level = float(y[pre].mean())
    window = float(dt[post].sum())
    shortfall = np.clip(level - y[post], 0.0, None)
    return Disruption(
        pre_level=level,
        area=float((shortfall * dt[post]).sum() / window),
        mean_change=float(((y[post] - level) * dt[post]).sum() / window),
        lowest=float(y[post].min()),
        window=int(window),
        n_pre=int(pre.sum()),
    )
