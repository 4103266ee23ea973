"""``trustcomm demo`` on shipped checkpoints (issue 14 item 5): verifies the manifest, evaluates TrustComm and MAGIC
clean / PGD / adaptive PGD, writes the table's JSON, the curve, the GIF and the report; bad checkpoint sets are refused
by name before any evaluation."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sb3_trustcomm.config import ConfigError
from sb3_trustcomm.experiment.campaign.manifest import ManifestError
from sb3_trustcomm.experiment.cli import main

ROOT = Path(__file__).resolve().parents[1]
TOY = "TrustComm/CommRelay-v0"


@pytest.fixture(scope="module")
def shipped(tmp_path_factory) -> Path:
    """A checkpoint set with one tiny TrustComm and one tiny MAGIC model of the toy env."""
    tmp = tmp_path_factory.mktemp("demo")
    root = tmp / "checkpoints"
    for method in ("trustcomm", "magic"):
        run = tmp / method
        cfg = ROOT / "zoo_configs" / f"{method}_ppo.yml"
        assert main(["train", "--env", TOY, "--method", method, "-c", str(cfg), "-n", "64", "--out", str(run),
                     "--no-progress-bar", "-v", "0"]) == 0  # fmt: skip
        assert "git_commit" in json.loads((run / "run.json").read_text())  # provenance recorded at training time
        assert main(["checkpoints", "add", str(run), "--root", str(root)]) == 0
    return root


def test_demo_evaluates_both_shipped_methods_and_writes_every_output(shipped, tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--checkpoints", str(shipped), "--env", TOY, "--n-episodes", "2", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    # TrustComm: clean, PGD, adaptive PGD; MAGIC has no TrustNet, so no adaptive row
    assert sorted(summary["success"]) == sorted(
        ["TrustComm clean", "TrustComm PGD", "TrustComm adaptive PGD", "MAGIC clean", "MAGIC PGD"]
    )
    assert all(0.0 <= v <= 1.0 for v in summary["success"].values())
    for key in ("eval_trustcomm", "eval_magic", "learning_curve", "gif", "report"):
        assert Path(summary["outputs"][key]).is_file(), key
    magic = json.loads((out / "eval_magic.json").read_text())
    assert magic["method"] == "magic" and [r["label"] for r in magic["results"]] == ["MAGIC clean", "MAGIC PGD"]
    printed = capsys.readouterr().out
    assert "TrustComm adaptive PGD" in printed and "sha256 ok" in printed
    report = Path(summary["outputs"]["report"]).read_text()
    assert "| pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.0 |" in report and "| adaptive_pgd:epsilon=0.5 |" in report
    assert "{'name'" not in report and "'params'" not in report  # the attack as the CLI takes it, not a raw dict


def test_demo_refuses_a_corrupt_checkpoint_by_name_before_evaluating(shipped, tmp_path):
    import shutil

    root = tmp_path / "checkpoints"
    shutil.copytree(shipped, root)
    entry = next(e for e in json.loads((root / "manifest.json").read_text()) if e["method"] == "magic")
    with open(root / entry["path"], "ab") as f:
        f.write(b"tampered")
    from sb3_trustcomm.experiment.demo import run_demo

    with pytest.raises(ManifestError, match=r"model\.zip.*sha256"):
        run_demo(tmp_path / "out", checkpoints=root, env_id=TOY)
    assert not (tmp_path / "out").exists()


def test_demo_without_a_checkpoint_for_the_env_or_method_names_what_is_shipped(shipped, tmp_path):
    from sb3_trustcomm.experiment.demo import pick_checkpoints

    with pytest.raises(ConfigError, match=r"no 'trustcomm' checkpoint for 'TrustComm/Intersection-v1'.*CommRelay"):
        pick_checkpoints(shipped, "TrustComm/Intersection-v1")
    with pytest.raises(ConfigError, match="no 'ic3net' checkpoint"):
        pick_checkpoints(shipped, TOY, methods=("ic3net",))
    with pytest.raises(ConfigError, match=r"no shipped checkpoints here.*--train"):
        pick_checkpoints(tmp_path / "nowhere", TOY)


def test_demo_n_timesteps_without_train_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as info:
        main(["demo", "-n", "100"])
    assert info.value.code == 2 and "--train" in capsys.readouterr().err


def test_repository_ships_the_demo_checkpoints():
    """`make demo` needs TrustComm and MAGIC checkpoints of the demo scenario in checkpoints/ (sha256 verified)."""
    from sb3_trustcomm.experiment.demo import DEMO_ENV, pick_checkpoints

    picked = pick_checkpoints(ROOT / "checkpoints", DEMO_ENV)
    # the shipped Table I cells: the complete-graph variants (no learned-scheduler cell of the demo scenario is shipped)
    assert [e["method"] for e, _ in picked] == ["trustcomm_complete", "magic_complete"]
    assert all(e["timesteps"] >= 100_000 for e, _ in picked)


def test_demo_train_runs_the_from_scratch_miniature(tmp_path):
    """`trustcomm demo --train` (make demo-train): trains, evaluates clean and attacked, writes curve, GIF, summary."""
    out = tmp_path / "train_demo"
    assert main(["demo", "--train", "--env", TOY, "-n", "256", "--n-episodes", "1", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["env_id"] == TOY and summary["timesteps"] >= 256
    assert 0.0 <= summary["clean_success"] <= 1.0 and 0.0 <= summary["attacked_success"] <= 1.0
    for key in ("model", "eval", "learning_curve", "gif", "report"):
        assert Path(summary["outputs"][key]).exists(), key
