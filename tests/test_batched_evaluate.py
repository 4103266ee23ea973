"""Evaluation on the batched backend: the same episodes as on highway-env (``trustcomm evaluate --backend batched``)."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import sb3_trustcomm  # noqa: F401  (registers the ids)
from sb3_trustcomm.batched import make_single_world_env
from sb3_trustcomm.experiment.cli import main

ROOT = Path(__file__).resolve().parent.parent
MODEL = ROOT / "checkpoints/TrustComm-Intersection-v1/trustcomm_complete/s0/intersectionv1_trustcomm_s0"


@pytest.mark.parametrize(
    ("env_id", "steps"),
    [
        ("TrustComm/Intersection-v1", 6),
        ("TrustComm/Highway-v1", 6),
        ("TrustComm/LaneMerge-v1", 6),
        ("TrustComm/Intersection-v0", 0),
    ],
)
def test_mirrored_reset_starts_highway_envs_episode(env_id, steps):
    """Reset with seed s: the batched world holds highway-env's episode s (v0: its warm-up traffic too), and on the v1
    ids, which spawn nothing during an episode, random actions keep the two within 1e-5 of each other. (v0 spawns
    traffic every step from each backend's own generator, so its episodes share only their start.)"""
    config = {"attackers": 1}
    hw, bt = gym.make(env_id, config=config), make_single_world_env(env_id, config=config)
    for seed in (0, 3, 11):
        o_hw, _ = hw.reset(seed=seed)
        o_bt, _ = bt.reset(seed=seed)
        assert set(o_hw) == set(o_bt)
        for key in o_hw:
            np.testing.assert_allclose(o_bt[key], o_hw[key], rtol=0, atol=1e-6, err_msg=f"{key} seed {seed}")
        rng = np.random.default_rng(seed)
        for _ in range(steps):
            action = rng.integers(0, 7, size=hw.action_space.shape)
            o_hw, r_hw, te_hw, tr_hw, _ = hw.step(action)
            o_bt, r_bt, te_bt, tr_bt, _ = bt.step(action)
            np.testing.assert_allclose(o_bt["obs"], o_hw["obs"], rtol=0, atol=1e-5)
            assert (te_bt, tr_bt) == (te_hw, tr_hw) and abs(r_bt - r_hw) < 1e-6
            if te_hw or tr_hw:
                break
    other = make_single_world_env(env_id, config=config)  # a fresh env gives the same episode for the same seed
    np.testing.assert_array_equal(other.reset(seed=3)[0]["obs"], bt.reset(seed=3)[0]["obs"])


def test_cli_evaluate_on_both_backends_gives_the_same_episodes(tmp_path: Path):
    """The shipped TrustComm checkpoint, deterministic, clean and under PGD: identical block results on the two
    backends (the episodes start from the same states and the dynamics agree to ~1e-6 m)."""
    payloads = {}
    for backend in ("highway-env", "batched"):
        out = tmp_path / f"{backend}.json"
        argv = ["evaluate", str(MODEL), "--n-episodes", "3", "--seeds", "5", "--backend", backend, "--out", str(out)]
        assert main([*argv, "--attack", "pgd:epsilon=0.5,alpha=0.1,steps=2,beta=0.3"]) == 0
        payloads[backend] = json.loads(out.read_text())
    assert payloads["batched"]["backend"] == "batched" and payloads["highway-env"]["backend"] == "highway-env"
    for hw, bt in zip(payloads["highway-env"]["results"], payloads["batched"]["results"], strict=True):
        assert hw["attack_label"] == bt["attack_label"]
        assert bt["env_id"].endswith("[batched]")
        for key in ("success_rate_mean", "collision_rate_mean", "episode_length_mean"):
            assert bt[key] == pytest.approx(hw[key], abs=1e-9), key


def test_cli_evaluate_batched_rejects_an_id_it_does_not_simulate(capsys: pytest.CaptureFixture[str]):
    with pytest.raises(SystemExit) as info:
        main(["evaluate", str(MODEL / "model.zip"), "--env", "TrustComm/CommRelay-v0", "--backend", "batched"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "'TrustComm/CommRelay-v0' is not simulated by the batched backend" in err and "Traceback" not in err


def test_batched_env_spec_names_itself_and_refuses_other_env_kwargs():
    """``batched_env_spec``: the env constructor ``evaluate`` takes for the batched backend (what ``trustcomm evaluate
    --backend batched`` uses): named ``<id>[batched]``, highway-env's episodes, config only."""
    from sb3_trustcomm.batched import batched_env_spec
    from sb3_trustcomm.envs.config import ConfigError

    env_id, config = "TrustComm/Intersection-v1", {"attackers": 1}
    spec = batched_env_spec(env_id)
    assert spec.__name__ == f"{env_id}[batched]"
    hw = gym.make(env_id, config=config)
    np.testing.assert_allclose(spec(config=config).reset(seed=4)[0]["obs"], hw.reset(seed=4)[0]["obs"], atol=1e-6)
    with pytest.raises(ConfigError, match="render_mode"):
        spec(config=config, render_mode="rgb_array")
