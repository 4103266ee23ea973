"""Detection statistics: ROC AUC (Mann-Whitney, ties averaged), precision / recall, and mean ± std over blocks."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["precision_recall", "roc_auc", "wilson_interval"]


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
