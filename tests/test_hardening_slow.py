"""Real processes (issue 10, slow): two trainers on one --out, kill -9 then --resume with the logs cut back, a killed
tuning trial that must not count against --max-total-trials."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TOY = "TrustComm/CommRelay-v0"
TINY = """
TrustComm/CommRelay-v0:
  policy: TrustCommPolicy
  n_timesteps: !!float 4096
  n_envs: 2
  n_steps: 64
  batch_size: 64
  n_epochs: 1
  policy_kwargs: {msg_dim: 4, hidden_dim: 16, latent_dim: 16, critic_dim: 16}
  env_kwargs:
    render_mode: null
    config: {n_agents: 3, horizon: 8, attackers: [0]}
"""
CLI = [sys.executable, "-m", "sb3_trustcomm"]

pytestmark = pytest.mark.slow


@pytest.fixture
def tiny(tmp_path: Path) -> Path:
    path = tmp_path / "trustcomm_ppo.yml"
    path.write_text(textwrap.dedent(TINY))
    return path


def _wait(predicate, timeout: float = 180.0, what: str = "condition") -> None:
    deadline = time.time() + timeout
    while not predicate():
        if time.time() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.1)


def test_two_trainers_on_one_out(tmp_path: Path, tiny: Path) -> None:
    out = tmp_path / "run"
    cmd = [*CLI, "train", "--env", TOY, "-c", str(tiny), "-n", "1024", "--out", str(out), "--no-progress-bar"]
    procs = [subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    results = [(p.wait(timeout=600), p.stderr.read()) for p in procs]
    codes = sorted(rc for rc, _ in results)
    assert codes == [0, 2], results
    loser = next(err for rc, err in results if rc == 2)
    assert str(out) in loser and ("in use" in loser or "already holds a run" in loser) and "Traceback" not in loser
    with open(out / "progress.csv") as f:
        rows = list(csv.reader(f))
    assert len({len(r) for r in rows}) == 1  # one writer: no rows of mixed width
    from sb3_trustcomm import TrustCommPPO

    assert TrustCommPPO.load(out / "model.zip").num_timesteps == json.loads((out / "run.json").read_text())["n_timesteps"]


def _monitor_rows(run: Path) -> dict[str, list[dict[str, str]]]:
    out = {}
    for path in sorted((run / "monitor").glob("*.monitor.csv")):
        with open(path) as f:
            f.readline()
            out[path.name] = list(csv.DictReader(f))
    return out


def test_kill_then_resume_cuts_the_logs(tmp_path: Path, tiny: Path) -> None:
    from sb3_trustcomm.experiment.training import read_latest_checkpoint

    run = tmp_path / "run"
    cmd = [*CLI, "train", "--env", TOY, "-c", str(tiny), "-n", "4096", "--out", str(run), "--checkpoint-freq", "512"]
    proc = subprocess.Popen([*cmd, "--no-progress-bar"], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:

        def lost_episodes() -> bool:  # a checkpoint, then episodes played after it
            latest = read_latest_checkpoint(run / "checkpoints") if (run / "checkpoints").is_dir() else None
            if latest is None:
                return False
            rows = _monitor_rows(run)
            return sum(len(r) for r in rows.values()) > sum(latest["logs"]["monitor"].values()) + 4

        _wait(lost_episodes, what="a checkpoint followed by played episodes")
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    latest = read_latest_checkpoint(run / "checkpoints")
    assert latest["num_timesteps"] < 4096
    subprocess.run([*CLI, "train", "--resume", "--out", str(run), "--no-progress-bar"], cwd=ROOT, check=True)
    for name, rows in _monitor_rows(run).items():
        steps = sum(int(r["l"]) for r in rows)
        assert steps <= 4096 // 2, f"{name}: {steps} logged env steps > the 2048 each env played in the kept history"
        t = [float(r["t"]) for r in rows]
        assert t == sorted(t), f"{name}: the time column jumps back"
    from sb3_trustcomm.experiment.logs import read_progress

    steps = list(read_progress(run)["time/total_timesteps"])
    assert steps == sorted(set(steps)) and steps[-1] == 4096


@pytest.mark.parametrize("storage", ["study.log", "study.db"])
def test_killed_trial_fails_and_does_not_count(tmp_path: Path, storage: str) -> None:
    import optuna
    from optuna.trial import TrialState

    from sb3_trustcomm.experiment.storage import make_storage

    url = str(tmp_path / storage)
    base = [*CLI, "tune", "--env", TOY, "-n", "1024", "--n-eval-episodes", "1", "--n-evaluations", "2"]
    base += ["--storage", url, "--study-name", "s", "--out", str(tmp_path / "out")]
    first = subprocess.Popen([*base, "--n-trials", "5", "--worker-id", "0"], cwd=ROOT, stdout=subprocess.DEVNULL)

    def running() -> bool:
        if not Path(url).exists():
            return False
        try:
            study = optuna.load_study(study_name="s", storage=make_storage(url))
        except KeyError:
            return False
        return any(t.state == TrialState.RUNNING and "worker" in t.user_attrs for t in study.trials)

    try:
        _wait(running, what="a running trial")
        os.kill(first.pid, signal.SIGKILL)
    finally:
        first.wait()
    done = subprocess.run(
        [*base, "--n-trials", "5", "--worker-id", "1", "--max-total-trials", "2"], cwd=ROOT, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr[-3000:]
    study = optuna.load_study(study_name="s", storage=make_storage(url))
    states = [t.state for t in study.trials]
    killed = [t for t in study.trials if t.state == TrialState.FAIL]
    assert len(killed) >= 1 and all("dead" in t.user_attrs.get("fail_reason", "") for t in killed)
    assert sum(s in (TrialState.COMPLETE, TrialState.PRUNED) for s in states) == 2  # the killed trial did not count
    assert TrialState.RUNNING not in states
    assert any("retried_from" in t.user_attrs for t in study.trials)  # the killed trial's parameters were retried
    assert "[tune] trial" in done.stdout and (tmp_path / "out" / "trials.csv").is_file()
