"""Method keys and the communication graph (issue 28): ``trustcomm`` / ``magic`` are the paper's learned scheduler,
``trustcomm_complete`` / ``magic_complete`` their complete-graph ablations. A config's, a model's and a shipped cell's
method follows from policy + graph, and every name a user types must agree with it."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from sb3_trustcomm.config import GRAPH_VARIANTS, METHODS, ConfigError, base_method, load_config, method_of

ROOT = Path(__file__).resolve().parent.parent
TOY = "TrustComm/CommRelay-v0"


def test_method_follows_from_policy_and_graph() -> None:
    assert method_of("TrustCommPolicy") == method_of("TrustCommPolicy", "learned") == "trustcomm"
    assert method_of("TrustCommPolicy", "complete") == "trustcomm_complete"
    assert method_of("sb3_trustcomm.MagicPolicy", "complete") == "magic_complete"  # a dotted path too
    assert method_of("IC3NetPolicy", "complete") == "ic3net"  # no variant: the method is its own
    assert method_of("AMEPolicy", "complete") == "ame"
    for variant, (base, graph) in GRAPH_VARIANTS.items():
        assert METHODS[variant] == METHODS[base] and base_method(variant) == base and graph == "complete"
    assert base_method("trustcomm") == "trustcomm"


@pytest.mark.parametrize("method", ["trustcomm", "magic", "trustcomm_complete", "magic_complete"])
def test_each_method_has_a_zoo_file_whose_entries_are_that_method(method: str) -> None:
    path = ROOT / "zoo_configs" / f"{method}_ppo.yml"
    entries = [k for k in yaml.safe_load(path.read_text()) if not k.startswith("_")]
    assert {"TrustComm/Intersection-v1", "TrustComm/LaneMerge-v2", TOY} <= set(entries)
    for env_id in entries:
        cfg = load_config(path, env_id, "ppo")
        assert cfg.method == method, env_id
        assert cfg.policy_kwargs.get("graph", "learned") == ("complete" if method.endswith("_complete") else "learned")


def test_train_refuses_a_method_its_config_is_not_and_writes_nothing(tmp_path: Path) -> None:
    out = tmp_path / "run"
    done = subprocess.run(
        [sys.executable, "-m", "sb3_trustcomm", "train", "--env", TOY, "--method", "trustcomm",
         "-c", str(ROOT / "zoo_configs" / "trustcomm_complete_ppo.yml"), "--out", str(out), "-n", "64"],
        capture_output=True, text=True, cwd=ROOT,
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert "trustcomm_complete" in done.stderr and "Traceback" not in done.stderr
    assert not out.exists()


def test_a_campaign_key_that_is_not_its_configs_method_is_refused_by_name(tmp_path: Path) -> None:
    from sb3_trustcomm.experiment.campaign import check_spec, load_spec

    spec = {
        "name": "keys",
        "out": str(tmp_path / "out"),
        "scenarios": {TOY: {"ceiling": None}},
        "methods": {"magic": {"config": str(ROOT / "zoo_configs" / "magic_complete_ppo.yml")}},
        "seeds": [0],
        "pretrain": {"budget": 64, "eval_freq": 64, "eval_episodes": 1, "eval_seeds": [100]},
        "evaluation": {"n_episodes": 1, "seeds": [0], "attacks": ["gaussian"]},
    }
    path = tmp_path / "spec.yml"
    path.write_text(yaml.safe_dump(spec))
    with pytest.raises(ConfigError, match="magic_complete"):
        check_spec(load_spec(path))
    assert not (tmp_path / "out").exists()


def test_a_loaded_model_names_its_variant() -> None:
    from sb3_trustcomm import TrustCommPPO
    from sb3_trustcomm.envs.toy import CommRelayEnv
    from sb3_trustcomm.experiment.run_resolve import model_method

    env = CommRelayEnv({"n_agents": 3, "horizon": 8})
    kw = {"n_steps": 16, "batch_size": 16, "n_epochs": 1}
    assert model_method(TrustCommPPO("TrustCommPolicy", env, policy_kwargs={"graph": "complete"}, **kw)) == (
        "trustcomm_complete"
    )
    assert model_method(TrustCommPPO("MagicPolicy", env, **kw)) == "magic"
    assert model_method(TrustCommPPO("IC3NetPolicy", env, **kw)) == "ic3net"


def test_every_shipped_cell_is_keyed_by_the_method_of_its_config() -> None:
    """No complete-graph cell is shipped under the paper's name, and the folder, the manifest and the cell's records
    agree on the key."""
    manifest = json.loads((ROOT / "checkpoints" / "manifest.json").read_text())
    seen = set()
    for entry in manifest:
        folder = Path(entry["path"]).parts[1]
        config = next(f["path"] for f in entry["files"] if f["path"].endswith("config.yml"))
        [(_, zoo)] = yaml.safe_load((ROOT / "checkpoints" / config).read_text()).items()
        graph = (zoo.get("policy_kwargs") or {}).get("graph")
        assert entry["method"] == folder == method_of(zoo["policy"], graph), entry["path"]
        run = json.loads((ROOT / "checkpoints" / Path(entry["path"]).parent / "run.json").read_text())
        assert run["method"] == entry["method"], entry["path"]
        seen.add(entry["method"])
    assert {"trustcomm_complete", "magic_complete"} <= seen
