"""Error types shared by every layer (configuration files and values)."""
from __future__ import annotations

__all__ = ['ConfigError']


class ConfigError(ValueError):
    """A configuration file or value is invalid; the message names the key (and the file)."""
