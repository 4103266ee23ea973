"""The config error type: every problem names the file, the key path and the offending value."""

from __future__ import annotations

import os
from typing import Any

from sb3_trustcomm.envs.config import ConfigError as _EnvConfigError

__all__ = ["ConfigError"]


class ConfigError(_EnvConfigError):
    """A config problem: names the file, the key path and the value.

    A subclass of the envs' ``ConfigError`` (what ``sb3_trustcomm.ConfigError`` exports), so one ``except`` catches
    both bad YAML entries and bad env configs.
    """

    def __init__(self, source: str | os.PathLike | None, key: str, value: Any, reason: str):
        self.source = str(source) if source is not None else "<config>"
        self.key = key
        self.value = value
        self.reason = reason
        super().__init__(f"{self.source}: {key}={value!r}: {reason}")
