"""Shipped checkpoints: ``checkpoints/manifest.json`` and the checks that guard it.

The manifest is a JSON list, one entry per checkpoint::

    {"path": "TrustComm-LaneMerge-v1/trustcomm/s0/model.zip",   # relative to checkpoints/
     "sha256": "...", "env": "TrustComm/LaneMerge-v1", "method": "trustcomm", "seed": 0,
     "command": "trustcomm campaign run --spec experiments/paper/campaign.yml", "git_commit": "...",
     "timesteps": 200000, "wall_s": 1234.5, "stage": "pretrain",
     "git_commits": ["...", "..."],   # only for a run resumed on another checkout: every one, first to last
     "files": [{"path": ".../run.json", "sha256": "..."}, {"path": ".../eval.json", "sha256": "..."}]}

:func:`add_run` copies a finished run folder's ``model.zip`` (+ ``run.json``, ``config.yml`` and the eval JSON) in
and writes the entry; :func:`load_manifest` refuses, naming the file, any entry whose file is missing or fails its
sha256, and a checkpoint set over :data:`MAX_TOTAL_BYTES`.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import zipfile
from pathlib import Path
from typing import Any

from sb3_trustcomm.io import atomic_write_json

__all__ = [
    "MANIFEST_KEYS",
    "MAX_TOTAL_BYTES",
    "ManifestError",
    "add_run",
    "entry_env_kwargs",
    "load_manifest",
    "sha256_file",
    "slim_model_zip",
]

MANIFEST_KEYS = ("path", "sha256", "env", "method", "seed", "command", "git_commit", "timesteps", "wall_s")
MAX_TOTAL_BYTES = 60 * 1024 * 1024


class ManifestError(ValueError):
    """A shipped checkpoint is missing, corrupt (sha256 mismatch) or the manifest is malformed; names the file."""


def sha256_file(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _check_file(root: Path, rel: str, sha: str, manifest: Path) -> int:
    path = root / rel
    if not path.is_file():
        raise ManifestError(f"{path}: listed in {manifest} but missing")
    actual = sha256_file(path)
    if actual != sha:
        raise ManifestError(f"{path}: sha256 {actual} does not match {manifest} ({sha}); refusing the corrupt file")
    return path.stat().st_size


def load_manifest(root: str | Path = "checkpoints", verify: bool = True) -> list[dict[str, Any]]:
    """The manifest's entries; with ``verify`` every file's sha256 and the total size are checked first."""
    root = Path(root)
    manifest = root / "manifest.json"
    if not manifest.is_file():
        raise ManifestError(f"{manifest}: no manifest")
    try:
        entries = json.loads(manifest.read_text())
    except json.JSONDecodeError as e:
        raise ManifestError(f"{manifest}: not valid JSON ({e})") from None
    if not isinstance(entries, list):
        raise ManifestError(f"{manifest}: expected a list of entries")
    total = 0
    for i, entry in enumerate(entries):
        missing = [k for k in MANIFEST_KEYS if not isinstance(entry, dict) or k not in entry]
        if missing:
            raise ManifestError(f"{manifest}: entry {i} lacks {missing}")
        if Path(entry["path"]).is_absolute() or ".." in Path(entry["path"]).parts:
            raise ManifestError(f"{manifest}: entry {i} path {entry['path']!r} must be relative to {root}")
        if verify:
            total += _check_file(root, entry["path"], entry["sha256"], manifest)
            for extra in entry.get("files", []):
                total += _check_file(root, extra["path"], extra["sha256"], manifest)
    if verify and total > MAX_TOTAL_BYTES:
        raise ManifestError(f"{manifest}: checkpoints total {total / 2**20:.1f} MB > {MAX_TOTAL_BYTES / 2**20:.0f} MB")
    return entries


def entry_env_kwargs(root: str | Path, entry: dict[str, Any]) -> dict[str, Any] | None:
    """The env kwargs a shipped checkpoint was evaluated with: its eval JSON's, else its training config's."""
    folder = (Path(root) / entry["path"]).parent
    if (folder / "eval.json").is_file():
        kwargs = json.loads((folder / "eval.json").read_text()).get("env_kwargs")
        if kwargs is not None:
            return kwargs
    if (folder / "config.yml").is_file() and (folder / "run.json").is_file():
        from sb3_trustcomm.config import load_config

        meta = json.loads((folder / "run.json").read_text())
        return load_config(folder / "config.yml", entry["env"], meta.get("learner")).env_kwargs
    return None


def slim_model_zip(src: str | Path, dst: str | Path) -> Path:
    """Copy an SB3 model zip with the optimizer's per-parameter state (Adam moments) dropped, members deflated.

    The moments are two thirds of a zip and play no part in evaluating or rendering a model. The zip still loads
    with ``load_model`` (the optimizer keeps its parameter groups, so SB3's exact-match load holds); training from it
    (``--init-from``) starts with fresh Adam moments. Written atomically; the same ``src`` gives the same bytes.
    """
    import io

    import torch

    from sb3_trustcomm.io import atomic_write_bytes

    buf = io.BytesIO()
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = zin.read(info.filename)
            if info.filename == "policy.optimizer.pth":
                state = torch.load(io.BytesIO(data), map_location="cpu", weights_only=False)
                state["state"] = {}
                out = io.BytesIO()
                torch.save(state, out)
                data = out.getvalue()
            # the source member's name and timestamp, not now: the same model slims to the same bytes (and sha256)
            # every time, so re-adding a run whose model did not change leaves its shipped file as it is
            zout.writestr(zipfile.ZipInfo(info.filename, date_time=info.date_time), data, zipfile.ZIP_DEFLATED)
    return atomic_write_bytes(dst, buf.getvalue())


def _model_timesteps(path: Path) -> int:
    with zipfile.ZipFile(path) as archive:
        return int(json.loads(archive.read("data"))["num_timesteps"])


def add_run(
    run_dir: str | Path,
    root: str | Path = "checkpoints",
    dest: str | None = None,
    eval_json: str | Path | None = None,
    command: str | None = None,
    slim: bool = True,
) -> dict[str, Any]:
    """Copy a finished run folder into ``root`` and add (or replace) its manifest entry; returns the entry.

    Metadata comes from the run folder: ``run.json`` (env, method, seed), the model zip (timesteps), ``cell.json`` one
    level up for campaign runs (command, git commit), ``progress*.csv`` (training wall time). ``dest`` defaults to
    ``<env-slug>/<method>/s<seed>/<run folder name>``. ``slim`` ships the model without its optimizer moments
    (:func:`slim_model_zip`, about a third of the size); the entry says which.
    """
    from sb3_trustcomm.experiment.logs import training_wall_s
    from sb3_trustcomm.experiment.provenance import git_commit

    run_dir, root = Path(run_dir), Path(root)
    model = run_dir / "model.zip"
    meta_path = run_dir / "run.json"
    if not model.is_file() or not meta_path.is_file():
        raise ManifestError(f"{run_dir}: not a finished run folder (needs model.zip and run.json)")
    meta = json.loads(meta_path.read_text())
    cell_path = run_dir.parent / "cell.json"
    cell = json.loads(cell_path.read_text()) if cell_path.is_file() else {}
    env, method, seed = meta["env_id"], meta["method"], int(meta["seed"])
    dest = dest or f"{env.replace('/', '-')}/{method}/s{seed}/{run_dir.name}"
    target = root / dest
    if eval_json is None:
        stage_eval = {"pretrain": "zero_shot.json", "retrain": "retrain_eval.json"}.get(run_dir.name)
        for candidate in (run_dir / "eval.json", run_dir.parent / stage_eval if stage_eval else None):
            if candidate is not None and candidate.is_file():
                eval_json = candidate
                break
    target.mkdir(parents=True, exist_ok=True)
    files = []
    companions = [(meta_path, "run.json"), (run_dir / "config.yml", "config.yml"), (eval_json, "eval.json")]
    companions += [(run_dir / n, n) for n in ("done.json", "ceiling.json")]  # campaign stage summary (pretraining)
    companions += [(p, p.name) for p in sorted(run_dir.glob("progress*.csv"))]  # the learning curve (Fig. 5)
    for src, name in companions:
        if src is not None and Path(src).is_file():
            shutil.copyfile(src, target / name)
            files.append({"path": f"{dest}/{name}", "sha256": sha256_file(target / name)})
    if slim:
        slim_model_zip(model, target / "model.zip")
    else:
        shutil.copyfile(model, target / "model.zip")
    if meta.get("command"):
        command = command or meta["command"]
    entry = {
        "path": f"{dest}/model.zip",
        "sha256": sha256_file(target / "model.zip"),
        "env": env,
        "method": method,
        "seed": seed,
        "command": command or cell.get("command") or _train_command(meta),
        "git_commit": meta.get("git_commit") or cell.get("git_commit") or git_commit(),
        "timesteps": _model_timesteps(model),
        "wall_s": round(training_wall_s(run_dir), 1),
        "stage": run_dir.name if cell else "train",
        "init_from": meta.get("init_from"),
        "optimizer_state": "dropped (evaluation only; Adam moments reset)" if slim else "kept",
        "files": files,
    }
    later = [r.get("git_commit") for r in meta.get("resumed", []) if r.get("git_commit")]
    if any(c != entry["git_commit"] for c in later):  # trained across a code change: every checkout, in order
        entry["git_commits"] = list(dict.fromkeys([entry["git_commit"], *later]))
    manifest = root / "manifest.json"
    previous = manifest.read_text() if manifest.is_file() else None
    entries = json.loads(previous) if previous else []
    paths = [e["path"] for e in entries]
    if entry["path"] in paths:  # replaced where it stands: the manifest's order does not churn
        entries[paths.index(entry["path"])] = entry
    else:
        entries.append(entry)
    atomic_write_json(manifest, entries)
    try:
        load_manifest(root)  # size limit and every sha256, including the new files
    except ManifestError:
        if previous is None:
            manifest.unlink()
        else:
            manifest.write_text(previous)
        shutil.rmtree(target, ignore_errors=True)
        raise
    return entry


def _train_command(meta: dict[str, Any]) -> str:
    cmd = f"trustcomm train --env {meta['env_id']} --method {meta['method']} -c {meta['config']} --seed {meta['seed']}"
    cmd += f" -n {meta['n_timesteps']}"
    if meta.get("init_from"):
        cmd += f" --init-from {meta['init_from']}"
    return cmd
