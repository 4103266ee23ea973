"""Tuning (issue 10): search-space typos before trial 0, per-trial progress and the trial logs / plots in --out,
duplicate evaluation seeds."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sb3_trustcomm.config import ConfigError
from sb3_trustcomm.experiment.study import StudyConfig
from sb3_trustcomm.experiment.tuning import run_study

TINY = {
    "study_name": "tiny",
    "env_id": "TrustComm/CommRelay-v0",
    "n_timesteps": 256,
    "n_evaluations": 1,
    "n_eval_episodes": 1,
    "attack": {"name": "gaussian", "sigma": 0.5},
}


@pytest.mark.parametrize(
    ("key", "spec"),
    [
        ("policy_kwargs.eta_trst", {"type": "float", "low": 0.1, "high": 0.9}),
        ("learning_rat", {"type": "float", "low": 1e-4, "high": 1e-3, "log": True}),
        ("attack.sigmaa", {"type": "float", "low": 0.1, "high": 0.9}),
        ("n_step", {"type": "int", "low": 16, "high": 64}),
        ("learning_rate", {"type": "categorical", "choices": ["lin_3e-4", "lin_0"]}),
    ],
)
def test_search_space_typos_fail_before_trial_0(tmp_path: Path, key: str, spec: dict) -> None:
    storage = tmp_path / "s.log"
    cfg = StudyConfig(**TINY, storage=str(storage), search_space={key: spec})
    with pytest.raises(ConfigError) as info:
        run_study(cfg, n_trials=1, worker_id=0, out_dir=tmp_path)
    assert info.value.key == f"search_space.{key}"
    assert not storage.exists()  # no study, no failed trial


def test_trials_print_progress_and_write_logs_and_plots(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    space = {"policy_kwargs.eta_trust": {"type": "float", "low": 0.1, "high": 0.9}}
    cfg = StudyConfig(**TINY, storage=str(tmp_path / "s.log"), search_space=space, sampler={"name": "random"})
    run_study(cfg, n_trials=2, worker_id=0, out_dir=tmp_path)
    out = capsys.readouterr().out
    assert "[tune] trial 0 COMPLETE" in out and "[tune] trial 1 COMPLETE" in out and "success under attack" in out
    rows = (tmp_path / "trials.csv").read_text().splitlines()
    assert rows[0].startswith("number,state,value") and "policy_kwargs.eta_trust" in rows[0] and len(rows) == 3
    records = [json.loads(line) for line in (tmp_path / "trials.jsonl").read_text().splitlines()]
    assert [r["number"] for r in records] == [0, 1] and all(r["intermediate"] for r in records)
    assert (tmp_path / "plots" / "optuna_history.png").stat().st_size > 1000


def test_duplicate_eval_seeds(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="repeats"):
        StudyConfig(**TINY, eval_seeds=(3, 3)).validate()
