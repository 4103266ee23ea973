"""Zoo YAML files: where the shipped ones live, reading one, and validating its entries."""

from __future__ import annotations

import difflib
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from sb3_trustcomm.config.errors import ConfigError
from sb3_trustcomm.config.run_config import RunConfig
from sb3_trustcomm.config.validation import validate_entry

__all__ = [
    "default_config_path",
    "load_config",
    "load_zoo_file",
    "resolve_shipped",
    "shipped_path",
    "shipped_study_path",
    "validate_file",
]


def shipped_path(*parts: str) -> Path:
    """A file shipped with the package (``sb3_trustcomm/data/``: ``zoo_configs/``, ``tuning/``).

    In a source checkout ``sb3_trustcomm/data/zoo_configs`` and ``.../tuning`` are symlinks to the top-level folders
    (one copy of each file); a wheel (``pip install .``) holds real copies, so the defaults work from any folder.
    """
    return Path(__file__).resolve().parents[1] / "data" / Path(*parts)


def resolve_shipped(path: str | os.PathLike) -> str:
    """``path`` where it names a file; else, for a relative ``zoo_configs/<name>`` or ``tuning/<name>`` (the form the
    shipped campaign specs and docs use, relative to a checkout's root), the package's copy where it has one; else
    ``path`` unchanged, for the caller to report as missing. So the shipped specs work from any folder after
    ``pip install .``, and a file of that name in the working directory still wins."""
    text = os.fspath(path)
    parts = Path(text).parts
    if os.path.isfile(text) or Path(text).is_absolute() or len(parts) != 2 or parts[0] not in ("zoo_configs", "tuning"):
        return text
    shipped = shipped_path(*parts)
    return str(shipped) if shipped.is_file() else text


def default_config_path(method: str, learner: str = "ppo") -> Path:
    """The shipped ``zoo_configs/<method>_<learner>.yml`` (works in a checkout and after a non-editable install)."""
    return shipped_path("zoo_configs", f"{method}_{learner}.yml")


def shipped_study_path(name: str | os.PathLike) -> Path | None:
    """A shipped study config by name (``trustcomm_intersection`` or ``tuning/trustcomm_intersection.yml``), or None."""
    stem = Path(name).name
    for candidate in (stem, f"{stem}.yml"):
        path = shipped_path("tuning", candidate)
        if path.is_file():
            return path
    return None


def load_zoo_file(path: str | os.PathLike) -> dict[str, dict[str, Any]]:
    """Read a zoo YAML file (``yaml.safe_load``, as rl-zoo does): ``{env_id: entry}``."""
    source = resolve_shipped(path)
    if not os.path.isfile(source):
        raise ConfigError(source, "<file>", source, "no such config file")
    try:
        with open(source) as f:
            data = yaml.safe_load(f)
    except yaml.YAMLError as e:
        raise ConfigError(source, "<yaml>", str(e).splitlines()[0], "not valid YAML") from e
    if not isinstance(data, Mapping):
        raise ConfigError(source, "<top level>", type(data).__name__, "expected a mapping {env_id: hyperparameters}")
    for env_id, entry in data.items():
        if not isinstance(entry, Mapping):
            raise ConfigError(source, str(env_id), entry, "expected a mapping of hyperparameters")
    return dict(data)


def load_config(path: str | os.PathLike, env_id: str, learner: str | None = None, backend: str | None = None) -> RunConfig:
    """Load ``path`` and validate the entry for ``env_id`` (falling back to ``default`` like rl-zoo). ``backend``
    replaces the entry's ``backend:`` before the entry is validated (``trustcomm train --backend``)."""
    source = resolve_shipped(path)
    data = load_zoo_file(source)
    if env_id in data:
        entry = data[env_id]
    elif "default" in data:
        entry = data["default"]
    else:
        close = difflib.get_close_matches(env_id, [str(k) for k in data], n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ConfigError(source, env_id, env_id, f"no entry for this env id; entries: {sorted(map(str, data))}{hint}")
    if backend is not None:
        entry = {**entry, "backend": backend}
    return validate_entry(entry, env_id, source, learner)


def validate_file(path: str | os.PathLike, learner: str | None = None) -> list[RunConfig]:
    """Validate every entry of a zoo file (used by tests and ``trustcomm train --check``)."""
    data = load_zoo_file(path)
    return [
        validate_entry(entry, str(env_id), str(path), learner)
        for env_id, entry in data.items()
        if not str(env_id).startswith("_") and env_id != "default"
    ]
