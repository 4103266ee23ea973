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
import os
import re
import shutil
import zipfile
from pathlib import Path
from typing import Any

from sb3_trustcomm.io import to_jsonable

__all__ = [
    "MANIFEST_KEYS",
    "MAX_TOTAL_BYTES",
    "ManifestError",
    "add_run",
    "entry_env_kwargs",
    "listing_manifest",
    "load_manifest",
    "sha256_file",
    "slim_model_zip",
]

MANIFEST_KEYS = ("path", "sha256", "env", "method", "seed", "command", "git_commit", "timesteps", "wall_s")
MAX_TOTAL_BYTES = 60 * 1024 * 1024
_SHA256 = re.compile(r"[0-9a-f]{64}")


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


def _check_rel(manifest: Path, where: str, rel: Any, root: Path) -> str:
    """A listed path: a non-empty string relative to ``root`` that stays inside it."""
    if not isinstance(rel, str) or not rel.strip():
        raise ManifestError(f"{manifest}: {where} path {rel!r} must be a non-empty string")
    if Path(rel).is_absolute() or ".." in Path(rel).parts:
        raise ManifestError(f"{manifest}: {where} path {rel!r} must be relative to {root}")
    return Path(rel).as_posix()


def _check_sha(manifest: Path, where: str, sha: Any) -> None:
    if not isinstance(sha, str) or not _SHA256.fullmatch(sha):
        raise ManifestError(f"{manifest}: {where} sha256 {sha!r} is not a 64-digit hex digest")


def _read_entries(manifest: Path, root: Path) -> list[dict[str, Any]]:
    """The entries of ``manifest``, checked for form: a JSON list of objects with :data:`MANIFEST_KEYS`, relative
    paths, hex digests, ``files`` a list of ``{path, sha256}``, and no file listed twice."""
    try:
        entries = json.loads(manifest.read_text())
    except OSError as e:
        raise ManifestError(f"{manifest}: cannot be read ({e.strerror or e})") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ManifestError(f"{manifest}: not valid JSON ({e})") from None
    if not isinstance(entries, list):
        raise ManifestError(f"{manifest}: expected a list of entries, got {type(entries).__name__}")
    seen: dict[str, str] = {}
    for i, entry in enumerate(entries):
        missing = [k for k in MANIFEST_KEYS if not isinstance(entry, dict) or k not in entry]
        if missing:
            raise ManifestError(f"{manifest}: entry {i} lacks {missing}")
        files = entry.get("files", [])
        if not isinstance(files, list) or not all(isinstance(f, dict) and {"path", "sha256"} <= set(f) for f in files):
            raise ManifestError(f"{manifest}: entry {i} 'files' must be a list of {{path, sha256}} objects")
        for where, item in [(f"entry {i}", entry), *((f"entry {i} file {k}", f) for k, f in enumerate(files))]:
            rel = _check_rel(manifest, where, item["path"], root)
            _check_sha(manifest, where, item["sha256"])
            if rel in seen:
                raise ManifestError(f"{manifest}: {rel} is listed twice ({seen[rel]} and {where}); list each file once")
            seen[rel] = where
    return entries


def load_manifest(root: str | Path = "checkpoints", verify: bool = True, allow_empty: bool = False) -> list[dict[str, Any]]:
    """The manifest's entries, checked for form (:func:`_read_entries`); with ``verify`` every file's sha256 and the
    total size are checked too. An empty list is refused unless ``allow_empty`` (nothing would be checked or
    reproduced)."""
    root = Path(root)
    manifest = root / "manifest.json"
    if not manifest.is_file():
        raise ManifestError(f"{manifest}: no manifest")
    entries = _read_entries(manifest, root)
    if not entries and not allow_empty:
        raise ManifestError(f"{manifest}: lists no checkpoint (an empty list); add one with `trustcomm checkpoints add`")
    total = 0
    if verify:
        for entry in entries:
            total += _check_file(root, entry["path"], entry["sha256"], manifest)
            for extra in entry.get("files", []):
                total += _check_file(root, extra["path"], extra["sha256"], manifest)
    if verify and total > MAX_TOTAL_BYTES:
        raise ManifestError(f"{manifest}: checkpoints total {total / 2**20:.1f} MB > {MAX_TOTAL_BYTES / 2**20:.0f} MB")
    return entries


def listing_manifest(path: str | Path) -> tuple[Path, bool] | None:
    """``(manifest, listed)`` when ``path`` lies in a shipped checkpoint folder: the nearest ``manifest.json`` above
    it lists a file in ``path``'s folder; ``listed`` says whether it lists ``path`` itself (its sha256 would no longer
    match if it were written). A manifest that cannot be read counts as listing every folder below it. None otherwise.
    """
    target = Path(path).resolve()
    folder = target.parent
    for root in [folder, *folder.parents]:
        manifest = root / "manifest.json"
        if not manifest.is_file():
            continue
        try:
            entries = _read_entries(manifest, root)
        except ManifestError:
            return manifest, True
        listed = {(root / item["path"]).resolve() for e in entries for item in (e, *e.get("files", []))}
        if target in listed or any(p.parent == folder for p in listed):
            return manifest, target in listed
    return None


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
    from sb3_trustcomm.io import atomic_write_bytes

    return atomic_write_bytes(dst, _slim_model_bytes(src))


def _slim_model_bytes(src: str | Path) -> bytes:
    """The bytes :func:`slim_model_zip` writes."""
    import io

    import torch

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
    return buf.getvalue()


def _read_model(path: Path, slim: bool) -> tuple[bytes, int]:
    """The bytes to ship for a model zip (slimmed or as is) and its ``num_timesteps``; :class:`ManifestError` naming
    the file when it is not a readable SB3 zip."""
    try:
        with zipfile.ZipFile(path) as archive:
            timesteps = int(json.loads(archive.read("data"))["num_timesteps"])
        return (_slim_model_bytes(path) if slim else path.read_bytes()), timesteps
    except (KeyboardInterrupt, MemoryError):
        raise
    except Exception as e:  # BadZipFile, a missing member, a torch unpickling error: one message, no traceback
        raise ManifestError(f"{path}: not a readable SB3 model zip ({type(e).__name__}: {e})") from None


def _read_json_object(path: Path, what: str, required: tuple[str, ...] = ()) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except OSError as e:
        raise ManifestError(f"{path}: {what} cannot be read ({e.strerror or e})") from None
    except (ValueError, UnicodeDecodeError) as e:
        raise ManifestError(f"{path}: {what} is corrupt (not valid JSON: {e})") from None
    if not isinstance(data, dict):
        raise ManifestError(f"{path}: {what} is corrupt (expected a JSON object, got {type(data).__name__})")
    missing = [k for k in required if k not in data]
    if missing:
        raise ManifestError(f"{path}: {what} is corrupt (missing key(s) {missing})")
    return data


def _check_dest(root: Path, dest: str) -> str:
    """``dest`` as a folder below ``root``; :class:`ManifestError` naming it when it leaves ``root`` or a file is in
    the way."""
    if not dest.strip() or Path(dest).is_absolute() or ".." in Path(dest).parts or Path(dest).as_posix() == ".":
        raise ManifestError(f"--dest {dest!r}: expected a folder below {root} (relative, without '..')")
    if root.exists() and not root.is_dir():
        raise ManifestError(f"--root {str(root)!r} is a file, not a folder")
    folder = root
    for part in Path(dest).parts:
        folder = folder / part
        if folder.exists() and not folder.is_dir():
            raise ManifestError(f"--dest {dest!r}: {folder} is a file, not a folder")
    return Path(dest).as_posix()


def _eval_json(run_dir: Path, eval_json: str | Path | None) -> Path | None:
    """The eval JSON to ship: ``eval_json`` (must exist), else ``<run>/eval.json`` or the campaign stage's JSON."""
    if eval_json is not None:
        if not Path(eval_json).is_file():
            raise ManifestError(f"--eval {str(eval_json)!r}: no such file")
        found: Path | None = Path(eval_json)
    else:
        from sb3_trustcomm.experiment.run_resolve import beside_eval_json

        found = beside_eval_json(run_dir)
    if found is not None:
        _read_json_object(found, "eval JSON")
    return found


def _check_other_entries(root: Path, others: list[dict[str, Any]], new_files: dict[str, bytes], run_dir: Path) -> None:
    """Every other entry's files are present and match (else the add would be refused after the copy), none of
    them would be overwritten by ``new_files``, and the total with the new files stays under the limit."""
    manifest = root / "manifest.json"
    total = sum(len(b) for b in new_files.values())
    for other in others:
        for item in (other, *other.get("files", [])):
            rel = Path(item["path"]).as_posix()
            if rel in new_files:
                raise ManifestError(
                    f"{root / rel}: listed by the entry of {other['path']} in {manifest}; adding {run_dir} there "
                    "would overwrite it: give another --dest"
                )
            total += _check_file(root, item["path"], item["sha256"], manifest)
    if total > MAX_TOTAL_BYTES:
        raise ManifestError(
            f"{manifest}: with {run_dir} the checkpoints would total {total / 2**20:.1f} MB > {MAX_TOTAL_BYTES / 2**20:.0f} MB"
        )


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

    Everything is checked before the first write: the run folder's files, ``dest``, the manifest's form, every other
    entry's files (present, sha256) and the size limit with the new files counted. The files and then the manifest
    are written atomically; if any write fails, every file and folder is put back as it was (:func:`_write_all`).
    :raises ManifestError: naming the file, entry or value that is refused; nothing is written then.
    """
    from sb3_trustcomm.experiment.logs import training_wall_s
    from sb3_trustcomm.experiment.provenance import git_commit

    run_dir, root = Path(run_dir), Path(root)
    manifest = root / "manifest.json"
    model = run_dir / "model.zip"
    meta_path = run_dir / "run.json"
    if not model.is_file() or not meta_path.is_file():
        raise ManifestError(f"{run_dir}: not a finished run folder (needs model.zip and run.json)")
    meta = _read_json_object(meta_path, "run metadata", ("env_id", "method", "seed"))
    env, method = meta["env_id"], meta["method"]
    if not isinstance(env, str) or not isinstance(method, str) or not isinstance(meta["seed"], int):
        raise ManifestError(f"{meta_path}: run metadata is corrupt (env_id, method must be strings, seed an integer)")
    seed = int(meta["seed"])
    cell_path = run_dir.parent / "cell.json"
    cell = _read_json_object(cell_path, "campaign cell metadata") if cell_path.is_file() else {}
    dest = _check_dest(root, dest if dest is not None else f"{env.replace('/', '-')}/{method}/s{seed}/{run_dir.name}")
    eval_json = _eval_json(run_dir, eval_json)

    # the files to ship, in memory: nothing below root changes until every check has passed
    model_bytes, timesteps = _read_model(model, slim)
    companions = [(meta_path, "run.json"), (run_dir / "config.yml", "config.yml"), (eval_json, "eval.json")]
    companions += [(run_dir / n, n) for n in ("done.json", "ceiling.json")]  # campaign stage summary (pretraining)
    companions += [(p, p.name) for p in sorted(run_dir.glob("progress*.csv"))]  # the learning curve (Fig. 5)
    new_files: dict[str, bytes] = {}
    for src, name in companions:
        if src is not None and Path(src).is_file():
            new_files[f"{dest}/{name}"] = Path(src).read_bytes()
    new_files[f"{dest}/model.zip"] = model_bytes

    entries = load_manifest(root, verify=False, allow_empty=True) if manifest.exists() else []
    path = f"{dest}/model.zip"
    _check_other_entries(root, [e for e in entries if Path(e["path"]).as_posix() != path], new_files, run_dir)

    sha = {rel: hashlib.sha256(data).hexdigest() for rel, data in new_files.items()}
    if meta.get("command"):
        command = command or meta["command"]
    entry = {
        "path": path,
        "sha256": sha[path],
        "env": env,
        "method": method,
        "seed": seed,
        "command": command or cell.get("command") or _train_command(meta),
        "git_commit": meta.get("git_commit") or cell.get("git_commit") or git_commit(),
        "timesteps": timesteps,
        "wall_s": round(training_wall_s(run_dir), 1),
        "stage": run_dir.name if cell else "train",
        "init_from": meta.get("init_from"),
        "optimizer_state": "dropped (evaluation only; Adam moments reset)" if slim else "kept",
        "files": [{"path": rel, "sha256": sha[rel]} for rel in new_files if rel != path],
    }
    resumed = meta.get("resumed") if isinstance(meta.get("resumed"), list) else []
    later = [r.get("git_commit") for r in resumed if isinstance(r, dict) and r.get("git_commit")]
    if any(c != entry["git_commit"] for c in later):  # trained across a code change: every checkout, in order
        entry["git_commits"] = list(dict.fromkeys([entry["git_commit"], *later]))
    paths = [Path(e["path"]).as_posix() for e in entries]
    if path in paths:  # replaced where it stands: the manifest's order does not churn
        entries[paths.index(path)] = entry
    else:
        entries.append(entry)
    writes = [(root / rel, data) for rel, data in new_files.items()]
    writes.append((manifest, (json.dumps(to_jsonable(entries), indent=2, allow_nan=False) + "\n").encode()))
    _write_all(writes, check=lambda: load_manifest(root))
    return entry


def _write_all(writes: list[tuple[Path, bytes]], check: Any = None) -> None:
    """Write each ``(path, bytes)`` atomically, in order, then call ``check``; if a write or the check fails, every
    file is put back (the same inode, mode and bytes: the old file is kept as a hard link, or a copy, until the end)
    and every folder this call created is removed, then the error is raised. A file whose bytes do not change is
    left alone."""
    from sb3_trustcomm.io import atomic_write_bytes

    kept: list[tuple[Path, Path | None]] = []  # (target, saved original or None if the target did not exist)
    created: list[Path] = []
    try:
        for target, data in writes:
            missing = [p for p in reversed(target.parents) if not p.exists()]
            for folder in missing:
                folder.mkdir()
                created.append(folder)
            if target.is_file():
                if target.read_bytes() == data:
                    continue
                saved = target.with_name(f".{target.name}.before-add")
                saved.unlink(missing_ok=True)
                try:
                    os.link(target, saved)
                except OSError:
                    shutil.copy2(target, saved)
                kept.append((target, saved))
            else:
                kept.append((target, None))
            atomic_write_bytes(target, data)
        if check is not None:
            check()
    except BaseException:
        for target, saved in reversed(kept):
            if saved is None:
                target.unlink(missing_ok=True)
            elif target.exists() and os.path.samefile(saved, target):  # not replaced yet (rename of a hard link
                saved.unlink()  # onto itself does nothing, so the saved name has to go by itself)
            else:
                os.replace(saved, target)
        for folder in reversed(created):
            shutil.rmtree(folder, ignore_errors=True)  # created by this call: holds only what it wrote
        raise
    for _, saved in kept:
        if saved is not None:
            saved.unlink(missing_ok=True)


def _train_command(meta: dict[str, Any]) -> str:
    missing = [k for k in ("config", "n_timesteps") if k not in meta]
    if missing:
        raise ManifestError(f"run metadata lacks {missing} to write the training command from: give --command")
    cmd = f"trustcomm train --env {meta['env_id']} --method {meta['method']} -c {meta['config']} --seed {meta['seed']}"
    cmd += f" -n {meta['n_timesteps']}"
    if meta.get("init_from"):
        cmd += f" --init-from {meta['init_from']}"
    return cmd
