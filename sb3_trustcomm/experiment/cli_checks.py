"""argparse-level checks shared by the ``trustcomm`` subcommands (:mod:`sb3_trustcomm.experiment.cli` and
:mod:`sb3_trustcomm.experiment.campaign.cli`): refuse a repeated value or an unusable output path before any work."""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["_check_output_dir", "_check_output_file", "_nearest_existing", "_unique"]


def _unique(parser: argparse.ArgumentParser, flag: str, values: Sequence[Any] | None) -> None:
    """Refuse a repeated value (``--seeds 0 0`` replays the same episodes and understates the spread)."""
    values = list(values or [])
    repeated = sorted({str(v) for i, v in enumerate(values) if v in values[:i]})
    if repeated:
        parser.error(f"{flag} {' '.join(map(str, values))}: repeated value(s) {repeated}; give each value once")


def _nearest_existing(path: Path) -> Path:
    path = path.absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _check_output_file(parser: argparse.ArgumentParser, flag: str, path: str | os.PathLike) -> Path:
    """Fail now (not after the work) if ``path`` cannot be written as a file."""
    path = Path(path)
    if path.is_dir():
        parser.error(f"{flag} {str(path)!r} is a directory; give a file path (e.g. {str(path / 'eval.json')!r})")
    base = _nearest_existing(path.parent)
    if not base.is_dir():
        parser.error(f"{flag} {str(path)!r}: {str(base)!r} is a file, not a directory")
    if not os.access(base, os.W_OK | os.X_OK):
        parser.error(f"{flag} {str(path)!r}: {str(base)!r} is not writable")
    if path.exists() and not os.access(path, os.W_OK):
        parser.error(f"{flag} {str(path)!r} is not writable")
    return path


def _check_output_dir(parser: argparse.ArgumentParser, flag: str, path: str | os.PathLike) -> Path:
    """Fail now (not after the work) if ``path`` cannot be used as an output folder."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        parser.error(f"{flag} {str(path)!r} is a file, not a folder")
    base = _nearest_existing(path)
    if not base.is_dir():
        parser.error(f"{flag} {str(path)!r}: {str(base)!r} is a file, not a directory")
    if not os.access(base, os.W_OK | os.X_OK):
        parser.error(f"{flag} {str(path)!r}: {str(base)!r} is not writable")
    return path
