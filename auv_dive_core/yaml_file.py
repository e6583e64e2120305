"""Reading YAML files with errors that name the file (shared by every config loader)."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

__all__ = ['read_yaml']


def read_yaml(path: str | Path, what: str, error: type[Exception]) -> Any:
    """
    Read and parse a YAML file.

    Parameters
    ----------
    path
        the file.
    what
        what the file is, for messages (e.g. ``'vehicle file'``).
    error
        the exception type to raise (the caller's config error).

    Raises
    ------
    error
        ``cannot read <what> <path>: ...`` or ``invalid YAML in <what> <path>: ...``.

    """
    try:
        text = Path(path).read_text()
    except OSError as exc:
        msg = f'cannot read {what} {path}: {exc}'
        raise error(msg) from exc
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        msg = f'invalid YAML in {what} {path}: {exc}'
        raise error(msg) from exc
