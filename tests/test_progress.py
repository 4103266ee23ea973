"""Progress that works in a log file: ``train``, ``evaluate``, ``tune`` and ``campaign run`` print whole lines with a
rate and an ETA when their output is not a terminal (pytest's captured stdout is not one)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from sb3_trustcomm.experiment.cli import main
from sb3_trustcomm.experiment.progress import Rate, format_duration

ROOT = Path(__file__).resolve().parents[1]
TOY = "TrustComm/CommRelay-v0"
ETA = re.compile(r"ETA \d+:\d\d:\d\d")


def test_rate_eta_and_durations() -> None:
    now = [100.0]
    rate = Rate(1000, done=200, clock=lambda: now[0])  # a resumed job: 200 units were there before
    assert rate.eta_s(200) is None and "ETA ?" in rate.describe(200, "steps")
    now[0] = 110.0
    assert rate.per_s(400) == pytest.approx(20.0)  # only the units of this run count
    assert rate.eta_s(400) == pytest.approx(30.0)
    assert rate.describe(400, "steps") == "400/1000 steps (40.0%), 20 steps/s, elapsed 0:00:10, ETA 0:00:30"
    slow = Rate(10, clock=lambda: now[0])
    now[0] = 170.0
    assert slow.describe(1, "trials") == "1/10 trials (10.0%), 60 s per trial, elapsed 0:01:00, ETA 0:09:00"
    assert rate.eta_s(1000) == 0.0
    assert format_duration(3725) == "1:02:05" and format_duration(None) == "?" and format_duration(float("inf")) == "?"


@pytest.fixture(scope="module")
def toy_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("progress") / "run"
    assert main(["train", "--env", TOY, "-n", "256", "--out", str(out), "--no-progress-bar", "-v", "0"]) == 0
    return out


def test_train_prints_plain_progress_lines_without_a_terminal(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "run"
    assert main(["train", "--env", TOY, "-n", "256", "--out", str(out), "-v", "0"]) == 0  # default: bar only on a TTY
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("[train]")]
    assert len(lines) >= 5  # each tenth of the steps at least
    assert all("/256 steps" in ln and ETA.search(ln) for ln in lines)
    assert lines[-1].startswith("[train] 256/256 steps (100.0%)") and lines[-1].endswith("(end of training)")
    assert "steps/s" in lines[-1]


def test_evaluate_prints_progress_with_the_eta_of_every_condition(toy_run: Path, capsys: pytest.CaptureFixture) -> None:
    argv = ["evaluate", str(toy_run), "--n-episodes", "1", "--seeds", "0", "1", "--out", str(toy_run / "e.json")]
    assert main(argv) == 0
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("[evaluate]")]
    assert len(lines) == 4  # clean and the run's default attack, two seed blocks each
    assert all(ETA.search(ln) for ln in lines)
    assert "all: 2/4 episodes (50.0%)" in lines[1] and "all: 4/4 episodes (100.0%)" in lines[-1]


def test_tune_prints_one_line_per_trial_with_the_eta_of_the_worker(
    toy_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    from sb3_trustcomm.experiment.study import StudyConfig
    from sb3_trustcomm.experiment.tuning import run_study

    cfg = StudyConfig(study_name="attack", mode="attack", env_id=TOY, model=str(toy_run / "model.zip"),
                      attack={"name": "pgd", "epsilon": 0.5}, n_eval_episodes=1, eval_seeds=(0,),
                      search_space={"attack.steps": {"type": "int", "low": 1, "high": 2}})  # fmt: skip
    run_study(cfg, n_trials=2, worker_id=0, out_dir=tmp_path)
    lines = [ln for ln in capsys.readouterr().out.splitlines() if re.match(r"\[tune\] trial \d+ complete", ln)]
    assert len(lines) == 2 and all(ETA.search(ln) for ln in lines)
    assert "this worker: 1/2 trials (50.0%)" in lines[0] and "2/2 trials (100.0%)" in lines[1]


def test_campaign_run_prints_cells_done_with_an_eta(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    spec = {
        "name": "progress",
        "out": str(tmp_path / "out"),
        "scenarios": {TOY: {"ceiling": None, "stages": ["pretrain"]}},
        "methods": {"trustcomm": {"config": str(ROOT / "zoo_configs" / "trustcomm_ppo.yml")}},
        "seeds": [0],
        "hyperparams": {"n_envs": 2, "n_steps": 32, "batch_size": 64, "n_epochs": 1},
        "pretrain": {"budget": 128, "eval_freq": 128, "eval_episodes": 1, "eval_seeds": [100]},
        "checkpoint_freq": 64,
    }
    path = tmp_path / "spec.yml"
    path.write_text(yaml.safe_dump(spec))
    assert main(["campaign", "run", "--spec", str(path)]) == 0
    out = capsys.readouterr().out.splitlines()
    cells = [ln for ln in out if ln.startswith("[campaign]")]
    assert cells[0].startswith("[campaign] progress: 0/1 cells (0.0%)") and "1 open" in cells[0]
    assert cells[-1].startswith("[campaign] progress: 1/1 cells (100.0%)") and ETA.search(cells[-1])
    assert any(ln.startswith("[train] 128/128 steps") for ln in out)  # each cell's training prints its own lines
