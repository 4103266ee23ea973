"""Bad input of every class gets a clear error naming the bad item (issue 10): schedules, actions, attack parameters,
duplicates, VecNormalize, cross-loading, callback typos, --help defaults."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml

from sb3_trustcomm.config import ConfigError, LinearDecay, parse_attack_spec, validate_entry
from sb3_trustcomm.experiment.cli import main

ROOT = Path(__file__).resolve().parent.parent
TOY = "TrustComm/CommRelay-v0"
SMALL = {"msg_dim": 4, "hidden_dim": 16, "latent_dim": 16, "critic_dim": 16}
ENTRY = {
    "policy": "TrustCommPolicy",
    "n_timesteps": 128.0,
    "n_envs": 1,
    "n_steps": 32,
    "batch_size": 32,
    "n_epochs": 1,
    "policy_kwargs": SMALL,
    "env_kwargs": {"config": {"n_agents": 3, "horizon": 8, "attackers": [0]}},
}


def _argparse_error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err


# ------------------------------------------------------------------------------------------------------- schedules
BAD_SCHEDULES = ["lin_0", "lin_-1", "lin_nan", "lin_inf", "lin_", "lin_abc", "lin_0.0", "exp_0.1", "0.001", 0, -1e-3]


@pytest.mark.parametrize("key", ["learning_rate", "clip_range", "clip_range_vf"])
@pytest.mark.parametrize("value", [*BAD_SCHEDULES, math.nan, math.inf])
def test_bad_schedule_values_name_key_and_value(key: str, value: object) -> None:
    with pytest.raises(ConfigError) as info:
        validate_entry({**ENTRY, key: value}, TOY, "cfg.yml", "ppo")
    assert info.value.key == f"{TOY}.{key}" and key in str(info.value) and repr(value) in str(info.value)


@pytest.mark.parametrize("value", ["lin_3e-4", "lin_1", 3e-4])
def test_good_schedules_pass(value: object) -> None:
    cfg = validate_entry({**ENTRY, "learning_rate": value}, TOY, "cfg.yml", "ppo")
    lr = cfg.algo_kwargs_resolved()["learning_rate"]
    assert (lr(1.0) if callable(lr) else lr) > 0


@pytest.mark.parametrize("value", [0, -1e-4, math.nan, lambda p: 0.0, lambda p: p * math.nan])
def test_algorithm_refuses_schedules_that_never_learn(value: object) -> None:
    from sb3_trustcomm import TrustCommPPO
    from sb3_trustcomm.envs.toy import CommRelayEnv

    with pytest.raises(ValueError, match="learning_rate"):
        TrustCommPPO("TrustCommPolicy", CommRelayEnv(), learning_rate=value, n_steps=16, batch_size=16, policy_kwargs=SMALL)


@pytest.mark.parametrize("initial", [0, -1.0, math.nan, math.inf])
def test_linear_schedule_refuses_bad_initial(initial: float) -> None:
    with pytest.raises(ValueError, match="initial"):
        LinearDecay(initial)


# --------------------------------------------------------------------------------------------------------- actions
BAD_ACTIONS = [1.7, math.nan, math.inf, 7, -1, 100]


def _centralised():
    import gymnasium as gym

    import sb3_trustcomm.envs  # noqa: F401

    env = gym.make("TrustComm/Intersection-v0").unwrapped
    env.reset(seed=0)
    return env


@pytest.mark.parametrize("bad", BAD_ACTIONS)
@pytest.mark.parametrize("agent", [0, 2])
def test_centralised_step_names_the_agent(bad: float, agent: int) -> None:
    env = _centralised()
    action = np.full(env.n_agents, 4.0)
    action[agent] = bad
    with pytest.raises(ValueError, match=rf"agent {agent}\b"):
        env.step(action)


def test_integral_floats_and_ints_step_identically() -> None:
    a, b = _centralised(), _centralised()
    obs_a = a.step(np.array([0, 1, 2, 4]))[0]
    obs_b = b.step(np.array([0.0, 1.0, 2.0, 4.0]))[0]
    for key in obs_a:
        np.testing.assert_array_equal(obs_a[key], obs_b[key])


@pytest.mark.parametrize("bad", [*BAD_ACTIONS, "3", None, [1, 2]])
def test_parallel_view_step_names_the_agent(bad: object) -> None:
    from sb3_trustcomm.envs.pettingzoo_env import ParallelView

    env = ParallelView("intersection")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="'agent_1'"):
        env.step({"agent_0": 4, "agent_1": bad})
    with pytest.raises(ValueError, match="agent_99"):
        env.step({"agent_99": 4})


@pytest.mark.parametrize("bad", BAD_ACTIONS)
def test_toy_env_and_action_type_name_the_agent(bad: float) -> None:
    from sb3_trustcomm.envs.toy import CommRelayEnv

    env = CommRelayEnv(config={"n_agents": 3})
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"agent 1\b"):
        env.step(np.array([0.0, bad, 0.0]))
    scenario = _centralised().scenario
    with pytest.raises(ValueError, match=r"agent 3\b"):
        scenario.action_type.act(np.array([4, 4, 4, bad]))


# ---------------------------------------------------------------------------------------------- attack parameters
@pytest.mark.parametrize(
    ("spec", "param"),
    [
        ("pgd:steps=0", "steps"),
        ("pgd:steps=-3", "steps"),
        ("pgd:steps=1.5", "steps"),
        ("pgd:epsilon=[1,2]", "epsilon"),
        ("pgd:epsilon=.nan", "epsilon"),
        ("pgd:epsilon=.inf", "epsilon"),
        ("pgd:beta=1.5", "beta"),
        ("pgd:alpha=-1", "alpha"),
        ("pgd:beta_reduce=median", "beta_reduce"),
        ("pgd:random_start=maybe", "random_start"),
        ("gaussian:sigma=-1", "sigma"),
        ("nan:fraction=0", "fraction"),
        ("huge:sign=x", "sign"),
        ("replay:delay=0", "delay"),
        ("pgd:epsilon", "epsilon"),
        ("pgd:epsiln=0.1", "epsiln"),
    ],
)
def test_bad_attack_parameters_are_argparse_errors(spec: str, param: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(ConfigError) as info:
        parse_attack_spec(spec, "--attack")
    assert param in str(info.value)
    err = _argparse_error(["evaluate", "nope.zip", "--attack", spec], capsys)
    assert param in err


# ------------------------------------------------------------------------------------------------------ duplicates
@pytest.mark.parametrize(
    ("extra", "flag"),
    [
        (["--seeds", "0", "0"], "--seeds"),
        (["--seeds", "1", "2", "1"], "--seeds"),
        (["--attackers", "1", "1"], "--attackers"),
        (["--attack", "gaussian:sigma=0.3", "--attack", "gaussian:sigma=0.3"], "--attack"),
    ],
)
def test_duplicates_are_refused(extra: list[str], flag: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model = tmp_path / "m.zip"
    model.write_bytes(b"not read: the duplicate is refused first")
    err = _argparse_error(["evaluate", str(model), "--env", TOY, *extra], capsys)
    assert flag in err and "repeated" in err


def test_duplicate_seeds_in_the_api() -> None:
    from sb3_trustcomm.evaluation import evaluate

    with pytest.raises(ValueError, match=r"repeats seed\(s\) \[0\]"):
        evaluate(object(), TOY, seeds=[0, 0])


@pytest.mark.parametrize("attackers", [[0, 0], [1, 2, 1]])
def test_duplicate_attackers_in_a_config(attackers: list[int]) -> None:
    entry = {**ENTRY, "env_kwargs": {"config": {"n_agents": 3, "attackers": attackers}}}
    with pytest.raises(ConfigError, match="duplicate attacker"):
        validate_entry(entry, TOY, "cfg.yml", "ppo")


# ----------------------------------------------------------------------------------------------------- VecNormalize
def _venv():
    from stable_baselines3.common.env_util import make_vec_env

    return make_vec_env(TOY, n_envs=1, seed=0, env_kwargs={"render_mode": None, "config": {"n_agents": 3, "attackers": [0]}})


@pytest.mark.parametrize("keys", [None, ["obs", "comm_mask"], ["attacker"], ["alive", "obs"]])
def test_unsafe_vec_normalize_is_refused_with_the_safe_form(keys: list[str] | None) -> None:
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_trustcomm import TrustCommPPO

    with pytest.raises(ValueError, match=r'norm_obs_keys=\["obs"\]') as info:
        TrustCommPPO("TrustCommPolicy", VecNormalize(_venv(), norm_obs_keys=keys), n_steps=16, batch_size=16)
    assert any(k in str(info.value) for k in ("comm_mask", "attacker", "alive"))
    model = TrustCommPPO("TrustCommPolicy", _venv(), n_steps=16, batch_size=16, policy_kwargs=SMALL)
    with pytest.raises(ValueError, match="norm_obs_keys"):
        model.set_env(VecNormalize(_venv(), norm_obs_keys=keys))


def test_safe_vec_normalize_keeps_labels_and_masks_binary() -> None:
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_trustcomm import TrustCommPPO

    env = VecNormalize(_venv(), norm_obs_keys=["obs"])
    model = TrustCommPPO("TrustCommPolicy", env, n_steps=16, batch_size=16, n_epochs=1, policy_kwargs=SMALL, seed=0)
    model.learn(32)
    obs = env.reset()
    for key in ("comm_mask", "alive", "attacker"):
        assert set(np.unique(obs[key])) <= {0.0, 1.0}, key
    assert obs["attacker"][0, 0] == 1.0


@pytest.mark.parametrize(
    ("value", "needle"),
    [
        (True, "norm_obs_keys: [obs]"),
        ("{'norm_obs': True}", "mapping"),
        ({"norm_reward": True}, "norm_obs_keys"),
        ({"norm_obs_keys": ["obs", "comm_mask"]}, "comm_mask"),
        ({"norm_obs_keys": ["obs"], "clip_ob": 5}, "clip_ob"),
    ],
)
def test_config_normalize_forms(value: object, needle: str) -> None:
    with pytest.raises(ConfigError) as info:
        validate_entry({**ENTRY, "normalize": value}, TOY, "cfg.yml", "ppo")
    assert "normalize" in info.value.key and needle in str(info.value)


def test_config_normalize_safe_form_trains_and_evaluates(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg_path = tmp_path / "trustcomm_ppo.yml"
    entry = {**ENTRY, "normalize": {"norm_obs_keys": ["obs"], "norm_reward": True}}
    cfg_path.write_text(yaml.safe_dump({TOY: entry}))
    run = tmp_path / "run"
    assert main(["train", "--env", TOY, "-c", str(cfg_path), "-n", "64", "--out", str(run), "--no-progress-bar"]) == 0
    assert (run / "vecnormalize.pkl").is_file() and list((run / "checkpoints").glob("*.vecnormalize.pkl"))
    out = tmp_path / "eval.json"
    assert main(["evaluate", str(run), "--n-episodes", "1", "--seeds", "0", "--attack", "pgd", "--out", str(out)]) == 0
    assert out.is_file()
    assert main(["render", str(run), "--max-steps", "3", "--png-only", "--out", str(tmp_path / "render")]) == 0
    assert list((tmp_path / "render").glob("*.png"))
    (run / "vecnormalize.pkl").write_bytes(b"\x80\x04truncated")
    with pytest.raises(SystemExit):
        main(["evaluate", str(run), "--n-episodes", "1", "--seeds", "0", "--out", str(out)])
    assert "vecnormalize.pkl" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------------- cross-loading
def test_plain_ppo_load_of_a_trustcomm_zip_warns_when_training(tmp_path: Path) -> None:
    from stable_baselines3 import PPO

    from sb3_trustcomm import TrustCommPPO

    env = _venv()
    TrustCommPPO("TrustCommPolicy", env, n_steps=16, batch_size=16, n_epochs=1, policy_kwargs=SMALL).save(tmp_path / "tc")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        TrustCommPPO.load(tmp_path / "tc.zip", env=env).learn(16)  # the right class: silent
    plain = PPO.load(tmp_path / "tc.zip", env=env)
    with pytest.warns(UserWarning, match=r"TrustCommPPO\.load"):
        plain.learn(16)


# ----------------------------------------------------------------------------------------------- callbacks in YAML
@pytest.mark.parametrize(
    ("callback", "needle"),
    [
        ("sb3_trustcomm.callbacks.AttackCallbak", "AttackCallback"),
        ("sb3_trustcomm.callbaks.AttackCallback", "sb3_trustcomm.callbaks"),
        ({"stable_baselines3.common.callbacks.CheckpointCallback": {"save_frq": 10}}, "save_freq"),
    ],
)
def test_callback_typos_fail_before_envs_are_built(callback: object, needle: str, monkeypatch: pytest.MonkeyPatch) -> None:
    from sb3_trustcomm.config import RunConfig

    def no_env(*args: object, **kwargs: object) -> None:
        raise AssertionError("an env was built before the config error")

    monkeypatch.setattr(RunConfig, "make_env", no_env)
    with pytest.raises(ConfigError) as info:
        validate_entry({**ENTRY, "callback": [callback]}, TOY, "cfg.yml", "ppo")
    assert "callback[0]" in info.value.key and needle in str(info.value)


# --------------------------------------------------------------------------------------------------------- packaging
def test_cli_help_shows_defaults(capsys: pytest.CaptureFixture[str]) -> None:
    for verb, needle in [("evaluate", "(default: 100)"), ("train", "(default: ppo)"), ("tune", "(default: 10)")]:
        with pytest.raises(SystemExit):
            main([verb, "--help"])
        assert needle in capsys.readouterr().out


def test_license_file_matches_setup_cfg() -> None:
    import configparser

    meta = configparser.ConfigParser()
    meta.read(ROOT / "setup.cfg")
    assert meta["metadata"]["license"] == "MIT"
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("MIT License") and "WITHOUT WARRANTY OF ANY KIND" in text
