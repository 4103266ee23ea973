"""Readers of a run folder's logs: SB3's ``progress.csv`` (and the segments ``--resume`` leaves), the
``monitor/*.monitor.csv`` episode files and ``run.json``, and the learning curve built from them."""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from sb3_trustcomm.evaluation.metrics import Disruption, disruption

__all__ = ["learning_curve", "read_monitor", "read_progress", "read_run_meta", "run_disruption", "training_wall_s"]


# ---------------------------------------------------------------------------------------------------------- log files
def _read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        lines = [line for line in f if not line.startswith("#")]
    return list(csv.DictReader(lines))


def _float(v: Any) -> float:
    if isinstance(v, str) and v in ("True", "False"):
        return float(v == "True")
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _progress_files(run_dir: str | os.PathLike) -> list[Path]:
    """A run's progress logs in training order: the ``progress.<k>.csv`` segments left by resumes, then the live
    ``progress.csv`` (which may not exist)."""
    run_dir = Path(run_dir)
    segments = sorted(run_dir.glob("progress.*.csv"), key=lambda p: int(p.stem.split(".")[1]))
    return [*segments, run_dir / "progress.csv"]


def read_progress(run_dir: str | os.PathLike) -> dict[str, np.ndarray]:
    """SB3 ``progress.csv`` (plus ``progress.<k>.csv`` segments left by ``--resume``) as columns sorted by timesteps."""
    rows: list[dict[str, str]] = []
    for f in _progress_files(run_dir):
        if f.is_file() and f.stat().st_size > 0:
            rows.extend(_read_csv(f))
    if not rows:
        return {}
    keys = sorted({k for r in rows for k in r})
    cols = {k: np.array([_float(r.get(k)) for r in rows]) for k in keys}
    if "time/total_timesteps" in cols:
        steps = cols["time/total_timesteps"]
        order = np.argsort(steps, kind="stable")
        _, first = np.unique(steps[order], return_index=True)  # drop rows repeated after a resume
        idx = order[first]
        cols = {k: v[idx] for k, v in cols.items()}
    return cols


def read_monitor(run_dir: str | os.PathLike) -> dict[str, np.ndarray]:
    """Episode logs (``monitor/*.monitor.csv``) merged in wall-clock order with cumulative timesteps."""
    files = sorted(Path(run_dir).glob("**/*.monitor.csv"))
    eps: list[tuple[float, float, float, float]] = []
    for f in files:
        with open(f) as fh:
            header = json.loads(fh.readline()[1:] or "{}")
        t0 = float(header.get("t_start", 0.0))
        for r in _read_csv(f):
            eps.append((t0 + _float(r.get("t")), _float(r.get("r")), _float(r.get("l")), _float(r.get("is_success"))))
    if not eps:
        return {}
    eps.sort()
    arr = np.array(eps)
    return {"t": arr[:, 0], "r": arr[:, 1], "l": arr[:, 2], "is_success": arr[:, 3], "timesteps": np.cumsum(arr[:, 2])}


def _smooth(y: np.ndarray, k: int) -> np.ndarray:
    if k <= 1 or len(y) < k:
        return y
    kernel = np.ones(k) / k
    pad = np.concatenate([np.full(k - 1, y[0]), y])
    return np.convolve(pad, kernel, mode="valid")


def read_run_meta(run_dir: Path) -> dict[str, Any]:
    """The run folder's ``run.json`` (empty without one)."""
    p = run_dir / "run.json"
    return json.loads(p.read_text()) if p.is_file() else {}


def learning_curve(run_dir: str | os.PathLike, metric_name: str = "success") -> tuple[np.ndarray, np.ndarray]:
    """(timesteps, values) of one run for ``success`` or ``return``, from progress.csv or the monitor files."""
    cols = read_progress(run_dir)
    key = "rollout/success_rate" if metric_name == "success" else "rollout/ep_rew_mean"
    if cols and key in cols and np.isfinite(cols[key]).any():
        x, y = cols["time/total_timesteps"], cols[key]
        ok = np.isfinite(y)
        return x[ok], y[ok]
    mon = read_monitor(run_dir)
    if not mon:
        return np.array([]), np.array([])
    y = mon["is_success"] if metric_name == "success" else mon["r"]
    ok = np.isfinite(y)
    return mon["timesteps"][ok], _smooth(y[ok], 20)


def run_disruption(run_dir: str | os.PathLike) -> Disruption:
    """The Fig. 5 disruption (:func:`~sb3_trustcomm.evaluation.metrics.disruption`) of a run trained with an
    :class:`~sb3_trustcomm.callbacks.AttackCallback`, from its ``attack/enabled`` and ``attack/success_rate`` columns.

    :raises ValueError: naming the folder, when the run has no progress log or was not trained with the callback
    """
    cols = read_progress(run_dir)
    missing = [k for k in ("time/total_timesteps", "attack/enabled", "attack/success_rate") if k not in cols]
    if missing:
        raise ValueError(f"{run_dir}: no attack curve in its progress log (missing {', '.join(missing)})")
    try:
        return disruption(cols["time/total_timesteps"], cols["attack/success_rate"], cols["attack/enabled"] > 0.5)
    except ValueError as exc:
        raise ValueError(f"{run_dir}: {exc}") from None


def training_wall_s(run_dir: str | Path) -> float:
    """Training wall time of a run folder, over its ``progress.<k>.csv`` segments (one per resume) and the live
    ``progress.csv``, in that order. A resumed segment continues ``time/time_elapsed`` from the kept rows of the
    one before (:func:`~sb3_trustcomm.experiment.run_folder.make_logger`), so it adds only its own part; a segment
    whose clock starts again below the previous end (runs logged before that offset existed) adds all of its time.
    Steps after a segment's last log line, and steps cut back to a checkpoint on resume, are not counted."""
    total = previous_end = 0.0
    for path in _progress_files(run_dir):
        if not path.is_file():
            continue
        with open(path, newline="") as f:
            elapsed = [_float(r.get("time/time_elapsed")) for r in csv.DictReader(f)]
        elapsed = [e for e in elapsed if np.isfinite(e)]
        if not elapsed:
            continue
        start = previous_end if elapsed[0] >= previous_end else 0.0  # a continued clock, or one started again
        total += max(elapsed) - start
        previous_end = max(elapsed)
    return total
