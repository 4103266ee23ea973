"""Run folders, resume and files (issue 10): lock and reuse refusal, logs cut back to the checkpoint on resume,
corrupt / truncated files, outputs checked before the work, evaluate of a zoo run folder and of a mixed-up folder."""

from __future__ import annotations

import csv
import json
import os
import shutil
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

from sb3_trustcomm.config import load_config
from sb3_trustcomm.experiment.cli import main, read_latest_checkpoint, train
from sb3_trustcomm.experiment.logs import read_progress
from sb3_trustcomm.experiment.run_folder import RunFolderError, run_folder_lock

TOY = "TrustComm/CommRelay-v0"
TINY = """
TrustComm/CommRelay-v0:
  policy: {policy}
  n_timesteps: !!float 512
  n_envs: 2
  n_steps: 64
  batch_size: 64
  n_epochs: 1
  policy_kwargs: {{msg_dim: 4, hidden_dim: 16, latent_dim: 16, critic_dim: 16}}
  env_kwargs:
    render_mode: null
    config: {{n_agents: 3, horizon: 8, attackers: [0]}}
"""


def _config(tmp_path: Path, policy: str = "TrustCommPolicy", name: str = "trustcomm_ppo.yml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(TINY.format(policy=policy)))
    return path


def _train(cfg: Path, out: Path, *extra: str) -> int:
    return main(["train", "--env", TOY, "-c", str(cfg), "-n", "128", "--out", str(out), "--no-progress-bar", *extra])


def _error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err


@pytest.fixture
def run(tmp_path: Path) -> Path:
    out = tmp_path / "run"
    assert _train(_config(tmp_path), out) == 0
    return out


# ------------------------------------------------------------------------------------------------------ run folder
def test_reusing_a_run_folder_needs_resume_or_force(run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    before = (run / "model.zip").read_bytes()
    err = _error(["train", "--env", TOY, "-c", str(_config(tmp_path)), "-n", "128", "--out", str(run)], capsys)
    assert str(run) in err and "--resume" in err and "--force" in err and "finished" in err
    assert (run / "model.zip").read_bytes() == before  # untouched
    assert _train(_config(tmp_path), run, "--force") == 0
    assert len(read_progress(run)["time/total_timesteps"]) == 1  # the old run's rows are gone, not mixed in
    assert not list(run.glob("progress.*.csv"))


def test_a_locked_run_folder_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "busy"
    with run_folder_lock(out):
        err = _error(["train", "--env", TOY, "-c", str(_config(tmp_path)), "-n", "128", "--out", str(out)], capsys)
        assert "in use" in err and f"pid {os.getpid()}" in err
    with run_folder_lock(out), pytest.raises(RunFolderError, match="in use"):
        train(load_config(_config(tmp_path), TOY), out, total_timesteps=64)


def test_resume_and_force_together_and_out_is_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _config(tmp_path)
    err = _error(["train", "--env", TOY, "-c", str(cfg), "--out", str(tmp_path), "--resume", "--force"], capsys)
    assert "--force" in err
    afile = tmp_path / "afile"
    afile.write_text("x")
    err = _error(["train", "--env", TOY, "-c", str(cfg), "-n", "128", "--out", str(afile)], capsys)
    assert str(afile) in err and "file" in err


# ----------------------------------------------------------------------------------------------------------- resume
class Crash(RuntimeError):
    pass


def _crash_at(at: int):
    from stable_baselines3.common.callbacks import BaseCallback

    class CrashCallback(BaseCallback):
        def _on_rollout_start(self) -> None:
            if self.model.num_timesteps >= at:
                raise Crash(at)

        def _on_step(self) -> bool:
            return True

    return CrashCallback()


def _monitor_rows(run: Path) -> dict[str, list[dict[str, str]]]:
    out = {}
    for path in sorted((run / "monitor").glob("*.monitor.csv")):
        with open(path) as f:
            f.readline()
            out[path.name] = list(csv.DictReader(f))
    return out


def test_resume_cuts_every_log_back_to_the_checkpoint(tmp_path: Path) -> None:
    cfg = load_config(_config(tmp_path), TOY)
    run = tmp_path / "run"
    with pytest.raises(Crash):  # checkpoint at 256, then 128 more steps played and logged, then the crash
        train(cfg, run, total_timesteps=512, checkpoint_freq=256, extra_callbacks=[_crash_at(384)])
    latest = read_latest_checkpoint(run / "checkpoints")
    assert latest["num_timesteps"] == 256
    at_checkpoint = latest["logs"]["monitor"]
    crashed = _monitor_rows(run)
    assert sum(len(r) for r in crashed.values()) > sum(at_checkpoint.values())  # episodes played after the checkpoint
    assert max(read_progress(run)["time/total_timesteps"]) == 384

    train(cfg, run, total_timesteps=512, checkpoint_freq=256, resume=True)
    resumed = _monitor_rows(run)
    for name, rows in resumed.items():
        kept = at_checkpoint[name]
        assert rows[:kept] == crashed[name][:kept]  # the trained-on episodes are kept as they were
        steps = sum(int(r["l"]) for r in rows)
        assert steps <= 512 // cfg.n_envs, f"{name} logs {steps} env steps, more than the run played"
        t = [float(r["t"]) for r in rows]
        assert t == sorted(t), f"{name}: time column jumps back"
    progress = read_progress(run)
    assert list(progress["time/total_timesteps"]) == [128, 256, 384, 512]
    elapsed = progress["time/time_elapsed"]
    assert np.all(np.diff(elapsed) >= 0), elapsed
    rows_384 = [
        row for p in run.glob("progress*.csv") for row in csv.DictReader(open(p)) if row["time/total_timesteps"] == "384"
    ]
    assert len(rows_384) == 1  # the lost segment's row is gone, only the resumed run's remains
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(run))  # every event file of the run; the resumed writer purged steps > 256
    events.Reload()
    steps = [e.step for e in events.Scalars("rollout/ep_rew_mean")]
    assert steps == sorted(set(steps)) and steps[-1] == 512, steps  # no step twice: the lost 384 is hidden
    # one log, appended: no progress.<k>.csv segment, and one event file per training process, none of them empty
    assert sorted(p.name for p in run.glob("progress*.csv")) == ["progress.csv"]
    files = sorted(run.glob("events.out.tfevents.*"))
    assert len(files) == 2
    for path in files:
        acc = EventAccumulator(str(path))
        acc.Reload()
        assert acc.Tags()["scalars"], f"{path.name} holds no scalar"


# ------------------------------------------------------------------------------------------------- corrupt files
def test_corrupt_run_json_and_latest_json(run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (run / "run.json").write_text('{"env_id": "TrustComm/Comm')  # truncated
    err = _error(["evaluate", str(run), "--n-episodes", "1", "--seeds", "0"], capsys)
    assert "run.json" in err and "corrupt" in err
    err = _error(["train", "--resume", "--out", str(run)], capsys)
    assert "run.json" in err
    (run / "run.json").write_text("[1, 2]")
    assert "run.json" in _error(["evaluate", str(run), "--n-episodes", "1"], capsys)


@pytest.mark.parametrize("content", ["{not json", '{"path": "ckpt_128_steps.zip"}', '{"num_timesteps": "x", "path": 3}'])
def test_corrupt_latest_json_on_resume(run: Path, content: str, capsys: pytest.CaptureFixture[str]) -> None:
    (run / "checkpoints" / "latest.json").write_text(content)
    err = _error(["train", "--resume", "--out", str(run)], capsys)
    assert "latest.json" in err and "corrupt" in err


@pytest.mark.parametrize("member", ["policy.pth", "data", "pytorch_variables.pth"])
def test_corrupt_member_inside_a_valid_zip(run: Path, member: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.zip"
    with zipfile.ZipFile(run / "model.zip") as src, zipfile.ZipFile(bad, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            dst.writestr(item, b"\x00garbage" * 7 if item.filename == member else data)
    err = _error(["evaluate", str(bad), "--env", TOY, "--n-episodes", "1", "--seeds", "0"], capsys)
    assert "bad.zip" in err


@pytest.mark.parametrize("content", ['{"results": [{"label": "clean", "succ', "", "[]", '{"results": [{"x": 1}]}'])
def test_truncated_eval_json_to_report(tmp_path: Path, content: str, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "eval.json"
    bad.write_text(content)
    err = _error(["report", str(bad), "--out", str(tmp_path / "rep")], capsys)
    assert "eval.json" in err


def test_report_lists_an_evaluation_once(run: Path, tmp_path: Path) -> None:
    assert main(["evaluate", str(run), "--n-episodes", "1", "--seeds", "0", "--attack", "gaussian"]) == 0
    assert main(["report", str(run), str(run / "eval.json"), "--out", str(tmp_path / "rep")]) == 0
    text = (tmp_path / "rep" / "report.md").read_text()
    assert text.count("gaussian") == 1


# --------------------------------------------------------------------------------------------- outputs before work
def test_outputs_are_checked_before_the_work(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    garbage = tmp_path / "m.zip"
    garbage.write_bytes(b"never loaded: --out is refused first")
    outdir = tmp_path / "adir"
    outdir.mkdir()
    err = _error(["evaluate", str(garbage), "--env", TOY, "--out", str(outdir)], capsys)
    assert "is a directory" in err and str(outdir) in err  # not "cannot load m.zip": nothing ran
    afile = tmp_path / "afile"
    afile.write_text("x")
    err = _error(["evaluate", str(garbage), "--env", TOY, "--out", str(afile / "eval.json")], capsys)
    assert str(afile) in err
    for verb in (["report", str(garbage)], ["render", str(garbage), "--env", TOY], ["tune"]):
        assert str(afile) in _error([*verb, "--out", str(afile)], capsys)


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="needs a non-root POSIX user")
def test_unwritable_out(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    locked = tmp_path / "ro"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        garbage = tmp_path / "m.zip"
        garbage.write_bytes(b"x")
        assert "not writable" in _error(["evaluate", str(garbage), "--env", TOY, "--out", str(locked / "e.json")], capsys)
    finally:
        locked.chmod(0o700)


# ------------------------------------------------------------------------------------------------- mixed-up folders
def test_evaluate_refuses_a_model_of_another_method(run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    other = tmp_path / "magic"
    assert _train(_config(tmp_path, "MagicPolicy", "magic_ppo.yml"), other) == 0
    shutil.copy(other / "model.zip", run / "model.zip")
    err = _error(["evaluate", str(run), "--n-episodes", "1", "--seeds", "0"], capsys)
    assert "MagicPolicy" in err and "'magic'" in err and "'trustcomm'" in err


def test_evaluate_records_the_model_method(run: Path) -> None:
    meta = json.loads((run / "run.json").read_text())
    (run / "run.json").write_text(json.dumps({k: v for k, v in meta.items() if k != "method"}))
    assert main(["evaluate", str(run), "--n-episodes", "1", "--seeds", "0", "--attack", "gaussian"]) == 0
    assert json.loads((run / "eval.json").read_text())["method"] == "trustcomm"


def test_a_resumed_logger_appends_to_progress_csv_and_a_new_column_pads_the_kept_rows(tmp_path: Path) -> None:
    from sb3_trustcomm.experiment.run_folder import make_logger

    (tmp_path / "progress.csv").write_text("time/total_timesteps,time/time_elapsed\n128,1.5\n256,3\n")
    logger = make_logger(tmp_path, purge_step=257, time_offset=3.0)
    logger.record("time/total_timesteps", 384)
    logger.record("time/time_elapsed", 1)
    logger.dump(384)
    logger.record("time/total_timesteps", 512)
    logger.record("time/time_elapsed", 2)
    logger.record("attack/enabled", 1.0)  # a column the kept rows do not have
    logger.dump(512)
    logger.close()
    rows = list(csv.DictReader(open(tmp_path / "progress.csv")))
    assert [r["time/total_timesteps"] for r in rows] == ["128", "256", "384", "512"]
    assert [float(r["time/time_elapsed"]) for r in rows] == [1.5, 3.0, 4.0, 5.0]  # continued from the kept rows
    assert [r["attack/enabled"] for r in rows] == ["", "", "", "1.0"]
    assert len(list(tmp_path.glob("events.out.tfevents.*"))) == 1  # one writer, no empty file beside it
