"""What the commands do with bad input (issue 26): every class is refused with an error naming the bad item, a
non-zero exit and every file as it was.

* ``checkpoints add`` / ``verify``: everything checked before the first write, the tree put back byte for byte when a
  write fails, a manifest listing a file twice or nothing refused (on a copy of two shipped entries);
* ``evaluate``: never writes into a shipped checkpoint folder unless asked; an attack the policy cannot take is
  refused before any episode; the note that says how the eval shipped beside a model was made;
* ``train``: config errors that show only when the env or the policy is built are refused before the run folder is
  touched; a start that fails before its first checkpoint leaves no run behind;
* ``reproduce``, ``campaign run / status / report``, ``tune``, ``report``: flags, spec and storage checked up front;
  the read-only commands create nothing.
"""

from __future__ import annotations

import json
import shutil
import textwrap
from pathlib import Path

import pytest
import yaml

from sb3_trustcomm.config import ConfigError, load_config
from sb3_trustcomm.experiment.campaign import manifest as manifest_mod
from sb3_trustcomm.experiment.campaign.manifest import add_run, load_manifest
from sb3_trustcomm.experiment.cli import main

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "checkpoints"
#: two small shipped entries (no-communication models, ~120 kB each) and a MAGIC and an AME checkpoint
SMALL = (
    "TrustComm-LaneMerge-v1/nocomm/s0/lanemergev1_nocomm_s0",
    "TrustComm-Intersection-v1/nocomm/s0/intersectionv1_nocomm_s0",
)
MAGIC = SHIPPED / "TrustComm-Intersection-v1/magic_complete/s0/pretrain"
AME = SHIPPED / "TrustComm-Intersection-v1/ame/s0/pretrain"
TOY = "TrustComm/CommRelay-v0"
ZOO = str(ROOT / "zoo_configs" / "trustcomm_ppo.yml")


def snapshot(*paths: Path) -> dict[str, object]:
    """Every file's bytes and mode and every folder under ``paths`` (None for a path that does not exist)."""
    out: dict[str, object] = {}
    for top in paths:
        out[str(top)] = None if not top.exists() else ("dir" if top.is_dir() else top.read_bytes())
        for p in sorted(top.rglob("*")) if top.is_dir() else []:
            out[str(p)] = (p.read_bytes() if p.is_file() else "dir", p.stat().st_mode)
    return out


def refused(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """Run ``trustcomm argv``: it must end as an argparse error (exit 2, no traceback); returns stderr."""
    with pytest.raises(SystemExit) as info:
        main(argv)
    err = capsys.readouterr().err
    assert info.value.code == 2, err
    assert "Traceback" not in err
    return err


@pytest.fixture
def tree(tmp_path: Path) -> Path:
    """``tmp/checkpoints``: a copy of two shipped entries with a manifest listing just them."""
    root = tmp_path / "checkpoints"
    entries = [e for e in load_manifest(SHIPPED, verify=False) if any(e["path"].startswith(s + "/") for s in SMALL)]
    assert len(entries) == 2
    for e in entries:
        for item in (e, *e["files"]):
            (root / item["path"]).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(SHIPPED / item["path"], root / item["path"])
    (root / "manifest.json").write_text(json.dumps(entries, indent=2) + "\n")
    load_manifest(root)
    return root


def _run_folder(tree: Path, tmp_path: Path, name: str = "run") -> Path:
    """A finished run folder to add: a copy of the first shipped entry's folder (model.zip, run.json, ...)."""
    run = tmp_path / name
    shutil.copytree(tree / SMALL[0], run)
    return run


def _corrupt(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))


# ----------------------------------------------------------------------------------------------- checkpoints add
@pytest.mark.parametrize(
    ("case", "named"),
    [
        ("shipped dest, another entry corrupt", "model.zip"),  # the data loss of the issue
        ("corrupt manifest", "not valid JSON"),
        ("manifest entry without a path", "path"),
        ("corrupt run.json", "run.json"),
        ("run.json seed not an int", "seed"),
        ("corrupt model zip", "model zip"),
        ("dest outside the root", "--dest"),
        ("dest through a file", "is a file"),
        ("missing --eval", "--eval"),
        ("corrupt --eval", "eval JSON"),
        ("over the size limit", "MB"),
        ("dest over another entry's file", "overwrite"),
    ],
)
def test_checkpoints_add_checks_everything_before_the_first_write(case, named, tree, tmp_path, capsys, monkeypatch):
    run = _run_folder(tree, tmp_path)
    argv = ["checkpoints", "add", str(run), "--root", str(tree)]
    if case == "shipped dest, another entry corrupt":
        argv += ["--dest", SMALL[0]]
        _corrupt(tree / SMALL[1] / "model.zip")
        named = str(tree / SMALL[1] / "model.zip")
    elif case == "corrupt manifest":
        (tree / "manifest.json").write_text((tree / "manifest.json").read_text()[:-20])
    elif case == "manifest entry without a path":
        entries = json.loads((tree / "manifest.json").read_text())
        entries[1]["path"] = None
        (tree / "manifest.json").write_text(json.dumps(entries))
    elif case == "corrupt run.json":
        (run / "run.json").write_text('{"env_id": "TrustComm/LaneMerge-v1", ')
    elif case == "run.json seed not an int":
        meta = json.loads((run / "run.json").read_text())
        (run / "run.json").write_text(json.dumps({**meta, "seed": "zero"}))
    elif case == "corrupt model zip":
        (run / "model.zip").write_bytes(b"not a zip")
    elif case == "dest outside the root":
        argv += ["--dest", "../escaped"]
    elif case == "dest through a file":
        argv += ["--dest", f"{SMALL[1]}/model.zip/inside"]
    elif case == "missing --eval":
        argv += ["--eval", str(tmp_path / "nope.json")]
    elif case == "corrupt --eval":
        (tmp_path / "bad.json").write_text("{")
        argv += ["--eval", str(tmp_path / "bad.json")]
    elif case == "over the size limit":
        monkeypatch.setattr(manifest_mod, "MAX_TOTAL_BYTES", 200_000)
    elif case == "dest over another entry's file":
        # the other entry lists a file in the folder above its own; adding there would overwrite that file
        argv += ["--dest", str(Path(SMALL[1]).parent)]
        entries = json.loads((tree / "manifest.json").read_text())
        moved = f"{Path(SMALL[1]).parent}/run.json"
        shutil.copy2(tree / SMALL[1] / "run.json", tree / moved)
        entries[1]["files"][0] = {"path": moved, "sha256": manifest_mod.sha256_file(tree / moved)}
        (tree / "manifest.json").write_text(json.dumps(entries))
    before = snapshot(tree, run)
    err = refused(argv, capsys)
    assert named in err
    assert snapshot(tree, run) == before


def test_checkpoints_add_puts_every_file_back_when_a_write_fails(tree, tmp_path, monkeypatch):
    """A write that fails halfway (here: the manifest's own) leaves the tree byte for byte as it was, for a new
    destination (its folders removed) and for a shipped one (its listed files restored, its folder kept)."""
    from sb3_trustcomm import io

    run = _run_folder(tree, tmp_path)
    real = io.atomic_write_bytes

    def failing(path, data):
        if Path(path).name == "manifest.json":
            raise OSError(28, "No space left on device")
        return real(path, data)

    monkeypatch.setattr(io, "atomic_write_bytes", failing)
    run_meta = json.loads((run / "run.json").read_text())
    (run / "run.json").write_text(json.dumps({**run_meta, "command": "a changed command"}))  # new bytes to write
    for dest in ("new/place", SMALL[0]):
        before = snapshot(tree)
        with pytest.raises(OSError, match="No space"):
            add_run(run, root=tree, dest=dest)
        assert snapshot(tree) == before, dest
    monkeypatch.undo()
    entry = add_run(run, root=tree, dest=SMALL[0])  # and the same add goes through once the disk has room
    assert entry["command"] == "a changed command" and len(load_manifest(tree)) == 2


# -------------------------------------------------------------------------------------------- checkpoints verify
@pytest.mark.parametrize(
    ("change", "named"),
    [
        (lambda e: [*e, e[0]], "listed twice"),
        (lambda e: [e[0], {**e[1], "files": [*e[1]["files"], e[1]["files"][0]]}], "listed twice"),
        (lambda e: [], "lists no checkpoint"),
        (lambda e: {"entries": e}, "expected a list"),
        (lambda e: [{**e[0], "sha256": 12}, e[1]], "sha256"),
        (lambda e: [{**e[0], "files": "run.json"}, e[1]], "'files'"),
    ],
)
def test_checkpoints_verify_refuses_a_malformed_manifest(change, named, tree, capsys):
    entries = json.loads((tree / "manifest.json").read_text())
    (tree / "manifest.json").write_text(json.dumps(change(entries)))
    before = snapshot(tree)
    assert named in refused(["checkpoints", "verify", "--root", str(tree)], capsys)
    assert snapshot(tree) == before
    (tree / "manifest.json").write_text("[{")
    assert "not valid JSON" in refused(["checkpoints", "verify", "--root", str(tree)], capsys)


# ------------------------------------------------------------------------------------------------------- evaluate
def test_evaluate_never_writes_into_a_shipped_checkpoint_folder_unless_asked(tree, tmp_path, capsys):
    folder = tree / SMALL[0]
    before = snapshot(tree)
    for target in (str(folder), str(folder / "model.zip")):
        err = refused(["evaluate", target, "--n-episodes", "1", "--seeds", "0"], capsys)
        assert "shipped checkpoint folder" in err and "--out" in err and str(tree / "manifest.json") in err
    err = refused(["evaluate", str(folder), "--n-episodes", "1", "--out", str(folder / "eval.json")], capsys)
    assert "listed with its sha256" in err
    assert snapshot(tree) == before


@pytest.mark.parametrize(("model", "attack"), [(MAGIC, "adaptive_pgd"), (MAGIC, "selective"), (AME, "mimic")])
def test_evaluate_refuses_an_attack_the_policy_cannot_take_before_any_episode(model, attack, tmp_path, capsys):
    out = tmp_path / "eval.json"
    err = refused(["evaluate", str(model), "--attack", attack, "--n-episodes", "1", "--seeds", "0", "--out", str(out)],
                  capsys)  # fmt: skip
    assert f"attack {attack!r}" in err and "[evaluate]" not in err  # not even the clean condition was played
    assert not out.exists()


def test_render_and_tune_refuse_an_attack_the_policy_cannot_take_before_any_work(tmp_path, capsys):
    err = refused(["render", str(MAGIC), "--attack", "adaptive_pgd", "--out", str(tmp_path / "render")], capsys)
    assert "attack 'adaptive_pgd'" in err and not (tmp_path / "render").exists()
    study = {"study_name": "magic-toy", "mode": "defence", "env_id": TOY, "method": "magic", "n_timesteps": 128,
             "attack": {"name": "adaptive_pgd", "epsilon": 0.5}, "n_eval_episodes": 1, "n_evaluations": 1,
             "search_space": {"learning_rate": {"type": "float", "low": 1.0e-4, "high": 3.0e-3}}}  # fmt: skip
    (tmp_path / "study.yml").write_text(yaml.safe_dump(study))
    err = refused(["tune", "--study", str(tmp_path / "study.yml"), "--n-trials", "1", "--out", str(tmp_path / "t")], capsys)
    assert "attack 'adaptive_pgd" in err and "MagicPolicy" in err and not (tmp_path / "t").exists()  # no study.db


TINY = """
TrustComm/CommRelay-v0:
  policy: {policy}
  n_timesteps: !!float 128
  n_envs: 2
  n_steps: 32
  batch_size: 64
  n_epochs: 1
  policy_kwargs: {{msg_dim: 4, hidden_dim: 16, latent_dim: 16, critic_dim: 16{extra}}}
  env_kwargs:
    render_mode: null
    config: {{n_agents: 3, horizon: 8, attackers: [0]}}
"""


def _toy_config(tmp_path: Path, policy: str = "TrustCommPolicy", extra: str = "", name: str = "trustcomm_ppo.yml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(TINY.format(policy=policy, extra=extra)))
    return path


def test_evaluate_says_how_the_eval_beside_the_model_was_made(tmp_path, capsys):
    """The shipped evaluations drew one attacker per episode while the run's config fixes ``attackers: [0]``: the
    command says so before the work and which flag gives that protocol; with it, no note."""
    run = tmp_path / "run"
    assert main(["train", "--env", TOY, "-c", str(_toy_config(tmp_path)), "--out", str(run), "--no-progress-bar"]) == 0
    shipped = {"env_kwargs": {"render_mode": None, "config": {"n_agents": 3, "horizon": 8}},
               "results": [{"attack_label": "clean", "n_attackers_requested": 1}]}  # fmt: skip
    (run / "eval.json").write_text(json.dumps(shipped))
    capsys.readouterr()
    base = ["evaluate", str(run), "--attack", "gaussian", "--n-episodes", "2", "--seeds", "0"]
    assert main([*base, "--out", str(tmp_path / "a.json")]) == 0
    err = capsys.readouterr().err
    assert "note:" in err and "--n-attackers 1" in err and err.index("note:") < err.index("[evaluate]")
    assert main([*base, "--n-attackers", "1", "--out", str(tmp_path / "b.json")]) == 0
    assert "note:" not in capsys.readouterr().err
    rows = json.loads((tmp_path / "b.json").read_text())["results"]
    assert all(r["n_attackers"] == 1 for r in rows)
    assert "give one of them" in refused([*base, "--n-attackers", "1", "--attackers", "0"], capsys)
    assert "more attackers than the 3 agents" in refused([*base, "--n-attackers", "4"], capsys)


# ---------------------------------------------------------------------------------------------------------- train
DRIVING = """
TrustComm/Intersection-v1:
  policy: {policy}
  n_timesteps: !!float 64
  n_envs: 1
  n_steps: 64
  batch_size: 64
  n_epochs: 1
  policy_kwargs: {policy_kwargs}
  env_kwargs: {{config: {config}}}
"""


@pytest.mark.parametrize(
    ("policy", "policy_kwargs", "config", "extra", "named"),
    [
        ("TrustCommPolicy", "{msg_dim: 4}", "{n_agentz: 4}", [], "n_agentz"),  # a key typo of a driving env
        ("AMEPolicy", "{msg_dim: 4, ablate_k: 4}", "{n_agents: 4}", [], "ablate_k"),
        ("AMEPolicy", "{msg_dim: 4}", "{n_agents: 1, attackers: []}", [], "n_agents"),
        ("TrustCommPolicy", "{msg_dim: 4}", "{fast_sim: true}", ["--backend", "batched"], "fast_sim"),
        ("TrustCommPolicy", "{msg_dim: 4}", "{traffic_slots: 8}", [], "traffic_slots"),
    ],
)
def test_train_refuses_a_config_that_fails_when_built_before_touching_the_run_folder(
    policy, policy_kwargs, config, extra, named, tmp_path, capsys
):
    cfg = tmp_path / "x_ppo.yml"
    cfg.write_text(textwrap.dedent(DRIVING.format(policy=policy, policy_kwargs=policy_kwargs, config=config)))
    for out in (tmp_path / "fresh", tmp_path / "existing"):
        if out.name == "existing":
            out.mkdir()
            (out / "notes.txt").write_text("mine")
        before = snapshot(out)
        err = refused(["train", "--env", "TrustComm/Intersection-v1", "-c", str(cfg), "--out", str(out), *extra], capsys)
        assert named in err and str(cfg) in err
        assert snapshot(out) == before  # nothing half-made: the next train into --out is not blocked


def test_train_backend_flag_is_applied_before_the_file_is_checked(tmp_path):
    cfg = tmp_path / "x_ppo.yml"
    cfg.write_text(textwrap.dedent(DRIVING.format(policy="TrustCommPolicy", policy_kwargs="{msg_dim: 4}",
                                                  config="{traffic_slots: 8}")))  # fmt: skip
    with pytest.raises(ConfigError, match="traffic_slots"):
        load_config(cfg, "TrustComm/Intersection-v1")
    assert load_config(cfg, "TrustComm/Intersection-v1", backend="batched").backend == "batched"


def test_a_start_that_fails_before_its_first_checkpoint_leaves_no_run_behind(tmp_path):
    from stable_baselines3.common.callbacks import BaseCallback

    from sb3_trustcomm.experiment.training import train

    class Boom(BaseCallback):
        def _on_step(self) -> bool:
            raise RuntimeError("boom at the first step")

    cfg = load_config(_toy_config(tmp_path), TOY)
    for out in (tmp_path / "fresh", tmp_path / "existing"):
        if out.name == "existing":
            out.mkdir()
            (out / "notes.txt").write_text("mine")
        before = snapshot(out)
        with pytest.raises(RuntimeError, match="boom"):
            train(cfg, out, total_timesteps=128, checkpoint_freq=64, extra_callbacks=[Boom()])
        assert snapshot(out) == before
        assert train(cfg, out, total_timesteps=64, checkpoint_freq=64).num_timesteps == 64  # not blocked


# ------------------------------------------------------------------------------------------------------ reproduce
@pytest.mark.parametrize(
    ("flags", "named"),
    [
        (["--budget-s", "nan"], "--budget-s"),
        (["--budget-s", "-5"], "--budget-s"),
        (["--seeds", "0", "0"], "--seeds"),
        (["--out", "<file>"], "is a file"),
        (["--root", "<empty>"], "lists no checkpoint"),
    ],
)
def test_reproduce_checks_its_flags_before_any_checkpoint_is_evaluated(flags, named, tree, tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "manifest.json").write_text("[]\n")
    subs = {"<file>": str(tmp_path / "file"), "<empty>": str(tmp_path / "empty")}
    flags = [subs.get(f, f) for f in flags]
    argv = ["reproduce", "--quick", "--root", str(tree), "--out", str(tmp_path / "rep"), *flags]
    before = snapshot(tmp_path)
    assert named in refused(argv, capsys)
    assert snapshot(tmp_path) == before


# ------------------------------------------------------------------------------------------------------- campaign
def _spec(tmp_path: Path, **changes) -> Path:
    spec = {
        "name": "tiny",
        "out": str(tmp_path / "out"),
        "scenarios": {TOY: {"ceiling": None}},
        "methods": {"trustcomm": {"config": ZOO}},
        "seeds": [0],
        "hyperparams": {"n_envs": 2, "n_steps": 32, "batch_size": 64, "n_epochs": 1},
        "pretrain": {"budget": 128, "eval_freq": 128, "eval_episodes": 1, "eval_seeds": [100]},
        "evaluation": {"n_episodes": 1, "seeds": [0], "attacks": ["gaussian"]},
        "retrain": {"n_timesteps": 64, "attack_start": 32, "attack": "gaussian"},
    }
    spec.update(changes)
    path = tmp_path / "spec.yml"
    path.write_text(yaml.safe_dump(spec))
    return path


@pytest.mark.parametrize("verb", ["status", "report", "run"])
def test_campaign_commands_check_the_spec_first_and_status_report_create_nothing(verb, tmp_path, capsys):
    bad = _spec(tmp_path, scenarios={"TrustComm/Intersecton-v1": {"ceiling": None}})
    before = snapshot(tmp_path)
    err = refused(["campaign", verb, "--spec", str(bad)], capsys)
    assert "TrustComm/Intersecton-v1" in err and "TrustComm/Intersection-v1" in err  # named, with the close match
    assert snapshot(tmp_path) == before
    (tmp_path / "file").write_text("x")
    err = refused(["campaign", verb, "--spec", str(_spec(tmp_path, out=str(tmp_path / "file")))], capsys)
    assert "out" in err and "is a file" in err
    if verb == "status":  # a good spec before any worker: every cell open, and still nothing created
        good = _spec(tmp_path, storage=str(tmp_path / "study.log"))
        before = snapshot(tmp_path)
        assert main(["campaign", "status", "--spec", str(good)]) == 0
        assert "open" in capsys.readouterr().out
        assert snapshot(tmp_path) == before


def test_campaign_run_with_a_tampered_init_from_checkpoint_is_a_config_error(tree, tmp_path, capsys):
    scen = {"TrustComm/Intersection-v1": {"ceiling": None, "stages": ["zero_shot", "retrain", "retrain_eval"]}}
    spec = _spec(tmp_path, scenarios=scen, methods={"nocomm": {"config": str(ROOT / "zoo_configs" / "nocomm_ppo.yml")}},
                 retrain={"n_timesteps": 64, "attack_start": 32, "attack": "gaussian", "init_from": str(tree)})  # fmt: skip
    _corrupt(tree / SMALL[1] / "model.zip")
    before = snapshot(tmp_path)
    err = refused(["campaign", "run", "--spec", str(spec)], capsys)
    assert "retrain.init_from" in err
    assert snapshot(tmp_path) == before


# ------------------------------------------------------------------------------------------------------- storage
def test_one_storage_parser_names_the_value_and_the_accepted_forms(tmp_path, capsys):
    from sb3_trustcomm.experiment.campaign import load_spec
    from sb3_trustcomm.experiment.storage import STORAGE_FORMS, make_storage

    before = snapshot(tmp_path)
    err = refused(["tune", "--storage", "study.txt", "--n-trials", "1", "--out", str(tmp_path / "tune")], capsys)
    assert "study.txt" in err and STORAGE_FORMS in err
    for bad in ("study.txt", "nodialect://x", ""):
        with pytest.raises(ConfigError, match="storage") as info:
            load_spec(_spec(tmp_path, storage=bad))
        assert STORAGE_FORMS in str(info.value)
        with pytest.raises(ConfigError, match="--storage"):
            make_storage(bad, tmp_path / "nowhere")
    (tmp_path / "spec.yml").unlink()
    assert snapshot(tmp_path) == before
    err = refused(["report", "--storage", str(tmp_path / "missing.db"), "--out", str(tmp_path / "rep")], capsys)
    assert "missing.db" in err and not (tmp_path / "missing.db").exists()
