"""Paths users take from SB3 / rl-zoo / TensorBoard (issue 10): zoo -optimize samples what is used under `trustcomm
tune`'s names, the zoo entry is validated before anything is built, enjoy / record_video / `trustcomm evaluate` on a
zoo run, TensorBoard run names carrying method and scenario."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import optuna
import pytest

from sb3_trustcomm.config import METHODS

ROOT = Path(__file__).resolve().parent.parent
TOY = "TrustComm/CommRelay-v0"


@pytest.mark.parametrize("method", sorted(METHODS))
def test_zoo_sampler_draws_only_used_params_under_tune_names(method: str) -> None:
    import rl_zoo3.hyperparams_opt as hpo

    from sb3_trustcomm.experiment.study import DEFAULT_SEARCH_SPACE
    from sb3_trustcomm.experiment.zoo import register, zoo_search_space

    register()
    trial = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0)).ask()
    params = hpo.HYPERPARAMS_SAMPLER[f"{method}_ppo"](trial, 7, 2, {})
    assert set(trial.params) == set(zoo_search_space(method)) <= set(DEFAULT_SEARCH_SPACE)
    assert not {"net_arch", "activation_fn", "eta_trust"} & set(trial.params)  # no dead or renamed parameters
    assert "learning_rate" in trial.params
    if method == "trustcomm":
        assert {"policy_kwargs.eta_trust", "tom_coef", "trust_coef"} <= set(trial.params)
        assert params["policy_kwargs"]["eta_trust"] == trial.params["policy_kwargs.eta_trust"]
    if method == "nocomm":
        assert not any(k.startswith("policy_kwargs.") for k in trial.params)
    assert hpo.HYPERPARAMS_CONVERTER[f"{method}_ppo"](dict(trial.params)) == params


@pytest.mark.parametrize(
    ("entry_patch", "needle"),
    [("  normalize: true\n", "normalize"), ("  n_step: 64\n", "n_step"), ("  learning_rate: lin_0\n", "learning_rate")],
)
def test_zoo_entry_is_validated_before_the_zoo_runs(tmp_path: Path, entry_patch: str, needle: str) -> None:
    from sb3_trustcomm.experiment.zoo import main

    text = (ROOT / "zoo_configs" / "trustcomm_ppo.yml").read_text()
    head, sep, rest = text.partition(f"{TOY}:\n")
    assert sep, "the shipped config has a CommRelay entry"
    conf = tmp_path / "bad.yml"
    conf.write_text(head + sep + entry_patch + rest)
    with pytest.raises(SystemExit) as info:
        main(["--algo", "trustcomm_ppo", "--env", TOY, "-conf", str(conf), "-f", str(tmp_path / "logs"), "-n", "64"])
    assert needle in str(info.value) and str(conf) in str(info.value)
    assert not (tmp_path / "logs").exists()  # nothing was built or written


def test_tensorboard_run_names_carry_method_and_scenario(tmp_path: Path) -> None:
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_trustcomm import TrustCommA2C, TrustCommPPO

    env = make_vec_env(TOY, n_envs=1, env_kwargs={"render_mode": None, "config": {"n_agents": 3}})
    small = {"msg_dim": 4, "hidden_dim": 16, "latent_dim": 16, "critic_dim": 16}
    TrustCommPPO(
        "MagicPolicy", env, n_steps=16, batch_size=16, n_epochs=1, policy_kwargs=small, tensorboard_log=str(tmp_path)
    ).learn(16)
    TrustCommA2C("TrustCommPolicy", env, n_steps=8, policy_kwargs=small, tensorboard_log=str(tmp_path)).learn(8)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["magic_ppo_TrustComm-CommRelay-v0_1", "trustcomm_a2c_TrustComm-CommRelay-v0_1"]


@pytest.mark.slow
def test_zoo_run_replays_with_enjoy_record_video_and_trustcomm_evaluate(tmp_path: Path) -> None:
    env_id = "TrustComm/Intersection-v0"
    zoo = [sys.executable, "-m", "sb3_trustcomm.experiment.zoo"]
    common = ["--algo", "trustcomm_ppo", "--env", env_id, "-f", str(tmp_path / "logs")]
    train = [*zoo, *common, "-conf", str(ROOT / "zoo_configs" / "trustcomm_ppo.yml"), "-n", "64", "--eval-freq", "-1"]
    train += ["--hyperparams", "n_envs:1", "n_steps:64", "batch_size:32", "n_epochs:1"]
    subprocess.run(train, cwd=ROOT, check=True, capture_output=True, timeout=600)
    run = tmp_path / "logs" / "trustcomm_ppo" / "TrustComm-Intersection-v0_1"
    assert (run / "TrustComm-Intersection-v0.zip").is_file()
    enjoy = subprocess.run([*zoo, "enjoy", *common, "-n", "30", "--no-render"], cwd=ROOT, capture_output=True, text=True)
    assert enjoy.returncode == 0, enjoy.stderr[-2000:]
    video = subprocess.run([*zoo, "record_video", *common, "-n", "20"], cwd=ROOT, capture_output=True, text=True)
    assert video.returncode == 0, video.stderr[-2000:]
    assert list(run.rglob("*.mp4")), "record_video wrote no video"
    out = tmp_path / "eval.json"
    cmd = [sys.executable, "-m", "sb3_trustcomm", "evaluate", str(run), "--n-episodes", "1", "--seeds", "0", "--out", str(out)]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    import json

    payload = json.loads(out.read_text())
    assert payload["env_id"] == env_id and payload["method"] == "trustcomm"
    assert payload["results"][0]["attack_label"] == "clean" and "[evaluate]" in done.stderr


# --------------------------------------------------------------------------------------------- SB3 conventions
@pytest.mark.parametrize("env_id", ["TrustComm/CommRelay-v0", "TrustComm/Intersection-v1", "TrustComm/LaneMerge-v2"])
def test_make_vec_env_with_sb3s_default_render_mode(env_id: str) -> None:
    """SB3's ``make_vec_env`` asks every env for ``render_mode="rgb_array"``; each env takes it and renders."""
    import numpy as np
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env(env_id, n_envs=1)
    try:
        venv.reset()
        frame = venv.render()
        assert isinstance(frame, np.ndarray) and frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    finally:
        venv.close()


def test_every_registered_env_constructor_takes_render_mode() -> None:
    import gymnasium as gym

    import sb3_trustcomm  # noqa: F401  (registers the ids)

    ids = sorted(i for i in gym.registry if i.startswith("TrustComm/"))
    assert "TrustComm/CommRelay-v0" in ids and len(ids) >= 10
    for env_id in ids:
        env = gym.make(env_id, render_mode="rgb_array")
        assert env.unwrapped.render_mode == "rgb_array"
        env.close()
    from sb3_trustcomm.envs.toy import CommRelayEnv

    with pytest.raises(ValueError, match=r"render_mode 'ansi'.*\['rgb_array'\]"):
        CommRelayEnv(render_mode="ansi")


def test_sb3_policy_kwargs_net_arch_and_activation_fn_map_onto_the_networks_keys() -> None:
    from stable_baselines3.common.env_util import make_vec_env
    from torch import nn

    from sb3_trustcomm import TrustCommPPO

    env = make_vec_env(TOY, n_envs=1)
    kwargs = {"net_arch": {"pi": [32], "vf": [48, 48]}, "activation_fn": nn.Tanh}
    model = TrustCommPPO("TrustCommPolicy", env, n_steps=64, batch_size=64, policy_kwargs=kwargs)
    cfg = model.policy.comm_config
    assert (cfg["activation"], cfg["latent_dim"], cfg["critic_dim"]) == ("tanh", 32, 48)
    assert model.policy.action_net.linear.in_features == 32 and model.policy.value_net.in_features == 48
    assert any(isinstance(m, nn.Tanh) for m in model.policy.modules()) and not any(
        isinstance(m, nn.ReLU) for m in model.policy.modules()
    )
    for bad, needle in [
        ({"net_arch": [64, 64]}, r"net_arch=\[64, 64\].*latent_dim / critic_dim"),
        ({"net_arch": {"pi": [64, 64]}}, r"actor is one layer.*latent_dim"),
        ({"activation_fn": nn.LeakyReLU}, r"activation_fn='LeakyReLU'.*activation: one of"),
        ({"activation_fn": nn.Tanh, "activation": "relu"}, "activation_fn means activation='tanh'"),
    ]:
        with pytest.raises(ValueError, match=needle):
            TrustCommPPO("TrustCommPolicy", env, n_steps=64, batch_size=64, policy_kwargs=bad)
    env.close()


def test_zoo_yaml_with_sb3_policy_kwargs_is_mapped_or_refused_by_key() -> None:
    from sb3_trustcomm.config import ConfigError
    from sb3_trustcomm.config.validation import validate_entry

    def entry(pk: dict) -> dict:
        return {"policy": "MagicPolicy", "n_timesteps": 64, "policy_kwargs": pk}

    cfg = validate_entry(entry({"activation_fn": "nn.ELU", "net_arch": {"vf": [16, 16]}}), TOY, "m.yml")
    assert cfg.policy_kwargs == {"activation": "elu", "critic_dim": 16}  # what config.yml records
    with pytest.raises(ConfigError, match=r"policy_kwargs\.net_arch.*latent_dim / critic_dim"):
        validate_entry(entry({"net_arch": [64, 64]}), TOY, "m.yml")
    with pytest.raises(ConfigError, match=r"policy_kwargs\.activation_fn='nn\.SiLU'"):
        validate_entry(entry({"activation_fn": "nn.SiLU"}), TOY, "m.yml")


SPAWN = """
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import SubprocVecEnv

if __name__ == "__main__":
    venv = make_vec_env(ENV, n_envs=2, vec_env_cls=SubprocVecEnv, vec_env_kwargs={"start_method": "spawn"})
    print(tuple(venv.reset()["obs"].shape))
    venv.close()
"""


@pytest.mark.slow
def test_spawn_subproc_vec_env_finds_the_ids_by_module_qualified_id(tmp_path: Path) -> None:
    """A spawned worker is a fresh interpreter: gymnasium >= 1.0 loads no plugins, so it finds the ids through
    gymnasium's ``module:id`` form, which imports ``sb3_trustcomm`` (and so registers them) in the worker."""
    script = tmp_path / "spawn.py"
    script.write_text(f'ENV = "sb3_trustcomm:{TOY}"\n' + SPAWN)
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"}
    done = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == "(2, 4, 12)"
