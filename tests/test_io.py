"""Atomic writes: a failure at any point leaves the previous file (or nothing) and no temporary files."""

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
