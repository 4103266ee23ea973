"""The config error type (one class for env configs and config files; defined with the env configs, the lowest
layer): a file problem names the file, the key path and the offending value, ``ConfigError(source, key, value, reason)``.
"""

from sb3_trustcomm.envs.config import ConfigError

__all__ = ["ConfigError"]
