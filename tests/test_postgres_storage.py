"""PostgreSQL storage: a missing driver is one line; against a real throwaway server, two workers share one study.

The server test starts its own cluster (``initdb`` + ``pg_ctl``, trust auth, 127.0.0.1 on a free port) in a fresh
temporary folder and stops it afterwards. It runs where a PostgreSQL server binary is installed (``.ci/run`` installs
Debian's ``postgresql``) and psycopg 3 is importable (the ``postgres`` extra); elsewhere it is skipped with the reason.
As root, the server runs as the ``postgres`` user (PostgreSQL refuses to run as root).
"""

from __future__ import annotations

import glob
import multiprocessing
import os
import shutil
import socket
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import optuna
import pytest

from sb3_trustcomm.config import ConfigError
from sb3_trustcomm.experiment.db_driver import check_rdb_driver
from sb3_trustcomm.experiment.storage import make_storage

ROOT = Path(__file__).resolve().parent.parent


def _pg_bindir() -> Path | None:
    """The newest installed PostgreSQL server's bin folder (Debian layout first, then PATH)."""
    for d in sorted(glob.glob("/usr/lib/postgresql/*/bin"), key=lambda p: int(Path(p).parent.name), reverse=True):
        if (Path(d) / "initdb").is_file() and (Path(d) / "pg_ctl").is_file():
            return Path(d)
    found = shutil.which("initdb")
    return Path(found).resolve().parent if found and shutil.which("pg_ctl") else None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def postgres_url() -> Iterator[str]:
    """URL of a throwaway PostgreSQL cluster on 127.0.0.1, stopped and removed after the module."""
    bindir = _pg_bindir()
    if bindir is None:
        pytest.skip("no PostgreSQL server binary (initdb/pg_ctl) installed; Debian: apt-get install postgresql")
    pytest.importorskip("psycopg", reason="psycopg 3 not installed (pip install 'sb3-trustcomm[postgres]')")
    user: str | None = None
    if os.geteuid() == 0:
        try:
            import pwd

            pwd.getpwnam("postgres")
        except KeyError:
            pytest.skip("running as root and no 'postgres' user to run the server as")
        user = "postgres"
    base = Path(tempfile.mkdtemp(prefix="trustcomm-pg-"))
    if user:
        shutil.chown(base, user)
    data, log, port = base / "data", base / "server.log", _free_port()

    def pg(*args: str) -> None:
        subprocess.run([str(bindir / args[0]), *args[1:]], check=True, capture_output=True, timeout=120, user=user)

    try:
        pg("initdb", "-D", str(data), "-U", "postgres", "--auth=trust", "-E", "UTF8")
        opts = f"-c listen_addresses=127.0.0.1 -p {port} -k {base}"
        pg("pg_ctl", "-D", str(data), "-o", opts, "-l", str(log), "-w", "-t", "60", "start")
    except subprocess.CalledProcessError as exc:
        shutil.rmtree(base, ignore_errors=True)
        raise AssertionError(f"starting PostgreSQL failed: {exc.stderr}") from exc
    try:
        yield f"postgresql://postgres@127.0.0.1:{port}/postgres"
    finally:
        subprocess.run([str(bindir / "pg_ctl"), "-D", str(data), "-m", "fast", "-w", "stop"], capture_output=True,
                       timeout=120, user=user)  # fmt: skip
        shutil.rmtree(base, ignore_errors=True)


def _worker(storage: str, worker: int) -> None:
    """One tuning worker: joins the study and runs three trials (forked, so it skips re-importing torch)."""
    from sb3_trustcomm.experiment.storage import create_study
    from sb3_trustcomm.experiment.study import DEFAULT_SEARCH_SPACE, StudyConfig, sample_params

    study = create_study(StudyConfig(study_name="pg-two", storage=storage, seed=0), worker_id=worker)

    def objective(trial: optuna.Trial) -> float:
        p = sample_params(trial, DEFAULT_SEARCH_SPACE)
        for step in range(3):
            trial.report(p["policy_kwargs.eta_trust"] * step, step)
        return float(p["policy_kwargs.eta_trust"])

    study.optimize(objective, n_trials=3)


def test_missing_driver_is_one_line_naming_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "psycopg", None)  # import psycopg -> ImportError, as without the extra
    with pytest.raises(ConfigError) as info:
        make_storage("postgresql://me:secret@127.0.0.1:1/db")
    msg = str(info.value)
    assert "psycopg" in msg and "sb3-trustcomm[postgres]" in msg and "secret" not in msg and "\n" not in msg
    monkeypatch.setitem(sys.modules, "psycopg2", None)
    with pytest.raises(ConfigError, match="psycopg2-binary"):
        check_rdb_driver("postgresql+psycopg2://me@127.0.0.1/db")
    with pytest.raises(ConfigError, match="nosuchdb"):
        make_storage("nosuchdb://x/y")


def test_cli_missing_driver_exits_2_with_one_line(tmp_path: Path) -> None:
    code = "import sys; sys.modules['psycopg'] = None; from sb3_trustcomm.experiment.cli import main; main(sys.argv[1:])"
    cmd = [sys.executable, "-c", code, "tune", "--study", "trustcomm_commrelay", "--storage", "postgresql://u@127.0.0.1:1/d"]
    res = subprocess.run([*cmd, "--out", str(tmp_path / "t")], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr and "sb3-trustcomm[postgres]" in res.stderr


def test_two_workers_share_a_postgres_study(postgres_url: str) -> None:
    ctx = multiprocessing.get_context("fork")
    procs = [ctx.Process(target=_worker, args=(postgres_url, w)) for w in (0, 1)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(timeout=180)
        assert p.exitcode == 0
    study = optuna.load_study(study_name="pg-two", storage=make_storage(postgres_url))
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert len(done) == 6 and len(study.trials) == 6
    assert len({t.number for t in done}) == 6  # no trial number handed out twice
    assert len({t.params["policy_kwargs.eta_trust"] for t in done}) == 6  # per-worker seeds: no duplicated proposals
