"""Packaging (issue 10): the shipped zoo configs and study configs are package data, so a non-editable install
works from any folder; LICENSE is in the wheel."""

from __future__ import annotations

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
    assert any(n.endswith("licenses/LICENSE") for n in names)


@pytest.mark.slow
def test_installed_package_trains_and_tunes_from_another_folder(tmp_path: Path) -> None:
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
