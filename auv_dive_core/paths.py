"""Locate the package's configuration files (installed share dir, venv prefix, source tree)."""
from __future__ import annotations

import os
import sys
from pathlib import Path

from auv_dive_core.errors import ConfigError

__all__ = ['config_dirs', 'config_path', 'resolve_config']

PACKAGE = 'auv_dive'


def config_dirs() -> list[Path]:
    """
    Return the candidate config directories, in search order.

    1. ``<share>/auv_dive/config`` from the ament index, when ``AMENT_PREFIX_PATH`` is set
       and the package is registered there;
    2. ``<sys.prefix>/share/auv_dive/config`` (a pip/venv install with data files);
    3. the source tree's ``config/`` next to the Python packages.
    """
    dirs: list[Path] = []
    if os.environ.get('AMENT_PREFIX_PATH'):
        try:
            # optional: only a ROS install (or the ROS wheels) has the ament index
            from ament_index_python.packages import get_package_share_directory
            dirs.append(Path(get_package_share_directory(PACKAGE)) / 'config')
        except (ImportError, LookupError, ValueError, OSError):
            # PackageNotFoundError derives from KeyError (a LookupError).
            pass
    dirs.append(Path(sys.prefix) / 'share' / PACKAGE / 'config')
    dirs.append(Path(__file__).resolve().parents[1] / 'config')
    return dirs


def config_path(name: str) -> Path:
    """
    Return the path of the config file ``name`` (e.g. ``'remus100.yaml'``).

    Raises
    ------
    ConfigError
        When no candidate directory holds the file; the message lists them.

    """
    if not name or Path(name).name != name:
        msg = f'config file name must be a bare file name, got {name!r}'
        raise ConfigError(msg)
    dirs = config_dirs()
    for d in dirs:
        candidate = d / name
        if candidate.is_file():
            return candidate
    searched = ', '.join(str(d) for d in dirs)
    msg = f'config file {name!r} not found in any of: {searched}'
    raise ConfigError(msg)


def resolve_config(name_or_path: str | os.PathLike[str]) -> Path:
    """Return ``name_or_path`` itself when it is an existing file, else ``config_path(name)``."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    if path.name != str(name_or_path):
        msg = f'config file {str(name_or_path)!r} does not exist'
        raise ConfigError(msg)
    return config_path(path.name)
