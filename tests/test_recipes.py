"""Pretraining recipes (``recipe:`` in zoo entries) and the test episodes' disjointness from the stopping episodes."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import pytest
import yaml

from sb3_trustcomm.config import ConfigError, load_config, validate_entry
from sb3_trustcomm.config.recipes import RECIPES, apply_recipe
from sb3_trustcomm.evaluation.metrics import wilson_interval
from sb3_trustcomm.evaluation.seeding import derive_seed, episode_seeds, overlapping_episodes
from sb3_trustcomm.experiment.campaign.spec import load_spec

ENV = "TrustComm/Intersection-v1"
BASE = {
    "policy": "MagicPolicy",
    "n_timesteps": 1000,
    "backend": "batched",
    "policy_kwargs": {"graph": "learned", "msg_dim": 16},
    "env_kwargs": {"config": {"n_agents": 4, "attackers": [0]}},
}


def test_recipe_sets_learner_keys_and_entry_keys_win():
    cfg = validate_entry({**BASE, "recipe": "operating_point"}, ENV, "x_ppo.yml")
    assert cfg.algo_kwargs["n_epochs"] == 10 and cfg.algo_kwargs["batch_size"] == 1024
    assert cfg.n_envs == 64
    assert cfg.policy_kwargs == {"hidden_dim": 128, "latent_dim": 128, "critic_dim": 128, "graph": "learned", "msg_dim": 16}
    own = validate_entry(
        {**BASE, "recipe": "operating_point", "n_epochs": 3, "policy_kwargs": {"hidden_dim": 32}}, ENV, "x_ppo.yml"
    )
    assert (
        own.algo_kwargs["n_epochs"] == 3 and own.policy_kwargs["hidden_dim"] == 32 and own.policy_kwargs["latent_dim"] == 128
    )


def test_recipe_round_trips_through_the_saved_config(tmp_path):
    """A run's config.yml holds the expanded keys beside ``recipe``: reloading it gives the same RunConfig even if the
    recipe were redefined (the saved keys win)."""
    cfg = validate_entry({**BASE, "recipe": "operating_point"}, ENV, "x_ppo.yml")
    path = tmp_path / "config_ppo.yml"
    path.write_text(yaml.safe_dump({ENV: cfg.to_entry()}))
    again = load_config(path, ENV)
    assert again.algo_kwargs == cfg.algo_kwargs and again.policy_kwargs == cfg.policy_kwargs
    saved = yaml.safe_load(path.read_text())[ENV]
    assert saved["recipe"] == "operating_point" and saved["n_epochs"] == 10


def test_apply_recipe_leaves_its_input_alone_and_plain_entries_unchanged():
    entry = {**BASE, "recipe": "baseline"}
    before = copy.deepcopy(entry)
    apply_recipe(entry)
    assert entry == before
    assert apply_recipe(BASE) == BASE
    assert set(RECIPES) >= {"baseline", "operating_point"}


@pytest.mark.parametrize("bad", ["opp", 3, "operating-point"])
def test_unknown_recipe_names_the_key(bad):
    with pytest.raises(ConfigError, match=r"Intersection-v1\.recipe.*unknown recipe"):
        validate_entry({**BASE, "recipe": bad}, ENV, "x_ppo.yml")


def test_recipe_refused_for_a2c():
    with pytest.raises(ConfigError, match=r"recipe.*a2c"):
        validate_entry({**BASE, "recipe": "operating_point"}, ENV, "x_a2c.yml")


def test_shipped_base_configs_load_for_every_paper_scenario():
    for method in ("magic", "trustcomm", "ic3net", "nocomm"):
        for env_id in (
            "TrustComm/Intersection-v1",
            "TrustComm/LaneMerge-v2",
            "TrustComm/Highway-v2",
            "TrustComm/Intersection8-v1",
        ):
            cfg = load_config(f"experiments/operating_point/{method}_base.yml", env_id)
            assert cfg.algo_kwargs["n_epochs"] == RECIPES["operating_point"].n_epochs


# ------------------------------------------------------------------------------------------ episode disjointness
def test_episode_seeds_are_what_evaluate_plays():
    assert episode_seeds([3, 4], 5) == {derive_seed(b, i) for b in (3, 4) for i in range(5)}
    assert len(episode_seeds(range(20, 30), 50)) == 500  # no collisions among 500 test episodes


def test_overlap_found_when_a_test_block_is_a_stopping_block():
    assert overlapping_episodes([1000, 20], 10, [1000], 50) == episode_seeds([1000], 10)
    assert overlapping_episodes(list(range(20, 30)), 50, [1000, 1001, 1002, 1003], 50) == set()


def _spec(tmp_path, eval_seeds, test_seeds):
    text = f"""
name: t
out: {tmp_path / "out"}
seeds: [0]
methods: {{magic: {{config: zoo_configs/magic_ppo.yml}}}}
scenarios: {{TrustComm/Intersection-v1: {{ceiling: 1.0, stages: [pretrain]}}}}
pretrain: {{budget: 1000, eval_seeds: {eval_seeds}, eval_episodes: 20}}
evaluation: {{n_episodes: 10, seeds: {test_seeds}, attacks: [pgd]}}
"""
    path = tmp_path / "spec.yml"
    path.write_text(text)
    return path


def test_campaign_spec_refuses_test_episodes_shared_with_stopping(tmp_path):
    with pytest.raises(ConfigError, match=r"evaluation\.seeds.*pretrain\.eval_seeds"):
        load_spec(_spec(tmp_path, [1000, 5], [0, 5]))
    assert load_spec(_spec(tmp_path, [1000], [0, 1])).evaluation["seeds"] == [0, 1]


def test_shipped_specs_have_disjoint_test_episodes():
    import glob

    patterns = ["experiments/paper/*.yml", "experiments/paper_op/*.yml", "experiments/operating_point/*_*.yml"]
    for path in [p for pattern in patterns for p in glob.glob(pattern) if "name:" in Path(p).read_text()]:
        spec = load_spec(path)
        assert not overlapping_episodes(
            spec.evaluation["seeds"],
            spec.evaluation["n_episodes"],
            spec.pretrain["eval_seeds"],
            spec.pretrain["eval_episodes"],
        ), path


@pytest.mark.parametrize("name", ["intersection_v1", "lanemerge_v2", "highway_v2", "table2_intersection8_v1"])
def test_operating_point_paper_specs_check_and_use_the_recipe(name):
    """The paper grid at the operating point: every method's entry exists and trains with the operating-point recipe,
    and every condition is evaluated on at least 500 episodes."""
    from sb3_trustcomm.config.loading import load_config
    from sb3_trustcomm.experiment.campaign import check_spec

    spec = load_spec(f"experiments/paper_op/{name}.yml")
    check_spec(spec)
    assert spec.evaluation["n_episodes"] * len(spec.evaluation["seeds"]) >= 500
    for method, path in spec.methods.items():
        for scenario in spec.scenarios:
            entry = load_config(path, scenario.env_id).to_entry()
            assert entry.get("recipe") == "operating_point" and entry["n_epochs"] == 10, (method, scenario.env_id)


# ------------------------------------------------------------------------------------------------ intervals
def test_wilson_interval_known_values_and_edges():
    low, high = wilson_interval(500, 500)
    assert high == 1.0 and 0.99 < low < 0.9925  # 500 / 500 does not certify 100 %
    low, high = wilson_interval(0, 10)
    assert low == 0.0 and math.isclose(high, 0.2775, abs_tol=1e-3)
    low, high = wilson_interval(477, 500)  # the long MAGIC run's 95.4 %
    assert math.isclose(low, 0.932, abs_tol=1e-3) and math.isclose(high, 0.969, abs_tol=1e-3)
    for bad in [(1, 0), (-1, 5), (6, 5)]:
        with pytest.raises(ValueError):
            wilson_interval(*bad)


# ------------------------------------------------------------------------------------------------ learning
@pytest.mark.slow
def test_operating_point_recipe_beats_baseline_at_a_small_budget(tmp_path):
    """Same method (MAGIC, learned scheduler), env, seed and budget (16 rollouts of 64 worlds x 64 steps = 65,536
    steps) on the batched backend: the operating-point recipe's greedy clean success on 100 stopping-style episodes
    is above the baseline recipe's. Measured on this machine (one core): baseline ~0.35-0.45 rollout success at this
    budget, operating_point ~0.75-0.8 (``benchmarks/time_to_target.py``)."""
    import torch

    from sb3_trustcomm.config import load_zoo_file
    from sb3_trustcomm.experiment.training import train
    from sb3_trustcomm.experiment.tuning import success_under

    torch.set_num_threads(1)
    base = dict(load_zoo_file("experiments/operating_point/magic_base.yml")["default"])
    results = {}
    for recipe in ("baseline", "operating_point"):
        keys = set(RECIPES[recipe].entry()) - {"policy_kwargs"}
        entry = {k: v for k, v in base.items() if k not in keys}
        entry.update(recipe=recipe, n_timesteps=65_536, env_kwargs={"config": {"n_agents": 4, "attackers": [0]}})
        cfg = validate_entry(entry, ENV, "experiments/operating_point/magic_base.yml", "ppo")
        model = train(cfg, tmp_path / recipe, seed=0)
        results[recipe] = success_under(model, cfg, None, 50, (1000, 1001), n_envs=50)
    assert results["operating_point"] > results["baseline"] + 0.05, results


def test_anneal_recipe_decays_the_learning_rate_to_zero_over_the_run():
    """``operating_point_anneal``: operating_point's learner with rl-zoo's ``lin_1e-4`` (1e-4 at the start, 0 at the end)."""
    cfg = validate_entry({**BASE, "recipe": "operating_point_anneal"}, ENV, "x_ppo.yml")
    op = validate_entry({**BASE, "recipe": "operating_point"}, ENV, "x_ppo.yml")
    assert {k: v for k, v in cfg.algo_kwargs.items() if k != "learning_rate"} == {
        k: v for k, v in op.algo_kwargs.items() if k != "learning_rate"
    }
    assert cfg.policy_kwargs == op.policy_kwargs
    lr = cfg.algo_kwargs_resolved()["learning_rate"]
    assert math.isclose(lr(1.0), 1e-4) and math.isclose(lr(0.5), 5e-5) and lr(0.0) == 0.0


# ------------------------------------------------------------------------------------------------ time to target
def _time_to_target():
    import importlib.util

    spec = importlib.util.spec_from_file_location("time_to_target", Path("benchmarks/time_to_target.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _stage(folder: Path, evals, rows, init_from=None) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "ceiling.json").write_text(json.dumps({"evals": evals}))
    (folder / "progress.csv").write_text("time/total_timesteps,time/time_elapsed\n" + "".join(f"{n},{t}\n" for n, t in rows))
    (folder / "run.json").write_text(json.dumps({"init_from": init_from}))


def test_time_to_target_counts_a_warm_started_runs_first_stage(tmp_path):
    """A second stage reaching 99 % after 1e5 of its own steps, from a first stage that trained 8e5 steps in 400 s
    (10 s of which were its evaluations): 9e5 steps and 400 - 10 + 60 s to the target; without the first stage's
    curve beside its model the command refuses, naming the file, instead of printing the second stage alone."""
    ttt = _time_to_target()
    first = tmp_path / "eval"
    _stage(first, [{"timesteps": 800_000, "success": 0.96, "wall_s": 10.0}], [(400_000, 200.0), (800_000, 400.0)])
    for suffix in ("ceiling.json", "progress.csv"):
        (first / suffix).rename(tmp_path / f"cell.{suffix}")
    second = tmp_path / "second"
    evals = [{"timesteps": 100_000, "success": 0.99, "wall_s": 5.0}]
    _stage(second, evals, [(100_000, 60.0)], init_from=str(tmp_path / "cell.model.zip"))
    row = ttt.summarise("second", second)
    assert row["steps_0.99"] == 900_000 and row["wall_0.99"] == pytest.approx(450.0)
    assert "first stage 800,000 steps" in row["run"]
    alone = tmp_path / "alone"
    _stage(alone, evals, [(100_000, 60.0)])
    assert ttt.summarise("alone", alone)["steps_0.99"] == 100_000
    (tmp_path / "cell.progress.csv").unlink()
    with pytest.raises(SystemExit):
        ttt.main(["--runs", str(second)])


# ------------------------------------------------------------------------------------------- evaluate_cells.sh
def _fake_python(tmp_path: Path, fail: bool) -> Path:
    """A ``PY`` for evaluate_cells.sh: ``-m sb3_trustcomm evaluate ... --out X`` writes a stub result (or fails), and
    meanwhile replaces the cell's best model, as a cell still training would; anything else runs the real Python."""
    import sys

    fake = tmp_path / "py.sh"
    fake.write_text(f"""#!/usr/bin/env bash
if [ "$1" = "-m" ]; then
  out=""; model="$4"; prev=""
  for a in "$@"; do [ "$prev" = "--out" ] && out="$a"; prev="$a"; done
  echo newer > "$CELL/best_model.zip"; echo '{{"best": "newer"}}' > "$CELL/ceiling.json"
  {"exit 3" if fail else ""}
  printf '{{"model": "%s", "results": [], "evaluated": "%s"}}' "$model" "$(cat "$model")" > "$out"
  exit 0
fi
exec {sys.executable} "$@"
""")
    fake.chmod(0o755)
    return fake


@pytest.mark.parametrize("fail", [False, True])
def test_evaluate_cells_ships_the_snapshot_it_evaluated_and_nothing_on_failure(tmp_path, fail):
    import os
    import subprocess

    cell = tmp_path / "runs" / "TrustComm-Intersection-v1" / "magic" / "s0" / "pretrain"
    cell.mkdir(parents=True)
    (cell / "best_model.zip").write_text("evaluated\n")
    for name in ("ceiling.json", "progress.csv", "config.yml", "run.json"):
        (cell / name).write_text('{"best": "evaluated"}\n' if name == "ceiling.json" else "x\n")
    out = tmp_path / "eval"
    out.mkdir()
    (out / "Intersection-v1.magic.s0.model.zip").write_text("old\n")
    env = {**os.environ, "PY": str(_fake_python(tmp_path, fail)), "OUT": str(out), "CELL": str(cell)}
    run = subprocess.run(["bash", "experiments/operating_point/evaluate_cells.sh", str(cell)], env=env,
                         capture_output=True, text=True)  # fmt: skip
    tag = out / "Intersection-v1.magic.s0"
    assert not [p for p in out.iterdir() if p.name.startswith(".stage")]
    if fail:
        assert run.returncode != 0
        assert sorted(p.name for p in out.iterdir()) == ["Intersection-v1.magic.s0.model.zip"]
        assert (out / "Intersection-v1.magic.s0.model.zip").read_text() == "old\n"
        return
    assert run.returncode == 0, run.stderr
    result = json.loads(Path(f"{tag}.fresh500.json").read_text())
    assert result["evaluated"] == "evaluated" and result["model"] == f"{tag}.model.zip"
    assert Path(f"{tag}.model.zip").read_text() == "evaluated\n"  # not the best kept while it was evaluated
    assert json.loads(Path(f"{tag}.ceiling.json").read_text()) == {"best": "evaluated"}
