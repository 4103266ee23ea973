"""rl-zoo shim: registration in the zoo's dicts, full policy_kwargs from the samplers, a short zoo training run."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import optuna
import pytest

ROOT = Path(__file__).resolve().parent.parent


def test_register_adds_algorithms_samplers_converters() -> None:
    import rl_zoo3.hyperparams_opt as hpo
    import rl_zoo3.utils as zoo_utils

    from sb3_trustcomm import TrustCommA2C, TrustCommPPO
    from sb3_trustcomm.experiment.zoo import ZOO_ALGOS, register

    names = register()
    assert set(names) == set(ZOO_ALGOS) and "trustcomm_ppo" in names and "nocomm_a2c" in names
    assert zoo_utils.ALGOS["trustcomm_ppo"] is TrustCommPPO and zoo_utils.ALGOS["magic_a2c"] is TrustCommA2C
    for name in names:
        assert name in hpo.HYPERPARAMS_SAMPLER and name in hpo.HYPERPARAMS_CONVERTER
    assert register() == names  # idempotent


def test_sampler_returns_complete_policy_kwargs() -> None:
    import rl_zoo3.hyperparams_opt as hpo

    from sb3_trustcomm.experiment.zoo import register

    register()
    trial = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0)).ask()
    params = hpo.HYPERPARAMS_SAMPLER["trustcomm_ppo"](trial, 7, 2, {})
    assert params["policy_kwargs"]["msg_dim"] == 16 and 0.05 <= params["policy_kwargs"]["eta_trust"] <= 0.95
    assert "net_arch" not in params["policy_kwargs"] and "tom_coef" in params
    converted = hpo.HYPERPARAMS_CONVERTER["trustcomm_ppo"](dict(trial.params))
    assert converted["policy_kwargs"] == params["policy_kwargs"] and converted["tom_coef"] == params["tom_coef"]
    magic = hpo.HYPERPARAMS_SAMPLER["magic_ppo"](optuna.create_study().ask(), 7, 2, {})
    assert "eta_trust" not in magic["policy_kwargs"]


@pytest.mark.slow
def test_zoo_trains_a_few_hundred_steps(tmp_path: Path) -> None:
    cmd = [sys.executable, "-m", "sb3_trustcomm.experiment.zoo", "--algo", "trustcomm_ppo", "--env", "TrustComm/CommRelay-v0"]
    cmd += ["-conf", str(ROOT / "zoo_configs" / "trustcomm_ppo.yml"), "-n", "300", "-f", str(tmp_path), "--eval-freq", "-1"]
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, timeout=300)
    run = tmp_path / "trustcomm_ppo" / "TrustComm-CommRelay-v0_1"
    assert (run / "TrustComm-CommRelay-v0.zip").is_file()
    assert (run / "TrustComm-CommRelay-v0" / "config.yml").is_file()
