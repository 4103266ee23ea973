"""Zoo config loading and validation: every shipped file loads; each error kind names the file, key and value."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from sb3_trustcomm.config import (
    ConfigError,
    LinearDecay,
    load_config,
    load_zoo_file,
    parse_attack_spec,
    validate_file,
)

ZOO = Path(__file__).resolve().parent.parent / "zoo_configs"
TOY = "TrustComm/CommRelay-v0"

BASE = """
TrustComm/CommRelay-v0:
  policy: TrustCommPolicy
  n_timesteps: !!float 1e3
  n_envs: 2
  n_steps: 64
  batch_size: 64
  learning_rate: lin_3e-4
  policy_kwargs: {msg_dim: 8, eta_trust: 0.5}
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}
  callback:
    - sb3_trustcomm.callbacks.AttackCallback:
        start_timestep: 128
        attack: {name: pgd, epsilon: 0.5, alpha: 0.1, steps: 3, beta: 0.3}
"""


def write(tmp_path: Path, text: str, name: str = "trustcomm_ppo.yml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


@pytest.mark.parametrize(
    "name", ["trustcomm_ppo", "magic_ppo", "ic3net_ppo", "nocomm_ppo", "ame_ppo", "trustcomm_robust_ppo", "trustcomm_a2c"]
)
def test_shipped_zoo_files_validate(name: str) -> None:
    entries = validate_file(ZOO / f"{name}.yml")
    env_ids = {e.env_id for e in entries}
    assert {
        "TrustComm/Intersection-v0",
        "TrustComm/Intersection8-v0",
        "TrustComm/Highway-v0",
        "TrustComm/LaneMerge-v0",
    } <= env_ids
    method = name.rsplit("_", 1)[0]
    for e in entries:
        assert e.method == method
        assert e.learner == name.rsplit("_", 1)[1]
        assert e.attack_start == 4000 and e.attack is not None and e.attack.name == "pgd"


def test_every_scenario_times_method_has_an_entry() -> None:
    for method in ("trustcomm", "magic", "ic3net", "nocomm", "ame", "trustcomm_robust"):
        data = load_zoo_file(ZOO / f"{method}_ppo.yml")
        for env in ("Intersection-v0", "Intersection8-v0", "Highway-v0", "LaneMerge-v0"):
            assert f"TrustComm/{env}" in data


def test_load_base_entry(tmp_path: Path) -> None:
    cfg = load_config(write(tmp_path, BASE), TOY)
    assert cfg.n_timesteps == 1000 and cfg.n_envs == 2 and cfg.method == "trustcomm" and cfg.learner == "ppo"
    assert cfg.policy_kwargs == {"msg_dim": 8, "eta_trust": 0.5}
    assert cfg.attack.to_dict() == {"name": "pgd", "epsilon": 0.5, "alpha": 0.1, "steps": 3, "beta": 0.3}
    assert cfg.attack_start == 128
    lr = cfg.algo_kwargs_resolved()["learning_rate"]
    assert isinstance(lr, LinearDecay) and lr(0.5) == pytest.approx(1.5e-4)


@pytest.mark.parametrize(
    ("old", "new", "key", "value"),
    [
        ("  n_steps: 64\n", "  n_step: 64\n", "TrustComm/CommRelay-v0.n_step", "64"),  # unknown key (typo)
        ("  n_steps: 64\n", "  n_steps: lots\n", "TrustComm/CommRelay-v0.n_steps", "'lots'"),  # wrong type
        ("n_timesteps: !!float 1e3", "n_timesteps: 1e3", "TrustComm/CommRelay-v0.n_timesteps", "'1e3'"),  # YAML trap
        ("attackers: [0]", "attackers: 5", "attackers", "5"),  # more attackers than agents (count)
        ("attackers: [0]", "attackers: [0, 1, 2, 3, 3]", "attackers", "[0, 1, 2, 3, 3]"),
        ("attackers: [0]", "attackers: [7]", "attackers", "[7]"),  # index out of range
        ("epsilon: 0.5", "epsilon: -0.1", "attack.epsilon", "-0.1"),
        ("beta: 0.3", "beta: 1.5", "attack.beta", "1.5"),
        ("eta_trust: 0.5", "eta_trust: 1.2", "policy_kwargs.eta_trust", "1.2"),
        ("msg_dim: 8", "msg_dim: 8.5", "policy_kwargs.msg_dim", "8.5"),
        ("msg_dim: 8", "msg_dmi: 8", "policy_kwargs.msg_dmi", "8"),
        ("msg_dim: 8", "msg_dim: 8, gumbel_noise: gauss", "policy_kwargs.gumbel_noise", "'gauss'"),  # dataclass check
        ("msg_dim: 8", "msg_dim: 8, gumbel_tau: 0", "policy_kwargs.gumbel_tau", "0"),
        ("msg_dim: 8", "msg_dim: 8, sched_gradient: renorm", "policy_kwargs.sched_gradient", "'renorm'"),
        ("msg_dim: 8", "msg_dim: 8, sched_cost: -0.5", "policy_kwargs.sched_cost", "-0.5"),
        ("policy: TrustCommPolicy", "policy: GreatPolicy", "policy", "'GreatPolicy'"),
        ("name: pgd", "name: pgdd", "attack.name", "'pgdd'"),
        ("start_timestep: 128", "start_timestep: -1", "start_timestep", "-1"),
        ("  batch_size: 64\n", "  batch_size: 512\n", "batch_size", "512"),
        ("  n_envs: 2\n", "  n_envs: 2\n  seed: 3\n", "seed", "3"),
        ("  n_envs: 2\n", "  n_envs: 2\n  frame_stack: 4\n", "frame_stack", "4"),
        ("config: {n_agents: 4", "config: {n_agentz: 4", "config.n_agentz", "4"),
    ],
)
def test_errors_name_file_key_value(tmp_path: Path, old: str, new: str, key: str, value: str) -> None:
    assert old in BASE
    path = write(tmp_path, BASE.replace(old, new))
    with pytest.raises(ConfigError) as info:
        load_config(path, TOY)
    msg = str(info.value)
    assert str(path) in msg
    assert key in msg
    assert value in msg


def test_eta_trust_is_unknown_for_magic(tmp_path: Path) -> None:
    path = write(tmp_path, BASE.replace("policy: TrustCommPolicy", "policy: MagicPolicy"), "magic_ppo.yml")
    with pytest.raises(ConfigError, match=r"policy_kwargs\.eta_trust"):
        load_config(path, TOY)


def test_unknown_env_id(tmp_path: Path) -> None:
    path = write(tmp_path, BASE.replace("TrustComm/CommRelay-v0:", "TrustComm/Intersecton-v0:"))
    with pytest.raises(ConfigError, match=r"Intersecton-v0.*unknown env id.*Intersection-v0"):
        load_config(path, "TrustComm/Intersecton-v0")
    with pytest.raises(ConfigError, match="no entry for this env id"):
        load_config(path, TOY)


def test_file_and_yaml_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no such config file"):
        load_config(tmp_path / "missing.yml", TOY)
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(write(tmp_path, "a: [1, 2\n"), TOY)
    with pytest.raises(ConfigError, match="expected a mapping"):
        load_config(write(tmp_path, "- 1\n- 2\n"), TOY)


def test_a2c_rejects_ppo_only_keys(tmp_path: Path) -> None:
    path = write(tmp_path, BASE, "trustcomm_a2c.yml")
    with pytest.raises(ConfigError, match=r"batch_size.*unknown key for a2c"):
        load_config(path, TOY)


def test_parse_attack_spec_forms() -> None:
    assert parse_attack_spec("gaussian").to_dict() == {"name": "gaussian"}
    spec = parse_attack_spec("pgd:epsilon=0.2,steps=3,random_start=true")
    assert spec.params == {"epsilon": 0.2, "steps": 3, "random_start": True}
    assert spec.label() == "pgd(epsilon=0.2,steps=3,random_start=True)"
    assert parse_attack_spec("clean").build() is None
    with pytest.raises(ConfigError, match="unknown parameter"):
        parse_attack_spec("gaussian:epsilon=1")
    with pytest.raises(ConfigError, match="cannot parse"):
        parse_attack_spec("pgd:epsilon")
