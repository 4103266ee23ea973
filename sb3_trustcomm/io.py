"""Atomic file writes: results JSON, text, checkpoints.

Every writer follows the same protocol, so a crash or an exception never leaves a half-written file at the target:

1. write to a temporary file *in the same directory* as the target (so the final rename never crosses file systems),
2. ``flush`` + ``os.fsync`` the temporary file,
3. ``os.replace`` it onto the target (atomic on POSIX and Windows),
4. best-effort ``fsync`` of the directory so the rename itself is durable.

The file gets the mode a plain ``open(path, "w")`` would give it (``mkstemp`` alone makes it 0600): a file that is
replaced keeps its mode, a new one gets ``0666`` less the process umask (0644 under the usual umask 022, like the
files SB3 and TensorBoard write).

On any exception the temporary file is removed and the previous content of the target (if any) is untouched.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np

__all__ = [
    "atomic_open",
    "atomic_save_model",
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_text",
    "to_jsonable",
]

PathLike = str | os.PathLike


def _fsync_dir(directory: Path) -> None:
    """Best-effort fsync of a directory entry (not supported on every platform / file system)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _umask() -> int:
    """The process umask, read without changing it where ``/proc`` says it (Linux), else by setting and restoring."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _target_mode(target: Path) -> int:
    """The permission bits ``target`` should get: its own if it exists, else ``0666 & ~umask``."""
    try:
        return target.stat().st_mode & 0o7777
    except OSError:
        return 0o666 & ~_umask()


@contextlib.contextmanager
def atomic_open(path: PathLike, mode: str = "w", encoding: str | None = "utf-8") -> Iterator[IO[Any]]:
    """Open a temporary file next to ``path``; on a clean exit it atomically replaces ``path``.

    :param path: the final destination. Its parent directory is created if missing.
    :param mode: ``"w"`` (text) or ``"wb"`` (binary). Appending is not atomic and is refused.
    :param encoding: text encoding (ignored in binary mode).
    :raises ValueError: if ``mode`` is not a write mode.

    Example::

        with atomic_open("results.json") as f:
            json.dump(obj, f)
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open supports mode 'w' or 'wb', got mode={mode!r}")
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    tmp = Path(tmp_name)
    try:
        os.fchmod(fd, _target_mode(target))
        if "b" in mode:
            f: IO[Any] = os.fdopen(fd, mode)
        else:
            f = os.fdopen(fd, mode, encoding=encoding, newline="")
        with f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    _fsync_dir(target.parent)


def atomic_write_bytes(path: PathLike, data: bytes) -> Path:
    """Atomically write ``data`` to ``path``. Returns the path."""
    with atomic_open(path, "wb") as f:
        f.write(data)
    return Path(path)


def atomic_write_text(path: PathLike, text: str, encoding: str = "utf-8") -> Path:
    """Atomically write ``text`` to ``path``. Returns the path."""
    with atomic_open(path, "w", encoding=encoding) as f:
        f.write(text)
    return Path(path)


def to_jsonable(obj: Any) -> Any:
    """Convert ``obj`` into plain JSON types.

    numpy scalars/arrays and torch tensors become Python numbers/lists, dataclasses (and objects with ``to_dict``)
    become dicts, tuples and sets become lists, paths become strings, and non-finite floats (NaN, +-inf) become
    ``None`` so the output is strict JSON (``allow_nan=False``).

    :raises TypeError: naming the type of an object that has no JSON form.
    """
    if obj is None or isinstance(obj, bool | str):
        return obj
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        value = float(obj)
        return value if math.isfinite(value) else None
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if hasattr(obj, "detach") and hasattr(obj, "cpu") and hasattr(obj, "tolist"):  # torch.Tensor without importing torch
        return to_jsonable(obj.detach().cpu().tolist())
    if hasattr(obj, "to_dict") and callable(obj.to_dict):
        return to_jsonable(obj.to_dict())
    if hasattr(obj, "__dataclass_fields__"):
        import dataclasses

        return to_jsonable(dataclasses.asdict(obj))
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple | set | frozenset):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError(f"cannot convert object of type {type(obj).__name__} to JSON: {obj!r}")


def atomic_write_json(path: PathLike, obj: Any, indent: int | None = 2, sort_keys: bool = False) -> Path:
    """Atomically write ``obj`` as strict JSON (see :func:`to_jsonable` for the conversions). Returns the path.

    The object is fully serialised *before* the file is touched, so an unserialisable object raises ``TypeError``
    and leaves any previous file intact.
    """
    text = json.dumps(to_jsonable(obj), indent=indent, sort_keys=sort_keys, allow_nan=False)
    return atomic_write_text(path, text + "\n")


def atomic_save_model(model: Any, path: PathLike) -> Path:
    """Atomically save an SB3 model (anything with ``save(file_obj)``) to ``path``.

    SB3's ``save`` accepts an open binary file, so the zip archive is written to a temporary file and renamed.
    Unlike ``model.save(str)``, no ``.zip`` suffix is appended: the file lands exactly at ``path``.
    """
    with atomic_open(path, "wb") as f:
        model.save(f)
    return Path(path)
