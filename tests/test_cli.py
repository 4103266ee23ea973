"""`trustcomm` end to end on the toy env: train -> evaluate -> report, argparse errors, resume after an interruption."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from sb3_trustcomm.config import load_config
from sb3_trustcomm.evaluation import load_results
from sb3_trustcomm.experiment.cli import main, read_latest_checkpoint, train
from sb3_trustcomm.experiment.logs import read_progress

ROOT = Path(__file__).resolve().parent.parent
TOY = "TrustComm/CommRelay-v0"

# 2 envs x 64 steps = 128 timesteps per rollout; the attack switches at 256
TINY = """
TrustComm/CommRelay-v0:
  policy: TrustCommPolicy
  n_timesteps: !!float 512
  n_envs: 2
  n_steps: 64
  batch_size: 64
  n_epochs: 1
  tom_coef: 0.1
  trust_coef: 0.1
  recon_coef: 0.1
  policy_kwargs: {msg_dim: 4, hidden_dim: 16, latent_dim: 16, critic_dim: 16}
  env_kwargs:
    render_mode: null
    config: {n_agents: 3, horizon: 8, attackers: [0]}
  callback:
    - sb3_trustcomm.callbacks.AttackCallback:
        start_timestep: 256
        attack: {name: pgd, epsilon: 0.5, alpha: 0.2, steps: 2, beta: 0.0}
"""


@pytest.fixture
def tiny_config(tmp_path: Path) -> Path:
    path = tmp_path / "trustcomm_ppo.yml"
    path.write_text(textwrap.dedent(TINY))
    return path


def test_train_evaluate_report(tmp_path: Path, tiny_config: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run"
    args = ["train", "--env", TOY, "-c", str(tiny_config), "-n", "384", "--out", str(run), "--checkpoint-freq", "128"]
    assert main([*args, "--no-progress-bar"]) == 0
    assert (run / "model.zip").is_file() and (run / "progress.csv").is_file()
    assert list(run.glob("events.out.tfevents.*")), "TensorBoard events expected"
    meta = json.loads((run / "run.json").read_text())
    assert meta["env_id"] == TOY and meta["method"] == "trustcomm" and meta["attack_start"] == 256
    assert read_latest_checkpoint(run / "checkpoints")["num_timesteps"] == 384
    cols = read_progress(run)
    assert cols["attack/enabled"][-1] == 1.0 and cols["attack/enabled"][0] == 0.0

    out = tmp_path / "eval.json"
    assert (
        main(["evaluate", str(run), "--n-episodes", "2", "--seeds", "0", "--attack", "gaussian:sigma=0.3", "--out", str(out)])
        == 0
    )
    payload = json.loads(out.read_text())
    labels = [r["attack_label"] for r in payload["results"]]
    assert labels == ["clean", "gaussian(sigma=0.3)"]
    assert all(0.0 <= r["success_rate_mean"] <= 1.0 for r in payload["results"])
    assert "clean" in capsys.readouterr().out
    loaded = load_results(str(out))  # the library reads what the CLI wrote
    assert [r.label for r in loaded] == labels and loaded[1].attack["name"] == "gaussian"

    only_clean = tmp_path / "clean.json"  # clean always runs first: `--attack none` does not play it a second time
    assert main(["evaluate", str(run), "--n-episodes", "1", "--seeds", "0", "--attack", "none", "--out", str(only_clean)]) == 0
    assert [r["attack_label"] for r in json.loads(only_clean.read_text())["results"]] == ["clean"]

    report = tmp_path / "report"
    assert main(["report", str(run), str(out), "--out", str(report)]) == 0
    text = (report / "report.md").read_text()
    assert "gaussian:sigma=0.3" in text and "learning_curves_success.png" in text  # the --attack form
    assert (report / "learning_curves_success.png").stat().st_size > 1000


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["train", "--env", "TrustComm/Nowhere-v0"], "TrustComm/Nowhere-v0"),
        (["train", "--env", TOY, "-n", "-5"], "-5"),
        (["train", "--env", TOY, "--method", "magicc"], "magicc"),
        (["evaluate", "nope.zip", "--attack", "pgd:epsilon=-1"], "epsilon"),
        (["evaluate", "nope.zip", "--attack", "laser"], "laser"),
        (["evaluate", "nope.zip"], "nope.zip"),
        (["report", "does_not_exist.json"], "does_not_exist.json"),
    ],
)
def test_bad_input_is_an_argparse_error(argv: list[str], needle: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err


def test_config_error_is_an_argparse_error(tmp_path: Path, tiny_config: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad_ppo.yml"
    bad.write_text(tiny_config.read_text().replace("eta", "eta").replace("msg_dim: 4", "msg_dim: 4, eta_trust: 2.0"))
    with pytest.raises(SystemExit):
        main(["train", "--env", TOY, "-c", str(bad), "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert str(bad) in err and "policy_kwargs.eta_trust" in err and "2.0" in err


class Interrupt(RuntimeError):
    """Simulated crash."""


def _interrupter(at: int):
    from stable_baselines3.common.callbacks import BaseCallback

    class Crash(BaseCallback):
        def _on_rollout_start(self) -> None:  # runs after the checkpoint callback in the same hook
            if self.model.num_timesteps >= at:
                raise Interrupt(f"crash at {self.model.num_timesteps}")

        def _on_step(self) -> bool:
            return True

    return Crash()


def test_resume_after_interruption_reaches_the_same_total(tmp_path: Path, tiny_config: Path) -> None:
    cfg = load_config(tiny_config, TOY)
    run = tmp_path / "run"
    with pytest.raises(Interrupt):
        train(cfg, run, seed=0, total_timesteps=384, checkpoint_freq=128, extra_callbacks=[_interrupter(256)])
    latest = read_latest_checkpoint(run / "checkpoints")
    assert latest["num_timesteps"] == 256  # saved at the rollout boundary, before the crash
    assert not (run / "model.zip").exists()

    assert main(["train", "--resume", "--out", str(run), "--no-progress-bar"]) == 0
    from sb3_trustcomm.ppo_trustcomm import TrustCommPPO

    model = TrustCommPPO.load(run / "model.zip")
    assert model.num_timesteps == 384
    assert read_latest_checkpoint(run / "checkpoints")["num_timesteps"] == 384
    steps = read_progress(run)["time/total_timesteps"]
    assert list(steps) == [128, 256, 384]  # first segment + resumed segment, nothing lost or repeated
    import csv

    assert [r["time/total_timesteps"] for r in csv.DictReader(open(run / "progress.csv"))] == ["128", "256", "384"]
    assert not list(run.glob("progress.*.csv"))  # the resumed run appended to progress.csv
    assert read_progress(run)["attack/enabled"][-1] == 1.0  # the attack is re-attached after the reload
    import json

    from sb3_trustcomm.experiment.provenance import git_commit

    meta = json.loads((run / "run.json").read_text())
    assert meta["resumed"] == [{"from_timesteps": 256, "git_commit": git_commit()}]  # provenance of the 2nd segment
    assert main(["train", "--resume", "--out", str(run), "--no-progress-bar"]) == 0  # finished: a no-op, not a resume
    assert json.loads((run / "run.json").read_text())["resumed"] == meta["resumed"]


def test_resume_with_n_extends_a_finished_run_and_other_flags_are_refused(
    tmp_path: Path, tiny_config: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--resume -n N`` moves the run's target (recorded in run.json); resuming a finished run is a no-op, not a
    crash; a flag that would change the run, or a target below the last checkpoint, is an error naming it."""
    import json

    from sb3_trustcomm.ppo_trustcomm import TrustCommPPO

    cfg = load_config(tiny_config, TOY)
    run = tmp_path / "run"
    train(cfg, run, seed=0, total_timesteps=256, checkpoint_freq=128)
    assert main(["train", "--resume", "--out", str(run), "--no-progress-bar"]) == 0  # finished: nothing to learn
    assert TrustCommPPO.load(run / "model.zip").num_timesteps == 256
    assert main(["train", "--resume", "--out", str(run), "-n", "384", "--no-progress-bar"]) == 0
    assert TrustCommPPO.load(run / "model.zip").num_timesteps == 384
    assert json.loads((run / "run.json").read_text())["n_timesteps"] == 384
    assert list(read_progress(run)["time/total_timesteps"]) == [128, 256, 384]
    for extra, named in (
        (["-n", "128"], "below the run's last checkpoint"),
        (["--seed", "3"], "--seed"),
        (["-c", str(tiny_config)], "-c/--config"),
        (["--checkpoint-freq", "64"], "--checkpoint-freq"),
    ):
        with pytest.raises(SystemExit):
            main(["train", "--resume", "--out", str(run), *extra, "--no-progress-bar"])
        assert named in capsys.readouterr().err
    assert TrustCommPPO.load(run / "model.zip").num_timesteps == 384  # nothing was trained by the refused calls
    meta = json.loads((run / "run.json").read_text())
    (run / "run.json").write_text(json.dumps({**meta, "seed": 3}))  # a run of seed 3: an explicit --seed 0 changes it
    with pytest.raises(SystemExit):
        main(["train", "--resume", "--out", str(run), "--seed", "0", "--no-progress-bar"])
    assert "--seed" in capsys.readouterr().err
    assert main(["train", "--resume", "--out", str(run), "--seed", "3", "--no-progress-bar"]) == 0  # its own seed


@pytest.mark.slow
def test_resume_after_killing_the_process(tmp_path: Path, tiny_config: Path) -> None:
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "sb3_trustcomm", "train", "--env", TOY, "-c", str(tiny_config), "-n", "2048"]
    cmd += ["--out", str(run), "--checkpoint-freq", "128", "--no-progress-bar"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 120
        while read_latest_checkpoint(run / "checkpoints") is None and time.time() < deadline:
            time.sleep(0.2)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    first = read_latest_checkpoint(run / "checkpoints")["num_timesteps"]
    assert 0 < first < 2048
    subprocess.run([*cmd[:3], "train", "--resume", "--out", str(run), "--no-progress-bar"], cwd=ROOT, check=True)
    from sb3_trustcomm.ppo_trustcomm import TrustCommPPO

    assert TrustCommPPO.load(run / "model.zip").num_timesteps == 2048


def test_init_from_starts_a_new_run_from_pretrained_weights(tmp_path: Path, tiny_config: Path) -> None:
    """--init-from: the re-training phase starts from the pretrained weights with its own step counter (attack at 256)."""
    import torch

    from sb3_trustcomm import TrustCommPPO

    pre = tmp_path / "pre"
    base = ["train", "--env", TOY, "-c", str(tiny_config), "--no-progress-bar"]
    assert main([*base, "-n", "128", "--out", str(pre)]) == 0
    pretrained = TrustCommPPO.load(pre / "model.zip")

    # a 1e-12 learning rate keeps the weights where they started, so the start point is visible after training
    cfg_text = tiny_config.read_text().replace("n_epochs: 1", "n_epochs: 1\n  learning_rate: !!float 1e-12")
    frozen = tmp_path / "frozen.yml"
    frozen.write_text(cfg_text)
    retrain = tmp_path / "retrain"
    args = ["train", "--env", TOY, "-c", str(frozen), "-n", "384", "--out", str(retrain), "--init-from", str(pre)]
    assert main([*args, "--no-progress-bar"]) == 0
    meta = json.loads((retrain / "run.json").read_text())
    assert meta["init_from"] == str(pre / "model.zip")
    retrained = TrustCommPPO.load(retrain / "model.zip")
    assert retrained.num_timesteps == 384  # own counter: the attack switched at 256 of this run
    cols = read_progress(retrain)
    assert cols["attack/enabled"][0] == 0.0 and cols["attack/enabled"][-1] == 1.0
    for key, value in pretrained.policy.state_dict().items():
        assert torch.allclose(retrained.policy.state_dict()[key].float(), value.float(), atol=1e-8), key


def test_init_from_with_another_architecture_is_a_clear_error(
    tmp_path: Path, tiny_config: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pre = tmp_path / "pre"
    assert main(["train", "--env", TOY, "-c", str(tiny_config), "-n", "128", "--out", str(pre), "--no-progress-bar"]) == 0
    other = tmp_path / "other.yml"
    other.write_text(tiny_config.read_text().replace("msg_dim: 4", "msg_dim: 8"))
    with pytest.raises(SystemExit) as exc:
        main(["train", "--env", TOY, "-c", str(other), "-n", "128", "--out", str(tmp_path / "x"), "--init-from", str(pre)])
    assert exc.value.code == 2
    assert "--init-from" in capsys.readouterr().err


def test_init_from_missing_file_is_an_argparse_error(tmp_path: Path, tiny_config: Path) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["train", "--env", TOY, "-c", str(tiny_config), "--init-from", str(tmp_path / "nope.zip")])
    assert exc.value.code == 2


@pytest.mark.parametrize("content", [b"garbage", b"PK\x05\x06" + b"\x00" * 18])
def test_corrupt_model_file_is_an_argparse_error(tmp_path: Path, content: bytes, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.zip"
    bad.write_bytes(content)
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", str(bad), "--env", TOY, "--n-episodes", "1"])
    assert exc.value.code == 2
    assert "bad.zip" in capsys.readouterr().err
