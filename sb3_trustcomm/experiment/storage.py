"""Optuna storages, samplers and pruners for ``trustcomm tune`` and the campaign.

Storage (``--storage``): default an SQLite file ``<out>/study.db`` (embedded, nothing to start); a path ending in
``.log`` is a :class:`~optuna.storages.JournalStorage` file (several processes on one machine, NFS friendly); any
``dialect://`` URL is an RDB (PostgreSQL/MySQL for many machines) with heartbeats and retry of crashed trials. Studies
are created with ``load_if_exists=True`` so workers join and runs resume; ``optuna-dashboard <storage>`` reads them.
Each worker's TPE sampler gets ``seed + worker_id`` (worker id defaults to the process id), never one shared seed."""

from __future__ import annotations

import inspect
import os
import time
import warnings
from pathlib import Path
from typing import Any

from sb3_trustcomm.experiment.db_driver import check_rdb_driver
from sb3_trustcomm.experiment.study import StudyConfig

__all__ = ["STORAGE_FORMS", "create_study", "make_pruner", "make_sampler", "make_storage", "open_storage_read_only",
           "parse_storage"]  # fmt: skip

STORAGE_FORMS = "a .db/.sqlite/.sqlite3 SQLite file, a .log journal file, or an RDB URL (postgresql://..., sqlite:///...)"
"""What a storage string may be (every error about one names them)."""


# ------------------------------------------------------------------------------------------------------------ storage
def parse_storage(storage: Any, source: str = "command line", key: str = "--storage") -> tuple[str, str]:
    """The one parser of a storage string: ``("journal", path)``, ``("sqlite", path)`` or ``("rdb", url)``.

    :raises ConfigError: naming ``source``, ``key``, the value and :data:`STORAGE_FORMS` for anything else (a
        ``study.txt``, an empty string, a URL SQLAlchemy cannot parse or whose dialect it does not know).
    """
    from sb3_trustcomm.config import ConfigError

    if not isinstance(storage, str) or not storage.strip():
        raise ConfigError(source, key, storage, f"expected {STORAGE_FORMS}")
    if "://" in storage:
        from sqlalchemy.engine import make_url
        from sqlalchemy.exc import ArgumentError, NoSuchModuleError

        try:
            make_url(storage).get_dialect()
        except (ArgumentError, NoSuchModuleError, ValueError) as e:
            reason = f"not an RDB URL SQLAlchemy can use ({e}); expected {STORAGE_FORMS}"
            raise ConfigError(source, key, storage, reason) from None
        return "rdb", storage
    if storage.endswith(".log"):
        return "journal", storage
    if storage.endswith((".db", ".sqlite", ".sqlite3")):
        return "sqlite", storage
    raise ConfigError(source, key, storage, f"expected {STORAGE_FORMS}")


def open_storage_read_only(storage: str, source: str = "command line", key: str = "--storage") -> Any | None:
    """The Optuna storage of ``storage`` opened without writing anything: no folder, file, schema or study is
    created (``campaign status`` / ``report``). None when a file storage does not exist yet (no study in it)."""
    from optuna.storages import JournalStorage, RDBStorage
    from optuna.storages.journal import JournalFileBackend

    kind, target = parse_storage(storage, source, key)
    if kind == "journal":
        return JournalStorage(JournalFileBackend(target)) if Path(target).is_file() else None
    if kind == "sqlite":
        if not Path(target).is_file():
            return None
        target = f"sqlite:///{Path(target).resolve()}"
    if target.startswith("sqlite:///"):
        path = target[len("sqlite:///") :]
        if path and path != ":memory:" and not Path(path).is_file():
            return None
    import sqlalchemy

    from sb3_trustcomm.config import ConfigError

    try:
        engine = sqlalchemy.create_engine(target)
        try:  # optuna's own check writes its version row into an empty database: look first
            if not sqlalchemy.inspect(engine).has_table("version_info"):
                return None
        finally:
            engine.dispose()
    except (ImportError, sqlalchemy.exc.SQLAlchemyError) as e:  # no driver, server down, no such database
        reason = str(getattr(e, "orig", None) or e).strip().splitlines()[0]
        raise ConfigError(source, key, storage, f"cannot be read: {type(e).__name__}: {reason}") from None
    return RDBStorage(target, skip_table_creation=True)


def make_storage(storage: str | None, default_dir: str | os.PathLike = ".", source: str = "command line",
                 key: str = "--storage") -> Any:  # fmt: skip
    """Optuna storage from a CLI string (see the module docstring); None -> ``<default_dir>/study.db``. The string
    is checked by :func:`parse_storage` (``source``, ``key``: where it came from, for the error) before anything is
    created."""
    import optuna
    from optuna.storages import JournalStorage, RDBStorage

    try:  # optuna >= 4.9 (the older name is deprecated there)
        from optuna.storages import RetryHeartbeatStaleTrialCallback as Retry
    except ImportError:  # pragma: no cover - optuna < 4.9
        from optuna.storages import RetryFailedTrialCallback as Retry
    from optuna.storages.journal import JournalFileBackend

    if storage is None:
        Path(default_dir).mkdir(parents=True, exist_ok=True)
        storage = str(Path(default_dir) / "study.db")
    kind, storage = parse_storage(storage, source, key)
    if kind == "journal":
        Path(storage).parent.mkdir(parents=True, exist_ok=True)
        return JournalStorage(JournalFileBackend(storage))
    if kind == "sqlite":
        Path(storage).parent.mkdir(parents=True, exist_ok=True)
        storage = f"sqlite:///{Path(storage).resolve()}"
    check_rdb_driver(storage)  # a missing DB driver is one line, not a traceback after five retries
    kwargs: dict[str, Any] = {"engine_kwargs": {"connect_args": {"timeout": 60}}} if storage.startswith("sqlite") else {}
    params = inspect.signature(RDBStorage.__init__).parameters
    retry_kw = "heartbeat_stale_trial_callback" if "heartbeat_stale_trial_callback" in params else "failed_trial_callback"
    for attempt in range(5):  # two workers creating the schema of a fresh SQLite file at once may collide
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                return RDBStorage(
                    storage,
                    heartbeat_interval=60,
                    grace_period=180,
                    **{retry_kw: Retry(max_retry=1)},
                    **kwargs,
                )
        except Exception:  # sqlalchemy OperationalError / IntegrityError during concurrent schema creation
            if attempt == 4:
                raise
            time.sleep(0.5 + attempt)
    raise AssertionError("unreachable")  # pragma: no cover


def make_sampler(cfg: StudyConfig, worker_id: int | None) -> Any:
    """TPE (v5 defaults: multivariate, constant liar) or random, seeded ``seed + worker_id``."""
    import optuna

    wid = os.getpid() if worker_id is None else worker_id
    seed = int(cfg.seed) + int(wid)
    opts = {k: v for k, v in cfg.sampler.items() if k != "name"}
    if cfg.sampler.get("name", "tpe") == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    return optuna.samplers.TPESampler(seed=seed, **opts)


def make_pruner(cfg: StudyConfig) -> Any:
    """MedianPruner over the intermediate evaluations (warm-up: a third of them), or no pruning."""
    import optuna

    opts = {k: v for k, v in cfg.pruner.items() if k != "name"}
    if cfg.pruner.get("name", "median") == "none":
        return optuna.pruners.NopPruner()
    if "n_warmup_steps" not in opts and cfg.mode == "defence":
        budget = cfg.n_timesteps or 0
        opts["n_warmup_steps"] = budget // 3
    return optuna.pruners.MedianPruner(**opts)


def create_study(cfg: StudyConfig, out_dir: str | os.PathLike = "tuning_runs", worker_id: int | None = None) -> Any:
    """Create or join the study (``load_if_exists=True``), with this worker's sampler and the pruner."""
    import optuna

    storage = make_storage(cfg.storage, out_dir)
    for attempt in range(5):
        try:
            return optuna.create_study(
                study_name=cfg.study_name,
                storage=storage,
                sampler=make_sampler(cfg, worker_id),
                pruner=make_pruner(cfg),
                direction=cfg.direction,
                load_if_exists=True,
            )
        except Exception:  # concurrent creation by another worker
            if attempt == 4:
                raise
            time.sleep(0.5 + attempt)
    raise AssertionError("unreachable")  # pragma: no cover
