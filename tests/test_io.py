"""Atomic writes: a failure at any point leaves the previous file (or nothing) and no temporary files; the files get
the mode a plain ``open`` gives (the umask for a new file, the old mode for a replaced one)."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

from sb3_trustcomm.io import atomic_open, atomic_save_model, atomic_write_json, atomic_write_text, to_jsonable


def _listing(path):
    return sorted(p.name for p in path.iterdir())


def test_write_json_roundtrip_and_strict_json(tmp_path):
    target = tmp_path / "sub" / "r.json"
    atomic_write_json(target, {"a": np.float32(0.5), "b": np.arange(3), "nan": math.nan, "inf": -math.inf, "t": (1, 2)})
    data = json.loads(target.read_text())
    assert data == {"a": 0.5, "b": [0, 1, 2], "nan": None, "inf": None, "t": [1, 2]}
    assert _listing(target.parent) == ["r.json"]


def test_unserialisable_object_leaves_previous_file_intact(tmp_path):
    target = tmp_path / "r.json"
    atomic_write_json(target, {"v": 1})
    with pytest.raises(TypeError, match="object"):
        atomic_write_json(target, {"v": object()})
    assert json.loads(target.read_text()) == {"v": 1}
    assert _listing(tmp_path) == ["r.json"]


def test_exception_while_writing_leaves_no_partial_file(tmp_path):
    target = tmp_path / "out.txt"
    with pytest.raises(RuntimeError, match="boom"), atomic_open(target) as f:
        f.write("half of the con")
        raise RuntimeError("boom")
    assert not target.exists()
    assert _listing(tmp_path) == []
    atomic_write_text(target, "old")
    with pytest.raises(RuntimeError, match="boom"), atomic_open(target) as f:
        f.write("new but partial")
        raise RuntimeError("boom")
    assert target.read_text() == "old"
    assert _listing(tmp_path) == ["out.txt"]


def test_failing_rename_keeps_old_content_and_cleans_up(tmp_path, monkeypatch):
    target = tmp_path / "out.txt"
    atomic_write_text(target, "old")

    def broken_replace(src, dst):
        raise OSError("disk on fire")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk on fire"):
        atomic_write_text(target, "new")
    monkeypatch.undo()
    assert target.read_text() == "old"
    assert _listing(tmp_path) == ["out.txt"]


def test_bad_mode_and_unknown_type():
    with pytest.raises(ValueError, match="mode='a'"), atomic_open("x.txt", "a"):
        pass
    with pytest.raises(TypeError, match="complex"):
        to_jsonable(1j)


def test_atomic_save_model_exact_path_and_loadable(tmp_path):
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", "CartPole-v1", n_steps=16, batch_size=16, device="cpu", seed=0)
    path = atomic_save_model(model, tmp_path / "ckpt")  # no ".zip" appended
    assert _listing(tmp_path) == ["ckpt"]
    loaded = PPO.load(path, device="cpu")
    obs = np.zeros(4, dtype=np.float32)
    assert loaded.predict(obs, deterministic=True)[0] == model.predict(obs, deterministic=True)[0]


@pytest.fixture
def umask():
    """Set the process umask for one test, restoring it afterwards."""
    old = os.umask(0o022)
    yield os.umask
    os.umask(old)


def test_new_files_respect_the_umask_and_replaced_files_keep_their_mode(tmp_path, umask):
    from sb3_trustcomm.io import atomic_write_bytes

    umask(0o022)
    assert oct(atomic_write_json(tmp_path / "a.json", {"x": 1}).stat().st_mode & 0o777) == "0o644"
    assert oct(atomic_write_bytes(tmp_path / "b.bin", b"1").stat().st_mode & 0o777) == "0o644"
    umask(0o077)
    assert oct(atomic_write_text(tmp_path / "c.txt", "1").stat().st_mode & 0o777) == "0o600"
    umask(0o002)
    assert oct(atomic_write_text(tmp_path / "d.txt", "1").stat().st_mode & 0o777) == "0o664"
    os.chmod(tmp_path / "a.json", 0o640)  # a replaced file keeps its mode, as with open(path, "w")
    assert oct(atomic_write_json(tmp_path / "a.json", {"x": 2}).stat().st_mode & 0o777) == "0o640"


def test_every_file_of_a_training_run_is_0644_under_umask_022(tmp_path, umask):
    """What ``trustcomm train`` writes (model, run.json, config, logs, monitor) has the same mode as SB3's own files."""
    from sb3_trustcomm.experiment.cli import main

    umask(0o022)
    out = tmp_path / "run"
    argv = ["train", "--env", "TrustComm/CommRelay-v0", "-n", "64", "--out", str(out), "--no-progress-bar", "-v", "0"]
    assert main(argv) == 0
    modes = {str(p.relative_to(out)): oct(p.stat().st_mode & 0o777) for p in out.rglob("*") if p.is_file()}
    assert "model.zip" in modes and "run.json" in modes
    assert {k: v for k, v in modes.items() if v != "0o644"} == {}
