"""Optuna plumbing: storages, per-worker seeds, deep param merge, study-config errors, two workers on one study."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import optuna
import pytest

from sb3_trustcomm.config import ConfigError
from sb3_trustcomm.experiment.storage import create_study, make_sampler, make_storage
from sb3_trustcomm.experiment.study import DEFAULT_SEARCH_SPACE, StudyConfig, apply_params, load_study_config, sample_params
from sb3_trustcomm.experiment.tuning import run_study

ROOT = Path(__file__).resolve().parent.parent


def test_storage_kinds(tmp_path: Path) -> None:
    assert isinstance(make_storage(None, tmp_path), optuna.storages.RDBStorage)
    assert (tmp_path / "study.db").is_file()
    assert isinstance(make_storage(str(tmp_path / "s.log")), optuna.storages.JournalStorage)
    assert isinstance(make_storage(f"sqlite:///{tmp_path / 'u.db'}"), optuna.storages.RDBStorage)
    with pytest.raises(ValueError, match=r"study\.txt"):
        make_storage(str(tmp_path / "study.txt"))


def test_worker_seeds_differ() -> None:
    cfg = StudyConfig(seed=7)
    a, b = make_sampler(cfg, 0), make_sampler(cfg, 1)
    assert isinstance(a, optuna.samplers.TPESampler)
    sa = optuna.create_study(sampler=a).ask().suggest_float("x", 0, 1)
    sb = optuna.create_study(sampler=b).ask().suggest_float("x", 0, 1)
    sa2 = optuna.create_study(sampler=make_sampler(cfg, 0)).ask().suggest_float("x", 0, 1)
    assert sa != sb and sa == sa2


def test_apply_params_is_a_deep_merge() -> None:
    entry = {
        "policy_kwargs": {"msg_dim": 16, "eta_trust": 0.5},
        "learning_rate": 3e-4,
        "callback": [
            {"sb3_trustcomm.callbacks.AttackCallback": {"start_timestep": 4000, "attack": {"name": "pgd", "beta": 0.3}}}
        ],
    }
    new, attack = apply_params(entry, {"policy_kwargs.eta_trust": 0.8, "learning_rate": 1e-3, "attack.beta": 0.6})
    assert new["policy_kwargs"] == {"msg_dim": 16, "eta_trust": 0.8}
    assert new["learning_rate"] == 1e-3 and attack == {"beta": 0.6}
    assert new["callback"][0]["sb3_trustcomm.callbacks.AttackCallback"]["attack"]["beta"] == 0.6
    assert entry["policy_kwargs"]["eta_trust"] == 0.5  # the input is untouched


def test_sample_params_names_are_dotted_keys() -> None:
    trial = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0)).ask()
    params = sample_params(trial, DEFAULT_SEARCH_SPACE)
    assert set(params) == set(DEFAULT_SEARCH_SPACE) == set(trial.params)
    assert 0.05 <= params["policy_kwargs.eta_trust"] <= 0.95


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("study_nam: x\n", "study_nam"),
        ("mode: offence\n", "offence"),
        ("mode: attack\n", "model"),
        ("search_space:\n  policy_kwargs.eta_trust: {type: float, low: 0.0, high: 1.5}\n", "eta_trust"),
        ("search_space:\n  learning_rate: {type: float, low: 0.0, high: 0.1, log: true}\n", "log scale"),
        ("search_space:\n  learning_rate: {type: normal}\n", "normal"),
        ("attack: {name: pgd, epsilon: -1}\n", "epsilon"),
        ("min_clean_success: 2\n", "min_clean_success"),
    ],
)
def test_study_config_errors(tmp_path: Path, text: str, needle: str) -> None:
    path = tmp_path / "study.yml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_study_config(path)
    assert str(path) in str(info.value) and needle in str(info.value)


def test_shipped_study_configs_load() -> None:
    for path in sorted((ROOT / "tuning").glob("*.yml")):
        cfg = load_study_config(path)
        assert cfg.study_name


def test_defence_trial_reports_and_records(tmp_path: Path) -> None:
    """One real (tiny) trial: trains on the toy env, reports intermediate values, records the guard attributes."""
    cfg = StudyConfig(
        study_name="tiny",
        env_id="TrustComm/CommRelay-v0",
        n_timesteps=256,
        n_evaluations=1,
        n_eval_episodes=1,
        attack={"name": "gaussian", "sigma": 0.5},
        storage=str(tmp_path / "s.log"),
        search_space={"policy_kwargs.eta_trust": {"type": "float", "low": 0.1, "high": 0.9}},
    )
    study = run_study(cfg, n_trials=1, worker_id=0, out_dir=tmp_path)
    [trial] = study.trials
    assert trial.state == optuna.trial.TrialState.COMPLETE
    assert trial.intermediate_values  # the pruner was fed
    assert set(trial.user_attrs) >= {"clean_success", "attacked_success", "guard_passed"}
    assert study.user_attrs["config"]["env_id"] == "TrustComm/CommRelay-v0"


WORKER = textwrap.dedent(
    """
    import sys
    from sb3_trustcomm.experiment.storage import create_study
    from sb3_trustcomm.experiment.study import DEFAULT_SEARCH_SPACE, StudyConfig, sample_params
    storage, worker = sys.argv[1], int(sys.argv[2])
    study = create_study(StudyConfig(study_name="two", storage=storage, seed=0), worker_id=worker)
    def objective(trial):
        p = sample_params(trial, DEFAULT_SEARCH_SPACE)
        for step in range(3):
            trial.report(p["policy_kwargs.eta_trust"] * step, step)
        return p["policy_kwargs.eta_trust"]
    study.optimize(objective, n_trials=2)
    """
)


@pytest.mark.parametrize("kind", [pytest.param("study.db", marks=pytest.mark.slow), "study.log"])
def test_two_worker_processes_share_one_study(tmp_path: Path, kind: str) -> None:
    storage = str(tmp_path / kind)
    procs = [
        subprocess.Popen([sys.executable, "-c", WORKER, storage, str(w)], cwd=ROOT, stderr=subprocess.PIPE, text=True)
        for w in (0, 1)
    ]
    for p in procs:
        _, err = p.communicate(timeout=120)
        assert p.returncode == 0, err
    study = optuna.load_study(study_name="two", storage=make_storage(storage))
    trials = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert len(trials) == 4
    assert len({t.params["policy_kwargs.eta_trust"] for t in trials}) == 4
    # resumable: creating it again loads it
    again = create_study(StudyConfig(study_name="two", storage=storage), worker_id=5)
    assert len(again.trials) == 4


@pytest.mark.slow
def test_two_cli_workers_full_trials(tmp_path: Path) -> None:
    """Two `trustcomm tune` processes, real (tiny) training trials, on one journal file."""
    storage = str(tmp_path / "study.log")
    cmd = [sys.executable, "-m", "sb3_trustcomm", "tune", "--study", str(ROOT / "tuning" / "trustcomm_commrelay.yml")]
    cmd += ["-n", "256", "--n-trials", "1", "--n-evaluations", "1", "--n-eval-episodes", "1", "--storage", storage]
    cmd += ["--study-name", "cli-two", "--out", str(tmp_path)]
    procs = [subprocess.Popen([*cmd, "--worker-id", str(w)], cwd=ROOT, stderr=subprocess.PIPE, text=True) for w in (0, 1)]
    for p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
    study = optuna.load_study(study_name="cli-two", storage=make_storage(storage))
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert len(done) == 2 and done[0].params != done[1].params


@pytest.fixture(scope="module")
def untrained_model_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_trustcomm import TrustCommPPO

    env = make_vec_env("TrustComm/CommRelay-v0", n_envs=1, env_kwargs={"render_mode": None, "config": {"attackers": [0]}})
    model = TrustCommPPO("TrustCommPolicy", env, n_steps=64, batch_size=64, seed=0)
    path = tmp_path_factory.mktemp("model") / "model.zip"
    model.save(path)
    return path


def test_attack_study_minimises_victim_success(tmp_path: Path, untrained_model_path: Path) -> None:
    cfg = StudyConfig(
        study_name="attack",
        mode="attack",
        env_id="TrustComm/CommRelay-v0",
        model=str(untrained_model_path),
        attack={"name": "pgd", "epsilon": 0.5},
        n_eval_episodes=1,
        eval_seeds=(0, 1),
        search_space={
            "attack.beta": {"type": "float", "low": 0.0, "high": 0.5},
            "attack.steps": {"type": "int", "low": 1, "high": 3},
        },
    )
    study = run_study(cfg, n_trials=2, worker_id=0, out_dir=tmp_path)
    assert study.direction == optuna.study.StudyDirection.MINIMIZE
    assert all(t.state == optuna.trial.TrialState.COMPLETE for t in study.trials)
    assert all(sorted(t.intermediate_values) == [0, 1] for t in study.trials)
    assert study.trials[0].user_attrs["attack"]["epsilon"] == 0.5
