"""A training run folder as a unit: one writer at a time, no silent reuse, logs cut back on resume.

* :func:`run_folder_lock`: an exclusive ``fcntl.flock`` on ``<run>/.lock`` for the whole of ``train`` (a second
  process on the same ``--out`` gets :class:`RunFolderError` at once, naming the holder's pid and host). The lock
  dies with its process, so a ``kill -9`` never leaves a stale lock behind.
* :func:`prepare_run_folder`: refuse a folder that already holds a run (``run.json``, ``model.zip`` or checkpoints)
  unless the caller resumes it or forces a fresh start (``force`` deletes the run's own files, nothing else).
* :func:`log_positions` / :func:`cut_logs_to_checkpoint`: a checkpoint records how many episode rows each
  ``monitor/*.monitor.csv`` held; a resume truncates the episode logs to those rows, cuts ``progress.csv`` to rows
  with ``time/total_timesteps <= checkpoint`` and tells TensorBoard to purge later steps, so no log keeps the
  experience played between the checkpoint and the crash (the model never trained on it). The resumed run appends
  to ``progress.csv`` and writes one new event file. Time columns stay monotonic: the monitors keep their original
  ``t_start`` (:func:`restore_monitor_clocks`) and the appended rows continue ``time/time_elapsed`` from the kept
  ones (:func:`make_logger`).
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import shutil
import socket
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

__all__ = [
    "RunFolderError",
    "cut_logs_to_checkpoint",
    "log_positions",
    "make_logger",
    "prepare_run_folder",
    "remove_run_files",
    "restore_monitor_clocks",
    "run_folder_lock",
]

#: files and folders a run writes (what ``force`` removes)
RUN_FILES = ("run.json", "config.yml", "model.zip", "vecnormalize.pkl", "progress.csv")
RUN_DIRS = ("checkpoints", "monitor")
RUN_GLOBS = ("progress.*.csv", "events.out.tfevents.*")


class RunFolderError(ValueError):
    """A run folder is in use by another process, holds a run that would be overwritten, or cannot be written."""


@contextlib.contextmanager
def run_folder_lock(run_dir: str | os.PathLike) -> Iterator[Path]:
    """Hold an exclusive lock on ``run_dir`` (created if missing) for the duration of the ``with`` block."""
    run_dir = Path(run_dir)
    if run_dir.exists() and not run_dir.is_dir():
        raise RunFolderError(f"run folder {str(run_dir)!r} is a file, not a folder: give another --out")
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        handle = open(run_dir / ".lock", "a+")
    except OSError as exc:
        raise RunFolderError(f"run folder {str(run_dir)!r} cannot be written: {exc.strerror or exc}") from None
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: no lock, the reuse check still applies
        fcntl = None  # type: ignore[assignment]
    try:
        if fcntl is not None:
            try:
                fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                handle.seek(0)
                holder = handle.read().strip() or "another process"
                raise RunFolderError(
                    f"run folder {str(run_dir)!r} is in use by {holder}: two runs on one --out would overwrite each "
                    "other; wait for it or give another --out"
                ) from None
        handle.seek(0)
        handle.truncate()
        handle.write(f"pid {os.getpid()} on {socket.gethostname()}\n")
        handle.flush()
        yield run_dir
    finally:
        handle.close()  # releases the flock


def _describe_run(run_dir: Path) -> str:
    """``finished at N timesteps`` / ``unfinished, last checkpoint at N timesteps`` (best effort)."""
    parts = []
    if (run_dir / "model.zip").is_file():
        parts.append("finished (model.zip)")
    try:
        latest = json.loads((run_dir / "checkpoints" / "latest.json").read_text())
        parts.append(f"last checkpoint at {int(latest['num_timesteps'])} timesteps")
    except (OSError, ValueError, KeyError, TypeError):
        pass
    return ", ".join(parts) or "unfinished"


def prepare_run_folder(run_dir: str | os.PathLike, resume: bool = False, force: bool = False) -> None:
    """Check (under the lock) that ``run_dir`` may be written; ``force`` removes a previous run's files first.

    :raises RunFolderError: the folder holds a run and neither ``resume`` nor ``force`` is given, or is not writable.
    """
    run_dir = Path(run_dir)
    if not os.access(run_dir, os.W_OK | os.X_OK):
        raise RunFolderError(f"run folder {str(run_dir)!r} is not writable")
    if resume:
        return
    present = [n for n in (*RUN_FILES, *RUN_DIRS) if (run_dir / n).exists()]
    if not present:
        return
    if not force:
        raise RunFolderError(
            f"run folder {str(run_dir)!r} already holds a run ({_describe_run(run_dir)}; {', '.join(present)}): "
            "continue it with --resume, overwrite it with --force, or give another --out"
        )
    remove_run_files(run_dir)


def remove_run_files(run_dir: str | os.PathLike) -> None:
    """Delete the files and folders a run writes (:data:`RUN_FILES`, :data:`RUN_DIRS`, :data:`RUN_GLOBS`), nothing
    else: ``--force``, and a start that failed before its first checkpoint (nothing to resume from)."""
    run_dir = Path(run_dir)
    for name in RUN_FILES:
        (run_dir / name).unlink(missing_ok=True)
    for name in RUN_DIRS:
        if (run_dir / name).is_dir():
            shutil.rmtree(run_dir / name)
    for pattern in RUN_GLOBS:
        for path in run_dir.glob(pattern):
            path.unlink(missing_ok=True)


# ------------------------------------------------------------------------------------------------------ log cutting
def _monitor_files(monitor_dir: Path) -> list[Path]:
    return sorted(monitor_dir.glob("*.monitor.csv")) if monitor_dir.is_dir() else []


def _read_monitor(path: Path) -> tuple[list[str], list[str]]:
    """(two header lines, episode rows) of a monitor CSV, lines with their newline."""
    lines = path.read_text().splitlines(keepends=True)
    return lines[:2], [line for line in lines[2:] if line.strip()]


def log_positions(monitor_dir: str | os.PathLike) -> dict[str, int]:
    """Episode rows per monitor file now (recorded in ``latest.json`` by each checkpoint)."""
    return {p.name: len(_read_monitor(p)[1]) for p in _monitor_files(Path(monitor_dir))}


def _atomic_text(path: Path, text: str) -> None:
    from sb3_trustcomm.io import atomic_write_text

    atomic_write_text(path, text)


def _cut_monitors(monitor_dir: Path, latest: dict[str, Any], n_envs: int) -> dict[int, float]:
    """Truncate each monitor file to its rows at the checkpoint; returns ``{env rank: original t_start}``."""
    rows_at = latest.get("logs", {}).get("monitor")
    steps_per_env = int(latest["num_timesteps"]) // max(1, n_envs)
    clocks: dict[int, float] = {}
    for path in _monitor_files(monitor_dir):
        header, rows = _read_monitor(path)
        if isinstance(rows_at, dict):
            keep = rows[: int(rows_at.get(path.name, 0))]
        else:  # a checkpoint written before positions were recorded: keep episodes ending by the checkpoint's step
            keep, total = [], 0
            for row in rows:
                try:
                    total += int(float(next(csv.reader([row]))[1]))
                except (ValueError, IndexError):
                    break
                if total > steps_per_env:
                    break
                keep.append(row)
        _atomic_text(path, "".join(header + keep))
        try:
            clocks[int(path.name.split(".")[0])] = float(json.loads(header[0][1:])["t_start"])
        except (ValueError, KeyError, IndexError):
            pass
    return clocks


def _cut_progress(run_dir: Path, num_timesteps: int) -> float:
    """Keep progress rows with ``time/total_timesteps <= num_timesteps`` in ``progress.csv`` (and in the
    ``progress.<k>.csv`` segments that runs resumed by older versions left); returns the last kept
    ``time/time_elapsed`` (the offset of the rows the resumed run appends)."""
    segments = sorted(run_dir.glob("progress.*.csv"), key=lambda p: int(p.stem.split(".")[1]))
    live = run_dir / "progress.csv"
    if live.is_file():
        segments.append(live)
    elapsed = 0.0
    for path in segments:
        with open(path, newline="") as f:
            reader = csv.DictReader(f)
            fields, rows = reader.fieldnames or [], list(reader)
        kept = []
        for row in rows:
            try:
                if float(row.get("time/total_timesteps") or "nan") > num_timesteps:
                    continue
            except ValueError:
                continue
            kept.append(row)
            try:
                elapsed = max(elapsed, float(row.get("time/time_elapsed") or 0.0))
            except ValueError:
                pass
        if len(kept) != len(rows) or path == live:  # the live file always: the resumed run appends to whole lines
            from io import StringIO

            buf = StringIO()
            writer = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
            writer.writeheader()
            writer.writerows(kept)
            _atomic_text(path, buf.getvalue())
    return elapsed


def cut_logs_to_checkpoint(run_dir: str | os.PathLike, latest: dict[str, Any], n_envs: int) -> dict[str, Any]:
    """Cut the run's logs back to the checkpoint ``latest`` (see the module docstring).

    :return: ``{"clocks": {rank: t_start}, "time_offset": seconds}`` for :func:`restore_monitor_clocks` and
        :func:`make_logger`.
    """
    run_dir = Path(run_dir)
    clocks = _cut_monitors(run_dir / "monitor", latest, n_envs)
    offset = _cut_progress(run_dir, int(latest["num_timesteps"]))
    return {"clocks": clocks, "time_offset": offset}


def restore_monitor_clocks(venv: Any, clocks: dict[int, float]) -> None:
    """Give each env's Monitor its original ``t_start`` so the appended rows' ``t`` keeps growing."""
    for rank, t_start in clocks.items():
        if rank < venv.num_envs:
            with contextlib.suppress(AttributeError):
                venv.set_attr("t_start", t_start, indices=[rank])


def make_logger(run_dir: str | os.PathLike, verbose: int = 0, purge_step: int | None = None, time_offset: float = 0.0):
    """SB3 logger writing ``progress.csv`` + TensorBoard events (+ stdout) into ``run_dir``.

    After a resume (``purge_step`` given) the rows are appended to the kept ``progress.csv``, ``time_offset`` is
    added to ``time/time_elapsed`` so the column continues from them, and the one new TensorBoard event file hides
    the events at or after ``purge_step`` (those of the lost steps).
    """
    from stable_baselines3.common.logger import CSVOutputFormat, HumanOutputFormat, Logger, TensorBoardOutputFormat

    class _OffsetCSV(CSVOutputFormat):
        def __init__(self, filename: str, append: bool) -> None:
            if not (append and os.path.isfile(filename)):
                super().__init__(filename)
                return
            # SB3 opens with "w+" (emptying the file); open the kept rows for update instead, at their end, with
            # SB3's own attributes, so a new column still rewrites the header and pads the rows above
            self.file = open(filename, "r+")
            header = self.file.readline()
            self.keys: list[str] = next(csv.reader([header])) if header.strip() else []
            self.separator, self.quotechar = ",", '"'
            self.file.seek(0, os.SEEK_END)

        def write(self, key_values: dict[str, Any], key_excluded: dict[str, Any], step: int = 0) -> None:
            if time_offset and "time/time_elapsed" in key_values:
                key_values = {**key_values, "time/time_elapsed": key_values["time/time_elapsed"] + time_offset}
            super().write(key_values, key_excluded, step)

    class _TensorBoard(TensorBoardOutputFormat):
        def __init__(self, folder: str) -> None:
            if purge_step is None:
                super().__init__(folder)
                return
            from torch.utils.tensorboard import SummaryWriter  # one writer (one event file), purging the lost steps

            self.writer = SummaryWriter(log_dir=folder, purge_step=int(purge_step))
            self._is_closed = False

    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    formats = [_OffsetCSV(str(run_dir / "progress.csv"), append=purge_step is not None), _TensorBoard(str(run_dir))]
    if verbose:
        formats.append(HumanOutputFormat(sys.stdout))
    return Logger(str(run_dir), formats)
