"""Fault handling and logs of ``trustcomm tune`` workers: dead workers' trials, heartbeats, trial logs and plots.

What happens to a trial whose worker is killed (``kill -9``, OOM, a lost machine), per storage:

* every storage: each trial records its worker (``user_attrs["worker"] = {"host", "pid"}``). Before its first trial
  and after each trial, a worker marks FAIL every RUNNING trial of a *dead process on its own host*
  (:func:`fail_dead_trials`) and enqueues it once more with the same parameters (``user_attrs["retried_from"]``),
  like Optuna's ``RetryFailedTrialCallback(max_retry=1)``. FAIL trials do not count against ``--max-total-trials``.
* RDB (SQLite, PostgreSQL, MySQL): also Optuna's own heartbeat (``heartbeat_interval=60``, ``grace_period=180``) with
  its retry callback, which catches workers on *other* hosts too, 180 s after their last beat.
* Journal (``.log``): Optuna 5 has no heartbeat for it, so :class:`WorkerHeartbeat` writes
  ``user_attrs["heartbeat"]`` every 30 s; a trial on another host whose beat is older than 180 s is failed the same way.
* in-memory (Python API only): one process, nothing outlives it.
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

__all__ = ["GRACE_S", "HEARTBEAT_S", "TrialLog", "WorkerHeartbeat", "fail_dead_trials"]

HEARTBEAT_S = 30.0
GRACE_S = 180.0


def _pid_alive(pid: Any) -> bool:
    """True unless ``pid`` certainly is not a live process here (gone, or a zombie waiting to be reaped)."""
    if not isinstance(pid, int) or pid <= 0:
        return True
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return True
    return state not in ("Z", "X")


def _has_optuna_heartbeat(study: Any) -> bool:
    from optuna.storages._heartbeat import is_heartbeat_enabled

    return bool(is_heartbeat_enabled(study._storage))


def fail_dead_trials(study: Any, grace: float = GRACE_S) -> list[int]:
    """Mark FAIL the RUNNING trials whose worker is dead (see the module docstring) and retry each once.

    :return: the numbers of the trials failed by this call.
    """
    from optuna.trial import TrialState

    host = socket.gethostname()
    beating = _has_optuna_heartbeat(study)
    failed: list[int] = []
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        worker = trial.user_attrs.get("worker")
        reason = None
        if isinstance(worker, dict) and worker.get("host") == host and not _pid_alive(worker.get("pid")):
            reason = f"worker pid {worker.get('pid')} on {host} is dead"
        elif not beating and isinstance(trial.user_attrs.get("heartbeat"), (int, float)):
            age = time.time() - float(trial.user_attrs["heartbeat"])
            if age > grace:
                reason = f"no heartbeat for {age:.0f} s (grace {grace:.0f} s)"
        if reason is None:
            continue
        try:
            study._storage.set_trial_user_attr(trial._trial_id, "fail_reason", reason)
            study._storage.set_trial_state_values(trial._trial_id, TrialState.FAIL)
        except Exception:  # finished meanwhile, or another worker failed it first
            continue
        failed.append(trial.number)
        if "retried_from" not in trial.user_attrs and trial.params:
            study.enqueue_trial(dict(trial.params), user_attrs={"retried_from": trial.number})
    return failed


class WorkerHeartbeat:
    """Marks each trial with its worker and, on storages without Optuna's heartbeat, beats every ``interval`` s."""

    def __init__(self, study: Any, interval: float = HEARTBEAT_S):
        self.study = study
        self.interval = float(interval)
        self.own_heartbeat = not _has_optuna_heartbeat(study)

    @contextlib.contextmanager
    def beating(self, trial: Any) -> Iterator[None]:
        trial.set_user_attr("worker", {"host": socket.gethostname(), "pid": os.getpid()})
        stop = threading.Event()
        thread = None
        if self.own_heartbeat:
            trial.set_user_attr("heartbeat", time.time())

            def beat() -> None:
                while not stop.wait(self.interval):
                    with contextlib.suppress(Exception):
                        trial.set_user_attr("heartbeat", time.time())

            thread = threading.Thread(target=beat, name=f"trial-{trial.number}-heartbeat", daemon=True)
            thread.start()
        try:
            yield
        finally:
            stop.set()
            if thread is not None:
                thread.join(timeout=5)


class TrialLog:
    """Study callback: one line per finished trial on stdout, ``<out>/trials.csv`` (all trials, rewritten) and
    ``<out>/trials.jsonl`` (appended); :meth:`plots` writes the Optuna plots to ``<out>/plots/``."""

    def __init__(self, out_dir: str | os.PathLike, direction: str = "maximize"):
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.csv_path = self.out_dir / "trials.csv"
        self.jsonl_path = self.out_dir / "trials.jsonl"
        self.direction = direction
        self.t0 = time.perf_counter()

    def __call__(self, study: Any, trial: Any) -> None:
        from sb3_trustcomm.io import atomic_write_text, to_jsonable

        duration = trial.duration.total_seconds() if trial.duration is not None else None
        record = {
            "number": trial.number,
            "state": trial.state.name,
            "value": trial.value,
            "params": trial.params,
            "user_attrs": {k: v for k, v in trial.user_attrs.items() if k != "heartbeat"},
            "intermediate": {str(k): v for k, v in trial.intermediate_values.items()},
            "duration_s": duration,
        }
        with open(self.jsonl_path, "a") as f:
            f.write(json.dumps(to_jsonable(record)) + "\n")
        trials = study.get_trials(deepcopy=False)
        params = sorted({k for t in trials for k in t.params})
        attrs = ["clean_success", "attacked_success", "guard_passed", "retried_from", "fail_reason"]
        from io import StringIO

        buf = StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(["number", "state", "value", "duration_s", *params, *attrs])
        for t in trials:
            d = t.duration.total_seconds() if t.duration is not None else ""
            row = [t.number, t.state.name, "" if t.value is None else t.value, d]
            writer.writerow(row + [t.params.get(k, "") for k in params] + [t.user_attrs.get(k, "") for k in attrs])
        atomic_write_text(self.csv_path, buf.getvalue())
        try:
            best = f", best so far {study.best_value:.4g} (trial {study.best_trial.number})"
        except ValueError:
            best = ""
        value = "" if trial.value is None else f" value {trial.value:.4g}"
        extra = ", ".join(f"{k} {trial.user_attrs[k]:.3f}" for k in ("attacked_success", "clean_success")
                          if isinstance(trial.user_attrs.get(k), float))  # fmt: skip
        print(
            f"[tune] trial {trial.number} {trial.state.name}{value}{' (' + extra + ')' if extra else ''}"
            f"{best}; {duration or 0:.0f}s, {time.perf_counter() - self.t0:.0f}s in this worker; params {trial.params}",
            flush=True,
        )

    def plots(self, study: Any) -> list[Path]:
        """Optimisation history, intermediate values and importances into ``<out>/plots/`` (when enough trials)."""
        from sb3_trustcomm.experiment.figures import plot_optuna

        figures = plot_optuna(study, self.out_dir / "plots", prefix="optuna")
        if figures:
            print(f"[tune] plots: {', '.join(str(f) for f in figures)}", flush=True)
        return figures
