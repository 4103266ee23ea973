"""experiments/robustness_matrix: the matrix script and the TrustNet hardening script on tiny toy runs."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

from sb3_trustcomm.experiment.cli import main as cli

ROOT = Path(__file__).resolve().parent.parent
TOY = "TrustComm/CommRelay-v0"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "experiments" / "robustness_matrix" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("runs")
    for method in ("trustcomm", "magic"):
        args = ["train", "--env", TOY, "--method", method, "-n", "128", "--out", str(base / method), "--no-progress-bar"]
        assert cli([*args, "-v", "0"]) == 0
    return base


def test_matrix_rows_na_cells_and_resume(runs, tmp_path, monkeypatch):
    run = _load("run")
    out = tmp_path / "mx"
    argv = ["--model", f"tc={runs / 'trustcomm'}", "--model", f"magic={runs / 'magic'}", "--attacks", "none", "pgd",
            "adaptive_pgd", "nan", "--epsilons", "0.5", "--n-episodes", "1", "--seeds", "0", "--out", str(out)]  # fmt: skip
    assert run.main(argv) == 0
    rows = json.loads((out / "matrix.json").read_text())["rows"]
    cells = {(r["method"], r["attack"], r["epsilon"]): r for r in rows}
    assert len(rows) == 2 * 4
    na = cells[("magic", "adaptive_pgd", 0.5)]
    assert "MagicPolicy" in na["error"] and "adaptive_pgd" in na["error"]
    tc = cells[("tc", "adaptive_pgd", 0.5)]
    assert 0.0 <= tc["success_mean"] <= 1.0 and tc["threat_model"] == "message" and tc["spec"]["epsilon"] == 0.5
    assert "| tc | adaptive_pgd | 0.50 | message |" in (out / "matrix.md").read_text()
    assert run.main([*argv, "--resume"]) == 0  # nothing left to do: same rows
    assert len(json.loads((out / "matrix.json").read_text())["rows"]) == len(rows)
    monkeypatch.setattr(sys, "argv", ["run.py"])
    with pytest.raises(ValueError, match="epsilon"):
        run.main([*argv[:-2], "--epsilons", "3", "--out", str(tmp_path / "bad")])


@pytest.mark.slow
def test_tom_threat_model_is_labelled(runs, tmp_path):
    run = _load("run")
    out = tmp_path / "tom"
    argv = ["--model", f"tc={runs / 'trustcomm'}", "--attacks", "mimic", "--epsilons", "0.3", "--threat-model", "tom",
            "--n-episodes", "1", "--seeds", "0", "--out", str(out)]  # fmt: skip
    assert run.main(argv) == 0
    (row,) = json.loads((out / "matrix.json").read_text())["rows"]
    assert row["attack"] == "mimic[tom]" and row["threat_model"] == "tom" and row["spec"]["threat_model"] == "tom"


@pytest.mark.slow
def test_hardening_changes_only_trustnet(runs, tmp_path, monkeypatch):
    import torch

    from sb3_trustcomm.experiment.training import load_model

    harden = _load("harden_trustnet")
    out = tmp_path / "hard"
    argv = ["harden_trustnet.py", "--run", str(runs / "trustcomm"), "--out", str(out), "--episodes", "1", "--rounds",
            "1", "--epsilons", "0.5", "--train-steps", "5"]  # fmt: skip
    monkeypatch.setattr(sys, "argv", argv)
    assert harden.main() == 0
    before = load_model(runs / "trustcomm" / "model.zip").policy.state_dict()
    after = load_model(out / "model.zip").policy.state_dict()
    changed = {k for k in before if not torch.equal(before[k], after[k])}
    assert changed and all(k.startswith("mlp_extractor.trust_net.") for k in changed)
    assert json.loads((out / "run.json").read_text())["hardening"]["rounds_done"] == 1
