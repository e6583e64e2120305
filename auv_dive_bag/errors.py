"""Errors raised by auv_dive_bag (bag writing, reading, recovery, replay)."""
from __future__ import annotations


class BagError(Exception):
    """Base class of every auv_dive_bag error."""


class BagExistsError(BagError):
    """The output bag path exists already (a recorder never overwrites a bag)."""


class BagWriteError(BagError):
    """The bag cannot be created or written (unwritable directory, full disk, ...)."""


class BagReadError(BagError):
    """The bag cannot be read at all (not an MCAP file, cut inside the header, ...)."""


class TruncatedBagError(BagReadError):
    """The bag ends before its footer; only a prefix of it is readable."""


class MissingTopicsError(BagError):
    """The bag lacks topics the caller needs; ``missing`` lists them by name."""

    def __init__(self, msg: str, missing: list[str]) -> None:
        super().__init__(msg)
        self.missing = missing


class ReplayError(BagError):
    """Controller replay or report cannot be built from the bag's contents."""
