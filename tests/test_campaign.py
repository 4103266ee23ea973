"""Campaign runner (issue 14): spec validation, cells, workers (one killed mid-cell), statistics, status."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from sb3_trustcomm.config import ConfigError
from sb3_trustcomm.experiment.campaign import load_spec
from sb3_trustcomm.experiment.campaign.stats import bootstrap_difference, mean_std
from sb3_trustcomm.experiment.campaign.worker import cell_states, format_status, open_study, run_worker, status

ROOT = Path(__file__).resolve().parents[1]
ZOO = str(ROOT / "zoo_configs" / "trustcomm_ppo.yml")
TOY = "TrustComm/CommRelay-v0"


def tiny_spec(tmp_path: Path, **changes) -> Path:
    """Two toy cells (trustcomm, seeds 0 and 1) of a few hundred steps; every stage."""
    spec = {
        "name": "tiny",
        "out": str(tmp_path / "out"),
        "scenarios": {TOY: {"ceiling": None}},
        "methods": {"trustcomm": {"config": ZOO}},
        "seeds": [0, 1],
        "hyperparams": {"n_envs": 2, "n_steps": 32, "batch_size": 64, "n_epochs": 1},
        "pretrain": {"budget": 384, "eval_freq": 128, "eval_episodes": 2, "eval_seeds": [100]},
        "evaluation": {"n_episodes": 2, "seeds": [0], "attacks": ["pgd:epsilon=0.5,steps=2", "gaussian"]},
        "retrain": {"n_timesteps": 128, "attack_start": 64, "attack": "pgd:epsilon=0.5,steps=2"},
        "checkpoint_freq": 64,
        "claim_grace_s": 1.0,
    }
    for key, value in changes.items():
        spec[key] = value
    path = tmp_path / "spec.yml"
    path.write_text(yaml.safe_dump(spec))
    return path


def _model_steps(path: Path) -> int:
    import zipfile

    with zipfile.ZipFile(path) as z:
        return int(json.loads(z.read("data"))["num_timesteps"])


# ------------------------------------------------------------------------------------------------------ validation
@pytest.mark.parametrize(
    ("change", "named"),
    [
        ({"methods": {"trustcom": {"config": ZOO}}}, "trustcom"),
        ({"evaluation": {"attacks": ["pgd", "gausian"]}}, "gausian"),
        ({"retrain": {"attack": "replayy"}}, "replayy"),
        ({"scenarios": {"TrustComm/Intersection": {}}}, "TrustComm/Intersection"),
        ({"pretrain": {"budget": 0}}, "pretrain.budget"),
        ({"seeds": [0, 0]}, "seeds"),
        ({"scenarios": {TOY: {"stages": ["zero_shot"]}}}, "stages"),
        ({"scenarios": {TOY: {"ceiling": 1.5}}}, "ceiling"),
        ({"hyperparms": {}}, "hyperparms"),
    ],
)
def test_bad_spec_is_a_config_error_naming_the_item(tmp_path, change, named):
    with pytest.raises(ConfigError, match=named):
        load_spec(tiny_spec(tmp_path, **change))


def test_unknown_scenario_or_missing_zoo_entry_fails_before_any_training(tmp_path):
    spec = load_spec(tiny_spec(tmp_path, scenarios={"TrustComm/Nowhere-v9": {}}))
    with pytest.raises(ConfigError, match="Nowhere-v9"):
        run_worker(spec)
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").rglob("cell.json"))
    zoo = tmp_path / "zoo.yml"
    zoo.write_text(yaml.safe_dump({"TrustComm/Intersection-v0": yaml.safe_load(Path(ZOO).read_text())[TOY]}))
    spec = load_spec(tiny_spec(tmp_path, methods={"trustcomm": {"config": str(zoo)}}))
    with pytest.raises(ConfigError, match="CommRelay-v0"):
        run_worker(spec)
    assert not any((tmp_path / "out").rglob("cell.json"))


def test_paper_spec_loads_and_names_only_known_methods_and_attacks():
    spec = load_spec(ROOT / "experiments" / "paper" / "campaign.yml")
    assert {c.method for c in spec.cells()} == {"trustcomm", "magic", "ic3net", "nocomm"}
    assert len(spec.seeds) == 5
    assert spec.retrain["n_timesteps"] == 200_000 and spec.retrain["attack_start"] == 4000
    assert any(sc.attackers == (1, 2, 3, 4, 5) for sc in spec.scenarios)
    import gymnasium as gym

    if all(sc.env_id in gym.registry for sc in spec.scenarios):  # v1 ids registered: the whole spec must check
        from sb3_trustcomm.experiment.campaign import check_spec

        check_spec(spec)


@pytest.mark.parametrize(
    "name",
    [
        "intersection_v1.yml",
        "lanemerge_v2.yml",
        "fig5_intersection_v1.yml",
        "fig5_lanemerge_v2.yml",
        "fig5_highway_v2.yml",
        "table2_intersection_v1.yml",
        "table2_intersection8_v1.yml",
        "highway_v2.yml",
    ],
)
def test_session_specs_check_before_any_training(name, monkeypatch):
    """The specs the RESULTS tables come from: every method, zoo entry, scenario and attack exists (and, for the
    re-training specs, every shipped checkpoint they start from, sha256 included)."""
    from sb3_trustcomm.experiment.campaign import check_spec

    monkeypatch.chdir(ROOT)  # the specs name repo-relative paths
    spec = load_spec(ROOT / "experiments" / "paper" / name)
    check_spec(spec)
    paper = {"trustcomm_complete", "magic_complete", "ic3net"}  # the shipped tables: complete-graph variants
    expected = {"table2_intersection8_v1.yml": paper | {"nocomm"}}.get(
        name, paper if name.startswith(("fig5", "table2")) else paper | {"nocomm", "ame"}
    )
    assert {c.method for c in spec.cells()} == expected


# ----------------------------------------------------------------------------------------------------- statistics
@pytest.mark.parametrize(
    ("change", "named"),
    [
        ({"attackers": [1, 9]}, "more attackers than the 8 agents"),  # Intersection8-v1's own team
        ({"hyperparams": {"env_kwargs": {"config": {"n_agents": 2}}}}, "more attackers than the 2 agents"),
        ({"hyperparams": {"backend": "batchd"}}, r"spec\.yml: hyperparams\.backend='batchd'"),
        ({"hyperparams": {"n_envs": "x"}}, r"spec\.yml: hyperparams\.n_envs='x'"),
    ],
)
def test_attacker_counts_and_hyperparams_are_checked_against_each_cell_before_training(tmp_path, change, named):
    """An attacker count above a cell's team would only fail in the zero-shot stage, after pretraining; a bad value
    the spec's ``hyperparams`` put into a zoo entry is named in the spec, not in the zoo file."""
    from sb3_trustcomm.experiment.campaign import check_spec

    zoo = str(ROOT / "experiments" / "intersection_zero_shot" / "magic_complete_ppo.yml")
    sc = {"ceiling": 1.0, "attackers": change.get("attackers", [1, 5]), "stages": ["pretrain", "zero_shot"]}
    spec = load_spec(
        tiny_spec(
            tmp_path,
            scenarios={"TrustComm/Intersection8-v1": sc},
            methods={"magic_complete": {"config": zoo}},
            hyperparams=change.get("hyperparams", {}),
        )
    )
    with pytest.raises(ConfigError, match=named):
        check_spec(spec)
    assert not (tmp_path / "out").exists()


def test_mean_std_and_bootstrap_interval():
    assert mean_std([0.5]) == (0.5, 0.0)
    m, s = mean_std([0.2, 0.4, float("nan")])
    assert m == pytest.approx(0.3) and s == pytest.approx(np.std([0.2, 0.4], ddof=1))
    far = bootstrap_difference([0.9, 0.92, 0.95, 0.91, 0.93], [0.4, 0.45, 0.5, 0.42, 0.47])
    assert far.low > 0 and far.called == "a>b"
    assert far.low <= far.diff <= far.high
    same = bootstrap_difference([0.5, 0.7, 0.6], [0.55, 0.65, 0.6])
    assert same.low < 0 < same.high and same.called is None
    assert bootstrap_difference([0.1], [0.9]).called is None  # one seed: never called
    rev = bootstrap_difference([0.4, 0.45, 0.5], [0.9, 0.92, 0.95])
    assert rev.called == "b>a"
    # the interval of the difference of means covers the truth at about the nominal rate
    rng = np.random.default_rng(1)
    hits = sum(
        (d := bootstrap_difference(rng.normal(0.6, 0.1, 8), rng.normal(0.5, 0.1, 8), n_boot=2000, seed=k)).low <= 0.1 <= d.high
        for k in range(200)
    )
    assert 0.85 <= hits / 200 <= 0.99


def test_success_trend_is_the_later_half_slope_in_points_per_1e5_steps():
    from sb3_trustcomm.experiment.campaign.stats import success_trend

    flat_then_rising = [{"timesteps": t, "success": 0.1 if t <= 2e5 else 0.1 + 0.05 * (t - 2e5) / 1e5}
                        for t in (1e5, 2e5, 3e5, 4e5, 5e5, 6e5)]  # fmt: skip
    assert success_trend(flat_then_rising) == pytest.approx(5.0)  # evaluations 4-6 only: +5 points per 1e5 steps
    assert success_trend(flat_then_rising, per_steps=1e6) == pytest.approx(50.0)
    falling = [{"timesteps": 1e5 * k, "success": 1 - 0.1 * k} for k in range(1, 6)]
    assert success_trend(falling) == pytest.approx(-10.0)
    assert success_trend(falling[:3]) is None and success_trend([]) is None  # too few evaluations for a slope


def test_pretrain_summary_table_over_seeds():
    from sb3_trustcomm.experiment.campaign.report import pretrain_summary_table

    def record(seed, slope, success, stopped_by="budget"):
        evals = [{"timesteps": 1e5 * k, "success": 0.01 * slope * k} for k in range(1, 7)]
        done = {"stopped_by": stopped_by, "kept": "last", "last_test_success": success, "evals": evals}
        return {"env": "E", "method": "magic", "seed": seed, "stage": "zero_shot", "results": [], "pretrain": done}

    records = [record(0, 2.0, 0.5), record(1, 4.0, 0.7), record(2, 6.0, 0.9, "ceiling"), record(2, 6.0, 0.9, "ceiling")]
    row = pretrain_summary_table(records).splitlines()[2]  # a seed listed twice (two stages) counts once
    assert row == "| E | magic | 3 | 2 / 3 | 70.0 ± 20.0 | +4.0 ± 2.0 |"
    assert pretrain_summary_table([{**records[0], "pretrain": None}]) == ""


# ------------------------------------------------------------------------------------------------------ one worker
@pytest.fixture(scope="module")
def toy_campaign(tmp_path_factory):
    """One toy cell, every stage, run by one in-process worker; the ceiling target (0.03 - 0.03 = 0) is reached at
    the first evaluation (128 steps), so pretraining ends by the ceiling, not the budget."""
    tmp = tmp_path_factory.mktemp("campaign")
    spec = load_spec(tiny_spec(tmp, seeds=[0], scenarios={TOY: {"ceiling": 0.03}}))
    counts = run_worker(spec, wait=False, log=lambda *_: None)
    return spec, counts


def test_ceiling_stops_pretraining_and_the_table_says_so(toy_campaign):
    spec, counts = toy_campaign
    assert counts == {"done": 1}
    cell_dir = spec.cell_dir(spec.cells()[0])
    done = json.loads((cell_dir / "pretrain" / "done.json").read_text())
    assert done["stopped_by"] == "ceiling" and done["stopped_at"] == 128
    assert done["num_timesteps"] < spec.pretrain["budget"]
    assert _model_steps(cell_dir / "retrain" / "model.zip") == spec.retrain["n_timesteps"]
    from sb3_trustcomm.experiment.campaign.report import collect_cells, markdown_report

    text = markdown_report(collect_cells(spec))
    assert "| ceiling |" in text and "Table I, zero-shot" in text and "after adversarial re-training" in text
    st = status(spec)
    assert st["counts"] == {"done": 1} and "done 1 / running 0" in format_status(st)
    # a second worker finds nothing to do and trains nothing
    assert run_worker(spec, wait=False, log=lambda *_: None) == {"done": 1}
    assert json.loads((cell_dir / "cell.json").read_text())["segments"] == 1


def test_keep_best_ships_the_best_evaluated_model_and_keeps_the_last(tmp_path):
    """``pretrain.keep: best``: model.zip is the model of the best pretraining evaluation (the first of equal ones),
    the last one stays as last_model.zip, done.json and the report say which; finishing twice changes nothing."""
    from sb3_trustcomm.experiment.campaign.cells import _finish_pretrain
    from sb3_trustcomm.experiment.campaign.manifest import sha256_file
    from sb3_trustcomm.experiment.campaign.report import collect_cells, pretrain_table

    pretrain = {"budget": 384, "eval_freq": 128, "eval_episodes": 2, "eval_seeds": [100], "keep": "best"}
    stages = {TOY: {"ceiling": None, "stages": ["pretrain", "zero_shot"]}}
    spec = load_spec(tiny_spec(tmp_path, seeds=[0], scenarios=stages, pretrain=pretrain))
    assert run_worker(spec, wait=False, log=lambda *_: None) == {"done": 1}
    run = spec.cell_dir(spec.cells()[0]) / "pretrain"
    state = json.loads((run / "ceiling.json").read_text())
    evals = state["evals"]
    first_best = max(evals, key=lambda e: (e["success"], -e["timesteps"]))
    assert state["best"] == {"timesteps": first_best["timesteps"], "success": first_best["success"]}
    assert _model_steps(run / "model.zip") == first_best["timesteps"] < _model_steps(run / "last_model.zip") == 384
    assert sha256_file(run / "model.zip") == sha256_file(run / "best_model.zip")
    done = json.loads((run / "done.json").read_text())
    assert done["kept"] == "best" and done["best_timesteps"] == first_best["timesteps"]
    zero = json.loads((run.parent / "zero_shot.json").read_text())
    assert zero["model"].endswith("pretrain/model.zip")  # the zero-shot stage evaluated the kept model
    table = pretrain_table(collect_cells(spec))
    assert f"best, at {first_best['timesteps']}" in table
    from sb3_trustcomm.experiment.campaign.stats import success_trend

    slope = success_trend(evals)  # the evaluation history reaches the table (None: too few evaluations, "-")
    assert "trend (pts / 1e5 steps)" in table and (f"| {slope:+.1f} |" if slope is not None else "| - |") in table
    cfg = spec.run_config(spec.cells()[0], "pretrain")
    before = sha256_file(run / "last_model.zip")
    assert _finish_pretrain(run, cfg, state)["kept"] == "best"  # idempotent: the last model is not overwritten
    assert sha256_file(run / "last_model.zip") == before and _model_steps(run / "model.zip") == first_best["timesteps"]
    with pytest.raises(ConfigError, match=r"pretrain\.keep"):
        load_spec(tiny_spec(tmp_path, pretrain={**pretrain, "keep": "newest"}))


def test_every_new_best_is_checkpointed_so_a_resume_keeps_it(tmp_path, monkeypatch):
    """``keep: best`` writes a checkpoint at each new best, and only then: a resume starts from the latest checkpoint and
    forgets only what came after it, so the best evaluated model is never forgotten by a kill between checkpoints."""
    from sb3_trustcomm.experiment.campaign.cells import CeilingStopCallback
    from sb3_trustcomm.experiment.training import read_latest_checkpoint

    spec = load_spec(tiny_spec(tmp_path, seeds=[0]))
    cfg = spec.run_config(spec.cells()[0], "pretrain")
    model = cfg.build_model(cfg.make_env(seed=0), seed=0)
    from stable_baselines3.common.logger import configure

    model.set_logger(configure(None, []))
    successes = {128: 0.5, 256: 0.4, 384: 0.9}
    monkeypatch.setattr("sb3_trustcomm.experiment.tuning.success_under", lambda m, *a, **k: successes[m.num_timesteps])
    run = tmp_path / "run"
    run.mkdir()
    stopper = CeilingStopCallback(cfg, None, 128, 2, [100], run / "ceiling.json", keep_best=True)
    stopper.init_callback(model)
    stopper.on_training_start({}, {})
    latest = []
    for n in successes:
        model.num_timesteps = n
        stopper.on_rollout_start()
        latest.append(read_latest_checkpoint(run / "checkpoints")["num_timesteps"])
    assert latest == [128, 128, 384]  # 256 was no better: no checkpoint
    state = json.loads((run / "ceiling.json").read_text())
    assert state["best"] == {"timesteps": 384, "success": 0.9} and _model_steps(run / "best_model.zip") == 384


def test_ceiling_evaluation_in_lockstep_gives_the_sequential_success(toy_campaign):
    """The stop callback's test evaluation with ``evaluation.n_envs`` > 1 plays the same episodes with the same
    outcomes as one at a time, so the ceiling decision does not depend on it."""
    from sb3_trustcomm.experiment.training import load_model
    from sb3_trustcomm.experiment.tuning import success_under

    spec, _ = toy_campaign
    cell = spec.cells()[0]
    model = load_model(spec.cell_dir(cell) / "pretrain" / "model.zip")
    cfg = spec.run_config(cell, "pretrain")
    one = success_under(model, cfg, None, 6, (100, 101))
    assert success_under(model, cfg, None, 6, (100, 101), n_envs=3) == one
    assert 0.0 <= one <= 1.0


def test_a_grown_grid_opens_its_own_study_and_keeps_the_done_cells(toy_campaign, tmp_path):
    """More seeds on the same out folder: Optuna refuses a categorical whose choices change, so the grown grid gets a
    study of its own (name + grid digest); the cell already done is done by its folder and is never trained again."""
    import shutil

    from sb3_trustcomm.experiment.campaign.worker import study_name

    toy, _ = toy_campaign
    shutil.copytree(toy.out, tmp_path / "out")  # the module's campaign stays as it is for the other tests
    data = yaml.safe_load(Path(toy.source).read_text())
    data["out"] = str(tmp_path / "out")
    spec_path = tmp_path / "spec.yml"
    spec_path.write_text(yaml.safe_dump(data))
    spec = load_spec(spec_path)
    data["seeds"] = [0, 1]
    grown_path = tmp_path / "grown.yml"
    grown_path.write_text(yaml.safe_dump(data))
    grown = load_spec(grown_path)
    assert grown.out == spec.out and study_name(grown) != study_name(spec)
    assert study_name(grown) == study_name(load_spec(grown_path))  # stable: workers of one grid join one study
    states = cell_states(grown, open_study(grown))
    first, second = (c.key for c in grown.cells())
    assert states[first]["state"] == "done" and states[second]["state"] == "open"
    assert not grown.cell_dir(grown.cells()[1]).exists()  # looking at a cell's lock creates nothing
    from sb3_trustcomm.experiment.campaign.worker import cell_lock

    with cell_lock(grown, grown.cells()[1]) as got:  # a worker of another study (the old grid's) trains it
        assert got
        assert cell_states(grown, open_study(grown))[second]["state"] == "running"
        assert "running 1" in format_status(status(grown))
    assert cell_states(grown, open_study(grown))[second]["state"] == "open"  # released: open again
    assert run_worker(grown, wait=False, log=lambda *_: None) == {"done": 2}
    cell0 = spec.cell_dir(spec.cells()[0])
    assert json.loads((cell0 / "cell.json").read_text())["segments"] == 1  # not run again
    assert json.loads((grown.cell_dir(grown.cells()[1]) / "cell.json").read_text())["done"]


def test_a_dead_workers_cell_is_open_in_status_not_running(tmp_path):
    """A worker killed mid-cell leaves its Optuna trial RUNNING; once nobody holds the cell's lock past the claim
    grace, ``status`` shows the cell open (with why) and counts no worker for it, before any worker reaps it. A live
    worker's claim (lock held, or younger than the grace) stays running; status itself changes nothing."""
    from optuna.trial import TrialState

    from sb3_trustcomm.experiment.campaign.worker import PARAM, cell_lock

    spec = load_spec(tiny_spec(tmp_path, claim_grace_s=0.2))
    study = open_study(spec)
    first = spec.cells()[0]
    study.enqueue_trial({PARAM: first.key})
    trial = study.ask()  # claimed: RUNNING, as a worker's trial before its first stage
    assert cell_states(spec, study)[first.key]["state"] == "running"  # within the grace: the lock may be coming
    time.sleep(0.3)
    with cell_lock(spec, first) as got:  # a live worker holds it
        assert got
        assert cell_states(spec, study)[first.key]["state"] == "running"
    info = cell_states(spec, study)[first.key]  # lock free past the grace: the worker died
    assert info["state"] == "open" and "died" in info["note"]
    st = status(spec)
    assert st["workers"] == 0 and st["counts"] == {"open": 2}
    assert "its worker died" in format_status(st)
    assert study.get_trials(deepcopy=False)[trial.number].state == TrialState.RUNNING  # status reaped nothing


def test_status_prices_each_cell_at_its_methods_measured_rate(tmp_path, monkeypatch):
    """A slow method's open cell is not priced at the rate of a fast method's finished ones (the campaign-wide rate
    would say 4.3 s here; TrustComm's own rate says 10.2 s)."""
    from sb3_trustcomm.experiment.campaign import cells as cells_mod
    from sb3_trustcomm.experiment.campaign import worker as worker_mod

    spec = load_spec(
        tiny_spec(
            tmp_path, methods={"trustcomm": {"config": ZOO}, "magic": {"config": ZOO.replace("trustcomm_ppo", "magic_ppo")}}
        )
    )
    walls = {("trustcomm", 0): 8.0, ("magic", 0): 1.0, ("magic", 1): 1.0}  # 400 steps each: 50 and 400 steps/s

    def progress(spec, cell):
        wall = walls.get((cell.method, cell.seed))
        stages = {} if wall is None else {"pretrain": {"segment_wall_s": wall}}
        return {"steps": 0 if wall is None else 400, "stage": None, "summary": {"stages": stages}}

    def states(spec, study):
        return {c.key: {"state": "done" if (c.method, c.seed) in walls else "open", "error": None} for c in spec.cells()}

    monkeypatch.setattr(cells_mod, "cell_progress", progress)
    monkeypatch.setattr(worker_mod, "cell_states", states)
    st = status(spec)
    left = spec.expected_steps(next(c for c in spec.cells() if (c.method, c.seed) == ("trustcomm", 1)))
    assert st["remaining_steps"] == left
    assert st["eta_s"] == pytest.approx(left / 50.0)
    assert st["steps_per_s"] == pytest.approx(1200 / 10.0)
    assert "ETA about" in format_status(st)


def test_white_box_attack_on_a_method_without_trustnet_is_recorded_not_applicable(tmp_path):
    """adaptive_pgd needs TrustNet: on MAGIC the zero-shot stage records the row as not applicable (the error names
    the attack) instead of failing the cell, and the tables leave it out while PGD keeps its value."""
    from sb3_trustcomm.experiment.campaign.report import collect_cells, success_table

    magic = str(ROOT / "zoo_configs" / "magic_ppo.yml")
    spec = load_spec(
        tiny_spec(
            tmp_path,
            seeds=[0],
            methods={"magic": {"config": magic}},
            scenarios={TOY: {"ceiling": None, "stages": ["pretrain", "zero_shot"]}},
            pretrain={"budget": 128, "eval_freq": 128, "eval_episodes": 1, "eval_seeds": [100]},
            evaluation={"n_episodes": 1, "seeds": [0], "attacks": ["pgd:epsilon=0.5,steps=2", "adaptive_pgd:epsilon=0.5"]},
        )
    )
    assert run_worker(spec, wait=False, log=lambda *_: None) == {"done": 1}
    rows = json.loads((spec.cell_dir(spec.cells()[0]) / "zero_shot.json").read_text())["results"]
    by_label = {r["attack_label"]: r for r in rows}
    skipped = [r for r in rows if r.get("not_applicable")]
    assert len(skipped) == 1 and "adaptive_pgd" in skipped[0]["not_applicable"]
    assert "success_rate_mean" not in skipped[0] and by_label["clean"]["success_rate_mean"] is not None
    table = success_table(collect_cells(spec), "zero_shot")
    header, _, magic_row = table.splitlines()[:3]
    assert "adaptive" not in header and "pgd" in header and magic_row.count("(n=1)") == 2


# ------------------------------------------------------------------------------------- shipped checkpoints, reproduce
@pytest.fixture()
def shipped(toy_campaign, tmp_path):
    from sb3_trustcomm.experiment.campaign.manifest import add_run

    spec, _ = toy_campaign
    cell_dir = spec.cell_dir(spec.cells()[0])
    root = tmp_path / "checkpoints"
    entries = [add_run(cell_dir / stage, root=root) for stage in ("pretrain", "retrain")]
    return root, entries


def test_manifest_entries_and_sha_check(shipped):
    from sb3_trustcomm.experiment.campaign.manifest import MANIFEST_KEYS, ManifestError, load_manifest
    from sb3_trustcomm.experiment.training import load_model

    root, entries = shipped
    listed = load_manifest(root)
    assert [e["path"] for e in listed] == [e["path"] for e in entries]
    for e in listed:
        assert set(MANIFEST_KEYS) <= set(e) and not Path(e["path"]).is_absolute()
        assert e["env"] == TOY and e["method"] == "trustcomm" and e["seed"] == 0
        assert e["git_commit"] and "campaign run" in e["command"]
        assert load_model(root / e["path"]).num_timesteps == e["timesteps"]
    assert [e["stage"] for e in listed] == ["pretrain", "retrain"]
    assert listed[1]["timesteps"] == 128 and listed[1]["optimizer_state"].startswith("dropped")
    victim = root / listed[1]["path"]
    data = bytearray(victim.read_bytes())
    data[len(data) // 2] ^= 0xFF
    victim.write_bytes(bytes(data))
    with pytest.raises(ManifestError, match=str(victim)):
        load_manifest(root)
    companion = root / listed[0]["files"][0]["path"]
    companion.write_text(companion.read_text() + " ")
    with pytest.raises(ManifestError, match="sha256"):
        load_manifest(root)


def test_re_adding_an_unchanged_run_leaves_its_shipped_files_and_sha256_as_they_are(toy_campaign, shipped):
    """The slimmed model zip keeps the source members' timestamps, so adding the same run again (to refresh its
    metadata) writes the same bytes: no new sha256, no churn in the shipped files."""
    import zipfile

    from sb3_trustcomm.experiment.campaign.manifest import add_run, load_manifest

    spec, _ = toy_campaign
    root, entries = shipped
    run = spec.cell_dir(spec.cells()[0]) / "pretrain"
    before = (root / entries[0]["path"]).read_bytes()
    with zipfile.ZipFile(run / "model.zip") as src, zipfile.ZipFile(root / entries[0]["path"]) as dst:
        assert [i.date_time for i in dst.infolist()] == [src.getinfo(i.filename).date_time for i in dst.infolist()]
    again = add_run(run, root=root)
    assert again["sha256"] == entries[0]["sha256"] and (root / again["path"]).read_bytes() == before
    assert [e["sha256"] for e in load_manifest(root)] == [e["sha256"] for e in entries]  # in place, same order


def test_a_run_resumed_on_another_checkout_lists_every_commit(toy_campaign, tmp_path):
    """``git_commit`` is the checkout a run started on; a run resumed on other checkouts (run.json ``resumed``) also
    ships ``git_commits``, first to last, so a model trained across a code change says so. One checkout: no key."""
    import json
    import shutil

    from sb3_trustcomm.experiment.campaign.manifest import add_run

    spec, _ = toy_campaign
    run = tmp_path / "cell" / "pretrain"
    shutil.copytree(spec.cell_dir(spec.cells()[0]) / "pretrain", run)
    meta = json.loads((run / "run.json").read_text())
    first = meta["git_commit"] or "a" * 40
    same = {**meta, "git_commit": first, "resumed": [{"from_timesteps": 64, "git_commit": first}]}
    (run / "run.json").write_text(json.dumps(same))
    assert "git_commits" not in add_run(run, root=tmp_path / "one")
    moved = {**same, "resumed": [*same["resumed"], {"from_timesteps": 96, "git_commit": "b" * 40}]}
    (run / "run.json").write_text(json.dumps(moved))
    entry = add_run(run, root=tmp_path / "two")
    assert entry["git_commit"] == first and entry["git_commits"] == [first, "b" * 40]


def test_retrain_from_shipped_checkpoints_without_a_pretrain_stage(shipped, tmp_path):
    """``retrain.init_from``: a scenario without ``pretrain`` evaluates and re-trains each cell's shipped checkpoint
    (sha256 checked before anything runs); a missing cell or a corrupt file is refused naming it; bad stages too."""
    from sb3_trustcomm.experiment.campaign import check_spec
    from sb3_trustcomm.experiment.campaign.manifest import ManifestError

    root, _ = shipped
    retrain = {"n_timesteps": 128, "attack_start": 64, "attack": "pgd:epsilon=0.5,steps=2", "init_from": str(root)}
    stages = {TOY: {"ceiling": None, "stages": ["zero_shot", "retrain", "retrain_eval"]}}
    spec = load_spec(tiny_spec(tmp_path, seeds=[0], scenarios=stages, retrain=retrain))
    cell = spec.cells()[0]
    assert spec.init_model(cell) == root / cell.slug / "pretrain" / "model.zip"
    run_worker(spec, wait=False, log=lambda *_: None)
    cell_dir = spec.cell_dir(cell)
    assert not (cell_dir / "pretrain").exists() and (cell_dir / "retrain_eval.json").is_file()
    zero = json.loads((cell_dir / "zero_shot.json").read_text())
    assert zero["model"] == str(spec.init_model(cell)) and {r["attack_label"] for r in zero["results"]} >= {"clean"}
    run = json.loads((cell_dir / "retrain" / "run.json").read_text())
    assert run["init_from"] == str(spec.init_model(cell)) and _model_steps(cell_dir / "retrain" / "model.zip") == 128

    (tmp_path / "b").mkdir()
    two = load_spec(tiny_spec(tmp_path / "b", seeds=[0, 1], scenarios=stages, retrain=retrain))
    with pytest.raises(ConfigError, match=r"s1/pretrain/model.zip"):
        check_spec(two)  # seed 1 was never shipped
    victim = spec.init_model(cell)
    victim.write_bytes(victim.read_bytes()[:-1] + b"x")
    with pytest.raises(ManifestError, match=str(victim)):
        check_spec(spec)
    for sub in "cd":
        (tmp_path / sub).mkdir()
    for bad in (["retrain"], ["zero_shot"]):
        with pytest.raises(ConfigError, match="init_from must be set"):
            load_spec(tiny_spec(tmp_path / "c", scenarios={TOY: {"stages": bad}}))
    with pytest.raises(ConfigError, match=r"retrain\.init_from"):
        load_spec(tiny_spec(tmp_path / "d", retrain={**retrain, "init_from": str(tmp_path / "nowhere")}))


def test_pretrain_warm_start_from_a_model_template(toy_campaign, tmp_path):
    """``pretrain.init_from``: each cell's pretraining starts from the model the template names for it (weights and
    optimizer state, its own step counter); a bad template or a missing model is refused before any cell runs."""
    from sb3_trustcomm.experiment.campaign import check_spec
    from sb3_trustcomm.experiment.training import load_model

    first, _ = toy_campaign
    template = str(Path(first.out) / "{env_slug}" / "{method}" / "s{seed}" / "retrain" / "model.zip")
    pretrain = {"budget": 128, "eval_freq": 128, "eval_episodes": 2, "eval_seeds": [100], "init_from": template}
    stages = {TOY: {"ceiling": None, "stages": ["pretrain"]}}
    # a learning rate of 1e-12: the trained weights stay where they started, so they show where that was
    frozen = {"n_envs": 2, "n_steps": 32, "batch_size": 64, "n_epochs": 1, "learning_rate": 1e-12}
    spec = load_spec(tiny_spec(tmp_path, seeds=[0], scenarios=stages, pretrain=pretrain, hyperparams=frozen))
    cell = spec.cells()[0]
    source = first.cell_dir(cell) / "retrain" / "model.zip"
    assert spec.pretrain_init(cell) == source
    check_spec(spec)
    run_worker(spec, wait=False, log=lambda *_: None)
    run_dir = spec.cell_dir(cell) / "pretrain"
    assert json.loads((run_dir / "run.json").read_text())["init_from"] == str(source)
    assert _model_steps(run_dir / "model.zip") == 128  # its own step counter

    def distance(a, b):
        pa, pb = a.policy.state_dict(), b.policy.state_dict()
        return sum(float((pa[k].float() - pb[k].float()).abs().sum()) for k in pa)

    start = load_model(source)
    (tmp_path / "cold").mkdir()
    cold_spec = load_spec(
        tiny_spec(tmp_path / "cold", seeds=[0], scenarios=stages, pretrain={**pretrain, "init_from": None}, hyperparams=frozen)
    )
    run_worker(cold_spec, wait=False, log=lambda *_: None)
    warm, cold = load_model(run_dir / "model.zip"), load_model(cold_spec.cell_dir(cell) / "pretrain" / "model.zip")
    assert distance(warm, start) < 1e-3 < 1.0 < distance(cold, start)

    for sub, bad, named in (("b", "{scenario}/{seeed}.zip", "seeed"), ("c", 3, "pretrain.init_from"), ("d", "{", "template")):
        (tmp_path / sub).mkdir()
        with pytest.raises(ConfigError, match=named):
            load_spec(tiny_spec(tmp_path / sub, seeds=[0], scenarios=stages, pretrain={**pretrain, "init_from": bad}))
    (tmp_path / "e").mkdir()
    two = load_spec(tiny_spec(tmp_path / "e", seeds=[0, 1], scenarios=stages, pretrain=pretrain))
    with pytest.raises(ConfigError, match=r"pretrain\.init_from.*s1/retrain/model\.zip.*\|1"):
        check_spec(two)  # seed 1 has no first-stage model
    assert not Path(two.out).exists()


def test_report_from_the_shipped_checkpoints_matches_the_campaigns(toy_campaign, shipped, tmp_path, capsys):
    """``campaign report --shipped``: the same records as the campaign folders give, for the cells that ship (both
    stages); a shipped eval JSON that fails its sha256 is refused by name."""
    from sb3_trustcomm.experiment.campaign.report import collect_cells, shipped_records
    from sb3_trustcomm.experiment.cli import main

    spec, _ = toy_campaign
    root, _ = shipped
    ours = shipped_records(spec, root)
    cell = spec.cells()[0]
    theirs = [r for r in collect_cells(spec) if (r["method"], r["seed"]) == (cell.method, cell.seed)]
    assert [r["stage"] for r in ours] == ["zero_shot", "retrain_eval"] == [r["stage"] for r in theirs]
    for a, b in zip(ours, theirs, strict=True):
        assert a["results"] == b["results"] and a["pretrain"] == b["pretrain"]
    assert ours[1]["run_dir"] == root / cell.slug / "retrain"
    out, grown = tmp_path / "rep", tmp_path / "grown.yml"
    grown.write_text(yaml.safe_dump({**yaml.safe_load(Path(spec.source).read_text()), "seeds": [0, 1]}))
    assert main(["campaign", "report", "--spec", str(grown), "--shipped", str(root), "--out", str(out)]) == 0
    assert "of 1 of the spec's 2 cells" in (out / "report.md").read_text()  # seed 1 never shipped: left out, said
    victim = root / cell.slug / "pretrain" / "eval.json"
    victim.write_text(victim.read_text().replace("success", "sucess", 1))
    with pytest.raises(SystemExit):
        main(["campaign", "report", "--spec", str(grown), "--shipped", str(root), "--out", str(out)])
    assert str(victim) in capsys.readouterr().err


def test_manifest_size_limit_and_cli_refusal(shipped, monkeypatch, capsys):
    from sb3_trustcomm.experiment.campaign import manifest
    from sb3_trustcomm.experiment.cli import main

    root, entries = shipped
    assert main(["checkpoints", "verify", "--root", str(root)]) == 0
    monkeypatch.setattr(manifest, "MAX_TOTAL_BYTES", 1000)
    with pytest.raises(manifest.ManifestError, match="MB"):
        manifest.load_manifest(root)
    monkeypatch.undo()
    (root / entries[0]["path"]).write_bytes(b"not a zip")
    with pytest.raises(SystemExit) as exc:
        main(["reproduce", "--quick", "--root", str(root), "--out", str(root.parent / "r")])
    assert exc.value.code == 2 and entries[0]["path"] in capsys.readouterr().err


def test_reproduce_quick_reevaluates_every_shipped_checkpoint(shipped, tmp_path):
    from sb3_trustcomm.experiment.campaign.reproduce import reproduce_quick

    root, entries = shipped
    report = reproduce_quick(root, tmp_path / "repro", n_episodes=2, log=lambda *_: None)
    text = report.read_text()
    assert "2 episodes x 1 seed(s) per condition" in text  # the reduced protocol is stated
    assert "Shipped vs re-evaluated" in text and "Table I, zero-shot" in text and "after adversarial" in text
    assert "| ceiling |" in text  # the pretraining table comes back from the shipped done.json
    assert f"| {TOY} | trustcomm | 1 | 0 / 1 |" in text  # the pretrained cell's summary, not the re-trained one's
    evaluated = json.loads((tmp_path / "repro" / "evaluations.json").read_text())
    assert [r["pretrain"] is not None for r in evaluated] == [e["stage"] == "pretrain" for e in entries]
    assert len(evaluated) == len(entries) and all(len(r["results"]) == 3 for r in evaluated)
    assert (tmp_path / "repro" / f"fig5_{TOY.replace('/', '-')}.png").is_file()


def test_reproduce_quick_plans_its_episodes_from_the_shipped_wall_times(shipped, tmp_path):
    """Without --n-episodes, --quick plays as many episodes (5-20) as fit the budget: bounded by the total over the
    processes and by the dearest checkpoint, which one process runs alone; the plan is stated in the report."""
    from sb3_trustcomm.experiment.campaign.manifest import load_manifest
    from sb3_trustcomm.experiment.campaign.reproduce import episode_costs, plan_episodes

    assert plan_episodes([1.0, 1.0, 4.0], budget_s=40.0, jobs=2, n_seeds=1) == (10, 40.0)  # max(6/2, 4) = 4 s/episode
    assert plan_episodes([1.0, 1.0], budget_s=40.0, jobs=1, n_seeds=2) == (10, 40.0)
    assert plan_episodes([1.0], budget_s=1.0, jobs=1, n_seeds=1)[0] == 5  # the floor
    assert plan_episodes([0.01], budget_s=1e6, jobs=1, n_seeds=1)[0] == 20  # the ceiling
    root, entries = shipped
    costs = episode_costs(root, load_manifest(root))
    assert len(costs) == len(entries) and all(c > 0 for c in costs)
    from sb3_trustcomm.experiment.campaign.reproduce import reproduce_quick

    text = reproduce_quick(root, tmp_path / "planned", budget_s=1e-3, log=lambda *_: None).read_text()
    assert "5 episodes x 1 seed(s) per condition" in text and "chosen to fit a 0 s budget" in text


def test_reproduce_quick_in_parallel_processes_gives_the_same_evaluations(shipped, tmp_path):
    from sb3_trustcomm.experiment.campaign.reproduce import reproduce_quick

    root, _ = shipped
    reproduce_quick(root, tmp_path / "one", n_episodes=2, log=lambda *_: None, jobs=1)
    report = reproduce_quick(root, tmp_path / "two", n_episodes=2, log=lambda *_: None, jobs=2)
    assert "(2 process(es))" in report.read_text()

    def key(path):
        rows = json.loads(path.read_text())
        return [(r["env"], r["method"], r["seed"], [(x["attack_label"], x["success_rate_mean"], x["return_mean"])
                                                    for x in r["results"]]) for r in rows]  # fmt: skip

    assert key(tmp_path / "one" / "evaluations.json") == key(tmp_path / "two" / "evaluations.json")


def _pretrain_pids(out: Path) -> dict[str, int]:
    """cell folder -> pid written in its lock file."""
    found = {}
    for lock in out.rglob(".lock"):
        text = lock.read_text().split()
        if len(text) == 2:
            found[str(lock.parent)] = int(text[1])
    return found


@pytest.mark.slow
def test_two_workers_one_killed_mid_cell_total_steps_match_a_clean_run(tmp_path):
    spec_path = tiny_spec(tmp_path)
    spec = load_spec(spec_path)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "sb3_trustcomm", "campaign", "run", "--spec", str(spec_path), "--poll", "0.5"]
    workers = [
        subprocess.Popen([*cmd, "--worker-id", str(k)], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        for k in range(2)
    ]
    out = tmp_path / "out"
    victim = None
    deadline = time.time() + 120
    while victim is None and time.time() < deadline:  # a cell with a checkpoint mid-pretraining
        for cell in spec.cells():
            d = spec.cell_dir(cell)
            if (d / "pretrain" / "checkpoints" / "latest.json").is_file() and not (d / "pretrain" / "done.json").exists():
                pid = _pretrain_pids(out).get(str(d))
                if pid in {w.pid for w in workers}:
                    victim = (cell, pid)
                    break
        time.sleep(0.05)
    assert victim is not None, "no worker reached a checkpoint"
    cell, pid = victim
    os.kill(pid, signal.SIGKILL)
    survivor = next(w for w in workers if w.pid != pid)
    log, _ = survivor.communicate(timeout=240)
    for w in workers:
        w.wait(timeout=10)
    assert survivor.returncode == 0, log.decode()[-3000:]
    st = status(spec)
    assert st["counts"] == {"done": 2}, format_status(st)
    for c in spec.cells():  # every cell reaches exactly the timesteps of a clean run
        d = spec.cell_dir(c)
        assert _model_steps(d / "pretrain" / "model.zip") == spec.pretrain["budget"]
        assert _model_steps(d / "retrain" / "model.zip") == spec.retrain["n_timesteps"]
        summary = json.loads((d / "cell.json").read_text())
        assert summary["segments"] == (2 if c == cell else 1)  # the other cell was never trained twice
    killed = spec.cell_dir(cell)
    assert json.loads((killed / "pretrain" / "done.json").read_text())["resumed"] is True
    assert [p.name for p in (killed / "pretrain").glob("progress*.csv")] == ["progress.csv"]  # resumed: appended
    study = open_study(spec)
    states = cell_states(spec, study)
    assert len(states[cell.key]["trials"]) >= 2  # the dead worker's trial, then its retry


def test_robustness_table_reports_flips_trust_blocked_share_and_auc_per_method_and_attack():
    from sb3_trustcomm.experiment.campaign.report import markdown_report, robustness_table

    def row(label, success, flips=None, detection=None, certified=None):
        return {"attack_label": label, "n_attackers_requested": 1, "success_rate_mean": success,
                "action_flip_rate_mean": flips, "detection": detection,
                "comm_stats": {} if certified is None else {"ame_certified_frac": certified}}  # fmt: skip

    det = lambda trust, recall, auc: {"attacker_trust_mean": trust, "recall": recall, "roc_auc": auc}  # noqa: E731
    records = (
        [
            {
                "env": "E",
                "method": "trustcomm",
                "seed": s,
                "stage": "zero_shot",
                "results": [
                    row("clean", 0.9),
                    row("pgd", 0.8 + 0.1 * s, 0.2, det(0.2, 1.0, 0.99)),
                    row("adaptive_pgd", 0.5, 0.4, det(0.6 + 0.02 * s, 0.0, 0.95)),
                ],
            }
            for s in (0, 1)
        ]
        + [
            {
                "env": "E",
                "method": "magic",
                "seed": 0,
                "stage": "zero_shot",
                "results": [
                    row("clean", 0.9),
                    row("pgd", 0.4, 0.5),
                    {"attack_label": "adaptive_pgd", "n_attackers_requested": 1, "not_applicable": "needs TrustNet"},
                ],
            }
        ]
        + [
            {
                "env": "E",
                "method": "ame",
                "seed": s,
                "stage": "zero_shot",
                "results": [row("clean", 0.7, certified=0.4), row("pgd", 0.7, 0.3, certified=0.2 + 0.1 * s)],
            }
            for s in (0, 1)
        ]
    )
    table = robustness_table(records, "zero_shot").splitlines()
    assert table[0].startswith("| scenario | method | attack | success % | action flips % | attacker trust |")
    rows = {tuple(c.strip() for c in line.split("|")[2:4]): line for line in table[2:]}
    assert set(rows) == {("trustcomm", "adaptive_pgd"), ("trustcomm", "pgd"), ("magic", "pgd"), ("ame", "pgd")}
    assert "| 85.0 ± 7.1 | 20.0 ± 0.0 | 0.200 ± 0.000 | 100.0 ± 0.0 | 0.990 ± 0.000 | - | 2 |" in rows[("trustcomm", "pgd")]
    assert "| 70.0 ± 0.0 | 30.0 ± 0.0 | - | - | - | 25.0 ± 7.1 | 2 |" in rows[("ame", "pgd")]
    assert "0.610 ± 0.014 | 0.0 ± 0.0 |" in rows[("trustcomm", "adaptive_pgd")]
    assert rows[("magic", "pgd")].endswith("| 40.0 ± 0.0 | 50.0 ± 0.0 | - | - | - | - | 1 |")
    assert "### Robustness, zero-shot" in markdown_report(records)
