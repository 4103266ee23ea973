"""Packaging (issues 10, 26): the shipped zoo configs, study configs and the demo's two checkpoints are package data,
so a non-editable install works from any folder (``trustcomm demo``, the shipped campaign specs' ``zoo_configs/...``
paths); LICENSE is in the wheel."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _build_wheel(tmp_path: Path) -> Path:
    """A wheel built from a copy of the sources (so the checkout gets no build/ or egg-info)."""
    src = tmp_path / "src"
    src.mkdir()
    for name in ("setup.cfg", "pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, src / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for name in ("zoo_configs", "tuning"):
        shutil.copytree(ROOT / name, src / name, ignore=ignore)
    shutil.copytree(ROOT / "sb3_trustcomm", src / "sb3_trustcomm", symlinks=True, ignore=ignore)
    for link in (src / "sb3_trustcomm" / "data" / "demo_checkpoints").rglob("*"):  # the demo's run folders
        if link.is_symlink():
            target = (ROOT / link.relative_to(src)).resolve()
            shutil.copytree(target, src / target.relative_to(ROOT), ignore=ignore)
    cmd = [sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "--no-build-isolation", "-q", "-w", str(tmp_path)]
    subprocess.run(cmd, check=True, capture_output=True, timeout=300)
    [wheel] = tmp_path.glob("sb3_trustcomm-*.whl")
    return wheel


def test_checkout_links_are_the_shipped_configs() -> None:
    from sb3_trustcomm.config import default_config_path
    from sb3_trustcomm.config.loading import shipped_study_path

    path = default_config_path("trustcomm", "ppo")
    assert path.is_file() and path.read_bytes() == (ROOT / "zoo_configs" / "trustcomm_ppo.yml").read_bytes()
    assert shipped_study_path("trustcomm_intersection") == shipped_study_path("tuning/trustcomm_intersection.yml")
    assert (
        shipped_study_path("trustcomm_intersection").read_bytes() == (ROOT / "tuning/trustcomm_intersection.yml").read_bytes()
    )
    assert shipped_study_path("no_such_study") is None


def test_wheel_ships_configs_studies_and_license(tmp_path: Path) -> None:
    names = set(zipfile.ZipFile(_build_wheel(tmp_path)).namelist())
    for path in sorted((ROOT / "zoo_configs").glob("*.yml")):
        assert f"sb3_trustcomm/data/zoo_configs/{path.name}" in names
    for path in sorted((ROOT / "tuning").glob("*.yml")):
        assert f"sb3_trustcomm/data/tuning/{path.name}" in names
    assert "sb3_trustcomm/data/tuning/README.md" in names
    demo = ROOT / "sb3_trustcomm" / "data" / "demo_checkpoints"
    entries = json.loads((demo / "manifest.json").read_text())
    listed = {e["path"] for e in entries} | {f["path"] for e in entries for f in e["files"]}
    shipped = {n.removeprefix("sb3_trustcomm/data/demo_checkpoints/") for n in names if "/demo_checkpoints/" in n}
    assert shipped == listed | {"manifest.json"}  # every listed file, nothing else
    assert any(n.endswith("licenses/LICENSE") for n in names)


@pytest.mark.slow
def test_installed_package_trains_tunes_and_demos_from_another_folder(tmp_path: Path) -> None:
    wheel = _build_wheel(tmp_path)
    site = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site), str(wheel)], check=True)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {**os.environ, "PYTHONPATH": str(site)}
    probe = "import sb3_trustcomm, sys; print(sb3_trustcomm.__file__)"
    where = subprocess.run([sys.executable, "-c", probe], cwd=elsewhere, env=env, capture_output=True, text=True, check=True)
    assert where.stdout.strip().startswith(str(site))  # the installed copy, not the checkout
    train = [sys.executable, "-m", "sb3_trustcomm", "train", "--env", "TrustComm/CommRelay-v0", "-n", "64", "--out", "r"]
    subprocess.run([*train, "--no-progress-bar"], cwd=elsewhere, env=env, check=True, capture_output=True, timeout=600)
    assert (elsewhere / "r" / "model.zip").is_file()
    tune = [sys.executable, "-m", "sb3_trustcomm", "tune", "--study", "trustcomm_commrelay", "-n", "64", "--n-trials", "1"]
    tune += ["--n-eval-episodes", "1", "--n-evaluations", "1", "--out", "t"]
    subprocess.run(tune, cwd=elsewhere, env=env, check=True, capture_output=True, timeout=600)
    assert (elsewhere / "t" / "trials.csv").is_file()
    demo = [sys.executable, "-m", "sb3_trustcomm", "demo", "--n-episodes", "1", "--out", "d"]
    done = subprocess.run(demo, cwd=elsewhere, env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    assert str(site / "sb3_trustcomm" / "data" / "demo_checkpoints") in done.stdout  # the installed copy, sha256 ok
    assert (elsewhere / "d" / "summary.json").is_file()


def test_demo_package_data_is_the_demo_picks_of_the_shipped_manifest() -> None:
    """``data/demo_checkpoints`` holds exactly what ``trustcomm demo`` picks from ``checkpoints/``, byte for byte."""
    from sb3_trustcomm.config.loading import shipped_path
    from sb3_trustcomm.experiment.demo import DEMO_ENV, pick_checkpoints

    picked = pick_checkpoints(ROOT / "checkpoints", DEMO_ENV)
    packaged = pick_checkpoints(shipped_path("demo_checkpoints"), DEMO_ENV)  # every sha256 verified
    assert [e for e, _ in packaged] == [e for e, _ in picked], (
        "sb3_trustcomm/data/demo_checkpoints/manifest.json must list checkpoints/manifest.json's entries of the demo "
        "picks (and link their run folders)"
    )
    assert [p.resolve() for _, p in packaged] == [p.resolve() for _, p in picked]


def test_demo_reads_the_packaged_checkpoints_outside_a_checkout(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from sb3_trustcomm.config.loading import shipped_path
    from sb3_trustcomm.experiment.demo import checkpoint_root

    monkeypatch.chdir(tmp_path)
    assert checkpoint_root() == shipped_path("demo_checkpoints")
    assert checkpoint_root("mine") == Path("mine")  # an explicit folder is never replaced
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "manifest.json").write_text("[]")
    assert checkpoint_root() == Path("checkpoints")  # a local checkpoint set wins


def test_campaign_spec_zoo_config_paths_resolve_outside_a_checkout(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from sb3_trustcomm.config import ConfigError
    from sb3_trustcomm.config.loading import shipped_path
    from sb3_trustcomm.experiment.campaign.spec import load_spec

    monkeypatch.chdir(tmp_path)
    spec = load_spec(ROOT / "experiments" / "paper" / "campaign.yml")
    assert spec.methods["trustcomm"] == str(shipped_path("zoo_configs", "trustcomm_ppo.yml"))
    assert all(Path(p).is_file() for p in spec.methods.values())
    (tmp_path / "zoo_configs").mkdir()  # a file of that name in the working directory still wins
    (tmp_path / "zoo_configs" / "trustcomm_ppo.yml").write_bytes((ROOT / "zoo_configs" / "trustcomm_ppo.yml").read_bytes())
    assert load_spec(ROOT / "experiments" / "paper" / "campaign.yml").methods["trustcomm"] == "zoo_configs/trustcomm_ppo.yml"
    bad = tmp_path / "bad.yml"
    text = (ROOT / "experiments" / "paper" / "campaign.yml").read_text()
    bad.write_text(text.replace("zoo_configs/magic_ppo.yml", "zoo_configs/no_such.yml"))
    with pytest.raises(ConfigError, match=r"methods\.magic\.config.*zoo_configs/no_such\.yml"):
        load_spec(bad)
