"""Campaign workers: one Optuna study whose :class:`~optuna.samplers.GridSampler` grid is the spec's cells.

Any number of ``trustcomm campaign run`` processes (on any number of machines sharing the storage and the ``out``
folder) loop: take the next open cell (a queued retry first, else the sampler's next unvisited grid point), run its
missing stages (:func:`~sb3_trustcomm.experiment.campaign.cells.run_cell`), repeat until every cell is done or failed.

Exclusivity and liveness. A worker holds an OS file lock (``flock``) on ``<cell>/.lock`` for as long as it runs the
cell; the lock, not the Optuna state, decides who trains: a trial that cannot take its cell's lock ends as a PRUNED
duplicate, so two workers never train one cell at once (GridSampler can hand one grid point to two workers in a
race). The OS drops the lock the moment its process dies (``kill -9`` included), so a RUNNING trial whose lock is
free for longer than ``claim_grace_s`` after its start belongs to a dead worker: any worker marks it FAIL and
:class:`~optuna.storages.RetryFailedTrialCallback` (``max_retry``) queues a copy, which the next free worker takes and
resumes from the cell's checkpoint. This is the heartbeat of the design; it works for every storage (SQLite,
journal file, PostgreSQL) but needs the ``out`` folder on one file system with working POSIX locks (local disk,
NFSv4), which resuming from checkpoints requires anyway. A cell interrupted with Ctrl-C is requeued on the next run;
a cell whose code raised is FAILED (status shows the error) and is not retried.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import random
import time
import warnings
from collections import Counter
from collections.abc import Iterator
from typing import Any

from sb3_trustcomm.experiment.campaign.spec import CampaignSpec, Cell, check_spec
from sb3_trustcomm.experiment.progress import Rate

__all__ = ["cell_lock", "cell_states", "open_study", "read_study", "reap_stale", "run_worker", "status", "study_name"]

PARAM = "cell"


# ---------------------------------------------------------------------------------------------------------- storage
def study_name(spec: CampaignSpec) -> str:
    """``<name>-<digest of the grid>``: Optuna refuses a categorical parameter whose choices change, so a spec whose
    grid grew (more seeds, another method) opens a study of its own on the same storage; the cells it shares with the
    old grid are recognised as done by their folders (:func:`cell_states`) and are not run again."""
    keys = sorted(c.key for c in spec.cells())
    return f"{spec.name}-{hashlib.sha256(chr(10).join(keys).encode()).hexdigest()[:8]}"


def open_study(spec: CampaignSpec, worker_id: int = 0) -> Any:
    """Create or join the campaign's study on ``spec.storage`` (default ``<out>/campaign.db``)."""
    import optuna

    from sb3_trustcomm.experiment.storage import make_storage

    storage = make_storage(spec.storage_url(), spec.out, source=spec.source, key="storage")
    sampler = optuna.samplers.GridSampler({PARAM: [c.key for c in spec.cells()]}, seed=worker_id)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    for attempt in range(5):
        try:
            return optuna.create_study(
                study_name=study_name(spec), storage=storage, sampler=sampler, direction="maximize", load_if_exists=True
            )
        except Exception:  # concurrent creation by another worker
            if attempt == 4:
                raise
            time.sleep(0.5 + attempt)
    raise AssertionError("unreachable")  # pragma: no cover


@contextlib.contextmanager
def cell_lock(spec: CampaignSpec, cell: Cell) -> Iterator[bool]:
    """Hold ``<cell>/.lock`` (non-blocking); yields False if another process holds it."""
    path = spec.cell_dir(cell) / ".lock"
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            yield False
            return
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.uname().nodename} {os.getpid()}\n".encode())
        try:
            yield True
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


def _lock_free(spec: CampaignSpec, cell: Cell) -> bool:
    with cell_lock(spec, cell) as got:
        return got


def _lock_held(spec: CampaignSpec, cell: Cell) -> bool:
    """Whether a live process holds the cell's lock; read-only (creates no folder or lock file, unlike :func:`cell_lock`)."""
    path = spec.cell_dir(cell) / ".lock"
    try:
        fd = os.open(path, os.O_RDWR)
    except FileNotFoundError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    else:
        fcntl.flock(fd, fcntl.LOCK_UN)
        return False
    finally:
        os.close(fd)


def _cell_of(trial: Any) -> str | None:
    value = trial.params.get(PARAM)
    if value is None:
        value = (trial.system_attrs.get("fixed_params") or {}).get(PARAM)
    return value


# ------------------------------------------------------------------------------------------------------------ state
def _folder_done(spec: CampaignSpec, cell: Cell) -> bool:
    """The cell folder says every stage of the spec is done (its markers are written atomically, last)."""
    path = spec.cell_dir(cell) / "cell.json"
    if not path.is_file():
        return False
    try:
        summary = json.loads(path.read_text())
    except (OSError, ValueError):
        return False
    stages = summary.get("stages", {})
    return all(stages.get(s, {}).get("done") for s in spec.scenario(cell.env_id).stages)


def read_study(spec: CampaignSpec) -> Any | None:
    """The campaign's study if its storage holds one, opened read-only (no file, schema or study is created); None
    when no worker has started yet."""
    import optuna

    from sb3_trustcomm.experiment.storage import open_storage_read_only

    storage = open_storage_read_only(spec.storage_url(), spec.source, "storage")
    if storage is None:
        return None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        return optuna.load_study(study_name=study_name(spec), storage=storage)
    except KeyError:  # no study of this grid in the storage yet
        return None


def cell_states(spec: CampaignSpec, study: Any) -> dict[str, dict[str, Any]]:
    """``{cell key: {"state": done|running|queued|failed|open, "trials": [...], "error": str|None, "note": str|None}}``.

    A RUNNING trial whose lock nobody holds past ``claim_grace_s`` (its worker died) is open, with a note. ``study``
    None (no worker has started): states from the cell folders only.
    """
    from optuna.trial import TrialState

    out: dict[str, dict[str, Any]] = {
        c.key: {"state": "open", "trials": [], "error": None, "note": None} for c in spec.cells()
    }
    now = time.time()
    for t in study.get_trials(deepcopy=False) if study is not None else []:
        key = _cell_of(t)
        if key in out and not t.user_attrs.get("duplicate"):
            out[key]["trials"].append(t)
    for key, info in out.items():
        trials = info["trials"]
        states = {t.state for t in trials}
        if TrialState.COMPLETE in states or _folder_done(spec, Cell.from_key(key)):
            info["state"] = "done"
        elif TrialState.RUNNING in states:
            running = [t for t in trials if t.state == TrialState.RUNNING]
            if all(_claim_old(spec, t, now) for t in running) and not _lock_held(spec, Cell.from_key(key)):
                # its worker died (nobody holds the lock past the claim grace): the next worker reaps the trial and
                # resumes the cell from its checkpoint; until then it is open, not running
                info["state"] = "open"
                info["note"] = "its worker died; the next worker resumes it from its checkpoint"
            else:
                info["state"] = "running"
        elif TrialState.WAITING in states:
            info["state"] = "queued"
        elif trials:
            last = max(trials, key=lambda t: t.number)
            error, interrupted = last.user_attrs.get("error"), last.user_attrs.get("interrupted")
            deaths = len(last.system_attrs.get("retry_history", [])) + 1
            if error and not interrupted:  # the cell's code raised: not retried
                info["state"], info["error"] = "failed", error
            elif not error and not interrupted and deaths > spec.max_retry:  # reaped, no retry left
                info["state"] = "failed"
                info["error"] = f"its worker died {deaths} times (max_retry={spec.max_retry})"
            else:  # interrupted (Ctrl-C), or reaped with its retry not yet queued: open again
                info["state"] = "open"
        if info["state"] == "open" and _lock_held(spec, Cell.from_key(key)):
            # trained by a worker of another study on the same folders (the study of the grid before it grew):
            # running, so this study's workers wait on it instead of claiming it again and again
            info["state"] = "running"
    return out


def _claim_old(spec: CampaignSpec, trial: Any, now: float) -> bool:
    """The trial was claimed longer than ``claim_grace_s`` ago (a worker takes the cell's lock within that grace)."""
    return trial.datetime_start is not None and now - trial.datetime_start.timestamp() >= spec.claim_grace_s


def reap_stale(spec: CampaignSpec, study: Any) -> list[int]:
    """Mark RUNNING trials of dead workers FAIL (their cell lock is free) and queue their retries; returns their numbers."""
    from optuna.storages import RetryFailedTrialCallback
    from optuna.trial import TrialState

    reaped = []
    now = time.time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # RetryFailedTrialCallback: deprecated alias / experimental
        retry = RetryFailedTrialCallback(max_retry=spec.max_retry)
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        key = _cell_of(t)
        if key is None or not _claim_old(spec, t, now):
            continue
        if not _lock_free(spec, Cell.from_key(key)):
            continue
        storage = study._storage
        try:
            if not storage.set_trial_state_values(t._trial_id, state=TrialState.FAIL):
                continue
        except Exception:  # another worker reaped it first (UpdateFinishedTrialError / a lost SQLite race)
            continue
        retry(study, storage.get_trial(t._trial_id))
        reaped.append(t.number)
    return reaped


# ----------------------------------------------------------------------------------------------------------- worker
def _objective(spec: CampaignSpec, command: str, log: Any):
    import optuna

    from sb3_trustcomm.experiment.campaign.cells import run_cell

    keys = [c.key for c in spec.cells()]

    def objective(trial: Any) -> float:
        key = trial.suggest_categorical(PARAM, keys)
        cell = Cell.from_key(key)
        trial.set_user_attr("worker", f"{os.uname().nodename}:{os.getpid()}")
        done_elsewhere = _folder_done(spec, cell) or any(
            t.state == optuna.trial.TrialState.COMPLETE and _cell_of(t) == key for t in trial.study.get_trials(deepcopy=False)
        )
        with cell_lock(spec, cell) as got:
            if not got or done_elsewhere:
                trial.set_user_attr("duplicate", True)
                raise optuna.TrialPruned(f"cell {key} is taken by another worker or done")
            try:
                summary = run_cell(spec, cell, command=command, log=log)
            except KeyboardInterrupt:
                trial.set_user_attr("interrupted", True)
                raise
            except Exception as e:
                trial.set_user_attr("error", f"{type(e).__name__}: {e}"[:1000])
                raise
        trial.set_user_attr("steps", sum(int(s.get("num_timesteps", 0)) for s in summary["stages"].values()))
        trial.set_user_attr("wall_s", sum(float(s.get("segment_wall_s", 0.0)) for s in summary["stages"].values()))
        zero = summary["stages"].get("pretrain", {}).get("last_test_success")
        return float(zero) if zero is not None else 0.0

    return objective


def run_worker(
    spec: CampaignSpec,
    worker_id: int = 0,
    max_cells: int | None = None,
    poll_s: float = 2.0,
    wait: bool = True,
    log: Any = print,
) -> dict[str, int]:
    """Work on the campaign until no cell is open (``wait``: also until no other worker's cell can still fail).

    Validates the whole spec first (:func:`check_spec`). Returns the count of cells by state at the end.
    """
    check_spec(spec)
    study = open_study(spec, worker_id)
    rng = random.Random(worker_id)
    objective = _objective(spec, f"trustcomm campaign run --spec {spec.source}", log)
    n_done = 0
    pace: Rate | None = None
    logged: int | None = None
    while max_cells is None or n_done < max_cells:
        reap_stale(spec, study)
        states = cell_states(spec, study)
        counts = Counter(v["state"] for v in states.values())
        pace = pace or Rate(len(states), done=counts["done"])  # cells finished by every worker since this one started
        if counts["done"] != logged:
            logged = counts["done"]
            waiting = counts["open"] + counts["queued"]
            log(f"[campaign] {spec.name}: {pace.describe(counts['done'], 'cells')} ({counts['running']} running, "
                f"{waiting} open, {counts['failed']} failed; ETA priced per step: campaign status)")  # fmt: skip
        if counts["open"] + counts["queued"] == 0:
            if counts["running"] and wait:
                time.sleep(poll_s)  # a running cell may still die and need a worker
                continue
            break
        from optuna.trial import TrialState

        if not study.get_trials(deepcopy=False, states=(TrialState.WAITING,)) and study.sampler.is_exhausted(study):
            opened = [k for k, v in states.items() if v["state"] == "open"]
            if opened:  # interrupted or never-sampled-again cells: queue one explicitly
                study.enqueue_trial({PARAM: rng.choice(opened)})
        study.optimize(objective, n_trials=1, catch=(Exception,), gc_after_trial=True)
        last = study.get_trials(deepcopy=False)[-1] if study.get_trials(deepcopy=False) else None
        if last is not None and not (last.user_attrs.get("duplicate")):
            n_done += 1
        else:
            time.sleep(rng.uniform(0.0, 0.2))
    return dict(Counter(v["state"] for v in cell_states(spec, study).values()))


# ----------------------------------------------------------------------------------------------------------- status
def status(spec: CampaignSpec) -> dict[str, Any]:
    """Cells by state with their progress and the estimated time left (``campaign status``); checks the spec
    (:func:`check_spec`) and writes nothing.

    The ETA prices each cell's remaining steps at its method's measured rate (steps over the wall time of its stages
    so far, evaluations included; the campaign-wide rate for a method not measured yet): methods differ several-fold
    (on Intersection8-v1 IC3Net pretrains at ~2900 steps/s, TrustComm at a fraction of that)."""
    from sb3_trustcomm.experiment.campaign.cells import cell_progress

    check_spec(spec)
    states = cell_states(spec, read_study(spec))  # read-only: creates no storage, study or folder
    rows = []
    steps_done = wall_done = 0.0
    remaining = 0
    by_method: dict[str, list[float]] = {}  # method -> [steps measured, wall s, steps remaining]
    for cell in spec.cells():
        info = states[cell.key]
        prog = cell_progress(spec, cell)
        wall = sum(float(s.get("segment_wall_s", 0.0)) for s in prog["summary"].get("stages", {}).values())
        expected = spec.expected_steps(cell)
        if info["state"] == "done":
            expected = prog["steps"]
        steps_done += prog["steps"]
        wall_done += wall
        m = by_method.setdefault(cell.method, [0.0, 0.0, 0.0])
        if wall > 0:
            m[0], m[1] = m[0] + prog["steps"], m[1] + wall
        if info["state"] in ("open", "queued", "running"):
            remaining += max(0, expected - prog["steps"])
            m[2] += max(0, expected - prog["steps"])
        rows.append({"cell": cell.key, "state": info["state"], "stage": prog["stage"], "steps": prog["steps"],
                     "expected_steps": expected, "wall_s": wall, "error": info["error"],
                     "note": info.get("note")})  # fmt: skip
    counts = Counter(r["state"] for r in rows)
    running = max(1, counts["running"])
    rate = steps_done / wall_done if wall_done > 0 else None
    eta = None
    if rate:
        eta = sum(left / (steps / wall if wall > 0 and steps > 0 else rate) for steps, wall, left in by_method.values())
        eta /= running
    return {"campaign": spec.name, "counts": dict(counts), "cells": rows, "remaining_steps": remaining,
            "steps_per_s": rate, "eta_s": eta, "workers": counts["running"]}  # fmt: skip


def format_status(st: dict[str, Any]) -> str:
    """The ``campaign status`` text: one line per cell, then the totals and the ETA."""
    lines = [f"campaign {st['campaign']}"]
    for r in st["cells"]:
        extra = f"  error: {r['error']}" if r["error"] else (f"  ({r['note']})" if r.get("note") else "")
        stage = r["stage"] or "-"
        lines.append(f"  {r['state']:8s} {r['cell']:48s} stage={stage:12s} steps={r['steps']}/{r['expected_steps']}{extra}")
    c = st["counts"]
    lines.append(
        "done {} / running {} / queued {} / open {} / failed {}".format(
            *(c.get(k, 0) for k in ("done", "running", "queued", "open", "failed"))
        )
    )
    if st["eta_s"] is None:
        lines.append(f"remaining <= {st['remaining_steps']} training steps; ETA unknown (no training measured yet)")
    else:
        lines.append(
            f"remaining <= {st['remaining_steps']} training steps, each method at its measured rate (all: "
            f"{st['steps_per_s']:.0f} steps/s per worker) x {max(1, st['workers'])} worker(s): "
            f"ETA about {st['eta_s'] / 3600:.2f} h (pretraining may stop earlier)"
        )
    return "\n".join(lines)
